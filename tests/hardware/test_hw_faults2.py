"""Issue 24: the emulator's new fault modes, and what a play does with them (a reset or a
lost torque is seen at the first read, an unplugged adapter is one line and a log, the load
bound follows the servo's own Torque Limit)."""

from __future__ import annotations

import contextlib
import json
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from stance.cli import main
from stance.hardware import protocol as p
from stance.hardware.budget import WatchPlan
from stance.hardware.bus import Bus, PortGone
from stance.hardware.emulated_servo import Motion
from stance.hardware.emulator import AxBusModel, Fault
from stance.hardware.emulator_server import EmulatorProcess, parse_fault
from stance.hardware.watch import Sample, Watcher, WatchFault

BEFORE_PLAY = 2  # goal packets before row 0 (see test_hw_faults)


def _model() -> AxBusModel:
    return AxBusModel({1: 512, 2: 300}, Motion(ticks_per_speed_unit=0.6, max_speed=800.0,
                                               voltage=120))  # fmt: skip


def _read(model: AxBusModel, ident: int, address: int, length: int, now: float) -> bytes | None:
    out = model.receive(p.packet(ident, p.READ, [address, length]), now)
    return out[0][1] if out else None


# ----------------------------------------------------------------------------- (F) the emulator


def test_reboot_resets_ram_and_is_deaf_for_a_while() -> None:
    m = _model()
    s = m.servo(1)
    s.write(p.ADDR_TORQUE_ENABLE, bytes([1]), 0.0)
    s.write(p.ADDR_GOAL, (600).to_bytes(2, "little") + (100).to_bytes(2, "little"), 0.0)
    s.write(p.ADDR_TORQUE_LIMIT, (700).to_bytes(2, "little"), 0.0)
    m.inject(Fault("reboot", 1, delay=0.05), 0.1)
    assert _read(m, 1, 0, 2, 0.12) is None  # booting: neither hears nor answers
    reply = _read(m, 1, p.ADDR_TORQUE_ENABLE, 12, 0.2)
    assert reply is not None
    data = reply[5:-1]
    assert data[0] == 0  # Torque Enable 0
    goal, speed, limit = (p.word(data, a, 24) for a in (30, 32, 34))
    assert speed == 0 and limit == 1023 and goal == s.get("present_position")
    assert s.get("return_delay_time") == 250  # EEPROM kept


def test_stuck_gear_stops_the_horn_and_loads_it_to_its_torque_limit() -> None:
    m = _model()
    s = m.servo(2)
    s.write(p.ADDR_TORQUE_LIMIT, (800).to_bytes(2, "little"), 0.0)
    s.write(p.ADDR_TORQUE_ENABLE, bytes([1]), 0.0)
    m.inject(Fault("stuck", 2, value=350), 0.0)
    s.write(p.ADDR_GOAL, (400).to_bytes(2, "little"), 0.0)
    s.advance(1.0)
    assert s.get("present_position") == 350
    assert s.get("present_load") & 0x3FF == 800  # its whole Torque Limit
    s.write(p.ADDR_GOAL, (320).to_bytes(2, "little"), 1.0)  # back the other way: free
    s.advance(2.0)
    assert s.get("present_position") == 320 and s.get("present_load") == 0


def test_supply_sag_and_heat_grow_over_time() -> None:
    m = _model()
    m.inject(Fault("sag", 1, value=0.5), 0.0)  # 0.5 V/s from 12 V
    s = m.servo(1)
    s.advance(4.0)
    assert s.get("present_voltage") == 100
    h = m.servo(2)
    h.write(p.ADDR_TORQUE_ENABLE, bytes([1]), 0.0)
    m.inject(Fault("load", 2, value=0.5), 0.0)
    m.inject(Fault("heat", 2, value=2.0), 0.0)  # 2 deg C/s at full load: 1 deg C/s here
    h.advance(10.0)
    assert h.get("present_temperature") >= 32 + 10


def test_wrong_id_and_late_replies() -> None:
    m = _model()
    m.inject(Fault("wrong_id", 1, value=7), 0.0)
    out = m.receive(p.packet(1, p.PING), 0.0)
    assert out[0][1][2] == 7
    m.inject(Fault("late", 2), 0.0)
    ((due, _),) = m.receive(p.packet(2, p.PING), 1.0)
    assert due - 1.0 == pytest.approx(0.2)


