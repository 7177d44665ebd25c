"""The DCM step adapter (stance.walk.adapt, issue 27 item 1) and its run (stance.walk.adapt_run).

By hand: the LIPM's DCM in closed form (Englsberger 2015) against the cart-table's own
cosh/sinh solution; the correction's gain and the ankle's share; the clamps at the legs'
reach, the soles' clearance (no crossing) and the swing's speed. On the shipped walk's
plan: zero error moves nothing, a forward DCM error lengthens the step, one towards the
swing foot's side widens it, one towards the stance foot's outside narrows it down to the
clearance and no further; the swing's reference does not jump when it is re-targeted, the
later footsteps move with it and the re-planned CoM is continuous. The online plan of an
adaptive walk gives the open-loop walk's goals where nothing moves (no physics).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from stance.errors import ScenarioError
from stance.run.setup import make_setup
from stance.walk import adapt
from stance.walk.adapt import Limits, StepAdapter, correction, dcm, predicted_dcm
from stance.walk.bench import SERVO, walk_scenario
from stance.walk.footsteps import rotation


def test_dcm_closed_form_is_the_lipms_own_solution():
    omega, p, T = 7.0, np.array([0.01, -0.02]), 0.3
    c0, cd0 = np.array([0.03, 0.01]), np.array([0.2, -0.1])
    # the cart-table c'' = omega^2 (c - p) solved by hand: cosh and sinh
    c = p + (c0 - p) * math.cosh(omega * T) + cd0 / omega * math.sinh(omega * T)
    cd = (c0 - p) * omega * math.sinh(omega * T) + cd0 * math.cosh(omega * T)
    np.testing.assert_allclose(
        predicted_dcm(dcm(c0, cd0, omega), p, omega, T), dcm(c, cd, omega), atol=1e-15
    )


def test_the_correction_by_hand():
    omega, left = 7.0, 0.2
    gain = math.exp(1.4)  # 4.0552
    np.testing.assert_allclose(correction(np.zeros(2), omega, left, 0.005), [0, 0])
    got = correction(np.array([0.01, -0.001]), omega, left, 0.005)
    # x: 4.0552 x 10 mm less what 5 mm of the ZMP cancels, 3.0552 x 5 mm; y: all cancelled
    np.testing.assert_allclose(got, [gain * 0.01 - (gain - 1) * 0.005, 0.0], atol=1e-15)
    np.testing.assert_allclose(correction(np.array([0.01, 0]), omega, 0.0, 0.005), [0.01, 0])


LIM = Limits(max_stride=0.11, max_speed=0.28, width=0.066, clearance=0.005,
             sole_widths=(0.06, 0.06))  # fmt: skip


def test_reach_and_clearance_clamps():
    right = -1.0  # a right foot landing, the stance foot left
    np.testing.assert_allclose(adapt.within_reach(np.array([0.05, -0.07]), right, LIM),
                               [0.05, -0.07])  # fmt: skip
    # too far forward: the legs' reach
    assert adapt.within_reach(np.array([0.3, -0.066]), right, LIM)[0] == pytest.approx(0.11)
    # inward past the stance sole (crossing): held at 30 + 30 + 5 mm on its own side
    np.testing.assert_allclose(adapt.within_reach(np.array([0.02, 0.01]), right, LIM),
                               [0.02, -0.065])  # fmt: skip
    # far out and forward: within max_stride of the place beside the stance foot
    got = adapt.within_reach(np.array([0.1, -0.2]), right, LIM)
    assert np.hypot(got[0], got[1] + 0.066) == pytest.approx(0.11)
    assert -got[1] >= LIM.min_width


def test_speed_clamp_stays_on_the_segment():
    swing, current = np.array([0.0, 0.0]), np.array([0.05, 0.0])
    wanted = np.array([0.2, 0.0])  # 0.2 m in 0.5 s: over 0.28 m/s
    got = adapt.within_speed(current, wanted, swing, 0.5, LIM)
    assert got[0] == pytest.approx(0.14, abs=1e-9) and got[1] == 0.0
    np.testing.assert_allclose(adapt.within_speed(current, np.array([0.1, 0]), swing, 0.5, LIM),
                               [0.1, 0])  # fmt: skip
    # the planned landing itself out of reach in the time left: kept
    np.testing.assert_allclose(adapt.within_speed(current, wanted, swing, 0.1, LIM), current)


@pytest.fixture()
def walk():
    """The shipped walk of 4 footsteps, its adapter; step 1 moves the right foot."""
    s = walk_scenario(4, **SERVO).with_overrides(walk_adapt=True)
    setup = make_setup(s)
    return setup, StepAdapter.from_setup(setup)


def nominal_dcm(a: StepAdapter, t: float, i: int):
    """The nominal plan's DCM and its stance sole at t: a measurement with no error."""
    st = a.nominal.steps[i]
    c, cd, _ = a.nominal.com(t)
    p = a.nominal._rest(st.stance, t)
    return dcm(c[:2], cd[:2], a.omega), np.array(p[:2]), p[2]


