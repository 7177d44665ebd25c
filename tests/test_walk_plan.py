"""The walk's plan (issue 13) without simulating it: the cart-table and its preview control
against hand-computed cases and the gains' known properties, footsteps (straight, sideways,
turning, narrow hips, clipping), swing feet (clearance, at rest and flat at touch-down),
the planned ZMP's margin, and the walk's metrics on logs made by hand."""

from __future__ import annotations

import numpy as np
import pytest

from stance.errors import ScenarioError
from stance.model.build import RobotModel
from stance.run.setup import make_setup
from stance.scenario import load_scenario
from stance.walk.footsteps import Gait, gap, plan_footsteps, sole_polygon
from stance.walk.lipm import GRAVITY, cart_table, com_from_zmp, preview_gains
from stance.walk.metrics import FALL_TILT, fall_time, walk_metrics

SOLE = (0.1, 0.06)  # [m] the Bioloid's sole, length x width


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.load()


# ------------------------------------------------------------------- the cart-table (LIPM)


def test_the_cart_table_gives_the_zmp_of_a_constant_acceleration_by_hand():
    """c(t) = c0 + a t^2 / 2 at height z_c: p = c - z_c a / g (Kajita 2003, eq. 3), and the
    discrete model integrates the jerk exactly (a constant acceleration stays constant)."""
    T, z_c, a, c0 = 0.01, 0.2, 0.5, 0.03
    A, B, C = cart_table(T, z_c)
    x = np.array([c0, 0.0, a])
    for k in range(50):
        t = k * T
        assert C @ x == pytest.approx(c0 + a * t * t / 2 - z_c * a / GRAVITY, abs=1e-15)
        x = A @ x + B * 0.0
    assert x[0] == pytest.approx(c0 + a * (50 * T) ** 2 / 2, abs=1e-14)


def test_a_constant_zmp_keeps_the_com_at_rest_over_it():
    """The steady state of the preview servo: a CoM at rest over a constant ZMP reference
    stays there (the input is zero: Gx[0] + sum Gp = 0, the servo's equilibrium)."""
    g = preview_gains(0.005, 0.21, 1.6)
    # zero up to the preview gains' tail beyond the 1.6 s horizon (2e-5 of Gx[0] here)
    assert abs(g.Gx[0] + g.Gp.sum()) < 1e-4 * abs(g.Gx[0])
    X, P = com_from_zmp(g, np.full(400, 0.04), np.array([0.04, 0.0, 0.0]))
    np.testing.assert_allclose(X[:, 0], 0.04, atol=2e-6)  # the tail again: 0.6 um
    np.testing.assert_allclose(P, 0.04, atol=2e-5)


