"""The AX-12A servo model against hand-computed cases (issue 6).

The embedded Bioloid's bus: stall torque 1.5 N m and no-load speed 59 rpm at 12 V,
supplied at 9 V; compliance margin 1 tick, slope 32 ticks, punch 32, torque limit 1023.
Hand values used below:

* tau_s(9 V) = 1.5 * 9 / 12 = 1.125 N m; omega_0(9 V) = 59 * 2 pi / 60 * 9 / 12 = 4.63385 rad/s;
* the torque-speed line: 1.5 / 6.17847 = 0.242779 N m s/rad, of which the joint's own
  D = 0.1, so K_emf = 0.142779;
* punch P = 32 / 1023 = 0.0312805; ramp at |e| ticks: P + (1 - P) (|e| - 1) / 32.

Single joints run in MuJoCo (an independent integrator, implicit damping), driven by
:class:`stance.servo.ServoBank` through ``qfrc_applied`` as the engine does.
"""

from __future__ import annotations

import dataclasses
import tomllib

import mujoco
import numpy as np
import pytest

from stance.errors import DescriptionError
from stance.model.description import default_robot_path, load_description, parse_description
from stance.scenario import load_scenario
from stance.servo import (
    ServoBank,
    ServoParams,
    advance_setpoint,
    compliance_duty,
    coulomb_friction,
    drive_torque,
    emf_damping,
    error_ticks,
    goal_offset,
    params_of,
    representative_slope,
    servo_description,
)
from stance.sim import simulate

TAU_S = 1.125  # [N m]
OMEGA_0 = 4.633849  # [rad/s]
LINE = 0.242779  # [N m s/rad]
PUNCH = 0.0312805


@pytest.fixture(scope="module")
def bus():
    return load_description().servo_bus


@pytest.fixture(scope="module")
def p(bus) -> ServoParams:
    return ServoParams.from_bus(bus)


def test_parameters_from_the_robot_file(p):
    assert p.stall_torque == pytest.approx(TAU_S, rel=1e-12)
    assert p.no_load_speed == pytest.approx(OMEGA_0, rel=1e-6)
    assert p.line_damping == pytest.approx(LINE, rel=1e-5)
    assert (p.margin, p.slope, p.torque_limit) == (1, 32, 1.0)
    assert p.punch == pytest.approx(PUNCH, rel=1e-5)
    assert p.moving_speed == np.inf and p.resolution == pytest.approx(5.1182e-3, rel=1e-4)
    assert (p.armature, p.friction, p.backlash) == (0.0, 0.011, 0.0)  # the robot file's estimate


@pytest.mark.parametrize(
    "value, used",
    [(0, 2), (3, 2), (4, 4), (7, 4), (8, 8), (25, 16), (32, 32), (63, 32), (64, 64), (254, 128)],
)
def test_compliance_slope_uses_the_representative_value(value, used):
    """The e-manual's table: 7 steps, 'even if the value is set to 25, 16 is used'."""
    assert representative_slope(value) == used


def test_compliance_law_hand_values(p):
    e = np.array([0, 1, -1, 2, -2, 17, 33, 34, -100])
    want = np.array(
        [0, 0, 0, 0.0615530, -0.0615530, 0.5156403, 1.0, 1.0, -1.0]
    )  # P + (1 - P)(|e| - 1)/32: e = 2 -> P + 0.96872/32; e = 17 -> P + 0.96872/2
    np.testing.assert_allclose(compliance_duty(e, p), want, atol=1e-6)
    np.testing.assert_allclose(drive_torque(e, p), TAU_S * want, atol=1e-6)


def test_torque_limit_and_punch_above_it(bus):
    half = ServoParams.from_bus(dataclasses.replace(bus, torque_limit=512))
    assert half.max_torque == pytest.approx(TAU_S * 512 / 1023)
    e = np.array([2.0, 33.0, 500.0])
    lim = 512 / 1023
    want = np.array([PUNCH + (lim - PUNCH) / 32, lim, lim])
    np.testing.assert_allclose(compliance_duty(e, half), want, atol=1e-6)
    low = ServoParams.from_bus(dataclasses.replace(bus, torque_limit=20, punch=32))
    assert compliance_duty(np.array([2.0]), low)[0] == pytest.approx(20 / 1023)  # punch clipped


