"""Faults during ``play``: stop within a stated time, say who and why, stop along the path,
keep the log; one corrupt reply is retried; signals run the stop policy."""

from __future__ import annotations

import csv
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hw_reference import BIOLOID_SERVOS

from stance.cli import main
from stance.hardware import protocol as p
from stance.hardware.emulator import GoalRecord
from stance.hardware.schedule import plan
from stance.hardware.stop import HOLD_DECEL
from stance.hardware.trajectory_file import load_joint_trajectory

BEFORE_PLAY = 2  # goal packets before row 0: goal = present pose, one ramp row (already there)
DETECT_WITHIN = 0.5  # [s] issue 17: a limp or blocked servo stops the play within this


def check_log_holds_everything(log: Path, records: list[GoalRecord]) -> list[dict[str, str]]:
    with log.open() as fh:
        rows = list(csv.DictReader(fh))
    for joint, (servo_id, _, _) in BIOLOID_SERVOS.items():
        received = [r.goal for r in records if r.servo_id == servo_id]
        sent = [int(r[f"goal_{joint}"]) for r in rows if r[f"goal_{joint}"]]
        assert sent == received, joint
    return rows


def check_stop(records: list[GoalRecord], rows, faulted: int | None, rate: float, path) -> None:
    """After the last play row: nothing to the faulted servo; the others get the short
    deceleration only (lasting at most HOLD_DECEL), along the planned path, slowing down."""
    play_packets = [r.packet for r in records if r.servo_id == 7][: sum(
        row["phase"] in ("start", "ramp", "play") for row in rows
    )]  # fmt: skip
    last = play_packets[-1]
    t_last = max(r.t for r in records if r.packet == last)
    after = [r for r in records if r.packet > last]
    assert all(r.servo_id != faulted for r in after), "a goal reached the faulted servo"
    n_stop = sum(row["phase"] == "stop" for row in rows)
    assert len({r.packet for r in after}) == n_stop <= np.ceil(HOLD_DECEL * rate)
    if after:  # the stop starts once the fault is seen (a silent servo: two reply timeouts)
        assert min(r.t for r in after) - t_last <= 0.25
        span = max(r.t for r in after) - min(r.t for r in after)  # rows on deadlines, or late
        assert span <= HOLD_DECEL + 0.25
    for servo_id, _, _ in sorted(BIOLOID_SERVOS.values()):
        goals = [r.goal for r in records if r.servo_id == servo_id]
        stop = np.array([r.goal for r in after if r.servo_id == servo_id])
        if stop.size == 0:
            continue
        planned = path[servo_id]
        assert planned.min() - 1 <= stop.min() and stop.max() <= planned.max() + 1
        steps = np.abs(np.diff(np.concatenate([[goals[len(goals) - len(stop) - 1]], stop])))
        assert np.all(np.diff(steps) <= 1), f"ID {servo_id} does not slow down: {steps}"


def planned_ticks(csv_path: Path, desc, smap, rate: float) -> dict[int, np.ndarray]:
    sched = plan(load_joint_trajectory(csv_path, desc.joint_names), smap, rate, 1.0)
    return {c.id: sched.ticks[:, j] for j, c in enumerate(smap.channels)}


FAULTS = [
    (
        "silent",
        13,
        0.0,
        r"servo ID 13 \(r_knee\) did not answer READ 32\+12 within .*twice in a row",
    ),
    ("corrupt", 8, 0.0, r"servo ID 8 \(l_hip_yaw\) sent a corrupted status packet .*twice in a"),
    ("corrupt", 8, 2.0, r"servo ID 8 \(l_hip_yaw\) sent a corrupted status packet .*twice in a"),
    ("overload", 15, 0.0, r"servo ID 15 \(r_ankle_pitch\) reports overload \(error 0x20\)"),
    ("overheating", 2, 0.0, r"servo ID 2 \(l_shoulder_pitch\) reports overheating"),
    ("delay", 9, 0.3, r"servo ID 9 \(r_hip_roll\) did not answer READ 32\+12 within"),
    ("limp", 13, 0.0, r"servo ID 13 \(r_knee\) is 0\.\d+ rad from its goals for 3 reads"),
    ("block", 14, 0.0, r"servo ID 14 \(l_knee\) carries 100% of full torque for 3 reads"),
    ("load", 12, 0.95, r"servo ID 12 \(l_hip_pitch\) carries 95% of full torque for 3 reads"),
    ("temperature", 5, 66.0, r"servo ID 5 \(r_elbow\) is at 66 deg C for 3 reads \(limit 65"),
    ("voltage", 11, 7.5, r"servo ID 11 \(r_hip_pitch\) reads a 7.5 V supply for 3 reads"),
]


@pytest.mark.parametrize(("kind", "servo_id", "value", "match"), FAULTS)
def test_fault_during_play(
    capsys,
    emulator,
    write_trajectory,
    tmp_path,
    desc,
    smap,
    full_rate,
    kind,
    servo_id,
    value,
    match,
) -> None:
    fault_packet = BEFORE_PLAY + 10  # the 10th row of the motion
    emulator.inject(kind, servo_id, after_goals=fault_packet, delay=value if kind == "delay"
                    else 0.0, value=0.0 if kind == "delay" else value)  # fmt: skip
    log = tmp_path / "log.csv"
    path = write_trajectory(duration=1.5, rate=full_rate, scale=3.0)  # knee 0 -> 1.2 -> 0 rad
    rc = main(["robot", "play", str(path), "--port", emulator.port, "--rate", str(full_rate),
               "--log", str(log)])  # fmt: skip
    out, err = capsys.readouterr()
    assert rc == 1
    assert len(err.strip().splitlines()) == 1 and re.search(match, err), err
    assert "Traceback" not in err and "stopped after" in out

    (fault,) = emulator.faults()
    assert fault["packet"] == fault_packet
    records = emulator.goal_records()
    rows = check_log_holds_everything(log, records)
    check_stop(records, rows, servo_id, full_rate, planned_ticks(path, desc, smap, full_rate))
    last_play = max(r.t for r in records if r.packet == BEFORE_PLAY + sum(
        row["phase"] == "play" for row in rows))  # fmt: skip
    assert last_play - fault["t"] <= DETECT_WITHIN, "not stopped in time"
    summary = json.loads(log.with_suffix(".json").read_text())
    assert summary["fault"]["servo_id"] == servo_id
    assert re.search(match, summary["fault"]["message"])
    assert summary["stop"]["policy"].startswith("hold")
    assert summary["speed_reset"]  # Moving Speed back to its value before the play