def test_fault_specs_of_the_command_line() -> None:
    assert parse_fault("reboot:13:30@12") == Fault("reboot", 13, 12, delay=0.03)
    assert parse_fault("late:9") == Fault("late", 9)
    assert parse_fault("stuck:14:600").value == 600
    assert parse_fault("wrong_id:3:4").value == 4
    for kind in ("unplug:1", "sag:2:0.1", "heat:2:1"):
        assert parse_fault(kind).kind == kind.split(":")[0]
    with pytest.raises(ValueError, match="reboot"):
        parse_fault("nope:1")


def test_unplug_makes_the_port_fail_as_port_gone() -> None:
    with EmulatorProcess() as emu:
        bus = Bus(emu.port).open()
        try:
            assert bus.read(1, p.ADDR_PRESENT, 2)
            emu.inject("unplug", 1)
            with pytest.raises(PortGone, match="serial device failed .*unplugged"):
                bus.read(1, p.ADDR_PRESENT, 2)
        finally:
            bus.close()
        old = emu.port
        emu.reset()  # a new adapter
        assert emu.port and emu.status()["port"] == emu.port
        with Bus(emu.port) as again:
            assert again.ping(1) is not None
        del old


# ----------------------------------------------------------------------------- (2, 8, 6) play


def _play(emulator, write_trajectory, tmp_path, full_rate, *extra: str):
    log = tmp_path / "log.csv"
    path = write_trajectory(duration=1.5, rate=full_rate, scale=3.0)
    rc = main(["robot", "play", str(path), "--port", emulator.port, "--rate", str(full_rate),
               "--log", str(log), *extra])  # fmt: skip
    return rc, log


def _rows_after_fault(emulator, packet: int) -> int:
    records = emulator.goal_records()
    return len({r.packet for r in records if r.packet > packet and r.servo_id == 7})


def test_a_reboot_during_play_is_seen_at_the_first_read(
    capsys, emulator, write_trajectory, tmp_path, full_rate
) -> None:
    fault_packet = BEFORE_PLAY + 10
    emulator.inject("reboot", 13, after_goals=fault_packet, delay=0.005)
    rc, log = _play(emulator, write_trajectory, tmp_path, full_rate)
    out, err = capsys.readouterr()
    assert rc == 1 and len(err.strip().splitlines()) == 1, err
    assert re.search(r"servo ID 13 \(r_knee\) was reset: Moving Speed reads 0", err), err
    summary = json.loads(log.with_suffix(".json").read_text())
    assert summary["fault"]["kind"] == "reset"
    # within one read round: the row of the reboot, at most one retried read, then the stop
    stop_rows = summary["stop"]["rows"]
    assert _rows_after_fault(emulator, fault_packet) - stop_rows <= 2
    assert all(r.servo_id != 13 for r in emulator.goal_records() if r.packet > fault_packet + 2)


def test_a_torque_limit_of_0_is_a_fault_at_once(smap, desc) -> None:
    plan = WatchPlan(39.0, 18, 18, 1e-3, 1e-3, False)
    w = Watcher(None, smap, desc.servo_safety, plan)  # type: ignore[arg-type]
    w.note_goals(None, {13: 100})
    with pytest.raises(WatchFault, match=r"r_knee\) lost its torque: Torque Limit reads 0"):
        w.check(Sample(13, 512, 0.0, 0.0, 9.0, 32, moving_speed=100, torque_limit=0))
    with pytest.raises(WatchFault, match=r"was reset"):
        w.check(Sample(13, 512, 0.0, 0.0, 9.0, 32, moving_speed=0, torque_limit=1023))


def test_the_load_bound_is_relative_to_the_torque_limit_as_read(
    capsys, emulator, write_trajectory, tmp_path, full_rate
) -> None:
    emulator.set(14, "torque_limit", 700)  # fit (>= 512) but below full torque
    emulator.inject("block", 14, after_goals=BEFORE_PLAY + 10)
    rc, log = _play(emulator, write_trajectory, tmp_path, full_rate)
    _, err = capsys.readouterr()
    assert rc == 1
    assert re.search(
        r"servo ID 14 \(l_knee\) carries 68% of full torque for 3 reads = 100% of its Torque "
        r"Limit 700",
        err,
    ), err


def test_an_unplugged_adapter_mid_play_is_one_line_and_a_log(
    capsys, write_trajectory, tmp_path, full_rate
) -> None:
    with EmulatorProcess() as emu:
        emu.inject("unplug", 1, after_goals=BEFORE_PLAY + 10)
        rc, log = _play(emu, write_trajectory, tmp_path, full_rate)
    out, err = capsys.readouterr()
    assert rc == 1, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert "serial device failed" in err and "unplugged" in err
    assert log.exists() and not list(tmp_path.glob(".log.csv.tmp-*"))
    summary = json.loads(log.with_suffix(".json").read_text())
    assert summary["fault"]["kind"] == "port" and "port is gone" in summary["stop"]["note"]
    assert f"log: {log}" in out
    assert np.isfinite(summary["rows"])