def landing(a: StepAdapter, i: int) -> np.ndarray:
    st = a.refs.steps[i]
    p = np.array(a.refs._rest(st.stance, st.t_lift))
    return rotation(-p[2]) @ (np.array(st.land[:2]) - p[:2])  # in the stance's frame


T_MID = 2.04  # [s] in step 1's single support (1.8-2.28), before its last fifth


def test_zero_error_moves_nothing(walk):
    _, a = walk
    before = list(a.refs.steps)
    xi, p, yaw = nominal_dcm(a, T_MID, 1)
    np.testing.assert_allclose(a.error(T_MID, 1, xi, p, yaw), [0, 0], atol=1e-12)
    assert a.correct(T_MID, 1, xi, p, yaw) == 0
    assert a.refs.steps == before
    # 5 mm each way, 0.24 s before touch-down: what the ankle's 15 mm cancel
    assert a.ankle == adapt.ANKLE == 0.015
    assert a.correct(T_MID, 1, xi + [0.005, -0.005], p, yaw) == 0
    assert a.refs.steps == before
    assert a.current(1.81) is None and a.current(2.25) is None  # settling, frozen
    assert a.current(T_MID) == 1


def test_a_forward_error_lengthens_the_step(walk):
    _, a = walk
    a.ankle = 0.0  # the whole predicted offset stepped for: eq. (2) by hand
    xi, p, yaw = nominal_dcm(a, T_MID, 1)
    rel0 = landing(a, 1)
    assert a.correct(T_MID, 1, xi + [0.002, 0.0], p, yaw) == 3  # this step and the two after
    rel = landing(a, 1)
    # 0.24 s before touch-down: the 2 mm grow by exp(omega 0.24) = 5.7 (omega = 7.26 1/s);
    # the swing foot, half-way at x = 12.8 mm, then has 48 mm to go in 0.24 s: within 0.28 m/s
    assert a.omega == pytest.approx(7.2559, abs=1e-4)
    assert rel[0] - rel0[0] == pytest.approx(math.exp(a.omega * 0.24) * 0.002, abs=1e-9)
    assert rel[1] == pytest.approx(rel0[1], abs=1e-12)
    d = np.array(a.refs.steps[1].land[:2]) - a.nominal.steps[1].land[:2]
    for j in (2, 3):  # the later footsteps move with it
        moved = np.array(a.refs.steps[j].land[:2]) - a.nominal.steps[j].land[:2]
        np.testing.assert_allclose(moved, d, atol=1e-15)
    np.testing.assert_allclose(a.refs.steps[3].start[:2], a.refs.steps[1].land[:2])
    assert a.refs.steps[2].start == a.nominal.steps[2].start  # the left foot stands where it is


def test_lateral_errors_widen_or_narrow_down_to_the_clearance(walk):
    _, a = walk
    a.ankle = 0.0
    xi, p, yaw = nominal_dcm(a, T_MID, 1)
    w0 = -landing(a, 1)[1]  # the right foot lands to the right of the left
    a.correct(T_MID, 1, xi + [0.0, -0.01], p, yaw)  # towards the swing foot's side
    assert -landing(a, 1)[1] > w0 + 0.005
    a.correct(T_MID + 0.005, 1, xi + [0.0, 0.05], p, yaw)  # far towards the stance's outside
    assert -landing(a, 1)[1] == pytest.approx(a.limits.min_width, abs=1e-9)  # no crossing


def test_a_large_error_hits_the_reach_and_speed_bounds(walk):
    _, a = walk
    xi, p, yaw = nominal_dcm(a, T_MID, 1)
    a.correct(T_MID, 1, xi + [0.5, 0.0], p, yaw)
    st = a.refs.steps[1]
    swing = a.refs.sole("right", T_MID)[0][:2]
    assert (
        np.linalg.norm(np.array(st.land[:2]) - swing) <= a.limits.max_speed * (2.28 - T_MID) + 1e-9
    )
    assert landing(a, 1)[0] <= a.limits.max_stride + 1e-12