def test_errors_are_whole_ticks(p):
    r = p.resolution
    np.testing.assert_array_equal(
        error_ticks(
            np.array([0.0, 0.0, 3.4 * r, -2.6 * r]), np.array([0.4 * r, 0.6 * r, 0.0, 0.0]), r
        ),
        [0, -1, 3, -3],
    )


def test_zero_torque_inside_the_margin(p):
    bank = ServoBank(p, np.zeros(4))
    r = p.resolution
    q = np.array([0.0, 0.3 * r, -1.2 * r, 1.4 * r])  # 0, 0, -1, 1 tick from the goal 0
    np.testing.assert_array_equal(bank.drive(np.zeros(4), q, 1e-3), 0.0)
    q2 = np.array([2.2 * r, -2.2 * r, 0.0, 0.0])  # 2 ticks: the punch region
    d = bank.drive(np.zeros(4), q2, 1e-3)
    np.testing.assert_allclose(d[:2], [-TAU_S * 0.061553, TAU_S * 0.061553], atol=1e-6)


def test_back_emf_gives_the_datasheet_line(bus, p):
    np.testing.assert_allclose(
        emf_damping(p, np.array([0.1, 0.0, 0.5])), [0.142779, LINE, 0.0], atol=1e-6
    )
    desc = load_description()
    sd = servo_description(desc)
    for j, k in zip(desc.joints, sd.joints, strict=True):
        assert k.damping == pytest.approx(LINE, rel=1e-5) and k.armature == j.armature
        assert (k.d, k.inertial, k.lower) == (j.d, j.inertial, j.lower)
    heavy = dataclasses.replace(desc, servo_bus=dataclasses.replace(bus, armature=2e-3))
    assert all(j.armature == 2e-3 for j in servo_description(heavy).joints)
    # at 12 V the unloaded speed is the datasheet's 59 rpm
    at12 = ServoParams.from_bus(dataclasses.replace(bus, supply_voltage=12.0))
    assert at12.max_torque / LINE == pytest.approx(59 * 2 * np.pi / 60, rel=1e-5)


def _hinge(inertia: float, damping: float, load: float = 0.0) -> mujoco.MjModel:
    """One hinge about y with the given inertia [kg m^2] and damping [N m s/rad]; with
    ``load`` [N m], a point mass 5 cm out whose gravity torque at q = 0 is ``load``."""
    mass = load / (9.81 * 0.05) if load else 0.01
    grav = "0 0 -9.81" if load else "0 0 0"
    return mujoco.MjModel.from_xml_string(
        f'<mujoco><option timestep="0.001" integrator="implicitfast" gravity="{grav}"/>'
        f'<worldbody><body><joint name="j" type="hinge" axis="0 -1 0" damping="{damping}"/>'
        f'<inertial pos="0.05 0 0" mass="{mass}" diaginertia="{inertia} {inertia} {inertia}"/>'
        "</body></worldbody></mujoco>"
    )


def _drive(m: mujoco.MjModel, bank: ServoBank, goal: float, steps: int):
    d = mujoco.MjData(m)
    speeds, drives = [], []
    for _ in range(steps):
        tau = bank.drive(np.array([goal]), d.qpos.copy(), m.opt.timestep)
        d.qfrc_applied[0] = tau[0]
        mujoco.mj_step(m, d)
        speeds.append(d.qvel[0])
        drives.append(tau[0])
    return d, np.array(speeds), np.array(drives)


def test_speed_never_above_the_no_load_speed(p):
    """Unloaded, full drive: the speed rises to L omega_0(9 V) and never above."""
    _, v, tau = _drive(_hinge(2e-4, p.line_damping), ServoBank(p, np.zeros(1)), 2.0, 400)
    assert p.max_speed == pytest.approx(OMEGA_0, rel=1e-6)
    assert v.max() <= p.max_speed * (1 + 1e-12)
    assert v.max() > 0.999 * p.max_speed  # it gets there: the bound is the binding one
    assert np.abs(tau).max() == pytest.approx(TAU_S, rel=1e-12)


def test_torque_saturates_under_a_load_it_cannot_hold(p):
    """A 2 N m gravity load (at q = 0) against 1.125 N m: the drive stays at the limit
    and the joint sinks until the load 2 cos(q) equals it, q = -acos(0.5625) = -0.9740."""
    d, _, tau = _drive(_hinge(2e-4, p.line_damping, load=2.0), ServoBank(p, np.zeros(1)), 0.0, 2000)
    assert np.abs(tau).max() == pytest.approx(TAU_S, rel=1e-12)
    assert tau[-1000:] == pytest.approx(TAU_S, rel=1e-12)
    assert d.qpos[0] == pytest.approx(-0.9740, abs=2e-3)
    assert abs(d.qvel[0]) < 1e-3


