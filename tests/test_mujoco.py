"""MuJoCo as an independent engine (issue 6): dynamics, contact wrenches, closed loops.

* Dynamics: on the exported MJCF (armature 0, the same inertias) MuJoCo's bias forces
  and forward dynamics equal Pinocchio's at seeded random states, once MuJoCo's
  free-joint convention is mapped (qvel = (R v_lin, omega, qdot), see test_export).
* Contact wrenches read back from MuJoCo carry the robot's weight and give the same ZMP
  as the centroidal dynamics of MuJoCo's own accelerations: a check of the sign and
  frame handling of ``mj_contactForce`` that does not use our simulator.
* Closed loops (the inverse-dynamics law and the servos): standing 2 s with the feet
  flat; the feasible scenario (dx = 0.03, dy = 0.02) against our simulator; the
  paper's scenario, whose outcome is pinned here and reported in docs/physics.md.
"""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from stance.cli import main
from stance.engines.mujoco import to_mj_forces
from stance.errors import ScenarioError
from stance.model.build import RobotModel
from stance.model.export import (
    a_from_mj_qacc,
    mj_qpos_from_q,
    mj_qvel_from_v,
    q_from_mj_qpos,
    to_mjcf,
    v_from_mj_qvel,
)
from stance.scenario import default_scenario_path, load_scenario
from stance.sim import simulate

pytestmark = pytest.mark.slow(weight=2)  # minutes of simulation: scheduled first (conftest)

N_CONFIGS = 6
FLAT = 0.5e-3  # [m] "feet flat": lift and slip below this (the issue)
ZMP_TOL = 0.5e-3  # [m] MuJoCo's ZMP vs ours once the soles have settled (measured 0.13 mm)
SETTLE = 0.05  # [s] the soles settling into MuJoCo's soft contact (ZMP 47 mm off at t = 0)
TORSO_TOL = 0.1e-3  # [m] MuJoCo's torso vs ours, whole run (measured 0.026 mm)


def _random_state(robot: RobotModel, rng: np.random.Generator):
    quat = rng.standard_normal(4)
    q = np.concatenate(
        [
            rng.uniform(-0.5, 0.5, 3),
            quat / np.linalg.norm(quat),
            rng.uniform(robot.lower, robot.upper),
        ]
    )
    return q, rng.standard_normal(robot.nv)


@pytest.fixture(scope="module")
def mj_free(robot) -> mujoco.MjModel:
    """The robot alone (no floor), armature 0 as in the robot file."""
    m = mujoco.MjModel.from_xml_string(to_mjcf(robot.description))
    assert np.all(m.dof_armature == 0)
    return m


def test_conversions_round_trip(robot, rng):
    desc = robot.description
    for _ in range(N_CONFIGS):
        q, v = _random_state(robot, rng)
        qpos = mj_qpos_from_q(desc, q)
        np.testing.assert_allclose(q_from_mj_qpos(desc, qpos), q, atol=1e-15)
        np.testing.assert_allclose(
            v_from_mj_qvel(desc, q, mj_qvel_from_v(desc, q, v)), v, atol=1e-14
        )
        tau = np.concatenate([np.zeros(6), rng.standard_normal(robot.n_joints)])
        # a joint torque maps like that joint's velocity
        np.testing.assert_array_equal(to_mj_forces(desc, tau)[6:], mj_qvel_from_v(desc, q, tau)[6:])


def test_bias_forces_equal_pinocchio(robot, mj_free, rng):
    """qfrc_bias = C qvel + g (MuJoCo coordinates) against Pinocchio's nonLinearEffects.

    With qvel = T v, T = diag(R, I, P): h_pin = T^T (qfrc_bias + M_mj Tdot v), where
    Tdot v = (R (omega x v_lin), 0, 0) is the change of coordinates' own acceleration."""
    desc, m = robot.description, mj_free
    d = mujoco.MjData(m)
    rel = []
    for _ in range(N_CONFIGS):
        q, v = _random_state(robot, rng)
        d.qpos[:], d.qvel[:] = mj_qpos_from_q(desc, q), mj_qvel_from_v(desc, q, v)
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        R = pin.Quaternion(q[3:7]).toRotationMatrix()
        tdot_v = np.zeros(m.nv)
        tdot_v[:3] = R @ np.cross(v[3:6], v[:3])
        f_mj = d.qfrc_bias + M @ tdot_v  # a generalized force in MuJoCo coordinates
        # T^T f: base linear by R^T, joints by the inverse permutation (as velocities map)
        h_mj = v_from_mj_qvel(desc, q, f_mj)
        h_pin = pin.nonLinearEffects(robot.model, robot.data, q, v)
        rel.append(np.abs(h_mj - h_pin).max() / np.abs(h_pin).max())
    assert max(rel) < 1e-8, rel


