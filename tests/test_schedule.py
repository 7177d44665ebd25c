"""Contact schedules (issue 11): phases, lift-off and touch-down, the inelastic impact, and
the shipped lift-foot scenario in our engine and in MuJoCo."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from stance import dynamics as dyn
from stance.cli import main
from stance.engines.native import impact
from stance.model.posture import standing_posture
from stance.run.schedule import ContactSchedule, Phase
from stance.scenario import load_scenario, shipped_scenarios
from stance.sim import simulate

pytestmark = pytest.mark.slow(weight=2)  # minutes of simulation: scheduled first (conftest)


@pytest.fixture(scope="module")
def lift_runs(robot):
    """lift-foot, inverse-dynamics law, torque actuation, in both engines."""
    s = load_scenario("lift-foot")
    return {e: simulate(s.with_overrides(engine=e), robot) for e in ("stance", "mujoco")}


# ------------------------------------------------------------------------- the schedule


def test_schedule_phases_and_switches():
    s = ContactSchedule(
        (Phase(0.0, ("right", "left")), Phase(1.0, ("right",)), Phase(3.0, ("right", "left")))
    )
    dt = 1e-3
    assert s.active(0.999, dt) == ("right", "left") and s.active(1.0, dt) == ("right",)
    assert s.active(1.0 - 1e-13, dt) == ("right",)  # on the grid despite rounding
    assert s.index_at(2.999, dt) == 1 and s.index_at(3.0, dt) == 2
    sw = s.switches()
    assert [(x.t, x.lift_off, x.touch_down) for x in sw] == [
        (1.0, ("left",), ()),
        (3.0, (), ("left",)),
    ]
    assert s.phases[1].kind == "single" and s.phases[0].kind == "double"
    for bad in ((Phase(0.5, ("right",)),), (Phase(0.0, ("right",)), Phase(0.0, ("left",)))):
        with pytest.raises(ValueError):
            ContactSchedule(bad)
    with pytest.raises(ValueError, match="no foot"):
        ContactSchedule((Phase(0.0, ()),))


def test_inelastic_impact_equals_pinocchio_impulse_dynamics(robot, rng):
    """Our touch-down model against Pinocchio's impulseDynamics (restitution 0)."""
    q = standing_posture(robot, -0.253)
    contacts = dyn.ContactSet.from_state(robot, q)
    v = 0.2 * rng.normal(size=robot.nv)
    v_plus, lam = impact(robot, q, v, contacts)
    models, datas = [], []
    for name, T in zip(contacts.feet, contacts.targets, strict=True):
        fr = robot.model.frames[robot.feet[name].contact_frame]
        cm = pin.RigidConstraintModel(
            pin.ContactType.CONTACT_6D,
            robot.model,
            fr.parentJoint,
            fr.placement,
            0,
            T,
            pin.LOCAL_WORLD_ALIGNED,
        )
        models.append(cm)
        datas.append(cm.createData())
    cms = pin.StdVec_RigidConstraintModel(models)
    cds = pin.StdVec_RigidConstraintData(datas)
    data = robot.model.createData()
    pin.initConstraintDynamics(robot.model, data, cms, cds)
    ref = pin.impulseDynamics(robot.model, data, q, v, cms, cds, 0.0, pin.ProximalSettings())
    np.testing.assert_allclose(v_plus, ref, atol=1e-10)
    np.testing.assert_allclose(lam.ravel(), data.impulse_c, atol=1e-10)
    Jc = dyn.contact_terms(robot, q, v_plus, contacts).Jc
    assert np.abs(Jc @ v_plus).max() < 1e-12  # on the new constraint manifold
    assert np.abs(lam).max() > 1e-3  # and it did something


# ------------------------------------------------------------------------- lift-foot


def test_shipped_scenarios_are_selectable_by_name(capsys):
    assert {"paper", "lift-foot"} <= set(shipped_scenarios())
    assert load_scenario("lift-foot").motion == "lift-foot"
    assert main(["simulate", "--list"]) == 0
    out = capsys.readouterr().out
    assert "paper" in out and "lift-foot" in out