# ----------------------------------------------------------------------------- (5) ramp, hold


def test_a_joint_limp_during_the_ramp_is_seen_during_the_ramp(
    capsys, emulator, write_trajectory, tmp_path, smap, full_rate
) -> None:
    knee = int(smap.to_ticks(np.eye(18)[3] * 0.45)[3])  # r_knee 0.45 rad from row 0
    emulator.set(13, "present_position", knee)
    emulator.inject("limp", 13, after_goals=5)  # early in a ramp of 2.25 s
    log = tmp_path / "log.csv"
    rc = main(["robot", "play", str(write_trajectory(rate=full_rate)), "--port", emulator.port,
               "--rate", str(full_rate), "--log", str(log)])  # fmt: skip
    _, err = capsys.readouterr()
    assert rc == 1
    assert re.search(r"servo ID 13 \(r_knee\) is 0\.2\d* rad from its goals for 3 reads", err), err
    summary = json.loads(log.with_suffix(".json").read_text())
    assert summary["rows"] == 0  # the motion never started
    (fault,) = emulator.faults()
    last = max(r.t for r in emulator.goal_records())
    assert last - fault["t"] < 1.5  # not the settle's 2 s after a whole ramp


def test_a_joint_short_of_the_last_row_is_a_goal_tolerance_fault(
    capsys, emulator, write_trajectory, tmp_path, full_rate
) -> None:
    """The knee goes limp near 0.12 rad on its way back to 0: under the tracking bound, over
    the goal tolerance (FollowJointTrajectory's GOAL_TOLERANCE_VIOLATED)."""
    at = BEFORE_PLAY + int(round(1.346 * full_rate))  # knee goal 1.2 sin^2 = 0.12 rad
    emulator.inject("limp", 13, after_goals=at)
    rc, log = _play(emulator, write_trajectory, tmp_path, full_rate)
    _, err = capsys.readouterr()
    assert rc == 1, err
    assert re.search(
        r"goal tolerance: after the hold of 1 s servo ID 13 \(r_knee\) is 0\.\d+ rad from the "
        r"last row \(tolerance 0\.1 rad\)",
        err,
    ), err
    summary = json.loads(log.with_suffix(".json").read_text())
    assert summary["fault"]["kind"] == "goal" and summary["final_error"] > 0.1


# ----------------------------------------------------------------------------- (4) end state


def test_after_a_fault_the_faulted_servo_is_torque_off_and_the_others_watched_then_relaxed(
    capsys, emulator, write_trajectory, tmp_path, smap, full_rate
) -> None:
    import csv

    from stance.hardware.player import FAULT_HOLD

    emulator.inject("overload", 15, after_goals=BEFORE_PLAY + 10)
    rc, log = _play(emulator, write_trajectory, tmp_path, full_rate)
    out, err = capsys.readouterr()
    assert rc == 1 and "reports overload" in err
    assert "torque off at once on ID 15, torque off" in out
    summary = json.loads(log.with_suffix(".json").read_text())
    assert summary["stop"]["torque_off"] == [15] and summary["stop"]["relaxed"]
    assert [emulator.table(i)[p.ADDR_TORQUE_ENABLE] for i in smap.ids] == [0] * 18
    with log.open() as fh:
        rows = list(csv.DictReader(fh))
    last_stop = max(k for k, r in enumerate(rows) if r["phase"] == "stop")
    watched = [r for r in rows[last_stop + 1 :] if r["phase"] == "hold"]
    assert watched and all(r["present_r_ankle_pitch"] == "" for r in watched)
    assert all(r["present_l_ankle_pitch"] != "" for r in watched)  # the others, still read
    span = float(watched[-1]["t"]) - float(watched[0]["t"])
    assert FAULT_HOLD - 0.1 <= span <= FAULT_HOLD + 0.3
    assert rows[-1]["phase"] == "relax"


# ----------------------------------------------------------------------------- (7) the lock


def test_a_second_program_on_the_port_is_refused_naming_the_first(capsys, emulator) -> None:
    import os

    with Bus(emulator.port) as holder:
        before = emulator.status()["packets"]
        rc = main(["robot", "pose", "--port", emulator.port])
        _, err = capsys.readouterr()
        assert rc == 1 and len(err.strip().splitlines()) == 1, err
        assert re.search(rf"in use by another program \(pid {os.getpid()}: .*\); one program", err)
        assert emulator.status()["packets"] == before  # not a byte from the second one
        assert holder.ping(1) is not None
    with Bus(emulator.port) as again:  # released on close
        assert again.ping(1) is not None


