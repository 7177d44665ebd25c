"""The paper's scenario and a feasible one, end to end; ``stance check``; bad scenarios."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stance.checks import check_scenario
from stance.cli import main
from stance.scenario import load_scenario
from stance.sim import simulate
from stance.sim_cli import write_run

FLOOR = -0.253


@pytest.fixture(scope="module")
def paper_runs(robot):
    return {
        law: simulate(load_scenario().with_overrides(law=law), robot)
        for law in ("paper", "inverse-dynamics")
    }


@pytest.mark.parametrize("law", ["paper", "inverse-dynamics"])
def test_paper_scenario_runs_to_one_second(paper_runs, law):
    run = paper_runs[law]
    s = run.summary
    assert s["completed"] and s["t_end"] == pytest.approx(1.0)
    for key in ("q", "v", "tau", "wrenches", "zmp"):
        assert np.all(np.isfinite(run.log[key])), key
    # the right (rear) leg meets its singularity / reach limit near t = 0.6 s (NOTES.md)
    right = [
        e
        for e in s["events"]
        if e["kind"] in ("reach limit", "singularity") and "right leg" in e["detail"]
    ]
    assert right, s["events"]
    assert 0.55 < min(e["t"] for e in right) < 0.7


def test_paper_law_does_not_hold_the_torso_on_its_path(paper_runs):
    """Eq. (12) with the small Hhat gives 0.1-4 N m/rad of stiffness: the torso misses its
    reference by centimetres (the README reports the numbers; we do not tune it away)."""
    assert paper_runs["paper"].summary["torso_tracking_max_m"] > 0.02
    assert paper_runs["inverse-dynamics"].summary["torso_tracking_rms_m"] < 0.01


def test_feasible_scenario_under_inverse_dynamics(robot):
    s = load_scenario().with_overrides(law="inverse-dynamics", dx=0.03, dy=0.02)
    run = simulate(s, robot)
    assert run.summary["completed"]
    assert run.summary["torso_tracking_rms_m"] < 1e-3
    assert run.summary["zmp_inside_support"]
    assert np.all(run.log["zmp_margin"] > 0)
    assert check_scenario(s, robot).feasible


def test_check_flags_the_paper_scenario(capsys):
    rep = check_scenario(load_scenario())
    assert not rep.feasible
    reach = [f for f in rep.findings if f.foot == "right" and f.kind == "reach"]
    assert reach and 0.55 < reach[0].t < 0.7
    assert max(rep.extension["right"]) == pytest.approx(rep.reach["right"], abs=1e-4)
    assert main(["check"]) == 1
    assert "right leg" in capsys.readouterr().out
    assert main(["check", "--dx", "0.03", "--dy", "0.02", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["feasible"] is True


def test_simulate_writes_every_output(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(
        [
            "simulate",
            "--dx",
            "0.03",
            "--dy",
            "0.02",
            "--law",
            "inverse-dynamics",
            "--duration",
            "0.2",
            "--tf",
            "0.2",
            "--out",
            str(out),
            "--quiet",
            "--no-figures",
        ]
    )
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    for key in (
        "scenario",
        "law",
        "completed",
        "t_end",
        "zmp_inside_support",
        "zmp_min_margin_m",
        "torso_tracking_rms_m",
        "torso_tracking_max_m",
        "contact_position_error_max_m",
        "min_leg_singular_value",
        "events",
        "wall_time_s",
    ):
        assert key in summary, key
    assert set(summary["min_leg_singular_value"]) == {"right", "left"}
    lines = (out / "joint_trajectory.csv").read_text().splitlines()
    # the compliance the goals assume (robot play writes it to the servos), the rate they
    # were simulated at (torque actuation: 0, not at a player's rate), then the header
    assert lines[0] == "# servo_bus: compliance_margin = 1, compliance_slope = 32, punch = 32"
    assert lines[1] == "# simulated: goal_rate_hz = 0"
    assert lines[2].split(",")[:3] == ["time", "r_hip_yaw", "r_hip_roll"]
    assert len(lines[2].split(",")) == 19 and len(lines) == 3 + 201
    log = np.load(out / "log.npz")
    assert log["q"].shape == (201, 25)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp left


@pytest.mark.parametrize(
    "args, key",
    [
        (["--tf", "-1"], "trajectory.t_f"),
        (["--dt", "0"], "scenario.dt"),
        (["--dt", "2", "--duration", "3"], "scenario.dt"),
    ],
)
def test_bad_overrides_are_one_line_errors(args, key, capsys):
    assert main(["simulate", *args, "--quiet", "--no-figures", "--out", "/nonexistent/x"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and key in err[0] and "valid" in err[0]


def test_unknown_law_and_unknown_key(tmp_path, capsys):
    bad_law = Path(load_scenario().source).read_text().replace('law = "paper"', 'law = "magic"')
    p = tmp_path / "law.toml"
    p.write_text(bad_law)
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err
    assert "control.law" in err and "inverse-dynamics" in err
    extra = Path(load_scenario().source).read_text().replace("[trajectory]", "[trajectory]\ndq = 1")
    p.write_text(extra)
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err
    assert "trajectory.dq" in err and "unknown key" in err and "dx" in err


def test_missing_scenario_file_no_traceback():
    r = subprocess.run(
        [sys.executable, "-m", "stance.cli", "simulate", "/no/such.toml"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "Traceback" not in r.stderr
    assert "/no/such.toml" in r.stderr


def test_controller_rate_below_simulation_rate_holds_the_torques(robot):
    """control_dt = 5 dt: the torques are held (zero-order hold) between controller ticks,
    and joint_trajectory.csv has one row per controller tick."""
    s = load_scenario().with_overrides(
        law="inverse-dynamics", dx=0.03, dy=0.02, duration=0.1, t_f=0.1, dt=0.001, control_dt=0.005
    )
    run = simulate(s, robot)
    tau = run.log["tau"]
    assert run.summary["completed"]
    for k in range(len(tau)):
        np.testing.assert_array_equal(tau[k], tau[k - k % 5])
    assert np.abs(tau[5] - tau[4]).max() > 0  # and they do change at a tick
    from stance.sim_cli import joint_trajectory_rows

    header, rows = joint_trajectory_rows(run.log, 5)
    np.testing.assert_allclose(np.diff(rows[:, 0]), 0.005)


def test_paper_joint_reference_is_playable_on_the_servos(robot, tmp_path):
    """joint_trajectory.csv of the paper's scenario stays inside every joint limit (the
    reference lands joints on their limits instead of crossing them: r_hip_pitch at
    0.4 rad after the singularity) and within the AX-12A's speed at 9 V, so the
    hardware player accepts it at full speed."""
    from stance.hardware.player import check_trajectory
    from stance.hardware.servo_map import ServoMap
    from stance.hardware.trajectory_file import load_joint_trajectory

    run = simulate(load_scenario(), robot)
    ref = run.log["joint_ref"]
    assert np.all(ref >= robot.lower - 1e-12) and np.all(ref <= robot.upper + 1e-12)
    i = robot.joint_names.index("r_hip_pitch")
    assert ref[:, i].max() == pytest.approx(robot.upper[i], abs=1e-9)  # it did reach it
    assert any(
        e["kind"] == "joint limit" and "r_hip_pitch" in e["detail"] for e in run.summary["events"]
    )
    out = tmp_path / "run"
    write_run(run, out, robot, figures=False)
    traj = load_joint_trajectory(out / "joint_trajectory.csv", robot.joint_names)
    check_trajectory(traj, ServoMap.from_description(robot.description), speed_scale=1.0)


def test_contact_feasibility_of_welded_feet(robot, paper_runs):
    """Welded feet hide what a real floor cannot give; the summary says it. A hand case
    first: a foot whose wrench pulls, tips or slides is flagged."""
    from stance.run.feasibility import contact_feasibility
    from stance.runlog import RunLog

    sole = [[-0.05, -0.03, FLOOR], [0.05, -0.03, FLOOR], [0.05, 0.03, FLOOR], [-0.05, 0.03, FLOOR]]
    meta = {
        "feet": ["a"],
        "floor_z": FLOOR,
        "soles": {"a": sole},
        "contact_points0": [[0.05, 0.0, FLOOR]],
    }  # the toe edge, as the paper's
    ok = np.array([[[0.0, 0.0, 10.0, 0.0, 0.1, 0.0]]])  # CoP 1 cm behind the toe edge
    res = contact_feasibility(RunLog({"wrenches": ok, "t": np.zeros(1)}, meta), 0.8)
    assert res["contacts_feasible"]
    assert res["foot_cop_margin_min_m"]["a"] == pytest.approx(0.01)
    cases = {
        "pull": [0.0, 0.0, -1.0, 0.0, 0.0, 0.0],
        "tip": [0.0, 0.0, 10.0, 0.0, -0.2, 0.0],  # CoP 2 cm beyond the toe
        "slide": [9.0, 0.0, 10.0, 0.0, 0.3, 0.0],  # 0.9 > mu
    }
    for w in cases.values():
        res = contact_feasibility(
            RunLog({"wrenches": np.array([[w]]), "t": np.zeros(1)}, meta), 0.8
        )
        assert not res["contacts_feasible"]
    # the paper's law, feet welded: the left foot would tip and slide (MuJoCo: it slides
    # 66 mm, tests/test_mujoco.py); a feasible scenario under inverse dynamics is fine
    s = paper_runs["paper"].summary
    assert not s["contacts_feasible"]
    assert s["foot_cop_margin_min_m"]["left"] < 0 and s["foot_friction_ratio_max"]["left"] > 0.8
    good = simulate(
        load_scenario().with_overrides(law="inverse-dynamics", dx=0.03, dy=0.02), robot
    ).summary
    assert good["contacts_feasible"]


def test_bad_command_line_is_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--law", "magic"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--law" in err[0] and "inverse-dynamics" in err[0]