def test_the_preview_gains_have_their_known_properties():
    """Katayama's optimal preview servo (Kajita 2003, fig. 5): a positive integral gain, a
    stable closed loop, preview gains that decay to nothing over the horizon, and a ZMP
    that follows a step of its reference with the CoM starting before the step."""
    T, z_c = 0.005, 0.21
    g = preview_gains(T, z_c, 1.6)
    assert g.Gi > 0
    assert len(g.Gp) == round(1.6 / T)
    K = np.concatenate([[g.Gi], g.Gx])[None, :]
    Ab = np.zeros((4, 4))
    Ab[0, 0], Ab[0, 1:], Ab[1:, 1:] = 1.0, g.C @ g.A, g.A
    Bb = np.concatenate([[g.C @ g.B], g.B])[:, None]
    assert max(abs(np.linalg.eigvals(Ab - Bb @ K))) < 1.0
    assert abs(g.Gp[-1]) < 1e-3 * abs(g.Gp[0])
    assert np.all(np.abs(g.Gp[len(g.Gp) // 2 :]) <= np.abs(g.Gp[: len(g.Gp) // 2]).max())
    ref = np.where(np.arange(800) * T >= 2.0, 0.03, 0.0)
    X, P = com_from_zmp(g, ref, np.zeros(3))
    before = np.arange(800) * T < 2.0
    assert X[before, 0].max() > 1e-3  # the CoM moves ahead of the step (the preview)
    assert abs(P[-1] - 0.03) < 1e-4 and abs(X[-1, 0] - 0.03) < 1e-4
    assert np.abs(P - ref)[np.arange(800) * T > 2.5].max() < 2e-3


# ---------------------------------------------------------------------------- footsteps


def _start(width: float = 0.066) -> dict[str, tuple[float, float, float]]:
    return {"right": (0.0, -width / 2, 0.0), "left": (0.0, width / 2, 0.0)}


def _gait(**kw) -> Gait:
    base = dict(steps=8, stride=(0.05,), lateral=0.0, turn=0.0, step_time=0.5, dsp_ratio=0.2)
    return Gait(**(base | kw))


def test_a_straight_walk_alternates_feet_with_a_reduced_first_step_and_a_closing_step():
    g = _gait()
    steps = plan_footsteps(g, _start(), {"right": SOLE, "left": SOLE}, 1.0, 10.0)
    assert [s.foot for s in steps] == ["left", "right"] * 4
    x = {s.foot: [] for s in steps}
    for s in steps:
        x[s.foot].append(s.land[0])
    # each landing is one stride ahead of the stance foot (the first half of it)
    stance_x = {"right": 0.0, "left": 0.0}
    for i, s in enumerate(steps):
        want = 0.025 if i == 0 else (0.0 if i == len(steps) - 1 else 0.05)
        assert s.land[0] - stance_x[s.stance] == pytest.approx(want, abs=1e-12)
        stance_x[s.foot] = s.land[0]
        assert s.t_land - s.t_lift == pytest.approx(0.4)
    assert steps[-1].land[0] == pytest.approx(steps[-2].land[0])  # side by side at the end
    assert steps[0].t_lift == pytest.approx(g.start_time)


def test_strides_are_clipped_to_the_reach_and_the_servos_speed():
    g = _gait(stride=(0.2,))
    by_reach = plan_footsteps(g, _start(), {"right": SOLE, "left": SOLE}, 0.07, 10.0)
    pairs = zip(by_reach, by_reach[1:], strict=False)
    assert max(abs(b.land[0] - a.land[0]) for a, b in pairs) <= 0.07 + 1e-12
    by_speed = plan_footsteps(g, _start(), {"right": SOLE, "left": SOLE}, 1.0, 0.1)
    limit = 0.5 * 0.1 * g.single  # the swing foot travels two strides in single support
    strides = [by_speed[i].land[0] - by_speed[i - 1].land[0] for i in range(1, 7)]
    assert max(strides) == pytest.approx(limit, abs=1e-12)


def test_the_stride_clip_uses_the_one_servo_model_the_qp_and_robot_play_use(robot):
    """Issue 25: the footstep planner's speed clip is the QP's joint speed bound, robot play's
    loaded speed (0.7 x the AX-12A's 4.63 rad/s no-load speed at 9 V) less ``[qp]
    speed_margin``: by hand, stride limit = 0.5 x SPEED_USE x bound x reach x single support;
    a larger margin clips shorter strides in proportion."""
    from stance import servo
    from stance.legs import leg_geometry
    from stance.run.setup import qp_speed_limits
    from stance.walk.plan import SPEED_USE

    s = load_scenario("walk").with_overrides(walk_stride=0.2)
    setup = make_setup(s)
    bound = qp_speed_limits(setup)  # what the QP holds the joints to
    loaded = servo.loaded_speed(setup.robot.description)
    assert loaded == pytest.approx(0.7 * 59.0 * 2 * np.pi / 60 * 9.0 / 12.0)  # 3.24 rad/s
    assert bound == pytest.approx(loaded * (1.0 - s.qp_speed_margin))
    reach = min(leg_geometry(setup.robot, f).reach for f in setup.feet)
    single = s.walk_step_time * (1.0 - s.walk_dsp_ratio)
    want = 0.5 * SPEED_USE * float(np.min(bound)) * reach * single
    notes = setup.plan.notes
    assert notes["strides_clipped"] and notes["stride_limit_m"] == pytest.approx(want, rel=1e-12)
    wider = make_setup(s.with_overrides(qp_speed_margin=0.6)).plan.notes["stride_limit_m"]
    assert wider == pytest.approx(want * 0.4 / 0.8, rel=1e-12)


@pytest.mark.parametrize(
    "kw",
    [
        dict(stride=(0.05,)),
        dict(stride=(0.0,), lateral=0.03, steps=10),
        dict(stride=(0.0,), lateral=-0.03, steps=10),
        dict(stride=(0.0,), turn=np.pi / 2 / 8, steps=9),
        dict(stride=(0.04,), turn=-0.2, lateral=0.01),
    ],
)
def test_no_landing_touches_the_stance_sole_even_with_narrow_hips(kw):
    """The Bioloid's hips (0.066 m apart) with its 0.06 m wide soles leave 6 mm between
    them; turning and stepping sideways never put one sole on the other (placo's planner
    collapses such steps to a millimetre instead): every landing clears the stance sole by
    the clearance, and forward strides keep their length."""
    g = _gait(**kw)
    steps = plan_footsteps(g, _start(), {"right": SOLE, "left": SOLE}, 1.0, 10.0)
    pose = dict(_start())
    for s in steps:
        assert gap(sole_polygon(s.land, SOLE), sole_polygon(pose[s.stance], SOLE)) >= (
            g.clearance - 1e-12
        )
        pose[s.foot] = s.land
    if kw.get("turn"):
        yaw = steps[-1].land[2]
        assert yaw == pytest.approx(kw["turn"] * (g.steps - 1), abs=1e-12)
    if kw.get("lateral") and not kw.get("turn"):
        mid_y = 0.5 * (pose["left"][1] + pose["right"][1])
        outward = g.steps // 2  # every other step, the closing one excluded, steps out
        assert mid_y == pytest.approx(kw["lateral"] * outward, abs=1e-12)


def test_the_first_step_is_with_the_foot_on_the_side_of_the_motion():
    sizes = {"right": SOLE, "left": SOLE}
    assert plan_footsteps(_gait(lateral=-0.02), _start(), sizes, 1.0, 10.0)[0].foot == "right"
    assert plan_footsteps(_gait(lateral=0.02), _start(), sizes, 1.0, 10.0)[0].foot == "left"
    assert plan_footsteps(_gait(turn=-0.1), _start(), sizes, 1.0, 10.0)[0].foot == "right"


# ------------------------------------------------------------------ swing feet, the plan


def _walk(robot, **kw):
    s = load_scenario("walk").with_overrides(**kw)
    return s, make_setup(s, robot)


@pytest.mark.parametrize(
    "kw", [dict(walk_steps=4), dict(walk_steps=5, walk_turn=0.3, walk_stride=0.0)]
)
def test_swing_feet_clear_the_stance_sole_and_land_flat_and_at_rest(robot, kw):
    s, setup = _walk(robot, **kw)
    refs = setup.plan.references
    size = {f: tuple(robot.description.foot(f).sole_size) for f in robot.feet}
    for st in refs.steps:
        taus = np.linspace(0.0, 1.0, 81)
        ts = st.t_lift + taus * (st.t_land - st.t_lift)
        heights = [refs.sole(st.foot, t)[0][2] - s.floor_z for t in ts]
        assert max(heights) == pytest.approx(s.walk_swing_height, rel=1e-3)
        stance = sole_polygon(refs._rest(st.stance, st.t_lift), size[st.stance])
        for t in ts:
            p, yaw = refs.sole(st.foot, t)
            gap_xy = gap(sole_polygon((p[0], p[1], yaw), size[st.foot]), stance)
            assert gap_xy >= s.walk_clearance - 1e-9 or p[2] - s.floor_z > 0.005
        p, v, a, yaw, w, alpha = refs.world_foot(st.foot, st.t_land)
        assert p[2] == pytest.approx(refs.sole(st.foot, st.t_land)[0][2] + refs.tip[st.foot][2])
        assert np.abs(v).max() < 1e-6 and abs(w) < 1e-6  # at rest at touch-down
        assert refs.sole(st.foot, st.t_land)[0][2] == pytest.approx(s.floor_z, abs=1e-12)
        assert refs.sole(st.foot, st.t_land)[0][:2] == pytest.approx(st.land[:2], abs=1e-12)


def test_the_planned_zmp_stays_inside_the_support_by_the_margin_or_the_walk_is_refused(robot):
    s, setup = _walk(robot, walk_steps=4)
    margin = setup.plan.notes["planned_zmp_margin_m"]
    assert s.walk_zmp_margin <= margin < 0.03  # inside the soles, by less than a half-width
    with pytest.raises(ScenarioError, match="the planned ZMP .* less than walk.zmp_margin"):
        _walk(robot, walk_steps=4, walk_zmp_margin=margin + 1e-3)


def test_the_com_reference_starts_and_ends_at_rest(robot):
    s, setup = _walk(robot, walk_steps=6)
    refs = setup.plan.references
    c0, v0, a0 = refs.com(0.0)
    np.testing.assert_allclose(v0[:2], 0.0, atol=1e-9)
    c1, v1, a1 = refs.com(refs.t_end)
    assert np.abs(v1[:2]).max() < 2e-3 and np.abs(a1[:2]).max() < 2e-2
    last = refs.steps[-1]
    mid = 0.5 * (np.array(last.land[:2]) + np.array(refs._rest(last.stance, last.t_land)[:2]))
    assert np.linalg.norm(c1[:2] - mid) < 2e-3  # over the middle of the feet


# ------------------------------------------------------------------------------ metrics


class _Log:
    def __init__(self, arrays, meta):
        self.arrays, self.meta = arrays, meta

    def __getitem__(self, key):
        return self.arrays[key]


def _fake_log(n=301, dt=0.01):
    t = np.arange(n) * dt
    torso = np.zeros((n, 3))
    torso[:, 0] = 0.1 * t
    torso[:, 2] = 0.2
    A = {
        "t": t,
        "torso_pos": torso,
        "torso_rpy": np.zeros((n, 3)),
        "contact_active": np.ones((n, 2)),
        "zmp_margin": np.full(n, 0.02),
        "v": np.zeros((n, 24)),
        "sole_height": np.zeros((n, 2, 4)),
        "sole_slip": np.zeros((n, 2)),
        "sole_corners": np.zeros((n, 2, 4, 3)),
        "wrenches": np.zeros((n, 2, 6)),
        "zmp": np.zeros((n, 2)),
    }
    A["wrenches"][:, :, 2] = 8.0  # [N] half the weight on each foot
    return A, {"feet": ["right", "left"]}


def test_a_tilt_past_30_degrees_is_a_fall_at_the_first_such_sample(robot):
    A, meta = _fake_log()
    A["torso_rpy"][150:, 1] = np.linspace(0.0, 1.0, 151)  # pitches over from t = 1.5 s
    log = _Log(A, meta)
    first = 150 + int(np.argmax(np.linspace(0.0, 1.0, 151) > FALL_TILT))
    t_fall, why = fall_time(log, robot, None)
    assert t_fall == pytest.approx(A["t"][first]) and "30 deg" in why
    A2, _ = _fake_log()
    A2["torso_pos"][200:, 2] = 0.2 - 0.1  # drops 0.1 m (> a third of the 0.187 m leg)
    assert fall_time(_Log(A2, meta), robot, None)[0] == pytest.approx(2.0)
    A3, _ = _fake_log()
    assert fall_time(
        _Log(A3, meta), robot, "t = 2.9 s: a part other than a sole touches the floor (fell)"
    )[0] == pytest.approx(3.0)
    assert fall_time(_Log(A3, meta), robot, None) == (None, None)


def test_walk_metrics_count_steps_before_a_fall_and_measure_the_speed(robot):
    A, meta = _fake_log()
    steps = [
        {
            "foot": f,
            "land": [0.05 * (i + 1), 0.0, 0.0],
            "t_lift": 0.5 + 0.5 * i,
            "t_land": 0.9 + 0.5 * i,
        }
        for i, f in enumerate(["left", "right", "left", "right", "left"])
    ]
    m = walk_metrics(_Log(A, meta), robot, {"steps": steps}, None, 3.0)
    assert (m["steps_planned"], m["steps_completed"], m["fell"]) == (5, 5, False)
    assert m["speed_mps"] == pytest.approx(0.1, rel=1e-9)  # the torso's 0.1 m/s
    assert m["distance_m"] == pytest.approx(0.3, rel=1e-9)
    A["torso_rpy"][160:, 0] = 1.0  # rolls over at t = 1.6 s: steps 1 and 2 are done
    m = walk_metrics(_Log(A, meta), robot, {"steps": steps}, None, 3.0)
    assert (m["steps_completed"], m["fell"], m["fall_time"]) == (2, True, pytest.approx(1.6))


def test_a_walk_far_outside_the_robots_limits_is_not_within_them(robot):
    """Issue 23: a walk that does not fall but puts the ZMP far outside the support polygon,
    leaves the floor, or drives a joint far past its actuator's torque or speed is not
    within the robot's limits (``within_limits`` false), each limit named with its worst
    value, its time and its tolerance; small excursions (what a walk in MuJoCo shows at its
    touch-downs) and what comes after a fall are not counted."""
    from stance.servo import actuator_limits
    from stance.walk.metrics import LIMIT_RATIO, ZMP_OUTSIDE, limits_exceeded

    steps = [{"foot": "left", "land": [0.05, 0.0, 0.0], "t_lift": 0.5, "t_land": 0.9}]
    A, meta = _fake_log()
    m = walk_metrics(_Log(A, meta), robot, {"steps": steps}, None, 3.0)
    assert m["within_limits"] and m["limits_exceeded"] == []
    tol = ZMP_OUTSIDE * 0.187  # a twentieth of the Bioloid's leg: 9.4 mm
    A["zmp_margin"][100:110] = -0.5 * tol  # half the tolerance outside: counted nowhere
    A["v"][50, 6 + 3] = 0.9 * LIMIT_RATIO * actuator_limits(robot)[1][3]
    assert limits_exceeded(_Log(A, meta), robot, 3.0) == []
    A["zmp_margin"][120] = -0.136  # the 136 mm
    A["v"][130, 6 + 3] = -2.7 * actuator_limits(robot)[1][3]  # 2.7 x the no-load speed
    A["zmp_margin"][200:203] = np.nan  # 0.03 s without an upward floor force
    A["tau"] = np.zeros((len(A["t"]), 24))
    A["tau"][140, 6] = 5.5 * actuator_limits(robot)[0][0]
    m = walk_metrics(_Log(A, meta), robot, {"steps": steps}, None, 3.0)
    assert not m["within_limits"]
    got = {e["limit"]: e for e in m["limits_exceeded"]}
    assert set(got) == {"zmp", "floor force", "torque", "joint speed"}
    assert got["zmp"]["worst"] == pytest.approx(0.136) and got["zmp"]["t"] == pytest.approx(1.2)
    assert "by up to 136.0 mm (from t = 1.200 s; tolerance 9.3 mm)" in got["zmp"]["detail"]
    assert got["joint speed"]["worst"] == pytest.approx(2.7) and got["joint speed"][
        "t"
    ] == pytest.approx(1.3)
    name = robot.description.joints[3].name
    assert (
        f"joint speed up to 2.70 x its limit ({name}: 12.5 of 4.63 rad/s at t = 1.300 s"
        in (got["joint speed"]["detail"])
    )
    assert got["torque"]["worst"] == pytest.approx(5.5) and got["torque"]["t"] == pytest.approx(1.4)
    assert got["floor force"]["worst"] == pytest.approx(0.03)
    assert m["zmp_min_margin_m_per_phase"]["double"] == 0.0  # the soles' corners: all at 0
    assert limits_exceeded(_Log(A, meta), robot, 1.15) == []  # a fall at 1.15 s: before all


def test_the_swing_ramp_cruises_at_its_stated_peak_speed():
    """``swing_ramp(tau, a)``: from 0 to 1 with zero speed at both ends; its peak speed is
    1 / (1 - a) x the mean (a = 0.25: 4/3), its peak acceleration pi / (2 a (1 - a)); at
    a = 0.5 it is eq. (5a)'s ramp itself. By finite differences on a fine grid."""
    from stance.walk.references import ramp, swing_ramp

    tau = np.linspace(0.0, 1.0, 20001)
    for a in (0.5, 0.25, 0.1):
        s = np.array([swing_ramp(x, a) for x in tau])
        v, acc = np.gradient(s, tau), np.gradient(np.gradient(s, tau), tau)
        assert s[0] == 0.0 and s[-1] == pytest.approx(1.0, abs=1e-12)
        assert abs(v[0]) < 1e-3 and abs(v[-1]) < 1e-3
        assert v.max() == pytest.approx(1.0 / (1.0 - a), rel=1e-6)
        assert np.abs(acc).max() == pytest.approx(np.pi / (2 * a * (1 - a)), rel=1e-3)
    assert all(swing_ramp(x, 0.5) == ramp(x) for x in tau[::100])
