"""Issue 23, outputs that destroy: every file a robot command writes (the play and goto logs
and their summaries, ``mtn import`` / ``export``, ``calibrate``) goes through the rules of
``stance.outputs``. An existing file is replaced only when stance wrote it or with
``--overwrite``, and never when it is the command's own input; a refusal is one line,
exit 2, before the port is opened, and every file that was there survives byte for byte."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from test_hw_inputs import one_line_error

from stance.cli import main

MTN = Path(__file__).parent / "data" / "two_pages.mtn"
GONE = "/dev/ttyUSB_gone"  # a refusal must come before the port is looked at


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _refused(capsys, tmp_path: Path, argv: list[str], *needles: str) -> None:
    before = snapshot(tmp_path)
    err = one_line_error(capsys, main(argv))
    for n in needles:
        assert n in err, err
    assert snapshot(tmp_path) == before  # nothing replaced, nothing left behind


def test_play_log_onto_a_users_file_is_refused(capsys, write_trajectory, tmp_path) -> None:
    traj = write_trajectory()
    notes = tmp_path / "notes.csv"
    notes.write_text("my notes\n")
    argv = ["robot", "play", str(traj), "--dry-run", "--log", str(notes)]
    _refused(capsys, tmp_path, argv, "--log", "not written by stance", "--overwrite")
    rc = main([*argv, "--overwrite"])  # said so: the check passes (a dry run writes nothing)
    assert rc == 0 and notes.read_text() == "my notes\n"


def test_play_log_onto_its_own_trajectory_is_refused_even_with_overwrite(
    capsys, write_trajectory, tmp_path
) -> None:
    traj = write_trajectory()
    for extra in ([], ["--overwrite"]):
        argv = ["robot", "play", str(traj), "--port", GONE, "--log", str(traj), *extra]
        _refused(capsys, tmp_path, argv, "is this command's input", "never replaced")


def test_play_log_whose_summary_would_replace_a_users_json(
    capsys, write_trajectory, tmp_path
) -> None:
    traj = write_trajectory()
    (tmp_path / "run.json").write_text('{"mine": true}\n')
    argv = ["robot", "play", str(traj), "--port", GONE, "--log", str(tmp_path / "run.csv")]
    _refused(capsys, tmp_path, argv, "run.json", "not written by stance")


def test_a_previous_play_log_is_replaced(capsys, emulator, write_trajectory, tmp_path) -> None:
    """What stance wrote (a log and its summary) it may replace without being asked."""
    traj, log = write_trajectory(), tmp_path / "log.csv"
    argv = ["robot", "play", str(traj), "--port", emulator.port, "--log", str(log)]
    assert main(argv) == 0, capsys.readouterr().err
    first = log.read_bytes()
    assert main(argv) == 0, capsys.readouterr().err
    assert log.read_bytes() != first and log.with_suffix(".json").is_file()


def test_mtn_import_onto_its_input_or_a_users_csv(capsys, tmp_path) -> None:
    mtn = tmp_path / "motion.mtn"
    shutil.copy(MTN, mtn)
    base = ["robot", "mtn", "import", str(mtn), "--page", "1", "--out"]
    for extra in ([], ["--overwrite"]):
        _refused(capsys, tmp_path, [*base, str(mtn), *extra], "is this command's input")
    thesis = tmp_path / "thesis.csv"
    thesis.write_text("chapter,pages\n1,30\n")
    _refused(capsys, tmp_path, [*base, str(thesis)], "not written by stance", "--overwrite")
    # a trajectory stance imported is its own; --overwrite replaces the user's file
    ours = tmp_path / "page1.csv"
    assert main([*base, str(ours)]) == 0 and main([*base, str(ours)]) == 0
    assert main([*base, str(thesis), "--overwrite"]) == 0
    assert thesis.read_bytes() == ours.read_bytes()
    capsys.readouterr()


def test_mtn_export_onto_its_input_or_a_motion_file(capsys, write_trajectory, tmp_path) -> None:
    traj = write_trajectory()
    base = ["robot", "mtn", "export", str(traj), "--out"]
    for extra in ([], ["--overwrite"]):
        _refused(capsys, tmp_path, [*base, str(traj), *extra], "is this command's input")
    roboplus = tmp_path / "walk.mtn"  # a user's RoboPlus file: never replaced unasked
    shutil.copy(MTN, roboplus)
    _refused(capsys, tmp_path, [*base, str(roboplus)], "not written by stance", "--overwrite")
    assert main([*base, str(roboplus), "--overwrite"]) == 0
    assert roboplus.read_bytes() != MTN.read_bytes()
    capsys.readouterr()


@pytest.mark.parametrize("mine", ["[servos]\nr_knee = { zero = 500 }\n", "# notes\n"])
def test_calibrate_out_onto_a_users_file(capsys, tmp_path, mine) -> None:
    out = tmp_path / "fragment.toml"
    out.write_text(mine)
    argv = ["robot", "calibrate", "--port", GONE, "--out", str(out)]
    _refused(capsys, tmp_path, argv, "--out", "not written by stance", "--overwrite")
