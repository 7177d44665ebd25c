"""Outputs never destroy (issue 10): what stance did not write is never deleted, moved or
replaced; run folders and files are swapped in atomically (``stance.outputs``).

The refusal table runs each command in a scratch folder (the cwd) and checks the exit
code, the one line naming the flag, and that every file that was there survives byte for
byte. The positive cases show what may be replaced, and how.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from input_cases import assert_refused
from stance import output_files, outputs
from stance.cli import main
from stance.errors import OutputError, OutputWriteError

QUICK = ["--duration", "0.02", "--tf", "0.02", "--dx", "0", "--dy", "0", "--dz", "0"]
SIM = ["simulate", "--quiet", "--no-figures", *QUICK]
SWEEP = ["sweep", "--quiet", "--dx", "0", "--dy", "0", "--tf", "0.02"]
WALK = ["walk", "--quiet", "--no-figures", "--steps", "2"]


def snapshot(root: Path) -> dict[str, bytes]:
    """Every regular file under ``root`` (or ``root`` itself) -> its bytes."""
    if root.is_file():
        return {"": root.read_bytes()}
    out = {}
    for dirpath, _, files in os.walk(root):
        for f in files:
            p = Path(dirpath) / f
            if p.is_file():
                out[str(p.relative_to(root))] = p.read_bytes()
    return out


def _foreign(t: Path) -> Path:
    d = t / "mydata"
    d.mkdir()
    (d / "notes.txt").write_text("keep\n")
    (d / "sub").mkdir()
    (d / "sub" / "data.bin").write_bytes(bytes(range(256)))
    return d


def _file(t: Path) -> Path:
    p = t / "result"
    p.write_text("precious\n")
    return p


def _fifo(t: Path) -> Path:
    p = t / "pipe"
    os.mkfifo(p)
    return p


def _run_with_notes(t: Path) -> Path:
    """A previous stance run into which the user put a file of their own."""
    d = t / "run"
    assert main([*SIM, "--out", str(d)]) in (0, 1)
    (d / "notes.txt").write_text("my notes\n")
    return d


def _marker_run(kind: str) -> Callable[[Path], Path]:
    def make(t: Path) -> Path:
        d = t / f"{kind}-run"
        d.mkdir()
        (d / "a.csv").write_text("x\n")
        (d / outputs.MARKER).write_text(
            json.dumps({"stance": "run", "kind": kind, "files": ["a.csv"]})
        )
        return d

    return make


def _home(t: Path) -> Path:
    home = t / "home"
    home.mkdir()
    (home / ".bashrc").write_text("# mine\n")
    os.environ["HOME"] = str(home)  # restored by the test's monkeypatch
    return home


def _socket(t: Path) -> Path:
    p = t / "sock"
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(p))
    return p


def _dangling(t: Path) -> Path:
    p = t / "link"
    p.symlink_to(t / "nowhere")
    return p


def _below_file(t: Path) -> Path:
    _file(t)
    return t / "result" / "x"


def _notes_in_cwd(t: Path) -> Path:
    (t / "notes.txt").write_text("keep\n")
    return t


# (id, command, make the target -> path, path given as text or None, exit code, named)
CASES = [
    ("sim-out-dot", SIM, _notes_in_cwd, ".", 2, ["--out .", "the current folder"]),
    ("sim-out-empty", SIM, _notes_in_cwd, "", 2, ["--out", "the current folder"]),
    ("sim-out-parent", SIM, _notes_in_cwd, "..", 2, ["above the current folder"]),
    ("sim-out-root", SIM, _notes_in_cwd, "/", 2, ["--out /", "the root folder"]),
    ("sim-out-home", SIM, _home, None, 2, ["your home folder"]),
    ("sim-out-foreign", SIM, _foreign, None, 2, ["not a stance run", "notes.txt"]),
    ("sim-out-foreign-overwrite", [*SIM, "--overwrite"], _foreign, None, 2,
     ["replaces only previous stance runs"]),
    ("sim-out-file", SIM, _file, None, 2, ["is a file, not a folder"]),
    ("sim-out-dev-null", SIM, lambda t: Path("/dev/null"), None, 2, ["is a device"]),
    ("sim-out-fifo", SIM, _fifo, None, 2, ["FIFO"]),
    ("sim-out-socket", SIM, _socket, None, 2, ["socket"]),
    ("sim-out-user-file-in-run", SIM, _run_with_notes, None, 2,
     ["files stance did not write", "notes.txt"]),
    ("sim-out-user-file-in-run-overwrite", [*SIM, "--overwrite"], _run_with_notes, None, 2,
     ["files stance did not write"]),
    ("sim-out-sweep-run", SIM, _marker_run("sweep"), None, 2,
     ["previous `stance sweep` run", "--overwrite"]),
    # issue 23: a walk and a simulation are runs of different commands (both were 'simulate')
    ("sim-out-walk-run", SIM, _marker_run("walk"), None, 2,
     ["previous `stance walk` run", "--overwrite"]),
    ("walk-out-simulate-run", WALK, _marker_run("simulate"), None, 2,
     ["previous `stance simulate` run", "--overwrite"]),
    ("sim-out-dangling-link", SIM, _dangling, None, 2, ["symbolic link to a missing place"]),
    ("sim-out-below-a-file", SIM, _below_file, None, 2, ["is a file, not a folder"]),
    ("sweep-out-foreign", SWEEP, _foreign, None, 2, ["not a stance run"]),
    ("sweep-out-file", SWEEP, _file, None, 2, ["is a file"]),
    ("sweep-out-dot", SWEEP, _notes_in_cwd, ".", 2, ["the current folder"]),
    ("sweep-out-simulate-run", SWEEP, _marker_run("simulate"), None, 2, ["--overwrite"]),
    ("compare-out-dot", ["compare", "RUN"], _notes_in_cwd, ".", 2, ["the current folder"]),
    ("compare-out-foreign", ["compare", "RUN"], _foreign, None, 2, ["not a stance run"]),
    ("compare-out-fifo", ["compare", "RUN"], _fifo, None, 2, ["FIFO"]),
]  # fmt: skip

EXPORT = ["model", "export", "--format", "urdf"]
FILES = [
    ("export-o-folder", EXPORT, _foreign, 2, ["is a folder"]),
    ("export-o-dev-null", EXPORT, lambda t: Path("/dev/null"), 2, ["is a device"]),
    ("export-o-dev-full", EXPORT, lambda t: Path("/dev/full"), 2, ["is a device"]),
    ("export-o-fifo", EXPORT, _fifo, 2, ["FIFO"]),
    ("export-o-socket", EXPORT, _socket, 2, ["socket"]),
    ("export-o-foreign-file", EXPORT, _file, 2, ["not written by stance", "--overwrite"]),
    ("export-o-missing-folder", EXPORT, lambda t: t / "no" / "x.urdf", 2, ["does not exist"]),
    ("export-o-below-a-file", EXPORT, _below_file, 2, ["is a file, not a folder"]),
    ("export-o-dangling-link", EXPORT, _dangling, 2, ["symbolic link"]),
    ("export-mjcf-o-foreign", ["model", "export", "--format", "mjcf"], _file, 2,
     ["--overwrite"]),
]  # fmt: skip


def _argv(command: list[str], tmp_path: Path) -> list[str]:
    if command[:1] == ["compare"]:
        run = tmp_path / "the-run"
        assert main([*SIM, "--out", str(run)]) in (0, 1)
        return ["compare", str(run)]
    return command


@pytest.mark.parametrize(
    "command, make, given, code, needles",
    [c[1:] for c in CASES],
    ids=[c[0] for c in CASES],
)
def test_refused_output_folder(command, make, given, code, needles, tmp_path, capsys, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setenv("HOME", os.environ.get("HOME", "/root"))
    argv = _argv(command, tmp_path)
    target = make(work)
    before = {p: snapshot(p) for p in (target, work) if not p.is_char_device()}
    capsys.readouterr()
    rc = main([*argv, "--out", str(target) if given is None else given])
    assert_refused(rc, capsys.readouterr().err, code, *needles)
    for p, files in before.items():  # every file that was there, byte for byte
        assert snapshot(p) == files, p
    hidden = [p.name for p in work.rglob(".*") if ".tmp-" in p.name or ".old-" in p.name]
    assert hidden == []


@pytest.mark.parametrize(
    "command, make, code, needles", [c[1:] for c in FILES], ids=[c[0] for c in FILES]
)
def test_refused_output_file(command, make, code, needles, tmp_path, capsys):
    target = make(tmp_path)
    before = snapshot(tmp_path)
    rc = main([*command, "-o", str(target)])
    assert_refused(rc, capsys.readouterr().err, code, "-o", *needles)
    assert snapshot(tmp_path) == before
    if target == Path("/dev/full"):
        assert target.is_char_device()  # still the device, not a regular file


# ----------------------------------------------------------------------------- what may go


def test_a_run_replaces_a_previous_run_of_the_same_command(tmp_path, capsys):
    out = tmp_path / "run"
    assert main([*SIM, "--out", str(out)]) in (0, 1)
    first = json.loads((out / outputs.MARKER).read_text())
    assert first["kind"] == "simulate" and "summary.json" in first["files"]
    (out / "log.npz").write_bytes(b"changed")  # a file stance wrote may be replaced
    assert main([*SIM, "--out", str(out)]) in (0, 1)
    assert (out / "log.npz").read_bytes() != b"changed"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no temp, no old copy


def test_overwrite_replaces_a_run_of_another_command(tmp_path, capsys):
    out = _marker_run("sweep")(tmp_path)
    assert main([*SIM, "--out", str(out), "--overwrite"]) in (0, 1)
    assert json.loads((out / outputs.MARKER).read_text())["kind"] == "simulate"
    assert not (out / "a.csv").exists()


def test_an_empty_folder_and_a_legacy_run_are_used(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main([*SIM, "--out", str(empty)]) in (0, 1)
    legacy = tmp_path / "legacy"  # written before the marker existed
    legacy.mkdir()
    for name in ("summary.json", "log.npz", "views.png"):
        (legacy / name).write_text("old")
    assert main([*SIM, "--out", str(legacy)]) in (0, 1)
    assert (legacy / outputs.MARKER).is_file() and not (legacy / "views.png").exists()


def test_a_link_to_a_run_folder_is_kept(tmp_path, capsys):
    real = tmp_path / "real"
    assert main([*SIM, "--out", str(real)]) in (0, 1)
    link = tmp_path / "latest"
    link.symlink_to(real)
    assert main([*SIM, "--out", str(link)]) in (0, 1)
    assert link.is_symlink() and (link / "summary.json").is_file()


def test_a_failure_while_writing_leaves_the_previous_run(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    assert main([*SIM, "--out", str(out)]) in (0, 1)
    before = snapshot(out)
    import stance.sim_cli as sim_cli

    def disk_full(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(sim_cli, "joint_trajectory_rows", disk_full)
    rc = main([*SIM, "--out", str(out)])
    assert_refused(rc, capsys.readouterr().err, 1, "No space left", "nothing was replaced")
    assert snapshot(out) == before and sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_export_replaces_its_own_file_and_foreign_ones_only_with_overwrite(tmp_path, capsys):
    p = tmp_path / "robot.urdf"
    assert main(["model", "export", "--format", "urdf", "-o", str(p)]) == 0
    os.chmod(p, 0o640)
    assert main(["model", "export", "--format", "mjcf", "-o", str(p)]) == 0  # stance's own
    assert "<mujoco" in p.read_text() and (p.stat().st_mode & 0o777) == 0o640
    p.write_text("mine\n")
    assert main(["model", "export", "--format", "urdf", "-o", str(p)]) == 2
    assert p.read_text() == "mine\n"
    assert main(["model", "export", "--format", "urdf", "-o", str(p), "--overwrite"]) == 0
    assert p.read_text().startswith("<?xml")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["robot.urdf"]


def test_atomic_file_api(tmp_path):
    """The API the hardware play log uses: validation first, then an atomic write."""
    p = tmp_path / "log.csv"
    assert output_files.check_output_file(p, "--log") == p.resolve()
    with pytest.raises(OutputError, match="--log"):
        output_files.check_output_file(tmp_path, "--log")
    output_files.write_text(p, "a\n", "--log")
    with pytest.raises(OutputError, match="--overwrite"):
        output_files.write_text(p, "b\n", "--log")
    with pytest.raises(RuntimeError), output_files.atomic_file(p, "--log", overwrite=True) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert p.read_text() == "a\n" and sorted(x.name for x in tmp_path.iterdir()) == ["log.csv"]
    with pytest.raises(OutputWriteError), output_files.atomic_file(p, "--log", overwrite=True):
        raise OSError(5, "Input/output error")
    assert p.read_text() == "a\n"


# ----------------------------------------------------------------------------- stale temps


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _temp(
    parent: Path, name: str, pid: int, host: str | None = None, marker=True, tag="abc123"
) -> Path:
    d = parent / f".{name}.tmp-{pid}-{tag}"
    d.mkdir()
    (d / "log.npz").write_bytes(b"half")
    if marker:
        doc = {"stance": "run", "kind": "simulate", "files": [], "pid": pid}
        doc["host"] = host or socket.gethostname()
        (d / outputs.MARKER).write_text(json.dumps(doc))
    return d


def test_a_run_removes_temp_folders_left_by_a_killed_run(tmp_path, capsys):
    dead = _dead_pid()
    stale = _temp(tmp_path, "run", dead)
    stale_old = tmp_path / f".run.old-{dead}-xyz"
    stale_old.mkdir()
    alive = _temp(tmp_path, "run", os.getppid())  # a run still going
    foreign_host = _temp(
        tmp_path, "run", dead, host="elsewhere", tag="host"
    )  # a shared file system
    no_marker = _temp(tmp_path, "run", dead, marker=False, tag="nomark")
    other_name = _temp(tmp_path, "other", dead)
    assert main([*SIM, "--out", str(tmp_path / "run")]) in (0, 1)
    assert not stale.exists() and not stale_old.exists()
    for kept in (alive, foreign_host, no_marker, other_name):
        assert (kept / "log.npz").read_bytes() == b"half", kept


def test_the_robot_commands_small_files_are_written_atomically(tmp_path, monkeypatch):
    """The poses file, a calibration fragment and a play summary go through
    ``output_files.replacing``: a failed write (a full disk) is one line naming the flag,
    the previous file is kept, no temporary file is left; a temporary file a killed
    writer left is removed by the next."""
    from stance.hardware.poses import write_poses
    from stance.hardware.telemetry import write_json

    poses = tmp_path / "poses.toml"
    write_poses(poses, {"rest": {"r_knee": 0.5}}, "bioloid")
    before = poses.read_text()
    summary = tmp_path / "play.json"
    write_json(summary, {"rows": 1})
    stale = tmp_path / f".poses.toml.tmp-{_dead_pid()}-abc123"
    stale.write_text("half")

    def full(self, *args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Path, "write_text", full)
    with pytest.raises(OutputWriteError, match=r"--poses .*No space left on device"):
        write_poses(poses, {"rest": {"r_knee": 0.7}}, "bioloid")
    with pytest.raises(OutputWriteError, match=r"--log .*No space left on device"):
        write_json(summary, {"rows": 2})
    monkeypatch.undo()
    assert poses.read_text() == before and json.loads(summary.read_text()) == {"rows": 1}
    assert sorted(x.name for x in tmp_path.iterdir()) == ["play.json", "poses.toml"]
    assert (poses.stat().st_mode & 0o777) == 0o666 & ~_umask_now()


def _umask_now() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
