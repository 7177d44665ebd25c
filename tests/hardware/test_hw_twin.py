"""The physics twin (``stance robot emulate --physics``, issue 25): the unmodified player,
over the real SDK and the emulator's byte timing, plays a joint_trajectory.csv onto the
robot simulated in MuJoCo; the twin writes a run folder that ``stance compare`` reads
beside the planned run's.

The motion is the shipped weight shift (``stance simulate shift``: 1.5 s, the torso over
the left foot), planned in a second; the twin starts in its first row. A robot whose
servos are switched off collapses (the fall is measured, not assumed)."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from stance.cli import main
from stance.hardware.emulator_server import EmulatorProcess
from stance.report.run_folder import load_run


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("twin") / "shift"
    assert main(["simulate", "shift", "--quiet", "--no-figures", "--out", str(run)]) == 0
    return run


def twin(out: Path, *more: str) -> EmulatorProcess:
    args = ["--physics", "--scenario", "shift", "--out", str(out), *more]
    return EmulatorProcess(extra=args, stop_timeout=60.0)


def wait_end(emu: EmulatorProcess) -> int:
    """The twin ends by itself once the host has left (``--linger``); its exit code."""
    return emu.proc.wait(timeout=120)


def check_summary(summary: dict) -> None:
    assert isinstance(summary["fell"], bool)
    assert summary["fall_time"] is None or isinstance(summary["fall_time"], float)
    for key in ("distance_m", "speed_mps", "t_end", "zmp_min_margin_m"):
        assert isinstance(summary[key], float), key
    margins = summary["zmp_min_margin_m_per_phase"]
    assert set(margins) == {"single", "double"}
    assert all(v is None or isinstance(v, float) for v in margins.values())
    tw = summary["twin"]
    assert isinstance(tw["rate_x_real_time"], float) and tw["rate_x_real_time"] > 0
    assert isinstance(tw["lag_max_s"], float) and tw["lag_max_s"] >= 0
    assert summary["engine"] == "mujoco" and summary["actuation"] == "servo"


def test_a_weight_shift_played_on_the_twin_stands_and_compares(
    capsys, planned: Path, tmp_path: Path
) -> None:
    csv_path = planned / "joint_trajectory.csv"
    out = tmp_path / "twin"
    log = tmp_path / "play.csv"
    align = ["--align", str(log.with_suffix(".json"))]  # t = 0 at the play's first row
    with twin(out, "--start-pose", str(planned), "--linger", "0.3", *align) as emu:
        slack = ["--rate", "20", "--max-late-ms", "2000"]  # a shared 2-core machine's spikes
        rc = main(["robot", "play", str(csv_path), "--port", emu.port, "--log", str(log), *slack])
        _, err = capsys.readouterr()
        assert rc == 0, err
        assert json.loads(log.with_suffix(".json").read_text())["fault"] is None
        assert wait_end(emu) == 0
    run = load_run(out)  # the run-folder checks of every reader
    check_summary(run.summary)
    assert run.summary["fell"] is False, run.summary["fall_reason"]
    assert run.summary["ended_by"] == "the host closed the port"
    assert run.summary["initial_posture"].startswith("the planned run's start")
    assert run.summary["twin"]["first_goal_t"] is not None
    assert run.summary["align"]["time_shift_s"] > run.summary["twin"]["first_goal_t"]
    assert run.log["t"][0] < 0 < run.log["t"][-1]  # standing and the ramp come before
    assert run.log["servo_goal"].shape == (len(run.log), 18)
    assert main(["compare", str(planned), str(out), "--out", str(tmp_path / "cmp")]) == 0
    table = capsys.readouterr().out
    assert "twin" in table.splitlines()[0] and "mujoco" in table


def test_servos_switched_off_let_the_twin_fall(capsys, tmp_path: Path) -> None:
    out = tmp_path / "twin"
    with twin(out, "--stay") as emu:
        assert main(["robot", "relax", "--port", emu.port]) == 0  # torque off on every servo
        deadline = time.monotonic() + 30.0
        while emu.status()["fell"] is None and time.monotonic() < deadline:
            time.sleep(0.1)  # a part other than a sole touches the floor
    capsys.readouterr()
    run = load_run(out)  # written on the control's stop
    check_summary(run.summary)
    assert run.summary["fell"] is True
    assert isinstance(run.summary["fall_reason"], str)
    assert run.summary["ended_by"] == "stop"


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--stay"], "only with --physics"),
        (["--physics", "--plan", "somewhere"], "--plan: needs --align"),
        (["--physics", "--linger", "-1"], "--linger -1"),
        (["--physics", "--start-pose", "missing.csv"], "missing.csv"),
        (["--physics", "--scenario", "nonesuch"], "nonesuch"),
    ],
)
def test_bad_twin_options_exit_2_in_one_line(capsys, tmp_path, args, says) -> None:
    rc = main(["robot", "emulate", *args, "--out", str(tmp_path / "twin")])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert says in err and len(err.splitlines()) == 1, err


def test_sigterm_ends_the_twin_with_its_run_folder(planned: Path, tmp_path: Path) -> None:
    out = tmp_path / "twin"
    with twin(out, "--start-pose", str(planned / "joint_trajectory.csv")) as emu:
        emu.status()  # serving
        emu.proc.send_signal(signal.SIGTERM)
        assert wait_end(emu) == 0
    run = load_run(out)
    assert run.summary["ended_by"] == "SIGTERM"
    assert run.summary["initial_posture"] == "the first row of --start-pose"
    assert run.summary["fell"] is False


def test_a_diverging_simulation_stands_still_and_says_so(smap) -> None:
    from stance.hardware.physics_twin import Twin, twin_setup
    from stance.scenario import load_scenario

    tw = Twin(twin_setup(load_scenario("shift"), None), smap, time.monotonic())
    tw.advance(tw.t0 + 0.01)
    tw.d.qvel[:] = float("nan")  # what an unstable step leaves
    tw.advance(tw.t0 + 0.02)
    assert tw.failure is not None and "diverged" in tw.failure
    assert all(np.isfinite(x).all() for x in (tw.d.qpos, tw.d.qvel))
    tw.advance(tw.t0 + 0.05)  # the bus time goes on
    assert tw.t >= 0.05 - tw.dt
    tw.close()


def test_a_plan_that_is_not_a_walk_is_refused(capsys, planned: Path, tmp_path: Path) -> None:
    args = ["--physics", "--plan", str(planned), "--align", str(tmp_path / "play.json")]
    rc = main(["robot", "emulate", *args, "--out", str(tmp_path / "twin")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "not a walk's run folder" in err and len(err.splitlines()) == 1, err


def test_a_planned_walk_scores_the_aligned_rows_with_the_walk_metrics(smap, tmp_path) -> None:
    from stance.hardware.physics_twin import Twin, twin_setup
    from stance.hardware.twin_log import alignment, twin_log, walk_entries
    from stance.scenario import load_scenario

    tw = Twin(twin_setup(load_scenario("shift"), None), smap, time.monotonic())
    tw.advance(tw.t0 + 0.5)
    play = tmp_path / "play.json"
    play.write_text(json.dumps({"t0": tw.t0 + 0.1, "speed_scale": 0.5}))
    step = {"foot": "left", "land": [0.0, 0.03, 0.0], "t_lift": 0.05, "t_land": 0.1}
    align = alignment(str(play), tw, {"steps": [step], "duration": 0.15})
    assert abs(align["time_shift_s"] - 0.1) < 1e-9
    assert align["plan"]["steps"][0]["t_land"] == 0.2  # at half speed, twice as late
    log = twin_log(tw, align["time_shift_s"])
    assert abs(log["t"][0] + 0.1) < 1e-9  # t = 0 at the play's first row
    walk = walk_entries(log, tw, align["time_shift_s"], align["plan"])
    assert walk["steps_planned"] == 1 and walk["fell"] is False  # walk_metrics' own entries
    assert "swing_clearance_min_m" in walk and "landing_error_max_m" in walk
    missing = alignment(str(tmp_path / "none.json"), tw, None)
    assert "not read" in missing["note"] and "time_shift_s" not in missing
    tw.close()