# ----------------------------------------------------------------------------- (12) causes


@pytest.mark.parametrize(
    ("faults", "match"),
    [
        ([("wrong_id", 9, 0.0, 0.0)], r"servo ID 9 \(r_hip_roll\) did not answer READ 32\+12: "
         r"a status packet from ID 10 came instead \(two servos with one ID"),
        ([("garble", 8, 0.0, 2.0)], r"servo ID 8 \(l_hip_yaw\) received a corrupted instruction "
         r"\(READ 32\+12; it answered with the checksum error bit\), twice in a row"),
        ([("delay", 9, 0.03, 0.0)], r"late \(> max 250 ms\); stopped: servo ID 9 \(r_hip_roll\) "
         r"answers slowly \(\d+\.\d ms a READ"),
        ([("drop", i, 0.0, 1.0) for i in range(1, 9)], r"late \(> max 250 ms\); stopped: 8 "
         r"read\(s\) were retried \(lost or corrupt replies, each waits the reply timeout"),
    ],
)  # fmt: skip
def test_each_message_names_its_cause(
    capsys, emulator, write_trajectory, tmp_path, full_rate, faults, match
) -> None:
    for kind, sid, delay, value in faults:
        emulator.inject(kind, sid, after_goals=BEFORE_PLAY + 10, delay=delay, value=value)
    rc, log = _play(emulator, write_trajectory, tmp_path, full_rate)
    _, err = capsys.readouterr()
    assert rc == 1 and len(err.strip().splitlines()) == 1, err
    assert re.search(match, err), err


def test_one_corrupted_instruction_is_retried_as_the_docs_say(
    capsys, emulator, write_trajectory, tmp_path, full_rate
) -> None:
    emulator.inject("garble", 8, after_goals=BEFORE_PLAY + 10, value=1)
    rc, log = _play(emulator, write_trajectory, tmp_path, full_rate)
    _, err = capsys.readouterr()
    assert rc == 0, err
    (retried,) = json.loads(log.with_suffix(".json").read_text())["retried_reads"]
    assert "servo ID 8 (l_hip_yaw) received a corrupted instruction" in retried


@contextlib.contextmanager
def _play_in_a_child(emulator, path, rate, log, packets: int, **pipes):
    """``stance robot play`` in a child process, yielded once the emulator has had
    ``packets`` goal packets (a play under way); killed on the way out if still running."""
    cmd = [sys.executable, "-m", "stance.cli", "robot", "play", str(path), "--port",
           emulator.port, "--rate", str(rate), "--log", str(log)]  # fmt: skip
    proc = subprocess.Popen(cmd, **pipes)
    try:
        deadline = time.monotonic() + 20.0  # [s] only a hang's guard
        while emulator.status()["goal_packets"] < packets:
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.005)
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_a_suspended_process_is_named_as_the_cause(
    emulator, write_trajectory, tmp_path, full_rate
) -> None:
    path = write_trajectory(duration=3.0, rate=full_rate)
    pipes = dict(stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    with _play_in_a_child(
        emulator, path, full_rate, tmp_path / "log.csv", BEFORE_PLAY + 10, **pipes
    ) as proc:
        proc.send_signal(signal.SIGSTOP)
        time.sleep(0.6)
        proc.send_signal(signal.SIGCONT)
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 1, err
    assert re.search(r"late \(> max 250 ms\); stopped: the process was suspended \(Ctrl-Z "
                     r"or SIGSTOP\) and continued", err), err  # fmt: skip


# ----------------------------------------------------------------------------- (13)


def test_after_sigkill_the_temporary_log_holds_every_row_sent(
    emulator, write_trajectory, tmp_path, full_rate
) -> None:
    path = write_trajectory(duration=3.0, rate=full_rate)
    pipes = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    with _play_in_a_child(emulator, path, full_rate, tmp_path / "log.csv", 16, **pipes) as proc:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    sent = emulator.status()["goal_packets"]
    (tmp,) = tmp_path.glob(".log.csv.tmp-*")
    lines = tmp.read_text().splitlines()
    assert lines[0].startswith("t,phase,row,late_ms,")
    assert len(lines) - 1 >= sent - 1  # every row but the one being sent at the kill


def test_emulate_help_prints_the_exit_codes_once(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["robot", "emulate", "--help"])
    out = capsys.readouterr().out
    assert out.count("exit codes:") == 1
    assert "reboot" in out and "unplug" in out
