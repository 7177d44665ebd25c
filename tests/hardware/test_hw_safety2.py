"""Issue 24: commands that move nothing move nothing; the servos' own protection is checked."""

from __future__ import annotations

import re
import time
from pathlib import Path

import pytest

import stance
from stance.cli import main
from stance.hardware import budget as bb
from stance.hardware import protocol as p


def _word(table: list[int], address: int) -> int:
    return table[address] + 256 * table[address + 1]


def test_restore_torque_limit_moves_no_joint(capsys, emulator, smap) -> None:
    # what an alarm shutdown leaves mid-motion: Torque Enable 1, an old goal far away, speed 0
    goal = int(smap.to_ticks(_knee_pose(smap, 1.295))[smap.ids.index(13)])
    emulator.set(13, "torque_limit", 0)
    emulator.set(13, "goal_position", goal)
    emulator.set(13, "moving_speed", 0)
    emulator.set(13, "torque_enable", 1)
    before = _word(emulator.table(13), 36)
    rc = main(["robot", "check", "--port", emulator.port, "--restore-torque-limit"])
    out, _ = capsys.readouterr()
    time.sleep(0.3)
    table = emulator.table(13)
    assert abs(_word(table, 36) - before) <= 1, out  # the knee did not move
    assert _word(table, 34) == 1023 and table[24] == 0  # restored, torque off
    assert _word(table, 30) == before  # a later torque on holds it where it is
    assert 1 <= _word(table, 32) <= int(smap.speed_units([0.3])[0])  # bounded Moving Speed
    assert rc == 0 and "restored: servo ID 13 (r_knee): Torque Limit 0 -> 1023" in out
    assert "torque off" in out and "nothing moved" in out


def _knee_pose(smap, q_knee: float):
    import numpy as np

    q = np.zeros(len(smap.ids))
    q[smap.ids.index(13)] = q_knee
    return q


OWN_ALARMS = [
    ("temperature_limit", 150, r"Temperature Limit \(11\) is 150 deg C \(150\); valid: 65\.\.80"),
    ("temperature_limit", 60, r"Temperature Limit \(11\) is 60 deg C \(60\); valid: 65\.\.80"),
    ("min_voltage_limit", 50, r"Min Voltage Limit \(12\) is 5 V \(50\); valid: 6\.\.8 V"),
    ("max_voltage_limit", 250, r"Max Voltage Limit \(13\) is 25 V \(250\); valid: 9\.\.14 V"),
    ("max_voltage_limit", 150, r"Max Voltage Limit \(13\) is 15 V \(150\); valid: 9\.\.14 V"),
]


@pytest.mark.parametrize(("field", "value", "match"), OWN_ALARMS)
def test_a_servo_whose_own_protection_is_off_is_refused(
    capsys, emulator, write_trajectory, tmp_path, field, value, match
) -> None:
    emulator.set(11, field, value)
    rc = main(["robot", "check", "--port", emulator.port])
    out, _ = capsys.readouterr()
    assert rc == 1 and re.search(r"not fit to move: servo ID 11 \(r_hip_pitch\): " + match, out)
    assert out.splitlines()[-1] == "17 of 18 servos fit to move"
    log = tmp_path / "l.csv"
    rc = main(
        ["robot", "play", str(write_trajectory()), "--log", str(log), "--port", emulator.port]
    )
    _, err = capsys.readouterr()
    assert rc == 1 and len(err.strip().splitlines()) == 1 and re.search(match, err), err
    assert emulator.goal_records() == []


def test_servo_safety_limits_must_agree(tmp_path) -> None:
    from stance.errors import DescriptionError
    from stance.model.description import load_description

    src = (Path(stance.__file__).parent / "robots" / "bioloid.toml").read_text()
    bad = tmp_path / "r.toml"
    bad.write_text(src.replace("min_voltage_limit = 6.0", "min_voltage_limit = 8.5"))
    with pytest.raises(DescriptionError, match=r"servo_safety\.min_voltage: min_voltage_"
                       r"limit = 8\.5 is above min_voltage = 8"):  # fmt: skip
        load_description(bad)


