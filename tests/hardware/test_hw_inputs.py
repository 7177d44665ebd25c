"""Issue 10, hardware families: bad CSVs, ports and port options, the order of the checks,
and budgets. Each case: exit 2 (the input is wrong), one line, no traceback, the field named."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from capped_child import PEAK_RSS_BOUND, run_capped
from stance.cli import main
from stance.model.description import default_robot_path

HEADER = "time," + ",".join(
    "r_hip_yaw r_hip_roll r_hip_pitch r_knee r_ankle_pitch r_ankle_roll l_hip_yaw l_hip_roll "
    "l_hip_pitch l_knee l_ankle_pitch l_ankle_roll r_shoulder_pitch r_shoulder_roll r_elbow "
    "l_shoulder_pitch l_shoulder_roll l_elbow".split()
)
ZERO = ",".join(["0"] * 18)


def rows(*values: str) -> str:
    return HEADER + "\n" + "".join(f"{v}\n" for v in values)


def one_line_error(capsys, rc: int, code: int = 2) -> str:
    out, err = capsys.readouterr()
    assert rc == code, (out, err)
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return err


# ----------------------------------------------------------------------------- CSV

CSV_CASES = [
    ("empty", b"", r"empty file"),
    ("bom-only", b"\xef\xbb\xbf", r"empty file"),
    ("binary", b"time,\x00\xff\xfe\n", r"line 1, character 7: byte 0xFF is not UTF-8"),
    ("utf16", "time,a\n".encode("utf-16"), r"line 1, character 1: byte 0xFF is not UTF-8"),
    # after a byte-order mark the file's own position (utf-8-sig's was 3 bytes off)
    ("bom-then-bad", b"\xef\xbb\xbftime,a\nZ\xa5\n", r"line 2, character 2: byte 0xA5 is not"),
    ("first-column", b"t,a\n0,1\n", r"line 1: first column is 't'; valid: 'time'"),
    ("missing-columns", b"time,r_knee\n0,0\n", r"line 1: missing column\(s\) r_hip_yaw"),
    ("unknown-column", (rows().strip() + ",knee\n").encode(), r"unknown column\(s\) knee"),
    ("unprintable-name", (rows().strip() + ",a\x07\n").encode(), r"unknown column\(s\) 'a\\x07'"),
    ("duplicate", (HEADER + ",r_knee\n").encode(), r"line 1: column 'r_knee' appears twice"),
    ("empty-name", b"time,,r_knee\n", r"line 1, column 2: empty column name"),
    ("wide-header", ("time" + "," * 200 + "\n").encode(), r"line 1: 201 columns \(valid: time"),
    ("header-only", rows().encode(), r"no data rows after the header"),
    ("few-fields", rows("0,0").encode(), r"line 2: 2 fields, the header has 19"),
    ("many-fields", rows("0," + ZERO + ",0").encode(), r"line 2: 20 fields, the header has 19"),
    (
        "nan",
        rows("0," + ZERO, "0.1,nan" + ZERO[1:]).encode(),
        r"line 3, column 2: r_hip_yaw = nan \(",
    ),
    ("inf", rows("0," + ZERO[:-1] + "inf").encode(), r"line 2, column 19: l_elbow = inf \(must"),
    ("-inf", rows("-inf," + ZERO).encode(), r"line 2, column 1: time = -inf \(must be finite"),
    ("overflow", rows("1e999," + ZERO).encode(), r"line 2, column 1: time = 1e999 overflows"),
    ("hex", rows("0x10," + ZERO).encode(), r"line 2, column 1: time = '0x10' is not a number"),
    ("underscore", rows("0," + "1_0" + ZERO[1:]).encode(), r"column 2: r_hip_yaw = '1_0' is not"),
    ("blank-field", rows("0, " + ZERO[1:]).encode(), r"line 2, column 2: r_hip_yaw = '' is not"),
    ("nul", rows("0,\x00" + ZERO[1:]).encode(), r"line 2, column 2: r_hip_yaw = '\\x00' is not"),
    ("long-field", rows("0," + "1" * 100 + ZERO[1:]).encode(), r"column 2: r_hip_yaw is 100 ch"),
    ("time-back", rows("0," + ZERO, "-1," + ZERO).encode(), r"line 3, column 1: time -1 s does no"),
    ("time-equal", rows("0," + ZERO, "0," + ZERO).encode(), r"line 3, column 1: time 0 s does not"),
    (
        "outside-limit",
        rows("0,0,0,0,-1" + ZERO[7:]).encode(),
        r"line 2 \(t = 0 s\): r_knee = -1\.0000 rad is outside its limits",
    ),  # fmt: skip
    (
        "too-fast",
        rows("0," + ZERO, "0.01,0,0,0,0.5" + ZERO[7:]).encode(),
        r"line 3 \(t = 0\.01 s\): r_knee moves 0\.5000 rad in 0\.01 s = 50\.00 rad/s",
    ),  # fmt: skip
    (
        "duration-budget",
        rows("0," + ZERO, "1e12," + ZERO).encode(),
        r"the motion lasts 1e\+12 s = .* rows at .* Hz, above the cap of 200000 rows",
    ),  # fmt: skip
]


@pytest.mark.parametrize(
    ("data", "match"), [c[1:] for c in CSV_CASES], ids=[c[0] for c in CSV_CASES]
)
def test_bad_trajectory_files(capsys, tmp_path, data: bytes, match: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_bytes(data)
    err = one_line_error(capsys, main(["robot", "play", str(path), "--dry-run"]))
    assert str(path) in err and re.search(match, err), err


@pytest.mark.parametrize("kind", ["folder", "missing", "device"])
def test_a_trajectory_that_is_not_a_file(capsys, tmp_path, kind: str) -> None:
    path = {"folder": str(tmp_path), "missing": str(tmp_path / "no.csv"), "device": "/dev/null"}
    want = {"folder": "a folder", "missing": "no such file", "device": "not a regular file"}
    err = one_line_error(capsys, main(["robot", "play", path[kind], "--dry-run"]))
    assert want[kind] in err


def test_crlf_and_a_bom_are_fine(capsys, tmp_path) -> None:
    path = tmp_path / "win.csv"
    path.write_bytes(
        b"\xef\xbb\xbf" + rows("0," + ZERO, "0.5," + ZERO).replace("\n", "\r\n").encode()
    )
    assert main(["robot", "play", str(path), "--dry-run", "--rate", "50"]) == 0
    assert "plan: 26 rows at 50 Hz" in capsys.readouterr().out


# ----------------------------------------------------------------------------- ports and options

OPTION_CASES = [
    (["--baudrate", "0"], r"--baudrate 0: not a rate the SDK can set \(valid: 9600"),
    (["--baudrate", "123"], r"--baudrate 123: not a rate"),
    (["--baudrate", "-1"], r"--baudrate -1: not a rate"),
    (["--reply-timeout-ms", "nan"], r"--reply-timeout-ms nan: valid: \(0, 1000\] ms"),
    (["--reply-timeout-ms", "0"], r"--reply-timeout-ms 0: valid: \(0, 1000\] ms"),
    (["--reply-timeout-ms", "-5"], r"--reply-timeout-ms -5: valid"),
    (["--reply-timeout-ms", "inf"], r"--reply-timeout-ms inf: valid"),
    (["--reply-timeout-ms", "1e6"], r"--reply-timeout-ms 1e\+06: valid"),
    (["--rate", "1e9"], r"--rate 1e\+09: above 1020 Hz, the most the bus carries"),
    (["--rate", "0"], r"--rate 0: valid: \[1, 1020\] Hz"),
    (["--rate", "-5"], r"--rate -5: valid: \[1, 1020\] Hz"),
    (["--rate", "nan"], r"--rate nan: valid"),
    (["--rate", "0.5"], r"--rate 0.5: valid: \[1, 1020\] Hz"),
    (
        ["--speed-scale", "1e-9"],
        r"--speed-scale 1e-09: the 1 s motion would play 1e\+09 s .*"
        r"above the cap of 200000 rows",
    ),  # fmt: skip
    (["--speed-scale", "0"], r"--speed-scale 0: valid: \(0, 100\]"),
    (["--speed-scale", "nan"], r"--speed-scale nan: valid"),
    (["--speed-scale", "1000"], r"--speed-scale 1000: valid: \(0, 100\]"),
    (["--speed-scale", "9"], r"r_knee moves .* at --speed-scale 9, above its limit 3\.24 rad/s"),
    (["--ramp-speed", "100"], r"--ramp-speed 100: above the 0\.5 rad/s a ramp may move without"),
    (["--ramp-speed", "100", "--force"], r"--ramp-speed 100: valid: \[0\.05, 4\.63\d*\] rad/s"),
    (["--ramp-speed", "0"], r"--ramp-speed 0: valid: \[0\.05, 0\.5\] rad/s"),
    (["--ramp-speed", "nan"], r"--ramp-speed nan: valid"),
    (["--max-late-ms", "0"], r"--max-late-ms 0: valid: \(0, 10000\] ms"),
    (["--max-late-ms", "nan"], r"--max-late-ms nan: valid"),
    (["--on-stop", "nope"], r"--on-stop 'nope': valid: hold, decelerate\[=T\]"),
    (["--on-stop", "relax-after=-1"], r"--on-stop 'relax-after=-1': '-1' is not a time in 0\.\.60"),
    (["--on-stop", "decelerate=5"], r"--on-stop 'decelerate=5': '5' is not a time in 0\.\.2 s"),
    (["--on-stop", "relax-after"], r"--on-stop 'relax-after': valid"),
    (["--rate", "abc"], r"argument --rate: invalid float value: 'abc'"),
]


@pytest.mark.parametrize(
    ("extra", "match"), OPTION_CASES, ids=[" ".join(c[0]) for c in OPTION_CASES]
)
def test_bad_play_options_exit_2_before_the_port(capsys, emulator, write_trajectory, tmp_path,
                                                 extra, match) -> None:  # fmt: skip
    args = ["robot", "play", str(write_trajectory()), "--port", emulator.port,
            "--log", str(tmp_path / "l.csv"), *extra]  # fmt: skip
    try:
        rc = main(args)
    except SystemExit as exc:  # argparse's own errors
        rc = int(exc.code or 0)
    err = one_line_error(capsys, rc)
    assert re.search(match, err), err
    assert emulator.status()["packets"] == {}  # not a byte on the bus
    assert not (tmp_path / "l.csv").exists()


PORT_CASES = [
    ("play", ["/dev/ttyUSB_missing"], r"port /dev/ttyUSB_missing: no such device"),
    ("play", ["FOLDER"], r"port .*: a folder, not a serial port"),
    ("play", ["FILE"], r"port .*: not a character device, not a serial port"),
    ("scan", ["/dev/ttyUSB_missing"], r"no such device"),
    ("check", ["FILE"], r"not a character device"),
    ("relax", ["FOLDER"], r"a folder"),
    ("pose", ["/dev/ttyUSB_missing"], r"no such device"),
]


@pytest.mark.parametrize(("command", "port", "match"), PORT_CASES)
def test_a_port_that_does_not_exist_is_input(capsys, tmp_path, write_trajectory, command, port,
                                             match) -> None:  # fmt: skip
    (tmp_path / "file").write_text("not a tty")
    path = {"FOLDER": str(tmp_path), "FILE": str(tmp_path / "file")}.get(port[0], port[0])
    extra = [str(write_trajectory()), "--log", str(tmp_path / "l.csv")] if command == "play" else []
    err = one_line_error(capsys, main(["robot", command, *extra, "--port", path]))
    assert re.search(match, err), err
    assert not (tmp_path / "l.csv").exists() and not list(tmp_path.glob(".l.csv*"))


OTHER_COMMANDS = [
    (["scan", "--ids", "0-999"], r"--ids '0-999'"),
    (["scan", "--baudrate", "0"], r"--baudrate 0"),
    (["pose", "--baudrate", "7"], r"--baudrate 7"),
    (["relax", "--reply-timeout-ms", "nan"], r"--reply-timeout-ms nan"),
    (["check", "--reply-timeout-ms", "-1"], r"--reply-timeout-ms -1"),
    (["return-delay", "--us", "600"], r"--us 600: valid 0 \.\. 508 us in 2 us steps"),
    (["return-delay", "--us", "nan"], r"--us nan: valid"),
    (["return-delay", "--us", "3"], r"--us 3: valid 0 \.\. 508 us in 2 us steps"),
    (["return-delay", "--us", "0", "--baudrate", "0"], r"--baudrate 0"),
]


@pytest.mark.parametrize(
    ("args", "match"), OTHER_COMMANDS, ids=[" ".join(c[0]) for c in OTHER_COMMANDS]
)
def test_other_commands_check_options_before_the_port(capsys, emulator, args, match) -> None:
    err = one_line_error(capsys, main(["robot", *args, "--port", emulator.port]))
    assert re.search(match, err), err
    assert emulator.status()["packets"] == {}


def test_a_robot_file_baud_rate_the_sdk_cannot_set(capsys, tmp_path, emulator) -> None:
    robot = tmp_path / "robot.toml"
    robot.write_text(default_robot_path().read_text().replace("baudrate = 1000000", "baudrate = 7"))
    err = one_line_error(
        capsys, main(["robot", "pose", "--robot", str(robot), "--port", emulator.port])
    )
    assert "servo_bus.baudrate: 7 is not a rate the SDK can set" in err
    assert emulator.status()["packets"] == {}


# ----------------------------------------------------------------------------- hardware order


def _log_target(tmp_path: Path, kind: str) -> str:
    if kind == "folder":
        (tmp_path / "log.csv").mkdir()
        return str(tmp_path / "log.csv")
    if kind == "fifo":
        os.mkfifo(tmp_path / "log.csv")
        return str(tmp_path / "log.csv")
    if kind == "json-folder":
        (tmp_path / "log.json").mkdir()
        return str(tmp_path / "log.csv")
    return {"unwritable": "/sys/stance_log.csv", "device": "/dev/null",
            "no-folder": str(tmp_path / "nowhere" / "log.csv"),
            "json-name": str(tmp_path / "log.json")}[kind]  # fmt: skip


LOG_CASES = [
    ("folder", r"--log .*log.csv: a folder \(valid: a regular file"),
    ("unwritable", r"--log /sys/stance_log.csv: cannot write in folder /sys"),
    ("device", r"--log /dev/null: a device node, FIFO or socket"),
    ("fifo", r"--log .*log.csv: a device node, FIFO or socket"),
    ("no-folder", r"--log .*log.csv: folder .*nowhere does not exist"),
    ("json-folder", r"--log .*log.json: a folder"),
    ("json-name", r"--log .*log.json: the summary goes beside the log as .json"),
]


@pytest.mark.parametrize(("kind", "match"), LOG_CASES, ids=[c[0] for c in LOG_CASES])
@pytest.mark.parametrize("command", ["play", "goto"])
def test_a_log_that_cannot_be_written_stops_before_any_byte(
    capsys, emulator, write_trajectory, tmp_path, command, kind, match
) -> None:
    log = _log_target(tmp_path, kind)
    if command == "play":
        args = ["play", str(write_trajectory())]
    else:
        (tmp_path / "p.toml").write_text("[poses.a]\nr_knee = 0.3\n")
        args = ["goto", "a", "--poses", str(tmp_path / "p.toml")]
    err = one_line_error(capsys, main(["robot", *args, "--port", emulator.port, "--log", log]))
    assert re.search(match, err), err
    assert emulator.goal_records() == []  # the emulator's log: no goal position, ever
    assert emulator.status()["packets"] == {}  # not even a READ: the port was never opened


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["teach", "--poses", "FOLDER"], r"--poses .*: a folder"),
        (["calibrate", "--out", "/dev/null"], r"--out /dev/null: a device node"),
    ],
)
def test_the_kit_checks_its_output_first(capsys, emulator, tmp_path, args, match) -> None:
    args = [str(tmp_path) if a == "FOLDER" else a for a in args]
    err = one_line_error(capsys, main(["robot", *args, "--port", emulator.port]))
    assert re.search(match, err) and emulator.status()["packets"] == {}


def test_a_previous_log_survives_a_refused_play(
    capsys, emulator, write_trajectory, tmp_path
) -> None:
    log = tmp_path / "log.csv"
    log.write_text("keep\n")
    rc = main(["robot", "play", str(write_trajectory()), "--port", "/dev/ttyUSB_gone",
               "--log", str(log)])  # fmt: skip
    one_line_error(capsys, rc)
    assert log.read_text() == "keep\n" and sorted(p.name for p in tmp_path.iterdir()) == [
        "log.csv", "traj.csv"]  # fmt: skip


# ----------------------------------------------------------------------------- budgets

BUDGET_CASES = [
    (["--rate", "1e9"], r"--rate 1e\+09: above 1020 Hz"),
    (["--speed-scale", "1e-9"], r"--speed-scale 1e-09: .* above the cap of 200000 rows"),
    (["--speed-scale", "1e-300"], r"--speed-scale 1e-300: .* above the cap of 200000 rows"),
    (
        ["--rate", "1000", "--speed-scale", "0.001"],
        r"--speed-scale 0.001: .*= 1e\+06 rows at 1000 Hz",
    ),
]


@pytest.mark.parametrize(
    ("extra", "match"), BUDGET_CASES, ids=[" ".join(c[0]) for c in BUDGET_CASES]
)
def test_blow_ups_exit_2_before_allocating_under_4_gib(write_trajectory, extra, match) -> None:
    """Rows are computed from duration x rate before anything is allocated: under a 4 GiB
    address-space cap the child exits 2 with the message, and its peak memory is the
    interpreter's and the imports' (:mod:`capped_child` says why the bound is what it is).
    Not timed: a loaded machine stretches any duration (issue 22)."""
    child = run_capped(["robot", "play", str(write_trajectory()), "--dry-run", *extra])
    assert child.returncode == 2, child.stderr
    assert "Traceback" not in child.stderr and re.search(match, child.stderr), child.stderr
    assert child.peak_rss < PEAK_RSS_BOUND, child.peak_rss
