"""``stance robot play`` end to end against the emulator, and the checks before it."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest
from hw_reference import BIOLOID_SERVOS, reference_ticks

from stance.cli import main
from stance.errors import TrajectoryFileError
from stance.hardware.schedule import check_trajectory, plan, plan_ramp
from stance.hardware.trajectory_file import load_joint_trajectory, write_joint_trajectory

RATE = 50.0


def read_log(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


def play(capsys, *args: str) -> tuple[int, str, str]:
    rc = main(["robot", "play", *map(str, args)])
    out, err = capsys.readouterr()
    return rc, out, err


# ----------------------------------------------------------------------------- checks


def test_out_of_limit_angle_names_line_and_joint(write_trajectory, desc, smap) -> None:
    traj = load_joint_trajectory(write_trajectory(), desc.joint_names)
    q = traj.q.copy()
    q[7, desc.joint_names.index("r_knee")] = -0.01  # knee limits [0, 2]
    bad = traj.__class__(traj.source, traj.joint_names, traj.t, q, traj.lines)
    with pytest.raises(TrajectoryFileError, match=r"line 9 \(t = 0.14 s\): r_knee = -0.0100 rad"):
        check_trajectory(bad, smap)


def test_servo_range_is_part_of_the_limits(desc, smap, tmp_path) -> None:
    names = desc.joint_names
    q = np.zeros((2, len(names)))
    q[1, names.index("l_shoulder_pitch")] = 2.617  # joint limit 2.618, servo reaches 2.6154
    path = tmp_path / "arm.csv"
    write_joint_trajectory(path, np.array([0.0, 1.0]), q, names)
    with pytest.raises(TrajectoryFileError, match=r"l_shoulder_pitch .* upper: servo range"):
        check_trajectory(load_joint_trajectory(path, names), smap)


def test_too_fast_step_names_line_and_joint(desc, smap, tmp_path) -> None:
    names = desc.joint_names
    t = np.arange(11) * 0.02
    q = np.zeros((11, len(names)))
    q[6:, names.index("l_hip_roll")] = 0.1  # 0.1 rad in 20 ms = 5 rad/s > 4.63
    path = tmp_path / "fast.csv"
    write_joint_trajectory(path, t, q, names)
    traj = load_joint_trajectory(path, names)
    with pytest.raises(
        TrajectoryFileError, match=r"line 8 .*l_hip_roll moves 0.1000 rad in 0.02 s"
    ):
        check_trajectory(traj, smap)
    check_trajectory(traj, smap, speed_scale=0.5)  # fine at half speed


def test_speed_scale_is_part_of_the_check(write_trajectory, desc, smap) -> None:
    traj = load_joint_trajectory(write_trajectory(duration=0.4), desc.joint_names)
    check_trajectory(traj, smap, 1.0)  # r_knee peaks at 0.4 pi / 0.4 = 3.1 rad/s
    with pytest.raises(TrajectoryFileError, match=r"r_knee .* at --speed-scale 2"):
        check_trajectory(traj, smap, 2.0)


def test_plan_at_the_file_rate_is_the_file(write_trajectory, desc, smap) -> None:
    traj = load_joint_trajectory(write_trajectory(), desc.joint_names)
    sched = plan(traj, smap, RATE, 1.0)
    assert np.allclose(sched.q, traj.q[:, smap.columns])
    assert np.allclose(sched.t, traj.t)
    half = plan(traj, smap, RATE, 0.5)  # half speed: twice the rows, same path
    assert len(half.t) == 2 * len(traj.t) - 1
    assert np.allclose(half.q[::2], traj.q[:, smap.columns])


def test_ramp_is_bounded_and_stays_within_limits(smap, hw_rng: np.random.Generator) -> None:
    start = hw_rng.uniform(smap.lower - 0.3, smap.upper + 0.3)  # partly outside the limits
    target = hw_rng.uniform(smap.lower, smap.upper)
    ramp = plan_ramp(start, target, smap, RATE, ramp_speed=0.5)
    q = np.vstack([np.clip(start, smap.lower, smap.upper), ramp.q])
    assert np.max(np.abs(np.diff(q, axis=0))) * RATE <= 0.5 * (1 + 1e-9)
    assert np.allclose(ramp.q[-1], target)
    qt = smap.to_rad(ramp.ticks)
    assert np.all(qt >= smap.lower - 1e-12) and np.all(qt <= smap.upper + 1e-12)
    assert np.all(ramp.speed == smap.speed_units(np.full(len(smap.ids), 0.5)))


# ----------------------------------------------------------------------------- end to end


def test_play_sends_every_row_in_order_on_time(capsys, emulator, write_trajectory, desc, tmp_path):
    csv_path = write_trajectory(duration=1.0, rate=RATE)
    log = tmp_path / "log.csv"
    rc, out, err = play(capsys, csv_path, "--port", emulator.port, "--rate", RATE, "--log", log)
    assert rc == 0, err
    assert "played 51 rows" in out and "achieved" in out and "p99" in out

    traj = load_joint_trajectory(csv_path, desc.joint_names)
    rows = read_log(log)
    goals = emulator.goals()
    assert sorted(goals) == sorted(i for i, _, _ in BIOLOID_SERVOS.values())
    for joint, (servo_id, _, _) in BIOLOID_SERVOS.items():
        received = [g.goal for g in goals[servo_id]]
        sent = [int(r[f"goal_{joint}"]) for r in rows if r[f"goal_{joint}"]]
        assert received == sent, joint  # the log holds exactly what the servo got, in order
        played = np.array([g.goal for g in goals[servo_id]][-len(traj.t) :])
        col = traj.q[:, desc.joint_names.index(joint)]
        expected = np.array([reference_ticks(joint, q) for q in col])
        assert np.all(np.abs(played - expected) <= 1.0), joint
    assert [r["phase"] for r in rows if r["phase"] == "play"] == ["play"] * len(traj.t)

    summary = json.loads(log.with_suffix(".json").read_text())
    assert summary["fault"] is None and summary["rows"] == len(traj.t)
    t0 = summary["t0"]
    arrivals = np.array([g.t for g in goals[7]][-len(traj.t) :])
    deadlines = t0 + np.arange(len(traj.t)) / RATE
    assert np.all(arrivals >= deadlines)  # never early: deadlines, not sleeps
    assert np.median(arrivals - deadlines) < 1.0 / RATE  # and not drifting late
    packets = [g.packet for g in goals[7]]
    assert packets == sorted(packets) and len(set(packets)) == len(packets)


def test_speed_scale_plays_the_same_rows_faster(capsys, emulator, write_trajectory, tmp_path):
    csv_path = write_trajectory(duration=1.0, rate=RATE)
    log = tmp_path / "log.csv"
    rc, _, err = play(
        capsys, csv_path, "--port", emulator.port, "--speed-scale", 2, "--rate", RATE, "--log", log
    )
    assert rc == 0, err
    file_rows = [r for r in csv.DictReader(csv_path.open())]
    played = [r for r in read_log(log) if r["phase"] == "play"]
    assert len(played) == 26
    for k, row in enumerate(played):
        q = float(file_rows[2 * k]["r_knee"])
        assert abs(int(row["goal_r_knee"]) - reference_ticks("r_knee", q)) <= 1.0


def test_ramp_from_a_pose_outside_the_limits(capsys, emulator, write_trajectory, tmp_path, smap):
    emulator.set(13, "present_position", 600)  # r_knee at -0.45 rad: below its 0 limit
    emulator.set(11, "present_position", 450)  # r_hip_pitch at -0.32 rad: inside
    log = tmp_path / "log.csv"
    rc, _, err = play(
        capsys,
        write_trajectory(duration=0.5),
        "--port",
        emulator.port,
        "--ramp-speed",
        3.0,
        "--force",  # above the 0.5 rad/s ramp cap
        "--rate",
        RATE,
        "--log",
        log,
    )
    assert rc == 0, err
    records = emulator.goal_records()
    for c in smap.channels:
        q = [smap.angle(c.id, r.goal) for r in records if r.servo_id == c.id]
        assert min(q) >= c.lower - 1e-12 and max(q) <= c.upper + 1e-12, c.joint
    ramp = [r for r in records if r.servo_id == 11][
        : sum(1 for r in read_log(log) if r["phase"] in ("start", "ramp"))
    ]
    q = np.array([smap.angle(11, r.goal) for r in ramp])
    assert np.max(np.abs(np.diff(q))) <= 3.0 / RATE + smap.resolution  # bounded ramp
    assert {r.speed for r in ramp} == {int(smap.speed_units(np.array([3.0]))[0])}
    assert ramp[0].goal == 450  # the first goal is where the servo stands


# ----------------------------------------------------------------------------- rejected before sending


def _edit(path: Path, line: int, column: str, value: str) -> Path:
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    fields = lines[line - 1].split(",")
    fields[header.index(column)] = value
    lines[line - 1] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")
    return path


def _rename_column(path: Path) -> Path:
    path.write_text(path.read_text().replace(",l_elbow", ",l_elbo"))
    return path


def _drop_last_column(path: Path) -> Path:
    lines = path.read_text().splitlines()
    path.write_text("\n".join(",".join(line.split(",")[:-1]) for line in lines) + "\n")
    return path


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda p: _edit(p, 12, "l_knee", "2.5"), r"line 12 .*l_knee = 2.5000 rad is outside"),
        (lambda p: _edit(p, 5, "r_ankle_roll", "nan"), r"line 5, column 7: r_ankle_roll = nan"),
        (lambda p: _edit(p, 9, "time", "0.1"), r"line 9, column 1: time 0.1 s does not incr"),
        (_rename_column, r"unknown column\(s\) l_elbo"),
        (_drop_last_column, r"missing column\(s\) l_elbow"),
    ],
    ids=["out-of-limit", "nan", "time-backwards", "unknown-column", "missing-column"],
)
def test_bad_files_are_rejected_before_anything_is_sent(
    capsys, emulator, write_trajectory, tmp_path, edit, match
) -> None:
    path = edit(write_trajectory())
    rc, _, err = play(capsys, path, "--port", emulator.port, "--log", tmp_path / "log.csv")
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert re.search(match, err), err
    assert emulator.status()["packets"] == {}  # not a byte on the bus


def test_missing_port_is_one_line(capsys, write_trajectory, tmp_path) -> None:
    rc, _, err = play(
        capsys, write_trajectory(), "--port", "/dev/ttyUSB_none", "--log", tmp_path / "l"
    )
    assert rc == 2  # a port that does not exist is input
    assert err.strip().splitlines() == [
        "stance: error: port /dev/ttyUSB_none: no such device (is the USB adapter plugged in? "
        "see ls /dev/ttyUSB* /dev/serial/by-id/)"
    ]


def test_dry_run_reads_but_never_writes(capsys, emulator, write_trajectory, tmp_path) -> None:
    rc, out, err = play(capsys, write_trajectory(), "--port", emulator.port, "--dry-run")
    assert rc == 0, err
    assert "nothing sent" in out
    assert set(emulator.status()["packets"]) == {"READ"}
    rc, out, _ = play(capsys, write_trajectory(), "--dry-run")  # no port: the file only
    # the default rate for an unknown port: a USB adapter at 1 ms latency, factory return delay
    assert rc == 0 and "plan: 20 rows at 19 Hz" in out and "estimated" in out
    rc, out, _ = play(capsys, write_trajectory(), "--dry-run", "--rate", 50)
    assert rc == 0 and "plan: 51 rows at 50 Hz" in out
    rc, _, err = play(capsys, write_trajectory())
    assert rc == 2 and "--port PORT is required" in err


@pytest.mark.parametrize(
    ("kind", "servo_id", "match"),
    [
        ("silent", 17, r"1 servo\(s\) do not answer: servo ID 17 \(r_ankle_roll\)"),
        ("overheating", 9, r"health check: servo ID 9 \(r_hip_roll\): status reports overheat"),
    ],
)
def test_a_bad_servo_at_the_start_stops_before_any_goal(
    capsys, emulator, write_trajectory, tmp_path, kind, servo_id, match
) -> None:
    emulator.inject(kind, servo_id)
    rc, _, err = play(
        capsys, write_trajectory(), "--port", emulator.port, "--log", tmp_path / "l.csv"
    )
    assert rc == 1
    assert re.search(match, err), err
    assert emulator.status()["goal_packets"] == 0


def test_a_row_later_than_the_limit_stops_the_play(capsys, emulator, write_trajectory, tmp_path):
    emulator.inject("delay", 11, after_goals=5, delay=0.010)  # 10 ms on every READ of ID 11
    log = tmp_path / "log.csv"
    rc, _, err = play(
        capsys, write_trajectory(), "--port", emulator.port, "--rate", 200, "--max-late-ms", 5,
        "--log", log,
    )  # fmt: skip
    assert rc == 1
    # the injected delay makes a play row late; on a loaded machine (issue 22) a ramp or
    # settle row may pass 5 ms first: the same check, in another phase
    assert re.search(
        r"timing: (start|ramp|settle|play) row \d+ is \d+ ms late \(> max 5 ms\); stopped", err
    ), err
    summary = json.loads(log.with_suffix(".json").read_text())
    assert summary["fault"]["kind"] == "bus"