def test_forward_dynamics_and_acceleration_map(robot, mj_free, rng):
    """MuJoCo's qacc (gravity, joint damping, random joint torques) mapped by
    a_from_mj_qacc equals Pinocchio's ABA with the damping as a torque."""
    desc, m = robot.description, mj_free
    d = mujoco.MjData(m)
    rel = []
    for _ in range(N_CONFIGS):
        q, v = _random_state(robot, rng)
        tau = np.concatenate([np.zeros(6), rng.standard_normal(robot.n_joints)])
        d.qpos[:], d.qvel[:] = mj_qpos_from_q(desc, q), mj_qvel_from_v(desc, q, v)
        d.qfrc_applied[:] = to_mj_forces(desc, tau)
        mujoco.mj_forward(m, d)
        a_mj = a_from_mj_qacc(desc, q, v, d.qacc)
        damping = np.concatenate([np.zeros(6), robot.damping])
        a_pin = pin.aba(robot.model, robot.data, q, v, tau - damping * v)
        rel.append(np.abs(a_mj - a_pin).max() / np.abs(a_pin).max())
    assert max(rel) < 1e-8, rel


# ------------------------------------------------------------------- closed loops


def _scenario(**kw):
    return load_scenario().with_overrides(**kw)


@pytest.fixture(scope="module")
def standing_id(robot):
    s = _scenario(engine="mujoco", law="inverse-dynamics", dx=0.0, dy=0.0, dz=0.0, duration=2.0)
    return simulate(s, robot)


def _assert_flat(summary):
    for foot in ("right", "left"):
        assert summary["foot_lift_max_m"][foot] < FLAT, summary["foot_lift_max_m"]
        assert summary["foot_slip_max_m"][foot] < FLAT, summary["foot_slip_max_m"]
        assert not summary["foot_tipping"][foot]


def test_contact_wrenches_carry_the_weight_and_match_the_centroidal_zmp(standing_id):
    """Independent of our simulator: MuJoCo's own contact forces against MuJoCo's own
    accelerations (Newton-Euler of the whole robot)."""
    log = standing_id.log
    fz = log["wrenches"][:, :, 2].sum(axis=1)
    settled = log["t"] >= SETTLE
    weight = standing_id.summary["weight_n"]
    assert np.abs(fz[settled] / weight - 1).max() < 0.01  # measured 0.5 %
    d = np.linalg.norm(log["zmp"] - log["zmp_centroidal"], axis=1)
    assert d.max() < 1e-6  # [m] measured 7e-10 m
    assert np.all(log["wrenches"][:, :, 2] >= 0)  # unilateral: the floor only pushes
    assert standing_id.summary["sole_contacts_max"] == 8  # four corners per sole


def test_inverse_dynamics_keeps_the_robot_standing_two_seconds(standing_id):
    s = standing_id.summary
    assert s["engine"] == "mujoco" and s["completed"] and s["t_end"] == pytest.approx(2.0)
    _assert_flat(s)
    assert s["torso_tracking_max_m"] < 1e-4  # measured 0.021 mm
    assert s["zmp_inside_support"]
    for key in ("friction", "cone", "impratio", "solref", "solimp", "timestep_s", "integrator"):
        assert key in s["mujoco"], key


def test_servos_hold_the_initial_pose_two_seconds(robot):
    s = _scenario(engine="mujoco", actuation="servo", dx=0.0, dy=0.0, dz=0.0, duration=2.0)
    run = simulate(s, robot)
    assert run.summary["completed"] and run.summary["actuation"] == "servo"
    _assert_flat(run.summary)
    # the compliance law sags under the load: the torso settles about 5 mm back
    assert 1e-3 < run.summary["torso_tracking_max_m"] < 0.01  # measured 6.1 mm


@pytest.fixture(scope="module")
def feasible(robot):
    kw = dict(law="inverse-dynamics", dx=0.03, dy=0.02)
    return simulate(_scenario(engine="mujoco", **kw), robot), simulate(_scenario(**kw), robot)