@pytest.mark.parametrize("engine", ["stance", "mujoco"])
def test_lift_foot_stands_on_one_foot(lift_runs, engine):
    run = lift_runs[engine]
    sm, log = run.summary, run.log
    assert sm["completed"], sm["failure"]
    left = log.meta["feet"].index("left")
    lift = log["sole_height"][:, left].min(axis=1)  # the lowest corner of the left sole
    assert lift.max() >= 0.015  # measured 0.0200 (stance), 0.0202 (MuJoCo)
    single = log["phase"] == 1
    assert single.any() and np.all(log["contact_active"][single, left] == 0)
    # the support polygon of single support is the right sole, and the ZMP stays in it
    # (measured margin 29.6 mm, MuJoCo 27.6 mm, of the sole's 30 mm half-width)
    poly = np.array(log.meta["phases"][1]["support_polygon"])
    assert poly.shape == (4, 2) and np.ptp(poly[:, 1]) == pytest.approx(0.06, abs=1e-4)
    assert log["zmp_margin"][single].min() > 0.01
    kinds = [e["kind"] for e in sm["events"]]
    assert kinds.count("lift-off") == 1 and kinds.count("touch-down") == 1
    assert sm["contacts_feasible"]


def test_lift_foot_engines_agree_and_touch_down_is_clean(lift_runs):
    ours, mj = lift_runs["stance"], lift_runs["mujoco"]
    n = min(len(ours.log), len(mj.log))
    d = np.linalg.norm(ours.log["com"][:n] - mj.log["com"][:n], axis=1)
    assert d.max() < 2e-3  # the bar; measured 2.2e-5 m
    log = ours.log
    row = int(np.flatnonzero(log["impulse"].any(axis=(1, 2)))[0])
    assert log["t"][row] == pytest.approx(3.0)  # the touch-down, logged where it happened
    after = log["t"] >= 3.0
    assert np.nanmax(np.abs(log["contact_err"][after][:, :3])) < 1e-4  # measured 5.4e-6 m
    # in the native engine the impact put the velocity on the manifold: the landed foot's
    # contact velocity is zero at the touch-down row
    assert np.abs(log["contact_vel"][row]).max() < 1e-9


def test_a_step_lands_where_it_was_planned(robot):
    """A 30 mm step in MuJoCo (lift-foot with [lift] step): the foot lands 30 mm forward,
    the floor could carry every wrench (per row, at the soles where they are), and the
    slip is counted only while a foot is down."""
    s = load_scenario("lift-foot").with_overrides(engine="mujoco", lift_step=(0.03, 0.0))
    run = simulate(s, robot)
    sm, log = run.summary, run.log
    assert sm["completed"] and sm["contacts_feasible"], sm["contacts_first_failure"]
    left = log.meta["feet"].index("left")
    moved = log["sole_corners"][-1, left, :, 0] - log["sole_corners"][0, left, :, 0]
    assert moved.mean() == pytest.approx(0.03, abs=2e-3)
    assert sm["foot_slip_max_m"]["left"] < 1e-3  # the 30 mm happened in the air


def _feasibility_at_t0(log, mu):
    """The contact feasibility stance had before issue 18 (kept here to show what it got
    wrong): every foot's wrench read as if at its contact point of t = 0 and its centre of
    pressure checked against its sole of t = 0."""
    from stance.zmp import convex_hull, signed_margin, zmp_from_contacts

    cop = {}
    for i, f in enumerate(log.meta["feet"]):
        sole = convex_hull(np.asarray(log.meta["soles"][f])[:, :2])
        pts = np.asarray(log.meta["contact_points0"])[i][None]
        w = log["wrenches"]
        cop[f] = min(
            signed_margin(zmp_from_contacts(pts, w[k : k + 1, i], log.meta["floor_z"]), sole)
            for k in range(len(log))
            if w[k, i, 2] > 1e-9
        )
    return cop


def test_feasibility_follows_a_foot_that_tips_and_slides(robot):
    """The paper's law in MuJoCo: the left foot slides (66 mm) and tips on its edge. Read
    at the sole where it is, every wrench is one the floor gave (MuJoCo's contacts are
    feasible by construction: the verdict must say so); read at t = 0's sole, its centre of
    pressure is centimetres outside (the old, wrong verdict)."""
    run = simulate(load_scenario().with_overrides(engine="mujoco"), robot)
    sm = run.summary
    assert sm["foot_slip_max_m"]["left"] > 0.02 and sm["foot_tipping"]["left"]
    assert sm["contacts_feasible"], sm["contacts_first_failure"]
    assert sm["foot_cop_margin_min_m"]["left"] > -1e-4  # on the edge, within tolerance
    assert _feasibility_at_t0(run.log, 0.8)["left"] < -0.02  # measured -0.056 before