def test_the_rate_is_costed_at_the_given_baudrate(capsys, emulator, write_trajectory, smap) -> None:
    traj = str(write_trajectory())
    args = ["robot", "play", traj, "--port", emulator.port, "--baudrate", "57600", "--dry-run"]
    rc = main([*args, "--rate", "500"])
    _, err = capsys.readouterr()
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert re.search(r"--rate 500: above 58 Hz, the most the bus carries .* at 57600 bit/s", err)
    rc = main(args)
    out, _ = capsys.readouterr()
    # 57600 bit/s: SYNC_WRITE 17.0 ms + 18 x READ (about 3.8 + 0.5 + 0.2 ms): 6-7 Hz, not 39
    slow = smap.at_baudrate(57600)
    rate = bb.sustainable_rate(slow, bb.read_time(slow, p.WATCH_LENGTH, 500e-6, 0.0))
    assert 1 <= rate < 10
    assert rc == 0 and re.search(rf"rate: {rate:g} Hz \(the bus sustains {rate:g} Hz", out), out
    assert emulator.goal_records() == []


def test_a_portless_dry_run_is_costed_at_the_given_baudrate(capsys, write_trajectory) -> None:
    traj = str(write_trajectory())
    rc = main(["robot", "play", traj, "--baudrate", "57600", "--rate", "500", "--dry-run"])
    _, err = capsys.readouterr()
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "57600 bit/s" in err and "--rate 500" in err, err


def test_a_rate_that_bends_the_path_is_refused_naming_one_that_fits(
    capsys, emulator, write_trajectory, desc, smap
) -> None:
    from stance.hardware.schedule import MAX_RESAMPLE_ERROR, resample_error
    from stance.hardware.trajectory_file import load_joint_trajectory

    path = write_trajectory(duration=1.5, scale=3.0)  # knee 1.2 rad in 1.5 s
    traj = load_joint_trajectory(path, desc.joint_names)
    assert resample_error(traj, smap, 50.0, 1.0)[0] < 1e-9  # the file's own rate: exact
    assert resample_error(traj, smap, 2.0, 1.0)[0] > 0.25
    rc = main(["robot", "play", str(path), "--port", emulator.port, "--rate", "2", "--dry-run"])
    out, err = capsys.readouterr()
    assert rc == 2 and len(err.strip().splitlines()) == 1, err  # a bad --rate: input
    m = re.search(r"played at 2 Hz the path is (\S+) rad from the file at servo ID "
                  r"\d+ \(\w+\), line \d+ .*above the 0\.05 rad allowed.*it fits at --rate (\d+)",
                  err)  # fmt: skip
    assert m, err
    fit = float(m.group(2))
    assert resample_error(traj, smap, fit, 1.0)[0] <= MAX_RESAMPLE_ERROR
    assert resample_error(traj, smap, fit - 1, 1.0)[0] > MAX_RESAMPLE_ERROR or fit == 50
    rc = main(["robot", "play", str(path), "--port", emulator.port, "--rate", f"{fit:g}",
               "--dry-run"])  # fmt: skip
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert emulator.goal_records() == []


def test_the_bus_default_rate_that_bends_the_path_is_a_slow_bus(
    capsys, emulator, write_trajectory
) -> None:
    path = write_trajectory(duration=1.0, scale=2.5)  # knee 1.0 rad in 1 s: 0.068 rad at 6 Hz
    rc = main(["robot", "play", str(path), "--port", emulator.port, "--baudrate", "57600",
               "--dry-run"])  # fmt: skip
    _, err = capsys.readouterr()
    assert rc == 1 and len(err.strip().splitlines()) == 1, err
    assert re.search(r"played at [67] Hz the path is .* it fits at --rate \d+ \(above the rate "
                     r"the bus sustains .* return delay", err), err  # fmt: skip
    assert emulator.goal_records() == []