def test_feasible_scenario_matches_our_simulator(feasible):
    mj, ours = feasible
    assert mj.summary["completed"] and ours.summary["completed"]
    assert len(mj.log) == len(ours.log)
    _assert_flat(mj.summary)
    t = mj.log["t"]
    dz = np.linalg.norm(mj.log["zmp"] - ours.log["zmp"], axis=1)
    assert dz[t >= SETTLE].max() < ZMP_TOL, dz[t >= SETTLE].max()
    dt = np.linalg.norm(mj.log["torso_pos"] - ours.log["torso_pos"], axis=1)
    assert dt.max() < TORSO_TOL, dt.max()
    assert mj.summary["torso_tracking_max_m"] < 1e-4
    assert mj.log["zmp_margin"][t >= SETTLE].min() > 0.03  # [m] well inside


LIGHT_DLS = {"dls_threshold": 0.005, "dls_max_damping": 0.01}  # lighter than the default


@pytest.fixture(scope="module")
def paper_id(robot):
    s = _scenario(law="inverse-dynamics", **LIGHT_DLS)
    return simulate(s.with_overrides(engine="mujoco"), robot), simulate(s, robot)


def test_paper_scenario_inverse_dynamics_blows_up_with_light_damping(paper_id):
    """With light damped least squares (threshold 0.005, lambda 0.01), our simulator's
    welded feet absorb what the law does at the right leg's singularity (t = 0.6 s); real
    contacts cannot: the torques explode, both feet leave the floor and MuJoCo stops.
    Until then the two engines agree."""
    mj, ours = paper_id
    assert ours.summary["completed"]
    assert not mj.summary["completed"]
    assert 0.58 < mj.summary["t_end"] < 0.65  # measured 0.613 s
    t = mj.log["t"]
    before = (t >= SETTLE) & (t < 0.55)
    n = len(mj.log)
    dz = np.linalg.norm(mj.log["zmp"] - ours.log["zmp"][:n], axis=1)
    assert dz[before].max() < ZMP_TOL
    tau = np.abs(mj.log["tau"][:, 6:]).max(axis=1)
    assert tau[t < 0.55].max() < 1.0  # [N m] below the AX-12A's 1.125 N m at 9 V
    assert tau.max() > 10.0  # measured 2e5 N m at the end
    assert max(mj.summary["foot_lift_max_m"].values()) > 0.01


def test_paper_scenario_inverse_dynamics_with_default_damping_keeps_the_feet_down(robot):
    """The default damping (threshold 0.008, lambda 0.05) bounds the joint accelerations
    at the singularity: in MuJoCo the robot completes the second with the soles flat and
    the torques within the AX-12A's 1.125 N m at 9 V (MuJoCo also stops r_hip_pitch at
    its limit, which our simulator does not enforce)."""
    run = simulate(_scenario(engine="mujoco", law="inverse-dynamics"), robot)
    s = run.summary
    assert s["completed"]
    _assert_flat(s)
    assert s["tau_max_nm"] < 1.125
    assert any(e["kind"] == "joint limit" for e in s["events"])


def test_paper_scenario_paper_law_falls_in_mujoco(robot):
    """Eq. (12)'s weak stiffness lets the robot sag in our simulator (feet welded); with
    real contacts it topples: the torso ends 14 cm off, a foot lifts and slides."""
    run = simulate(_scenario(engine="mujoco", law="paper"), robot)
    s = run.summary
    assert s["torso_tracking_max_m"] > 0.1  # measured 0.150 m
    assert s["foot_lift_max_m"]["left"] > 5e-3 and s["foot_slip_max_m"]["left"] > 0.02
    assert s["foot_tipping"]["left"]
    # tipping: the ZMP runs along the support polygon's edge (measured margin 0.03 mm from
    # a settled start on flat soles; it crossed it by 2.4 mm from the old, unsettled one)
    assert s["zmp_min_margin_m"] < 1e-3
    roll = np.degrees(np.abs(run.log["torso_rpy"][:, 0]).max())
    assert roll > 30  # measured 46 deg