def test_holding_a_load_settles_where_the_compliance_law_balances_it(p):
    """0.5 N m: 14 ticks give 0.478 N m (too little), 15 give 0.512 N m (enough), so the
    joint sits between 14 and 15 ticks below the goal."""
    d, _, _ = _drive(_hinge(2e-4, p.line_damping, load=0.5), ServoBank(p, np.zeros(1)), 0.0, 1500)
    ticks = -d.qpos[0] / p.resolution
    assert 13.5 < ticks < 15.5, ticks
    assert int(error_ticks(np.zeros(1), d.qpos, p.resolution)[0]) in (14, 15)


def test_moving_speed_limits_the_set_point(bus):
    p = ServoParams.from_bus(dataclasses.replace(bus, moving_speed=100))
    assert p.moving_speed == pytest.approx(100 * 0.111 * 2 * np.pi / 60)
    sp = np.zeros(2)
    for _ in range(10):
        new = advance_setpoint(sp, np.array([1.0, -0.002]), p, 1e-3)
        assert np.all(np.abs(new - sp) <= p.moving_speed * 1e-3 * (1 + 1e-12))
        sp = new
    assert sp[0] == pytest.approx(10 * p.moving_speed * 1e-3) and sp[1] == -0.002


def test_coulomb_friction_never_reverses_a_joint():
    f = coulomb_friction(np.array([1.0, -1.0, 1e-4, 0.0]), 0.05, np.full(4, 1e-3), 1e-3)
    np.testing.assert_allclose(f, [-0.05, 0.05, -1e-4, 0.0])
    assert np.all(coulomb_friction(np.ones(2), 0.0, np.ones(2), 1e-3) == 0)


def _bioloid_toml() -> dict:
    return tomllib.loads(default_robot_path().read_text())


@pytest.mark.parametrize(
    "key, value",
    [
        ("compliance_margin", 256),
        ("compliance_slope", -1),
        ("punch", 2000),
        ("torque_limit", 1.5),
        ("armature", -1e-3),
        ("friction", "0.1"),
        ("backlash", -0.01),
        ("latency_ms", 300.0),
    ],
)
def test_bad_servo_parameters_are_one_line_errors(key, value):
    data = _bioloid_toml()
    data["servo_bus"][key] = value
    with pytest.raises(DescriptionError, match=f"servo_bus.{key}") as exc:
        parse_description(data, source="bad.toml")
    assert "\n" not in str(exc.value) and str(exc.value).startswith("bad.toml")


def test_servo_actuation_needs_a_servo_bus():
    data = _bioloid_toml()
    del data["servo_bus"], data["servos"]
    with pytest.raises(DescriptionError, match="servo_bus: missing"):
        params_of(parse_description(data, source="plain.toml"))


def test_servos_play_the_paper_trajectory_in_our_simulator(robot):
    """Feet welded: the servos track the joint trajectory, the torso lags by their
    compliance; with the default damping no servo saturates, with a lighter one
    (threshold 0.005, lambda 0.01) and a new goal every step (``goal_rate = 0``) the rear
    knee saturates at the singularity (t = 0.6 s); at the player's 38 Hz the Moving Speed it
    writes with each row (1.5 x the row's speed) spreads the same jump, and none does."""
    run = simulate(load_scenario().with_overrides(actuation="servo"), robot)
    s = run.summary
    assert s["completed"] and s["actuation"] == "servo" and s["zmp_inside_support"]
    # measured 10.2 mm with the gearbox's 0.011 N m friction (8.4 mm without): compliance, mm
    assert 1e-3 < s["torso_tracking_max_m"] < 0.012
    assert s["tau_max_nm"] <= TAU_S + LINE * np.abs(run.log["v"][:, 6:]).max()
    assert not [e for e in s["events"] if e["kind"] == "servo saturated"]
    light = load_scenario().with_overrides(
        actuation="servo", dls_threshold=0.005, dls_max_damping=0.01
    )
    played = simulate(light, robot).summary
    assert played["servo_goals"]["rate_hz"] == 38.0
    assert not [e for e in played["events"] if e["kind"] == "servo saturated"]
    events = simulate(light.with_overrides(goal_rate=0), robot).summary["events"]
    sat = [e for e in events if e["kind"] == "servo saturated"]
    assert sat and sat[0]["detail"].startswith("r_knee") and 0.55 < sat[0]["t"] < 0.65


