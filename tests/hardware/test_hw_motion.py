"""Bounded motion: resampling to the bus's rate, the start distance, the Moving Speed floor
and reset, the deceleration along the path, the watch plan and its costs."""

from __future__ import annotations

import csv
import json
import re

import numpy as np
import pytest
from hw_reference import BIOLOID_SERVOS

from stance.cli import main
from stance.errors import TrajectoryFileError
from stance.hardware import budget as bb
from stance.hardware import protocol as p
from stance.hardware.schedule import (
    MOVING_SPEED_FLOOR,
    Schedule,
    check_schedule,
    decelerate,
    plan,
)
from stance.hardware.trajectory_file import load_joint_trajectory


def play(capsys, *args) -> tuple[int, str, str]:
    rc = main(["robot", "play", *map(str, args)])
    out, err = capsys.readouterr()
    return rc, out, err


def test_the_simulators_1khz_file_plays_at_the_rate_the_bus_sustains(
    capsys, emulator, write_trajectory, tmp_path, desc, smap, full_rate
) -> None:
    path = write_trajectory(rate=1000.0)  # like stance simulate's joint_trajectory.csv
    log = tmp_path / "log.csv"
    rc, out, err = play(capsys, path, "--port", emulator.port, "--log", log)
    assert rc == 0, err
    m = re.search(r"rate: (\d+) Hz \(the bus sustains \1 Hz with every servo read each cycle "
                  r"\(READ [\d.]+ ms, (computed|measured)\); the file, at 1000 Hz, is resampled\)",
                  out)  # fmt: skip
    assert m, out
    rate = float(m.group(1))
    assert rate <= full_rate and "watch: READ 32+12 of every servo every cycle" in out
    summary = json.loads(log.with_suffix(".json").read_text())
    assert summary["fault"] is None and summary["rows"] == int(np.ceil(rate)) + 1
    traj = load_joint_trajectory(path, desc.joint_names)
    file_speed = np.abs(np.diff(traj.q[:, smap.columns], axis=0)).max(0) * 1000.0
    records = emulator.goal_records()
    for j, c in enumerate(smap.channels):
        goals = [r.goal for r in records if r.servo_id == c.id][-summary["rows"] :]
        q = smap.to_rad(np.array(goals)[:, None].repeat(len(smap.ids), 1))[:, j]
        assert np.all(q >= c.lower - 1e-12) and np.all(q <= c.upper + 1e-12)
        speed = np.abs(np.diff(q)) * rate  # interpolated: never faster than the file
        assert np.all(speed <= file_speed[j] + smap.resolution * rate), c.joint
        last = smap.goal_ticks(traj.q[-1:, smap.columns])[0, j]
        assert goals[-1] == last  # the last row is the file's last row: no extrapolation


def test_resampled_rows_are_checked_again(smap) -> None:
    q = np.zeros((3, len(smap.ids)))
    q[2, 3] = 0.2  # r_knee 0.2 rad in one 20 ms row: 10 rad/s
    sched = Schedule(np.arange(3) / 50, q, smap.goal_ticks(q), np.ones_like(q, int), 50.0)
    with pytest.raises(TrajectoryFileError, match=r"x row 2: r_knee would move 10\.00 rad/s"):
        check_schedule(sched, smap, "x")
    q[2, 3] = -0.1  # below the knee's 0 limit
    bad = Schedule(sched.t, q, smap.to_ticks(q), sched.speed, 50.0)
    with pytest.raises(TrajectoryFileError, match=r"x row 2: r_knee goal -0\.10\d+ rad is outside"):
        check_schedule(bad, smap, "x")


def test_a_start_pose_far_from_the_first_row_needs_force(
    capsys, emulator, write_trajectory, tmp_path, smap
) -> None:
    knee = smap.by_id(13)
    emulator.set(
        13, "present_position", int(smap.goal_ticks(np.array([[0, 0, 0, 1.5] + [0] * 14]))[0, 3])
    )
    args = [write_trajectory(), "--port", emulator.port, "--log", tmp_path / "l.csv"]
    rc, _, err = play(capsys, *args)
    assert rc == 1 and re.search(r"start pose: servo ID 13 \(r_knee\) is 1\.50\d rad from the "
                                 r"first row \(limit 0\.5 rad without --force", err)  # fmt: skip
    assert emulator.goal_records() == []
    rc, _, err = play(capsys, *args, "--force", "--ramp-speed", 3.0)
    assert rc == 0, err
    ramp = [r for r in emulator.goal_records() if r.servo_id == 13]
    q = np.array([smap.angle(13, r.goal) for r in ramp])
    assert q[0] == pytest.approx(1.5, abs=smap.resolution) and knee.joint == "r_knee"


