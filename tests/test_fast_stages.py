"""The compiled loop against the Python loop, stage by stage (issue 11), on the lift-foot
scenario (inverse-dynamics law, load shares, damping feedforward, a swinging foot) and the
paper's: the plan's references and load shares, the support polygon, the dynamics step and
the touch-down impact on each contact set, a joint stopping at its limit, held there and
let go (the dynamics' joint limits), the controller with a foot in the air, the laws'
torques and planned wrenches, and one log row. All at 1e-10 (the wrenches relative to
their size), from states off the runs' paths (random perturbations)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from stance import dynamics as dyn
from stance import integrator
from stance.engines.compiled import RENAMED, CompiledEngine
from stance.engines.native import NativeEngine, impact
from stance.fast.bench import bench_scenario
from stance.run.recorder import Recorder, support_polygon_of
from stance.run.setup import make_controller, make_law, make_setup
from stance.scenario import load_scenario
from stance.zmp import sole_corners_world

TOL = 1e-10
SETS = [("right", "left"), ("right",), ("left",)]  # double support, each foot alone


@pytest.fixture(autouse=True)
def _lib(compiled_library):
    pass


def _engine(s, robot):
    setup = make_setup(s, robot)
    law = make_law(setup)
    ref = make_controller(setup, "realized", limit_dt=s.control_dt)
    return setup, law, CompiledEngine(setup, law, ref)


@pytest.fixture(scope="module")
def lift(robot):
    return _engine(load_scenario("lift-foot").with_overrides(joint_limits=False), robot)


@pytest.fixture(scope="module")
def paper_id(robot):
    return _engine(bench_scenario().with_overrides(law="inverse-dynamics"), robot)


def _state(robot, q0, rng, scale=1.0):
    q = pin.integrate(robot.model, q0, 0.02 * scale * rng.normal(size=robot.nv))
    v = 0.3 * scale * rng.normal(size=robot.nv)
    tau = np.concatenate([np.zeros(6), 0.2 * rng.normal(size=robot.nv - 6)])
    return q, v, tau


def _contacts(setup, feet, q):
    """Feet welded on the floor under where they are at q."""
    return dyn.ContactSet.from_state(setup.robot, q, feet, floor_z=setup.scenario.floor_z)


def _set(cm, setup, contacts, q=None):
    """The same contact set in the compiled model."""
    rows = cm.setup.target.copy()
    for f, T in zip(contacts.feet, contacts.targets, strict=True):
        i = setup.feet.index(f)
        rows[i] = np.concatenate([T.rotation.reshape(-1), T.translation])
    cm.set_contacts(contacts.feet, rows, q)


def _close(a, b, scale=1.0, tol=TOL):
    np.testing.assert_allclose(a, b, rtol=0, atol=tol * max(1.0, scale))


# ---------------------------------------------------------------------------- the plan


def test_references_and_load_shares_equal_the_plan(lift):
    setup, law, eng = lift
    cm = eng.model()
    plan = setup.plan
    assert plan.feet and plan.load  # a foot of its own and load shares: not trivial
    for t in np.linspace(-0.1, 4.6, 471):
        for got, want in zip(cm.reference(t), plan.torso.evaluate(t), strict=True):
            _close(got, want)
        for f in setup.feet:
            own = plan.feet.get(f)
            if own is not None:
                for got, want in zip(cm.reference(t, f), own.evaluate(t), strict=True):
                    _close(got, want)
            assert cm.load_share(f, t) == pytest.approx(plan.load_share(f, t), abs=TOL)
    assert 0 < cm.load_share("left", 0.5) < 1 and cm.load_share("left", 2.0) == 0.0


@pytest.mark.parametrize("feet", SETS)
def test_support_polygon_equals_the_recorders(lift, rng, feet):
    setup, law, eng = lift
    cm = eng.model()
    robot = setup.robot
    for scale in (0.0, 1.0):
        q, _, _ = _state(robot, setup.q0, rng, scale)
        _set(cm, setup, _contacts(setup, feet, q), q)
        want = support_polygon_of(sole_corners_world(robot, q), feet)
        got = cm.polygon()
        assert got.shape == want.shape
        _close(got, want)


# ------------------------------------------------------------------------ the dynamics


@pytest.mark.parametrize("feet", SETS)
def test_step_equals_the_native_step_on_each_contact_set(lift, rng, feet):
    setup, law, eng = lift
    cm, robot = eng.model(), setup.robot
    for _ in range(4):
        q, v, tau = _state(robot, setup.q0, rng)
        contacts = _contacts(setup, feet, setup.q0)  # welded where they were: e_c != 0
        _set(cm, setup, contacts)
        ref = integrator.step(robot, q, v, tau, contacts, setup.baumgarte, setup.scenario.dt)
        st, out = cm.step(q, v, tau)
        assert st == 0
        d = ref.dynamics
        _close(out["q_next"], ref.q_next)
        _close(out["v_next"], ref.v_next)
        _close(out["a"], d.a)
        _close(out["wrenches"], d.wrenches, abs(d.wrenches).max())
        for key in ("contact_acc", "uc", "ec", "vc"):
            _close(out[key], getattr(d, key))
        assert np.abs(d.ec).max() > 1e-4  # the Baumgarte terms are exercised


@pytest.mark.parametrize("feet", SETS)
def test_impact_equals_the_native_impact(lift, rng, feet):
    setup, law, eng = lift
    cm, robot = eng.model(), setup.robot
    for _ in range(3):
        q, v, _ = _state(robot, setup.q0, rng)
        contacts = _contacts(setup, feet, q)
        _set(cm, setup, contacts)
        v_ref, lam_ref = impact(robot, q, v, contacts)
        v_plus, lam = cm.impact(q, v)
        _close(v_plus, v_ref, abs(v_ref).max())
        _close(lam, lam_ref, abs(lam_ref).max())
        assert np.abs(lam_ref).max() > 1e-3


def test_engine_protocol_steps_and_lands_like_the_native_engine(lift, rng):
    """CompiledEngine step by step: a lift-off, three steps, a touch-down (impact), three
    steps, against NativeEngine from the same state."""
    setup, law, eng = lift
    robot = setup.robot
    native = NativeEngine.from_setup(setup)
    q, v, tau = _state(robot, setup.q0, rng, 0.3)
    both, right = _contacts(setup, ("right", "left"), q), _contacts(setup, ("right",), q)
    for e in (native, eng):
        e.reset(q, v)
        e.set_contacts(both)
    imp = []
    for contacts in (right, None, None, None, "land", None, None, None):
        if contacts is not None:
            qn, _ = native.state()
            c = _contacts(setup, ("right", "left"), qn) if contacts == "land" else contacts
            if contacts == "land":
                c = dyn.ContactSet(c.feet, (right.targets[0], c.targets[1]))
            imp.append((native.set_contacts(c), eng.set_contacts(c)))
        a, b = native.step(tau), eng.step(tau)
        for key in ("a", "wrenches", "ec", "vc"):
            x, y = getattr(a, key), getattr(b, key)
            np.testing.assert_array_equal(np.isnan(x), np.isnan(y))
            _close(np.nan_to_num(y), np.nan_to_num(x), abs(np.nan_to_num(x)).max())
        _close(eng.state()[0], native.state()[0])
        _close(eng.state()[1], native.state()[1], abs(native.state()[1]).max())
    assert imp[0] == (None, None)
    _close(imp[1][1], imp[1][0], abs(imp[1][0]).max())
    assert np.abs(imp[1][0]).max() > 1e-4  # the landing did something


# ----------------------------------------------------------------- controller and laws


@pytest.mark.parametrize("feet", SETS)
@pytest.mark.parametrize("transfer", ["commanded", "realized", "direct"])
def test_controller_with_a_foot_in_the_air(lift, rng, feet, transfer):
    """The reference foot is the scenario's (right) unless it is lifted; a lifted foot
    tracks its own reference x0 + Delta_f - Delta_torso (t = 1.2 s: the left foot rises)."""
    setup, law, eng = lift
    cm, robot = eng.model(), setup.robot
    ctrl = make_controller(setup, transfer)
    for t in (0.3, 1.2, 2.7, 3.5):
        q, v, _ = _state(robot, setup.q0, rng)
        ref = ctrl.command(t, q, v, feet)
        u, got = cm.command(t, q, v, transfer, feet)
        _close(u, ref.u, abs(ref.u).max(), 1e-9)
        for f, fc in ref.feet.items():
            for key in ("x", "x_ref", "error", "u_x"):
                _close(got[f][key], getattr(fc, key), abs(getattr(fc, key)).max())
            assert got[f]["sigma_min"] == pytest.approx(fc.sigma_min, abs=TOL)
            assert got[f]["damping"] == pytest.approx(fc.damping, abs=TOL)


@pytest.mark.parametrize("case", ["lift", "paper_id"])
@pytest.mark.parametrize("feet", SETS)
def test_inverse_dynamics_law_equals_python(request, rng, case, feet):
    """Torques, command and planned wrenches of InverseDynamicsLaw (lift-foot: load shares
    and the damping feedforward; the paper's: minimum-norm wrenches, no feedforward)."""
    setup, law, eng = request.getfixturevalue(case)
    cm, robot = eng.model(), setup.robot
    for t in (0.0, 0.4, 1.5, 3.3, 4.2):
        alpha = law.shares(t, feet)
        if alpha is not None and not alpha.any():
            continue  # only the lifted foot down, at share 0: nothing carries the robot
        q, v, _ = _state(robot, setup.q0, rng)
        contacts = _contacts(setup, feet, setup.q0)
        _set(cm, setup, contacts)
        ref = law(t, q, v, contacts)
        tau, u, got, W = cm.law(t, q, v)
        assert ref.wrenches_planned is not None
        _close(tau, ref.tau, abs(ref.tau).max())
        _close(u, ref.command.u, abs(ref.command.u).max(), 1e-9)
        _close(W, ref.wrenches_planned, abs(ref.wrenches_planned).max())
        assert abs(ref.tau).max() > 0.1


def test_the_paper_law_on_one_foot(robot, rng):
    setup, law, eng = _engine(bench_scenario(), robot)
    cm = eng.model()
    for feet in SETS[1:]:
        q, v, _ = _state(robot, setup.q0, rng)
        _set(cm, setup, _contacts(setup, feet, setup.q0))
        ref = law(0.5, q, v, _contacts(setup, feet, setup.q0))
        tau, u, _, W = cm.law(0.5, q, v)
        _close(tau, ref.tau, abs(ref.tau).max())
        assert np.isnan(W).all()  # the paper's law plans no wrenches


# ----------------------------------------------------------------------- joint limits


def test_a_joint_stops_is_held_and_lets_go_like_the_native_engine(robot):
    """stance.joint_limits in both engines, step by step: a torque drives the left shoulder
    (free in the air, both feet down) into its upper limit, where it stops (the inelastic
    stop and its floor impulse), is held while pushed, and is let go when pulled back.
    States, held flags and impulses equal at every step (1e-10)."""
    s = load_scenario("paper").with_overrides(joint_limits=True)
    setup, law, eng = _engine(s, robot)
    native = NativeEngine.from_setup(setup)
    contacts = setup.initial_contacts()
    j = robot.joint_names.index("l_shoulder_pitch")
    tau_hold, _ = dyn.static_torques(robot, setup.q0, contacts)
    for e in (native, eng):
        e.reset(setup.q0, np.zeros(robot.nv))
        e.set_contacts(contacts)
    held, stops = [], 0
    for k in range(600):
        tau = tau_hold.copy()
        tau[6 + j] += 1.0 if k < 400 else -1.0
        a, b = native.step(tau), eng.step(tau)
        np.testing.assert_array_equal(b.limit_active, a.limit_active)
        assert ("impulse_after" in b.info) == ("impulse_after" in a.info), k
        if "impulse_after" in a.info:
            stops += 1
            _close(b.info["impulse_after"], a.info["impulse_after"], 1.0)
        _close(b.wrenches, a.wrenches, abs(a.wrenches).max())
        for x, y in zip(eng.state(), native.state(), strict=True):
            _close(x, y, 1.0)
        held.append(bool(a.limit_active[j]))
    first = held.index(True)
    assert stops == 1 and all(held[first:400]) and not any(held[420:])


# ------------------------------------------------------------------------ one log row


@pytest.mark.parametrize("feet", SETS)
def test_one_log_row_equals_the_recorders(lift, rng, feet):
    """Recorder.record of a state, the native engine's output there, the law's command and
    a joint reference, against sf_row (ZMP, margin against the phase's polygon, CoM, torso,
    foot errors, leg extension, sole heights and slip, the phase's flags)."""
    setup, law, eng = lift
    cm, robot = eng.model(), setup.robot
    t = 1.7
    q, v, tau = _state(robot, setup.q0, rng, 0.5)
    contacts = _contacts(setup, feet, setup.q0)
    _set(cm, setup, contacts, setup.q0)
    native = NativeEngine.from_setup(setup)
    native.set_contacts(contacts)  # (the first contacts: an impact, at the state before)
    native.reset(q, v)
    out = native.step(tau)
    cmd = law.controller.command(t, q, v, contacts.feet)
    joint_ref = setup.q0[7:] + 0.01 * rng.normal(size=robot.n_joints)
    sigma = rng.uniform(0.01, 0.02, size=len(setup.feet))
    rec = Recorder(setup, 1)
    rec.start_phase(0.0, contacts.feet, setup.q0)
    rec.record(0, t, q, v, tau, out, cmd, joint_ref, sigma, contacts.feet)
    row = cm.row(t, q, v, tau, joint_ref, sigma)
    compared = 0
    for key, got in row.items():
        want = rec.A[RENAMED.get(key, key)][0]
        if key in ("tick_sigma", "tick_ext"):  # written by the reference's tick, not the row
            assert np.isnan(got).all() and np.isnan(want).all()
            continue
        if key in ("impulse", "tick_limit"):  # written by a touch-down / the reference's tick
            assert not got.any() and not want.any()
            continue
        np.testing.assert_array_equal(np.isnan(got), np.isnan(want), err_msg=key)
        scale = abs(np.nan_to_num(want)).max()
        np.testing.assert_allclose(
            np.nan_to_num(got), np.nan_to_num(want), rtol=0, atol=TOL * max(1, scale), err_msg=key
        )
        compared += 1
    assert compared >= 24
    assert row["contact_active"].tolist() == [f in feet for f in setup.feet]