def test_paper_scenario_with_servos_in_mujoco_matches_our_simulator(robot):
    """Servos tracking joint_trajectory.csv play the paper's motion with the feet flat;
    the torso lags by the servos' compliance (mm), both engines alike."""
    s = _scenario(actuation="servo")
    mj, ours = simulate(s.with_overrides(engine="mujoco"), robot), simulate(s, robot)
    assert mj.summary["completed"] and mj.summary["zmp_inside_support"]
    _assert_flat(mj.summary)
    # measured 10.2 mm with the gearbox's 0.011 N m friction (8.5 mm without): compliance, mm
    assert mj.summary["torso_tracking_max_m"] < 0.012
    dt = np.linalg.norm(mj.log["torso_pos"] - ours.log["torso_pos"], axis=1)
    assert dt.max() < 0.5e-3  # measured 0.17 mm
    dq = np.abs(mj.log["q"][:, 7:] - ours.log["q"][:, 7:]).max()
    assert dq < 5e-3  # [rad] measured 0.0009 rad
    kinds = {(e["kind"], e["detail"].split(":")[0]) for e in mj.summary["events"]}
    assert not any(k == "servo saturated" for k, _ in kinds)  # the default damping's
    # smooth joint reference stays within the servos' torque; the light damping's does not
    # with a new goal every step (at the player's 38 Hz its Moving Speed spreads the jump):
    light = simulate(s.with_overrides(engine="mujoco", goal_rate=0, **LIGHT_DLS), robot)
    kinds = {(e["kind"], e["detail"].split(":")[0]) for e in light.summary["events"]}
    assert ("servo saturated", "r_knee") in kinds


# --------------------------------------------------------------------- CLI, scenario


def test_cli_mujoco_run_and_compare(tmp_path, capsys):
    a, b = tmp_path / "mj", tmp_path / "st"
    common = ["--duration", "0.02", "--no-figures", "--quiet"]
    assert main(["simulate", "--engine", "mujoco", "--out", str(a), *common]) == 0
    assert main(["simulate", "--out", str(b), *common]) == 0
    s = json.loads((a / "summary.json").read_text())
    assert s["engine"] == "mujoco" and s["mujoco"]["cone"] == "elliptic"
    assert set(s["foot_lift_max_m"]) == set(s["foot_slip_max_m"]) == {"right", "left"}
    assert "foot lift / slip max" in capsys.readouterr().out
    assert main(["compare", str(b), str(a), "--out", str(tmp_path / "cmp")]) == 0
    engine_row = [r for r in capsys.readouterr().out.splitlines() if r.startswith("engine")]
    assert engine_row and engine_row[0].split()[1:] == ["stance", "mujoco"]
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


@pytest.mark.parametrize(
    "over, key",
    [
        (dict(engine="bullet"), "scenario.engine"),
        (dict(actuation="pwm"), "control.actuation"),
        (dict(mj_solref=(0.0001, 1.0)), "mujoco.solref"),
        (dict(mj_solimp=(0.9, 0.8, 0.001, 0.5, 2.0)), "mujoco.solimp"),
        (dict(mj_cone="round"), "mujoco.cone"),
        (dict(mj_substeps=0), "mujoco.substeps"),
        (dict(mj_condim=2), "mujoco.condim"),
        (dict(mj_friction=0.0), "mujoco.friction"),
    ],
)
def test_bad_engine_settings_are_one_line_errors(over, key):
    """The [mujoco] table is checked when the MuJoCo engine runs, and only then."""
    if key.startswith("mujoco."):
        assert _scenario(**over).engine == "stance"  # the stance engine never reads it
        over = {**over, "engine": "mujoco"}
    with pytest.raises(ScenarioError, match=key) as exc:
        _scenario(**over)
    assert "\n" not in str(exc.value) and "valid" in str(exc.value)


def test_mujoco_table_in_a_scenario_file(tmp_path):
    text = default_scenario_path().read_text()
    assert text.count('engine = "stance"') == 1 and text.count("friction = 0.8") == 1
    p = tmp_path / "s.toml"
    p.write_text(
        text.replace('engine = "stance"', 'engine = "mujoco"').replace(
            "friction = 0.8", "friction = 0.5"
        )
    )
    s = load_scenario(p)
    assert (s.engine, s.mj_friction, s.mj_substeps) == ("mujoco", 0.5, 4)
    p.write_text(text + "mu = 0.5\n")  # [mujoco] is the file's last table
    with pytest.raises(ScenarioError, match=r"mujoco\.mu: unknown key"):
        load_scenario(p)