def test_each_servos_watch_rate_is_said(capsys, emulator, write_trajectory, full_rate) -> None:
    path = write_trajectory(duration=0.5, rate=100)
    rc = main(["robot", "play", str(path), "--port", emulator.port, "--dry-run"])
    out, err = capsys.readouterr()
    assert rc == 0 and re.search(r"every servo every cycle \(each at \d+ Hz\)", out), out
    rc = main(["robot", "play", str(path), "--port", emulator.port, "--rate", "100", "--dry-run"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    m = re.search(r"warning: at 100 Hz the bus reads (\d+) of 18 servos a cycle: each servo is "
                  r"watched at ([\d.]+) Hz \(every (\d+) cycles\), so a fault is found up to "
                  r"([\d.]+) s late \(3 reads\)", err)  # fmt: skip
    assert m, err
    assert float(m.group(2)) == pytest.approx(100 / int(m.group(3)), abs=0.05)


def test_the_resampling_refusal_says_whose_rate_it_was(write_trajectory, desc, smap) -> None:
    from stance.errors import HardwareError, OptionError
    from stance.hardware.schedule import plan
    from stance.hardware.trajectory_file import load_joint_trajectory

    traj = load_joint_trajectory(write_trajectory(duration=1.5, scale=3.0), desc.joint_names)
    with pytest.raises(OptionError, match=r"played at 2 Hz .* it fits at --rate \d+; nothing"):
        plan(traj, smap, 2.0, 1.0, asked=True)
    with pytest.raises(HardwareError, match=r"played at 2 Hz .* the bus sustains"):
        plan(traj, smap, 2.0, 1.0, asked=False)
    assert len(plan(traj, smap, 50.0, 1.0, asked=True).t) == 76


class Script:
    """Standard input for teach/calibrate: before each line, ``before(i)`` may act on the bus."""

    def __init__(self, lines: list[str], before=None):
        self.lines, self.before, self.i = list(lines), before, 0

    def readline(self) -> str:
        if self.before is not None:
            self.before(self.i)
        self.i += 1
        return self.lines.pop(0) + "\n" if self.lines else ""


@pytest.mark.parametrize(
    ("inject", "match"),
    [
        (("overheating", 13, 0.0), r"servo ID 13 \(r_knee\).*overheating"),
        (("load", 13, 0.95), r"servo ID 13 \(r_knee\) carries 95% of full torque for 3 reads"),
    ],
)
def test_teach_watches_while_it_holds_and_stops_on_a_fault(
    capsys, emulator, monkeypatch, tmp_path, smap, inject, match
) -> None:
    import sys

    kind, sid, value = inject

    def before(i: int) -> None:
        if i == 1:  # after "hold": the knee overheats or is pushed while it holds
            emulator.inject(kind, sid, value=value)

    lines = ["hold", "show", "show", "show", "save late", "done"]
    monkeypatch.setattr(sys, "stdin", Script(lines, before))
    poses = tmp_path / "p.toml"
    rc = main(["robot", "teach", "--port", emulator.port, "--poses", str(poses)])
    out, err = capsys.readouterr()
    assert rc == 1 and len(err.strip().splitlines()) == 1, err
    assert re.search(r"teach stopped: .*" + match, err), err
    assert "torque off on servo ID 13 (r_knee), the other servos hold" in err
    assert not poses.exists() and "saved" not in out  # nothing after the fault was done
    assert emulator.table(13)[24] == 0
    assert all(emulator.table(i)[24] == 1 for i in smap.ids if i != 13)


def test_calibrate_runs_the_health_check_first(capsys, emulator, monkeypatch, tmp_path) -> None:
    import sys

    emulator.set(11, "temperature_limit", 150)
    monkeypatch.setattr(sys, "stdin", Script(["", "", ""]))
    out = tmp_path / "servos.toml"
    rc = main(["robot", "calibrate", "--port", emulator.port, "--out", str(out)])
    _, err = capsys.readouterr()
    assert rc == 1 and "servo ID 11 (r_hip_pitch): Temperature Limit (11) is 150" in err
    assert not out.exists() and set(emulator.status()["packets"]) == {"READ"}


@pytest.mark.parametrize("lines", [[], [""], ["", ""]])
def test_calibrate_whose_input_ends_writes_nothing(
    capsys, emulator, monkeypatch, tmp_path, lines
) -> None:
    import sys

    monkeypatch.setattr(sys, "stdin", Script(lines))
    out = tmp_path / "servos.toml"
    rc = main(["robot", "calibrate", "--port", emulator.port, "--out", str(out),
               "--joints", "r_knee,r_hip_roll"])  # fmt: skip
    _, err = capsys.readouterr()
    assert rc == 1 and len(err.strip().splitlines()) == 1, err
    assert re.search(r"calibrate: input ended .*nothing written, torque is off", err), err
    assert not out.exists() and list(tmp_path.iterdir()) == []


HANG_GUARD_S = 120.0  # [s] "done" is typed only after teach returned, or after this


def test_teach_watches_while_it_waits_for_a_command(capsys, emulator, monkeypatch, tmp_path):
    """The load is pushed while teach waits for a line that comes only once teach has
    returned: a teach that does not watch waits for that line (exit 0, or the guard)."""
    import os
    import sys
    import threading

    r, w = os.pipe()
    reader, writer = os.fdopen(r, "r"), os.fdopen(w, "w")
    writer.write("hold\n")
    writer.flush()

    ended = threading.Event()

    def later() -> None:
        time.sleep(0.3)
        emulator.inject("load", 13, value=0.95)  # pushed while nobody types
        ended.wait(HANG_GUARD_S)  # set when teach returned; the guard only ends a hang
        try:
            writer.write("done\n")  # a teach that does not watch ends here, exit 0
            writer.close()
        except (OSError, ValueError):
            pass

    thread = threading.Thread(target=later, daemon=True)
    thread.start()
    monkeypatch.setattr(sys, "stdin", reader)
    rc = main(["robot", "teach", "--port", emulator.port, "--poses", str(tmp_path / "p.toml")])
    _, err = capsys.readouterr()
    ended.set()
    thread.join()
    assert rc == 1 and "teach stopped: servo ID 13 (r_knee) carries 95% of full torque" in err
    reader.close()


def test_mtn_import_has_a_duration_cap(capsys, tmp_path) -> None:
    fixture = Path(__file__).parent / "data" / "two_pages.mtn"
    long = tmp_path / "long.mtn"  # page 2 repeated 10 times at Speed Rate 0.01: 20 min
    long.write_bytes(
        fixture.read_bytes().replace(b"play_param=0 1 1 1.0 32", b"play_param=0 1 10 0.01 32")
    )
    out = tmp_path / "long.csv"
    args = ["robot", "mtn", "import", str(long), "--page", "2", "--out", str(out), "--rate", "1"]
    rc = main(args)
    _, err = capsys.readouterr()
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    m = re.search(r"the pages play ([\d.]+) s, above the 600 s allowed \(--max-duration.*"
                  r"or --max-duration (\d+) to import it anyway", err)  # fmt: skip
    assert m and 600 < float(m.group(1)) <= 86400 and not out.exists(), err
    assert main([*args, "--max-duration", m.group(2)]) == 0 and out.exists()
    capsys.readouterr()
    assert main([*args, "--max-duration", "nan"]) == 2
    assert "--max-duration nan: valid: (0, 86400] s" in capsys.readouterr().err


def test_the_docs_give_the_speed_scale_the_program_asks_for(capsys, tmp_path) -> None:
    root = Path(__file__).parents[2]
    run = tmp_path / "paper"
    assert main(["simulate", "paper", "--out", str(run), "--no-figures", "--quiet"]) == 0
    capsys.readouterr()
    assert main(["robot", "play", str(run / "joint_trajectory.csv"), "--dry-run"]) == 2
    m = re.search(r"the whole file fits at --speed-scale ([\d.]+)", capsys.readouterr().err)
    assert m
    for doc in ("docs/hardware.md", "README.md"):
        said = re.findall(r"--speed-scale (0\.8\d+)", (root / doc).read_text())
        assert said and set(said) == {m.group(1)}, (doc, said, m.group(1))


def test_the_budget_counts_the_watchs_reads() -> None:
    from stance.hardware.watch import WATCH_CYCLES

    assert bb.WATCH_READS == WATCH_CYCLES
