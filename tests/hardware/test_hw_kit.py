"""The Bioloid owner's kit on the emulator: teach -> goto, the zero and sign check, named
poses, RoboPlus .mtn import (a fixture written from the format's documentation) and export."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest

from stance.cli import main
from stance.errors import MotionFileError, PoseFileError
from stance.hardware import protocol as p
from stance.hardware.mtn import load_mtn, page_sequence
from stance.hardware.poses import load_poses
from stance.hardware.teach import positive_motion
from stance.hardware.trajectory_file import load_joint_trajectory

FIXTURE = Path(__file__).parent / "data" / "two_pages.mtn"


class Hands:
    """Standard input for the interactive commands: each line may first move servos by hand."""

    def __init__(self, emulator, lines: list[tuple[str, dict[int, int]]]):
        self.emulator, self.lines = emulator, list(lines)

    def readline(self) -> str:
        if not self.lines:
            return ""
        line, moves = self.lines.pop(0)
        for servo_id, tick in moves.items():
            self.emulator.set(servo_id, "present_position", tick)
        return line + "\n"


def test_a_taught_pose_round_trips_into_goto(capsys, emulator, tmp_path, smap, monkeypatch) -> None:
    poses = tmp_path / "poses.toml"
    right, left = {13: 400, 11: 460}, {14: 624, 12: 564}  # knees bent, hips pitched, by hand
    crouch = right | left
    monkeypatch.setattr(sys, "stdin", Hands(emulator, [  # each limb moved while it is free
        ("free r_hip_yaw", {}), ("free l_hip_yaw", right), ("save crouch", left),
        ("save 9bad name", {}), ("hold", {}), ("done", {}),
    ]))  # fmt: skip
    assert main(["robot", "teach", "--port", emulator.port, "--poses", str(poses)]) == 0
    out = capsys.readouterr().out
    assert (
        "torque off: r_hip_yaw, r_hip_roll, r_hip_pitch, r_knee, r_ankle_pitch, r_ankle_roll" in out
    )
    assert "saved 'crouch'" in out and "not a command: 'save 9bad name'" in out
    assert all(emulator.table(i)[p.ADDR_TORQUE_ENABLE] == 1 for i in smap.ids)  # held at the end
    taught = load_poses(poses, smap)["crouch"]
    assert taught["r_knee"] == pytest.approx(smap.angle(13, 400), abs=1e-6)

    emulator.reset()  # power cycle: every servo back at q = 0
    log = tmp_path / "goto.csv"
    rc = main(["robot", "goto", "crouch", "--poses", str(poses), "--port", emulator.port,
               "--speed", "0.5", "--log", str(log)])  # fmt: skip
    out, err = capsys.readouterr()
    assert rc == 0, err
    for servo_id, tick in crouch.items():
        goals = [r for r in emulator.goal_records() if r.servo_id == servo_id]
        assert goals[-1].goal == tick  # the taught tick, exactly
        q = np.array([smap.angle(servo_id, r.goal) for r in goals])
        assert np.max(np.abs(np.diff(q))) <= 0.5 / 39 * 1.0 + smap.resolution  # <= 0.5 rad/s
    assert "at pose 'crouch'" in out and log.exists()


def test_goto_refuses_an_unknown_pose_and_a_speed_above_the_cap(capsys, emulator, tmp_path) -> None:
    poses = tmp_path / "poses.toml"
    poses.write_text("[poses.a]\nr_knee = 0.2\n")
    args = ["robot", "goto", "b", "--poses", str(poses), "--port", emulator.port]
    assert main(args) == 2 and "goto 'b': no such pose" in capsys.readouterr().err
    args[2] = "a"
    assert main([*args, "--speed", "2"]) == 2
    assert "--speed 2: above the 0.5 rad/s" in capsys.readouterr().err
    assert emulator.status()["packets"] == {}


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", r"poses: missing or empty"),
        ("[poses.a]\nr_knee = 5.0\n", r"poses\.a\.r_knee: 5\.0000 rad is outside its limits"),
        ("[poses.a]\nknee = 0.1\n", r"poses\.a\.knee: not a servo joint of bioloid"),
        ("[poses.a]\nr_knee = nan\n", r"poses\.a\.r_knee: nan is not a finite angle"),
        ("[poses.a]\nr_knee = 'x'\n", r"poses\.a\.r_knee: 'x' is not a finite angle"),
        ("[poses.a]\n", r"poses\.a: must be a table of joint = angle"),
        ("[other]\n", r"other: unknown table \(valid: robot, poses\)"),
        ("[poses\n", r"not valid TOML"),
        (b"\xff\xfe".decode("latin-1"), r"not valid TOML|not UTF-8"),
        (
            "\ufeff".encode().decode("latin-1") + "[poses.a]\nr_knee = '\xa5'\n",
            r"line 2, character 11: byte 0xA5 is not UTF-8",
        ),
    ],
)
def test_bad_pose_files(tmp_path, smap, text: str, match: str) -> None:
    path = tmp_path / "p.toml"
    path.write_bytes(text.encode("latin-1"))
    with pytest.raises(PoseFileError, match=match):
        load_poses(path, smap)


def test_calibrate_measures_zeros_and_signs(capsys, emulator, tmp_path, monkeypatch, desc) -> None:
    out = tmp_path / "servos.toml"
    zero = {7: 361, 13: 512, 9: 512}  # r_hip_yaw 3 ticks off in the zero pose
    monkeypatch.setattr(sys, "stdin", Hands(emulator, [
        ("", zero),
        ("", {13: 470}),  # r_knee bent forward by hand: its tick falls (the file's sign -1)
        ("", {9: 560}),  # r_hip_roll: tick rises (the file's sign +1)
        ("", {7: 361 + 5}),  # r_hip_yaw moved too little
        ("", {7: 361 + 60}),  # then enough: tick rises, the file says sign -1
    ]))  # fmt: skip
    rc = main(["robot", "calibrate", "--port", emulator.port, "--out", str(out),
               "--joints", "r_knee,r_hip_roll,r_hip_yaw"])  # fmt: skip
    text = capsys.readouterr().out
    assert rc == 0 and "moved 5 ticks, less than 34" in text
    lines = {
        line.split(" = ", 1)[0]: line for line in out.read_text().splitlines() if " = {" in line
    }
    assert lines["r_knee"].startswith("r_knee = { id = 13, zero = 512, sign = -1 }  # file")
    assert lines["r_hip_roll"].startswith("r_hip_roll = { id = 9, zero = 512, sign = 1 }")
    assert re.match(r"r_hip_yaw = \{ id = 7, zero = 361, sign = 1 \}  # r_hip_yaw differs: "
                    r"zero \+3 ticks .*sign reversed", lines["r_hip_yaw"])  # fmt: skip
    assert all(emulator.table(i)[p.ADDR_TORQUE_ENABLE] == 0 for i in range(1, 19))


def test_the_positive_direction_is_described_from_the_joint_table(desc) -> None:
    assert positive_motion(desc, "r_knee") == "the toe of foot 'right' moves backward"
    assert positive_motion(desc, "r_hip_pitch") == "the toe of foot 'right' moves backward"
    assert positive_motion(desc, "l_hip_roll").endswith("moves to the robot's left")
    assert positive_motion(desc, "r_hip_yaw").startswith("the toe of foot 'right' moves")


def test_the_mtn_fixture_imports_and_its_pages_play(capsys, emulator, tmp_path, smap) -> None:
    mf = load_mtn(FIXTURE)  # BOM, type=motion, version=1.01 and two trailing checksum bytes
    assert [(p.number, p.name, len(p.steps), p.next) for p in mf.pages.values()] == [
        (1, "stand", 1, 2), (2, "bow", 3, 0), (3, "", 0, 0)]  # fmt: skip
    assert [p.number for p in page_sequence(mf, 1, chain=True)] == [1, 2]
    for page in ("stand", "bow"):
        csv_path = tmp_path / f"{page}.csv"
        rc = main(["robot", "mtn", "import", str(FIXTURE), "--page", page, "--out", str(csv_path)])
        assert rc == 0, capsys.readouterr().err
        emulator.reset()
        rc = main(["robot", "play", str(csv_path), "--port", emulator.port,
                   "--log", str(tmp_path / f"{page}_log.csv")])  # fmt: skip
        out, err = capsys.readouterr()
        assert rc == 0, err
    bow = mf.pages[2].steps[1].positions  # the second step's ticks reach the servos exactly
    for servo_id in (11, 12, 13, 14, 15, 16):
        goals = [r.goal for r in emulator.goal_records() if r.servo_id == servo_id]
        assert bow[servo_id] in goals and goals[-1] == mf.pages[2].steps[2].positions[servo_id]
    traj = load_joint_trajectory(tmp_path / "bow.csv", smap.joint_names)
    assert traj.duration == pytest.approx(0.496 + 0.2 + 0.496)  # step, pause, step


def test_an_exported_trajectory_imports_back(
    capsys, tmp_path, write_trajectory, desc, smap
) -> None:
    src = write_trajectory(duration=1.0, rate=50.0)
    mtn, back = tmp_path / "out.mtn", tmp_path / "back.csv"
    assert main(["robot", "mtn", "export", str(src), "--out", str(mtn), "--step-time", "0.2"]) == 0
    assert mtn.read_bytes().startswith(b"\xef\xbb\xbftype=motion\nversion=1.01\n")
    assert (
        main(["robot", "mtn", "import", str(mtn), "--page", "1", "--chain", "--out", str(back)])
        == 0
    )
    capsys.readouterr()
    a = load_joint_trajectory(src, desc.joint_names)
    b = load_joint_trajectory(back, desc.joint_names)
    for t in np.arange(0.0, 1.0001, 0.2):  # the keyframes, within half a tick
        qa = np.array([np.interp(t, a.t, a.q[:, c]) for c in smap.columns])
        qb = np.array([np.interp(t, b.t, b.q[:, c]) for c in smap.columns])
        assert np.max(np.abs(qa - qb)) <= smap.resolution / 2 + 1e-6


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda s: s.replace("type=motion", "type=task"), r"type: 'task'; valid: 'motion'"),
        (lambda s: s.replace("page_end", "", 1), r"line \d+: page_begin inside a page"),
        (
            lambda s: s.replace(" 0.000 0.496", " 0.000 5.000", 1),
            r"step time: '5.000'; valid: 0\.072",
        ),
        (
            lambda s: s.replace(" 0.000 0.496", " 0.000", 1),
            r"step: valid: 26 positions, PAUSE, TIME",
        ),
        (lambda s: s.replace("play_param=2 0 1 1.0 32", "play_param=2 0"), r"play_param: valid"),
        (lambda s: s.replace("enable=0 1", "enable=1 1"), r"enable: IDs \[0\] are enabled but not"),
        (lambda s: s.replace("name=bow", "nom=bow"), r"'nom': unknown key in a page"),
        (lambda s: s.replace("step=512 512 512", "step=512 512 5x2", 1), r"step position: valid"),
        # issue 23: a Unicode digit is a digit to str.isdigit(), not to int()
        (
            lambda s: s.replace("step=512 512 512", "step=512 512 51\u00b2", 1),
            r"step position: valid",
        ),
        (lambda s: s.replace("play_param=2 0 1", "play_param=\u00b2 0 1", 1), r"play_param: valid"),
        # 255 repeats at Speed Rate 0.01: refused from the page list before rows are made
        (
            lambda s: s.replace("play_param=0 1 1 1.0 32", "play_param=0 1 255 0.01 32", 1),
            r"the pages play .* rows at 100 Hz, above the cap of 200000 rows",
        ),
    ],
)
def test_bad_motion_files(capsys, tmp_path, edit, match) -> None:
    data = FIXTURE.read_bytes()
    text = edit(data[3:-2].decode())
    bad = tmp_path / "bad.mtn"
    bad.write_bytes(data[:3] + text.encode() + data[-2:])
    rc = main(["robot", "mtn", "import", str(bad), "--page", "2", "--out", str(tmp_path / "o.csv")])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and re.search(match, err), err
    assert not (tmp_path / "o.csv").exists()


def test_a_motion_file_of_random_bytes_is_one_error(tmp_path, hw_rng) -> None:
    for k in range(20):
        path = tmp_path / f"r{k}.mtn"
        path.write_bytes(bytes(hw_rng.integers(0, 256, size=int(hw_rng.integers(0, 300)))))
        with pytest.raises(MotionFileError):
            load_mtn(path)


def test_holding_never_commands_a_joint_outside_its_limits(capsys, emulator, monkeypatch, smap,
                                                           tmp_path) -> None:  # fmt: skip
    knee = smap.by_id(13)
    beyond = int(smap.to_ticks(np.array([[0, 0, 0, -0.3] + [0] * 14]))[0, 3])  # r_knee -0.3 rad
    monkeypatch.setattr(sys, "stdin", Hands(emulator, [("free all", {13: beyond}), ("hold", {})]))
    assert (
        main(["robot", "teach", "--port", emulator.port, "--poses", str(tmp_path / "p.toml")]) == 0
    )
    capsys.readouterr()
    goals = [r.goal for r in emulator.goal_records() if r.servo_id == 13]
    assert goals and all(knee.lower <= smap.angle(13, g) <= knee.upper for g in goals)


def test_teach_runs_the_health_check_first(capsys, emulator, monkeypatch, tmp_path) -> None:
    emulator.set(9, "cw_angle_limit", 0)
    emulator.set(9, "ccw_angle_limit", 0)  # wheel mode: holding it would spin it
    monkeypatch.setattr(sys, "stdin", Hands(emulator, [("hold", {})]))
    rc = main(["robot", "teach", "--port", emulator.port, "--poses", str(tmp_path / "p.toml")])
    err = capsys.readouterr().err
    assert rc == 1 and "servo ID 9 (r_hip_roll): CW/CCW Angle Limit (6/8) are 0/0: wheel" in err
    assert set(emulator.status()["packets"]) == {"READ"}


@pytest.mark.parametrize("value", ["nan", "inf", "=-inf"])
def test_export_refuses_a_step_time_that_is_not_a_number(capsys, tmp_path, value) -> None:
    src = tmp_path / "traj.csv"
    assert main(["robot", "mtn", "import", str(FIXTURE), "--page", "2", "--out", str(src)]) == 0
    capsys.readouterr()
    out = tmp_path / "o.mtn"
    step = ["--step-time" + value] if value.startswith("=") else ["--step-time", value]
    rc = main(["robot", "mtn", "export", str(src), *step, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "--step-time" in err, err
    assert "valid: 0.072 .. 2.04 s" in err and not out.exists()


def test_a_full_disk_leaves_no_temporary_file_and_says_so(capsys, tmp_path, monkeypatch) -> None:
    """The write fails midway (ENOSPC): one line, exit 1, no .tmp left, the old file kept."""
    import errno

    import stance.hardware.mtn as mtn

    out = tmp_path / "o.csv"
    assert main(["robot", "mtn", "import", str(FIXTURE), "--page", "2", "--out", str(out)]) == 0
    before = out.read_bytes()
    capsys.readouterr()

    def full(path, *args):
        Path(path).write_text("time,")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(mtn, "write_joint_trajectory", full)
    rc = main(["robot", "mtn", "import", str(FIXTURE), "--page", "2", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1 and "No space left on device" in err and len(err.strip().splitlines()) == 1
    assert out.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["o.csv"]