def test_the_goal_offset_inverts_the_compliance_law(p):
    """goal_offset(tau) is the error at which the law drives tau: beyond the punch, the
    drive at that error (the continuous law) is tau exactly, and the whole-tick error the
    servo sees drives it to within half a tick's step of the ramp; below the punch an
    offset in proportion, up to half a tick beyond the margin (continuous), whose whole
    ticks drive 0 or the punch; beyond the limit, the limit's error."""
    step = (p.torque_limit - min(p.punch, p.torque_limit)) / p.slope  # duty per tick
    for tau in np.linspace(-1.2, 1.2, 97):
        e = goal_offset(np.array([tau]), p)[0] / p.resolution  # [tick]
        u = abs(tau) / p.stall_torque
        if u < p.punch:
            assert abs(e) == pytest.approx((p.margin + 0.5) * u / p.punch, abs=1e-12)
            whole = abs(drive_torque(np.array([np.rint(e)]), p)[0])
            assert whole in (0.0, pytest.approx(p.punch * p.stall_torque))
            continue
        if u >= p.punch + 0.5 * step and u <= p.torque_limit:
            ramp = p.punch + (p.torque_limit - p.punch) * (abs(e) - p.margin) / p.slope
            assert ramp * p.stall_torque * np.sign(e) == pytest.approx(tau, abs=1e-12)
        whole = abs(drive_torque(np.array([np.rint(e)]), p)[0])
        if u >= p.punch + 0.5 * step:  # whole ticks: within half a tick's step of the ramp
            want = min(abs(tau), p.max_torque)
            assert abs(whole - want) <= 0.5 * step * p.stall_torque + 1e-12
        else:  # half a tick beyond the margin: the law's first or second level
            assert p.punch * p.stall_torque - 1e-12 <= whole <= (p.punch + step) * p.stall_torque
        assert np.sign(e) == np.sign(tau)


def test_a_walks_continuous_torque_is_its_rms_against_a_fifth_of_stall(robot):
    """The AX-12A e-manual: stable motions with loads of 1/5 of the stall torque or less; at
    9 V the stall torque is 1.125 N m, so the budget is 0.225 N m. A joint holding 0.3 N m
    for half the rows and 0 for the rest has an RMS of 0.3 / sqrt 2."""
    from stance.walk.metrics import continuous_torque

    assert robot.description.servo_bus.continuous_torque_fraction == 0.2
    tau = np.zeros((100, robot.nv))
    knee = 6 + robot.joint_names.index("l_knee")
    tau[::2, knee] = 0.3
    got = continuous_torque({"tau": tau}, robot, np.ones(100, dtype=bool))
    assert got["budget_nm"] == pytest.approx(0.225)
    assert got["joint"] == "l_knee" and got["rms_nm"] == pytest.approx(0.3 / np.sqrt(2))
    assert got["rms_ratio_max"] == pytest.approx(0.3 / np.sqrt(2) / 0.225)


def test_backlash_holds_the_torque_back_while_the_motor_crosses_the_play(robot):
    """0.008 rad of play at full drive: the unloaded motor turns at the no-load speed (4.63
    rad/s at 9 V), so after a reversal no torque reaches the joint for 0.008 / 4.63 = 1.73 ms
    (two steps of 1 ms) and then all of it; at half the drive, twice as long. The first drive
    finds the gears engaged, and 0 (the default) changes nothing."""
    from dataclasses import replace

    from stance.servo import Backlash

    p = replace(ServoParams.from_bus(robot.description.servo_bus), backlash=0.008)
    gate = Backlash(2, p)
    full = np.array([p.stall_torque, 0.5 * p.stall_torque])
    assert np.array_equal(gate(full, 1e-3), full)  # engaged from the start
    passed = [gate(-full, 1e-3) for _ in range(5)]
    first = [next(i for i, x in enumerate(passed) if x[j] != 0) for j in range(2)]
    assert first == [int(np.ceil(0.008 / p.no_load_speed / 1e-3)), 4]  # 1.73 ms, 3.46 ms
    assert np.array_equal(passed[-1], -full)
    none = Backlash(2, replace(p, backlash=0.0))
    assert np.array_equal(none(-full, 1e-3), -full)