def test_retargeted_swing_has_no_jump_and_lands_on_the_new_footstep(walk):
    _, a = walk
    refs, t0, h = a.refs, T_MID, 1e-3
    before = [refs.sole("right", t0 + d)[0] for d in (-h, 0.0, h)]
    c_before = refs.com(t0)
    xi, p, yaw = nominal_dcm(a, t0, 1)
    a.correct(t0, 1, xi + [0.01, -0.01], p, yaw)
    after = [refs.sole("right", t0 + d)[0] for d in (-h, 0.0, h)]
    np.testing.assert_allclose(after[1], before[1], atol=1e-12)  # the position
    v0, v1 = (before[2] - before[0]) / (2 * h), (after[2] - after[0]) / (2 * h)
    np.testing.assert_allclose(v1, v0, atol=2e-4)  # the rate: the blend starts at rest
    land = refs.sole("right", 2.28)[0]
    np.testing.assert_allclose(land[:2], refs.steps[1].land[:2], atol=1e-12)
    for x, y in zip(c_before, refs.com(t0), strict=True):  # the re-planned CoM
        np.testing.assert_allclose(x, y, atol=1e-9)


def test_on_cycle_measures_pinocchios_com_and_velocity(walk):
    setup, a = walk
    q, v = setup.q0.copy(), np.zeros(setup.robot.nv)
    v[0], v[7] = 0.1, 0.3  # a base velocity and a joint's
    xi, p, _ = a.measure(q, v, "left")
    data = setup.robot.model.createData()
    c = pin.centerOfMass(setup.robot.model, data, q, v)
    np.testing.assert_allclose(xi, c[:2] + data.vcom[0][:2] / a.omega, atol=1e-15)
    assert a.on_cycle(0.5, q, v) == 0  # no step in single support at 0.5 s


def test_online_goals_are_the_open_loop_files_where_nothing_moves():
    from stance import dynamics as dyn
    from stance.run.goal_stream import goal_play
    from stance.run.reference import ReplayedReference
    from stance.run.setup import make_law, make_reference
    from stance.walk.adapt_run import OnlineReference

    s = walk_scenario(2, **SERVO).with_overrides(duration=1.5)  # the start's double support
    setup = make_setup(s)
    contacts = setup.initial_contacts()
    sigma0 = np.full(len(setup.feet), 0.1)
    _, smooth, limit = goal_play(setup)
    n, every = int(round(s.duration / s.dt)), int(round(s.control_dt / s.dt))
    law = make_law(setup)
    replayed = ReplayedReference(make_reference(setup, sigma0, contacts, law),
                                 setup.plan.schedule, n, every, s.dt, smooth, limit, bulk=False)  # fmt: skip
    online = OnlineReference(make_reference(setup, sigma0, contacts, law),
                             setup.plan.schedule, n, every, s.dt, smooth, limit)  # fmt: skip
    assert isinstance(contacts, dyn.ContactSet)
    for i in range(len(replayed.goals_at) - 1):
        np.testing.assert_allclose(online.goals, replayed.goals_at[i], atol=1e-12, err_msg=str(i))
        np.testing.assert_allclose(online.joints, replayed.joints_at[i], atol=1e-12)
        online.advance(i * online.control_dt, ())


def test_bad_adapt_value_says_the_key():
    with pytest.raises(ScenarioError, match="walk.adapt.*valid: true or false"):
        walk_scenario(2).with_overrides(walk_adapt="yes")


def test_adaptive_walk_refuses_the_compiled_step():
    from stance.fast._abi import UnsupportedError
    from stance.sim import simulate

    s = walk_scenario(2, **SERVO).with_overrides(walk_adapt=True)
    with pytest.raises(UnsupportedError, match="walk.adapt = true"):
        simulate(s, step="compiled")


def test_mid_inward_push_survived_open_loop_falls_adapted():
    """Why ``[walk] adapt`` ships false (docs/walking.md's push table): inward in mid single
    support the open-loop walk survives 0.263 N s, the adapted one 0.144 (this CPU); at
    0.2 N s, well between them, the open-loop walk completes and the adapted one falls (the
    torso past 30 deg or a part other than a sole on the floor: a physical outcome, not a
    bit pattern) after moving its landings by centimetres. A better adapter fails this test:
    then the table and the default are to be measured again."""
    from stance.sim import simulate
    from stance.walk import pushes

    base = walk_scenario(4, **SERVO)
    c = pushes.cases(base)[1]
    assert c.phase == "mid"
    push = tuple(float(x) for x in 0.2 * pushes.direction(base, "inward", c.stance))
    runs = {}
    for on in (False, True):
        s = base.with_overrides(walk_adapt=on, push_time=c.time, push_impulse=push)
        runs[on] = simulate(s).summary
    assert not runs[False]["fell"] and runs[False]["steps_completed"] == 4
    assert runs[True]["fell"]
    assert runs[True]["adapt"]["moves"] > 0
    assert runs[True]["adapt"]["landing_change_max_m"] > 0.01
