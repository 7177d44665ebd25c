"""The servo settings a motion was planned with (issue 25): a joint trajectory's ``# servo_bus:``
line (what ``stance walk`` writes: the compliance its feedforward assumes) is read by the
total reader, refused in one line when wrong, and written to every servo by ``robot play``
before torque on, read back (:mod:`stance.hardware.servo_settings`)."""

from __future__ import annotations

import pytest

from stance.cli import main
from stance.errors import TrajectoryFileError
from stance.hardware.trajectory_file import load_joint_trajectory, servo_line


def _with_line(path, line: str):
    text = path.read_text()
    path.write_text(line + "\n" + text)
    return path


def test_the_servo_line_is_read_and_its_errors_are_one_line(write_trajectory, desc):
    path = _with_line(write_trajectory(), servo_line({"compliance_slope": 16, "punch": 40}))
    traj = load_joint_trajectory(path, desc.joint_names)
    assert traj.servo_bus == {"compliance_slope": 16, "punch": 40}
    assert (
        load_joint_trajectory(write_trajectory(name="plain.csv"), desc.joint_names).servo_bus
        is None
    )
    for bad, what in (
        ("# servo_bus: compliance_slope = 255", "compliance_slope = '255'"),
        ("# servo_bus: slope = 16", "'slope = 16'"),
        ("# servo_bus: punch = -1", "punch = '-1'"),
        ("# servo_bus: punch = 32, punch = 33", "'punch = 33'"),
    ):
        p = _with_line(write_trajectory(name="bad.csv"), bad)
        with pytest.raises(TrajectoryFileError, match="line 1: servo_bus: ") as exc:
            load_joint_trajectory(p, desc.joint_names)
        assert what in str(exc.value) and "\n" not in str(exc.value)
        assert "valid: compliance_margin 0..255, compliance_slope 0..254, punch 0..1023" in str(
            exc.value
        )


def test_play_writes_the_files_settings_to_every_servo_before_torque_on(
    emulator, write_trajectory, smap, tmp_path, capsys
):
    """Margin and slope CW and CCW (26..29), punch (48): the emulator's tables after the
    play hold them; the dry run only says it would."""
    settings = {"compliance_margin": 2, "compliance_slope": 16, "punch": 40}
    path = _with_line(write_trajectory(), servo_line(settings))
    for sid in smap.ids:
        assert emulator.table(sid)[28] == 32  # factory slope before
    assert main(["robot", "play", str(path), "--port", emulator.port, "--dry-run"]) == 0
    assert "servo settings of the file (would write" in capsys.readouterr().out
    assert emulator.table(smap.ids[0])[28] == 32
    log = tmp_path / "play.csv"
    assert main(["robot", "play", str(path), "--port", emulator.port, "--log", str(log)]) == 0
    out = capsys.readouterr().out
    assert "servo settings of the file (written, all servos): compliance margin 2, " in out
    for sid in smap.ids:
        table = emulator.table(sid)
        assert table[26:30] == [2, 2, 16, 16], sid
        assert table[48] + 256 * table[49] == 40, sid