def test_one_corrupt_reply_is_retried_and_the_play_goes_on(
    capsys, emulator, write_trajectory, tmp_path, full_rate
) -> None:
    emulator.inject("corrupt", 8, after_goals=BEFORE_PLAY + 10, value=1)
    emulator.inject("drop", 16, after_goals=BEFORE_PLAY + 20, value=1)  # one reply lost
    log = tmp_path / "log.csv"
    rc = main(["robot", "play", str(write_trajectory(rate=full_rate)), "--port", emulator.port,
               "--rate", str(full_rate), "--log", str(log)])  # fmt: skip
    out, err = capsys.readouterr()
    assert rc == 0, err
    summary = json.loads(log.with_suffix(".json").read_text())
    assert summary["fault"] is None and summary["rows"] == full_rate + 1
    retried = summary["retried_reads"]
    assert len(retried) == 2 and "servo ID 8 (l_hip_yaw) sent a corrupted" in retried[0]
    assert "servo ID 16 (l_ankle_pitch) did not answer" in retried[1]
    assert "retried 2 read(s)" in out


def _run_and_signal(emulator, args: list[str], sig: int, after_packets: int):
    cmd = [sys.executable, "-m", "stance.cli", "robot", "play", *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 20.0
        while emulator.status()["goal_packets"] < after_packets:
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        t_signal = time.monotonic()
        os.kill(proc.pid, sig)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, out, err, t_signal


@pytest.mark.parametrize(
    ("sig", "name", "policy"),
    [
        (signal.SIGINT, "Ctrl-C", "hold"),
        (signal.SIGTERM, "SIGTERM", "relax-after=0.2"),
        (signal.SIGHUP, "SIGHUP", "decelerate=0.2"),
    ],
)
def test_signal_during_play_runs_the_stop_policy(
    emulator, write_trajectory, tmp_path, desc, smap, full_rate, sig, name, policy
) -> None:
    log = tmp_path / "log.csv"
    path = write_trajectory(3.0, rate=full_rate)
    rc, out, err, t_signal = _run_and_signal(
        emulator,
        [str(path), "--port", emulator.port, "--rate", str(full_rate), "--log", str(log),
         "--on-stop", policy],
        sig,
        BEFORE_PLAY + 10,
    )  # fmt: skip
    assert rc == 128 + int(sig), err  # the one contract: 130, 143, 129
    assert re.search(rf"interrupted \({name}\) after \d+ rows; stopped with {policy[:5]}", err)
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    records = emulator.goal_records()
    rows = check_log_holds_everything(log, records)  # the log is complete
    played = [r for r in rows if r["phase"] == "play"]
    assert 10 <= len(played) < 3 * full_rate
    summary = json.loads(log.with_suffix(".json").read_text())
    assert summary["fault"]["kind"] == "interrupted" and summary["log_rows"] == len(rows)
    sent_at = [summary["t0"] + float(r["t"]) for r in played]  # the player's own clock
    assert max(sent_at) <= t_signal + 1.0 / full_rate  # no motion row after the signal
    stop = [r for r in rows if r["phase"] == "stop"]
    decel = {"hold": HOLD_DECEL, "relax-after=0.2": HOLD_DECEL, "decelerate=0.2": 0.2}[policy]
    assert 1 <= len(stop) <= np.ceil(decel * full_rate)
    torque = [emulator.table(i)[p.ADDR_TORQUE_ENABLE] for i in smap.ids]
    if policy.startswith("relax"):
        assert summary["stop"]["relaxed"] and torque == [0] * len(smap.ids)
        assert rows[-1]["phase"] == "relax"
    else:
        assert torque == [1] * len(smap.ids)  # holding


def test_a_servo_limp_before_the_motion_stops_it_at_the_settle(
    capsys, emulator, write_trajectory, tmp_path, smap, full_rate
) -> None:
    """Issue 17's first case: a limp knee (Torque Limit 0 after an alarm, or a broken lead)
    used to play the whole motion; now the motion does not start: the ramp is watched."""
    emulator.set(13, "present_position", int(smap.to_ticks(np.eye(18)[3] * 0.3)[3]))  # r_knee
    emulator.inject("limp", 13)
    log = tmp_path / "log.csv"
    rc = main(["robot", "play", str(write_trajectory(rate=full_rate)), "--port", emulator.port,
               "--ramp-speed", "0.5", "--log", str(log)])  # fmt: skip
    _, err = capsys.readouterr()
    assert rc == 1 and re.search(  # issue 24: seen during the ramp, not 2 s after it
        r"servo ID 13 \(r_knee\) is 0\.\d+ rad from its goals for 3 reads", err
    ), err
    rows = check_log_holds_everything(log, emulator.goal_records())
    assert not [r for r in rows if r["phase"] == "play"]