def test_moving_speed_has_a_floor_and_is_reset_after_the_play(
    capsys, emulator, write_trajectory, tmp_path, smap, full_rate
) -> None:
    emulator.set(3, "moving_speed", 100)  # what the owner had set before
    log = tmp_path / "log.csv"
    rc, _, err = play(capsys, write_trajectory(rate=full_rate), "--port", emulator.port,
                      "--rate", full_rate, "--log", log)  # fmt: skip
    assert rc == 0, err
    floor = int(smap.speed_units(np.array([MOVING_SPEED_FLOOR]))[0])
    n_play = sum(r["phase"] == "play" for r in csv.DictReader(log.open()))
    packets = sorted({r.packet for r in emulator.goal_records()})[-n_play:]
    play_rows = [r for r in emulator.goal_records() if r.packet in packets]
    assert min(r.speed for r in play_rows) == floor  # still joints: the floor, not 1
    assert {r.speed for r in play_rows if r.servo_id == 5} == {floor}  # r_elbow never moves
    for servo_id in (i for i, _, _ in BIOLOID_SERVOS.values()):
        t = emulator.table(servo_id)
        assert t[p.ADDR_SPEED] + 256 * t[p.ADDR_SPEED + 1] == (100 if servo_id == 3 else 0)
    assert json.loads(log.with_suffix(".json").read_text())["speed_reset"]


def test_deceleration_follows_the_path_and_slows_down(write_trajectory, desc, smap) -> None:
    sched = plan(load_joint_trajectory(write_trajectory(), desc.joint_names), smap, 50.0, 1.0)
    k = 10
    rows = decelerate(sched, k, smap, 0.1)
    assert len(rows.t) == 5
    j = smap.ids.index(13)
    path = np.concatenate([[sched.q[k, j]], rows.q[:, j]])
    steps = np.diff(path)
    assert np.all(steps >= 0) and np.all(np.diff(steps) <= 1e-12)  # monotone, slowing
    assert steps[0] <= sched.q[k + 1, j] - sched.q[k, j] + 1e-12  # never faster than planned
    # it stops 2 rows further along: sum of (1 - i/5) for i = 1..5
    assert rows.q[-1, j] == pytest.approx(
        np.interp(k + 2.0, np.arange(len(sched.t)), sched.q[:, j])
    )
    assert len(decelerate(sched, len(sched.t) - 1, smap, 0.1).t) == 0  # the path has ended
    assert len(decelerate(sched, k, smap, 0.0).t) == 0


def test_the_watch_costs_computed_by_hand(smap) -> None:
    # 1 Mbps, 10 bits a byte: SYNC_WRITE 8 + 18 x 5 = 98 bytes; READ 8 + (6 + 8) = 22 bytes
    assert bb.write_time(smap) == pytest.approx(0.98e-3)
    read = bb.read_time(smap, 8, 500e-6, 0.0)
    assert read == pytest.approx(0.22e-3 + 0.5e-3 + 0.2e-3)
    assert bb.sustainable_rate(smap, read) == np.floor(0.7 / (0.98e-3 + 18 * read))  # 39 Hz
    usb = bb.read_time(smap, 8, 500e-6, 1e-3)  # 1 ms latency timer on every READ
    assert bb.sustainable_rate(smap, usb) == 19 and bb.sustainable_rate(smap, 1.0) == 0
    plan_w = bb.watch_plan(smap, 200.0, read, measured=False)
    assert plan_w.per_cycle == int((0.7 / 200 - 0.98e-3) // read) == 2 and plan_w.every == 9
    seen = set()
    for cycle in range(plan_w.every):
        seen |= set(plan_w.ids(cycle, smap.ids))
    assert seen == set(smap.ids)  # every servo is read within `every` cycles
    assert "2 of 18 servos a cycle in turn (each every 9 cycles = 22.2 Hz)" in plan_w.describe()


def test_a_rate_above_the_sustained_one_reads_the_servos_in_turn(
    capsys, emulator, write_trajectory, tmp_path
) -> None:
    rc, out, err = play(capsys, write_trajectory(duration=0.5, rate=100), "--port", emulator.port,
                        "--rate", 100, "--log", tmp_path / "l.csv")  # fmt: skip
    assert rc == 0, err
    assert re.search(r"watch: READ 32\+12 of \d+ of 18 servos a cycle in turn", out), out
    rows = list(csv.DictReader((tmp_path / "l.csv").open()))
    play_rows = [r for r in rows if r["phase"] == "play"]
    read = [sum(1 for k, v in r.items() if k.startswith("present_") and v) for r in play_rows]
    assert 1 <= min(read) and max(read) < 18
