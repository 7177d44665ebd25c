"""The rate a file's goals were simulated at: ``stance simulate`` / ``walk`` write it in a
``# simulated: goal_rate_hz = R`` line (the rate ``robot play`` would choose for the robot
file's bus, :mod:`stance.run.goal_stream`; 0 when the goals did not arrive at a player's
rate), the reader parses it strictly, and ``robot play`` warns in one line when it plays
slower than that (the simulated walk's numbers hold only at that rate)."""

from __future__ import annotations

import json

import pytest

from stance.cli import main
from stance.errors import TrajectoryFileError
from stance.hardware.budget import simulated_rate_warning
from stance.hardware.trajectory_file import load_joint_trajectory, simulated_line
from stance.model.build import RobotModel
from stance.run.goal_stream import bus_timing
from stance.scenario import load_scenario
from stance.sim import simulate
from stance.sim_cli import simulated_goal_rate, write_run


def _with_line(path, line: str):
    path.write_text(line + "\n" + path.read_text())
    return path


def _play(capsys, *args) -> tuple[int, str, str]:
    rc = main(["robot", "play", *map(str, args)])
    out, err = capsys.readouterr()
    return rc, out, err


def test_the_writer_says_the_players_rate_for_a_servo_run(tmp_path, desc) -> None:
    """A 0.05 s servo run (3 goal rows: the line, not the walk, is under test) says the rate
    its goals were played at, which is robot play's rate for the robot file's bus; with
    ``goal_rate = 0`` (a goal every step) it says 0."""
    scenario = load_scenario("paper").with_overrides(duration=0.05, actuation="servo")
    robot = RobotModel.load(scenario.robot)
    player = bus_timing(desc, None).rate  # 38 Hz for the shipped Bioloid
    for goal_rate, expected, text in ((None, player, f"{player:g}"), (0, 0.0, "0")):
        s = scenario if goal_rate is None else scenario.with_overrides(goal_rate=goal_rate)
        run = simulate(s, robot, progress=False)
        out = tmp_path / f"run-{goal_rate}"
        write_run(run, out, robot, figures=False)
        lines = (out / "joint_trajectory.csv").read_text().splitlines()
        assert lines[0].startswith("# servo_bus: ")  # kept, first, as it was
        assert lines[1] == f"# simulated: goal_rate_hz = {text}"
        assert lines[2].startswith("time,")
        traj = load_joint_trajectory(out / "joint_trajectory.csv", desc.joint_names)
        assert traj.simulated_rate_hz == expected
    assert run.summary["servo_goals"]["rate_hz"] == 0


def test_not_played_at_a_rate_is_zero() -> None:
    """Torque actuation: no servo_goals, or goals planned at a rate but not played."""
    assert simulated_goal_rate({}) == 0
    assert simulated_goal_rate({"servo_goals": {"rate_hz": 38.0, "played": False}}) == 0
    assert simulated_goal_rate({"servo_goals": {"rate_hz": 0, "source": "every step"}}) == 0
    assert simulated_goal_rate({"servo_goals": {"rate_hz": 38.0, "played": True}}) == 38.0


def test_the_line_reads_back_as_written(write_trajectory, desc) -> None:
    for rate in (38.0, 37.5, 0.0, 1.0, 1 / 3 * 100):
        p = _with_line(write_trajectory(name="r.csv"), simulated_line(rate))
        assert load_joint_trajectory(p, desc.joint_names).simulated_rate_hz == rate
    p = _with_line(write_trajectory(name="s.csv"), "  # simulated:goal_rate_hz=40  ")
    assert load_joint_trajectory(p, desc.joint_names).simulated_rate_hz == 40.0
    plain = write_trajectory(name="plain.csv")
    assert load_joint_trajectory(plain, desc.joint_names).simulated_rate_hz is None


