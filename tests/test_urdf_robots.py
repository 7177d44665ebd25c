"""Public humanoids from example-robot-data through the URDF path (issue 14): TALOS
(``robots/talos.toml``: talos_reduced.urdf, talos.srdf, half_sitting) and the Unitree G1
(``robots/g1.toml``: no SRDF, the standing posture computed). The package ships the files
(a test dependency, pyproject's dev extras); nothing is downloaded.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from stance.cli import main
from stance.legs import leg_geometry, leg_length
from stance.model.build import RobotModel
from stance.model.urdf_file import resolve
from stance.run.setup import make_setup
from stance.scenario import load_scenario
from stance.sim import simulate
from stance.zmp import sole_corners_world

pytestmark = pytest.mark.slow(weight=1)  # minutes of simulation: scheduled first (conftest)

ROBOTS = Path(str(resources.files("stance.robots")))
TALOS = ROBOTS / "talos.toml"
G1 = ROBOTS / "g1.toml"


@pytest.fixture(scope="module")
def talos() -> RobotModel:
    return RobotModel.load(TALOS)


def test_talos_is_pinocchios_own_model_of_its_urdf(talos, rng):
    """Frames and mass matrix equal those of ``pin.buildModelFromUrdf`` to 1e-12."""
    urdf = talos.description.urdf
    own = pin.buildModelFromUrdf(urdf, pin.JointModelFreeFlyer())
    data = own.createData()
    assert talos.notes == () and talos.joint_names == list(own.names)[2:]
    assert (talos.nq, talos.nv) == (own.nq, own.nv) == (39, 38)
    assert talos.description.feet[0].sole_frame == "left_sole_link"  # the URDF's own frame
    np.testing.assert_array_equal(talos.effort, own.effortLimit[6:])
    np.testing.assert_array_equal(talos.velocity, own.velocityLimit[6:])
    for _ in range(5):
        q = pin.randomConfiguration(
            own,
            np.r_[-np.ones(7), own.lowerPositionLimit[7:]],
            np.r_[np.ones(7), own.upperPositionLimit[7:]],
        )
        pin.framesForwardKinematics(own, data, q)
        pin.framesForwardKinematics(talos.model, talos.data, q)
        for f in own.frames:
            a = talos.data.oMf[talos.model.getFrameId(f.name, f.type)].homogeneous
            np.testing.assert_allclose(
                a,
                data.oMf[own.getFrameId(f.name, f.type)].homogeneous,
                rtol=0,
                atol=1e-12,
                err_msg=f.name,
            )
        M = pin.crba(talos.model, talos.data, q)
        np.testing.assert_allclose(M, pin.crba(own, data, q), rtol=0, atol=1e-12)
    assert talos.total_mass == pytest.approx(pin.computeTotalMass(own), abs=1e-12)


def test_talos_legs_from_the_tree(talos):
    for foot, side in (("left", "left"), ("right", "right")):
        g = leg_geometry(talos, foot)
        assert (g.hip, g.ankle) == (f"leg_{side}_3_joint", f"leg_{side}_5_joint")
        assert g.reach == pytest.approx(0.38 + 0.325, abs=1e-15)  # thigh + shank (URDF)
        assert leg_length(talos, foot) == pytest.approx(0.38 + 0.325 + 0.107, abs=1e-12)


def test_talos_half_sitting_stands_both_soles_on_the_floor(talos):
    s = load_scenario().with_overrides(robot=str(TALOS), law="inverse-dynamics")
    setup = make_setup(s, talos)
    assert setup.posture == "the robot's: SRDF reference 'half_sitting'"
    srdf_q = talos.description.reference_q
    assert np.abs(setup.q0[7:] - srdf_q[7:]).max() < 1e-3  # moved onto the floor, barely
    for foot, corners in sole_corners_world(talos, setup.q0).items():
        np.testing.assert_allclose(corners[:, 2], s.floor_z, rtol=0, atol=1e-6, err_msg=foot)


def _simulate_cli(tmp_path: Path, *args: str) -> tuple[dict, np.lib.npyio.NpzFile]:
    out = tmp_path / "run"
    rc = main(["simulate", *args, "--out", str(out), "--no-figures", "--quiet", "--overwrite"])
    summary = json.loads((out / "summary.json").read_text())
    assert rc == (0 if summary["completed"] else 1)
    return summary, np.load(out / "log.npz")


@pytest.mark.parametrize(
    "law, engine, side",
    [(law, engine, "left") for law in ("inverse-dynamics", "qp") for engine in ("stance", "mujoco")]
    + [(law, "stance", "right") for law in ("inverse-dynamics", "qp")],
)
def test_talos_moves_its_torso_over_a_foot(tmp_path, talos, engine, law, side):
    """``stance simulate --robot talos.toml --toward left|right`` under both laws:
    completes, ZMP inside (measured 35.5 mm left, 40.0 mm right), contacts feasible, every
    torque within the URDF's effort limit. Toward the right foot, the paper's reference
    foot, MuJoCo diverges (0.44 s inverse dynamics, 0.75 s QP: the ankles roll on its soft
    contacts under the paper's gains 900/60; README, "Any humanoid from its URDF")."""
    s, log = _simulate_cli(
        tmp_path, "--robot", str(TALOS), "--toward", side, "--law", law, "--engine", engine
    )
    assert s["completed"] and s["zmp_inside_support"] and s["contacts_feasible"], s["failure"]
    assert s["zmp_min_margin_m"] > 0.02
    sign = 1.0 if side == "left" else -1.0
    assert 0.08 < sign * s["trajectory"]["dy"] < 0.09  # to that sole (86.6 / 83.4 mm)
    tau = np.abs(log["tau"][:, 6:]).max(axis=0)
    assert np.all(tau <= talos.effort), talos.joint_names[int(np.argmax(tau / talos.effort))]
    assert s["initial_posture"] == "the robot's: SRDF reference 'half_sitting'"


def test_g1_stands_by_inverse_kinematics_and_shifts_in_mujoco():
    g1 = RobotModel.load(G1)
    assert g1.notes == () and g1.n_joints == 29
    s = load_scenario("shift").with_overrides(robot=str(G1), engine="mujoco", duration=1.0)
    run = simulate(s, g1)
    sm = run.summary
    assert sm["initial_posture"] == "the robot's: standing (crouch 0.1)"
    assert sm["completed"] and sm["zmp_inside_support"] and sm["contacts_feasible"]
    assert np.all(np.abs(run.log["tau"][:, 6:]).max(axis=0) <= g1.effort)
    assert max(sm["foot_slip_max_m"].values()) < 1e-3


def test_pkg_paths_resolve_in_the_installed_package(tmp_path):
    path = resolve("pkg://example-robot-data/robots/talos_data/srdf/talos.srdf", tmp_path, "x", "f")
    assert path.is_file() and path.name == "talos.srdf"
    from stance.errors import DescriptionError

    for ref, says in (
        ("pkg://no-such-distribution-xyz/a.urdf", "is not installed"),
        ("pkg://example-robot-data/robots/nope.urdf", "no file of example-robot-data"),
        ("pkg://example-robot-data", "valid: pkg://DISTRIBUTION/PATH"),
        ("no/such/file.urdf", "is not a file"),
    ):
        with pytest.raises(DescriptionError, match=says):
            resolve(ref, tmp_path, "robot.urdf", "f")


def test_model_show_and_export_on_talos(tmp_path, capsys):
    assert main(["model", "show", str(TALOS)]) == 0
    out = capsys.readouterr().out
    for words in (
        "32 joints, 38 DoF",
        "SRDF reference 'half_sitting'",
        "leg_left_4_joint",
        "hip 'leg_left_3_joint', ankle 'leg_left_5_joint', reach 0.7050 m",
    ):
        assert words in out, words
    import mujoco

    mjcf = tmp_path / "talos.xml"
    assert (
        main(["model", "export", "--format", "mjcf", "--scene", "-o", str(mjcf), str(TALOS)]) == 0
    )
    m = mujoco.MjModel.from_xml_string(mjcf.read_text())
    assert m.nq == 39 and m.nu == 32
    np.testing.assert_allclose(m.body_subtreemass[1], 90.272192, rtol=1e-12)
    assert main(["model", "export", "--format", "urdf", str(TALOS)]) == 0
    text = capsys.readouterr().out
    assert "generated by stance from" in text.splitlines()[1]
    back = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    assert back.nq == 39


def test_toward_is_checked_against_the_robots_feet(capsys):
    assert main(["check", "--toward", "middle"]) == 2
    err = capsys.readouterr().err
    assert "trajectory.toward: got 'middle'; valid: right or left" in err, err
    assert main(["check", "--toward", "left", "--dx", "0.01"]) == 2
    assert "--toward: replaces --dx and --dy" in capsys.readouterr().err


def test_the_compiled_loop_runs_talos_as_the_python_one(talos, compiled_library):
    # joint limits off: the compiled loop does not have them (yet)
    s = load_scenario().with_overrides(robot=str(TALOS), duration=0.1, joint_limits=False)
    a, b = simulate(s, talos, step="python"), simulate(s, talos, step="compiled")
    assert (a.summary["step"], b.summary["step"]) == ("python", "compiled")
    for key in ("q", "v", "tau", "wrenches", "zmp", "joint_ref", "sigma_min"):
        scale = max(1.0, float(np.nanmax(np.abs(a.log[key]))))
        np.testing.assert_allclose(b.log[key], a.log[key], rtol=0, atol=1e-12 * scale, err_msg=key)
    assert a.summary["events"] == b.summary["events"]


def test_the_compiled_loop_says_why_it_cannot_run_a_robot():
    """The tiny biped (three joints a leg): one line why. (It cannot stand in our engine
    either: two 6-D welds on planar legs over-constrain it, so it is only refused here.)"""
    from stance.engines.compiled import CompiledEngine
    from stance.fast._abi import UnsupportedError

    path = Path(__file__).with_name("urdf") / "biped.toml"
    robot = RobotModel.load(path)
    s = load_scenario().with_overrides(
        robot=str(path), floor_z=0.0, duration=0.01, joint_limits=False
    )
    reason = CompiledEngine.supports(make_setup(s, robot))
    assert reason == "foot 'left' has 3 leg joints; valid: 6"
    with pytest.raises(UnsupportedError, match="compiled step: foot 'left' has 3 leg joints"):
        simulate(s, robot, step="compiled")


def test_bench_times_talos_against_mujoco(compiled_library):
    from stance.fast.bench import run

    r = run(short=True, robot_file=str(TALOS))
    assert r["robot"] == "talos" and r["dof"] == 38 and r["engine"] == "compiled"
    assert r["ratio_vs_mujoco"] > 0 and r["agreement"]["agree"]


@pytest.mark.parametrize(
    "command", [["robot", "emulate"], ["robot", "scan", "--port", "/dev/null"]]
)
def test_servo_commands_say_a_urdf_robot_has_no_servo_map(capsys, command):
    """The hardware path needs a servo map (a GRyMA robot file's [servo_bus], [[servo]]): a
    URDF robot file is refused in one line that says so, before any port is opened."""
    assert main([*command, "--robot", str(G1)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a URDF robot file has no servo map" in err[0], err