@pytest.mark.parametrize(
    "bad",
    [
        "# simulated: goal_rate_hz = -1",
        "# simulated: goal_rate_hz = 0.5",
        "# simulated: goal_rate_hz = nan",
        "# simulated: goal_rate_hz = 1e3",
        "# simulated: goal_rate_hz = 38 Hz",
        "# simulated: goal_rate_hz = 200000",
        "# simulated: goal_rate_hz =",
        "# simulated: goal_rate_hz 38",
        "# simulated: rate = 38",
        "# simulated:",
    ],
)
def test_a_bad_line_is_one_error_line_naming_file_and_line(
    write_trajectory, desc, capsys, bad
) -> None:
    p = _with_line(write_trajectory(name="bad.csv"), bad)
    with pytest.raises(TrajectoryFileError) as exc:
        load_joint_trajectory(p, desc.joint_names)
    msg = str(exc.value)
    assert msg.startswith(f"{p}: line 1: simulated: ") and "\n" not in msg
    assert "valid: goal_rate_hz = 0 (goals not simulated at a player's rate) or a rate in" in msg
    rc, out, err = _play(capsys, p, "--dry-run")
    assert rc == 2 and not out and err.strip().splitlines() == [f"stance: error: {msg}"]


def test_a_second_line_is_refused(write_trajectory, desc) -> None:
    p = write_trajectory(name="two.csv")
    _with_line(_with_line(p, simulated_line(38)), simulated_line(38))
    with pytest.raises(TrajectoryFileError, match=r": line 2: a second simulated line; valid"):
        load_joint_trajectory(p, desc.joint_names)


def test_the_warning_line() -> None:
    assert simulated_rate_warning("w.csv", 38.0, 19.0) == (
        "warning: w.csv: its goals were simulated at 38 Hz; played at 19 Hz they arrive half "
        "as often as simulated, so the simulated walk's numbers (falls, ZMP, stumbles) do not "
        "hold: re-simulate with --goal-rate 19, or lower the bus latency / return delay"
    )
    assert "0.66 times as often" in (simulated_rate_warning("w.csv", 38.0, 25.0) or "")
    for simulated, rate in ((None, 19.0), (0.0, 19.0), (38.0, 38.0), (38.0, 75.0)):
        assert simulated_rate_warning("w.csv", simulated, rate) is None


def test_dry_run_warns_only_below_the_simulated_rate(write_trajectory, capsys) -> None:
    path = _with_line(write_trajectory(), simulated_line(50))
    rc, out, err = _play(capsys, path, "--dry-run", "--rate", 25)
    assert rc == 0 and "plan: 26 rows at 25 Hz" in out
    warned = [line for line in err.splitlines() if "simulated at" in line]
    assert warned == [
        f"warning: {path}: its goals were simulated at 50 Hz; played at 25 Hz they arrive half "
        "as often as simulated, so the simulated walk's numbers (falls, ZMP, stumbles) do not "
        "hold: re-simulate with --goal-rate 25, or lower the bus latency / return delay"
    ]
    # the rate estimated without a port (a USB adapter at 1 ms latency: 19 Hz) warns too
    rc, out, err = _play(capsys, path, "--dry-run")
    assert rc == 0 and "plan: 20 rows at 19 Hz" in out and "--goal-rate 19," in err
    for rate in (50, 60):  # at the simulated rate or above: nothing said
        rc, out, err = _play(capsys, path, "--dry-run", "--rate", rate)
        assert rc == 0 and f"at {rate} Hz" in out and "simulated at" not in err, err
    for other in (write_trajectory(name="old.csv"), _with_line(write_trajectory(name="z.csv"),
                                                              simulated_line(0))):  # fmt: skip
        rc, out, err = _play(capsys, other, "--dry-run", "--rate", 25)
        assert rc == 0 and "plan: 26 rows at 25 Hz" in out and "simulated at" not in err, err


def test_play_on_the_bus_warns_and_logs_it(emulator, write_trajectory, tmp_path, capsys) -> None:
    """With ``--port``: the dry run and the play say it on stderr, the play's JSON keeps it."""
    path = _with_line(write_trajectory(duration=0.5), simulated_line(50))
    rc, _, err = _play(capsys, path, "--port", emulator.port, "--dry-run", "--rate", 25)
    assert rc == 0 and "simulated at 50 Hz; played at 25 Hz" in err, err
    log = tmp_path / "play.csv"
    rc, _, err = _play(capsys, path, "--port", emulator.port, "--rate", 25, "--log", log)
    assert rc == 0, err
    assert [w for w in err.splitlines() if "simulated at" in w] == [
        w for w in json.loads(log.with_suffix(".json").read_text())["warnings"] if "simulated" in w
    ]
    assert "simulated at 50 Hz; played at 25 Hz" in err
    rc, _, err = _play(capsys, path, "--port", emulator.port, "--dry-run", "--rate", 50)
    assert rc == 0 and "simulated at" not in err, err
