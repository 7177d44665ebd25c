"""Signals (issue 10): SIGTERM and SIGHUP clean up exactly like Ctrl-C, and what a SIGKILL
leaves behind is removed by the next run into the same place.

Each case starts ``stance simulate`` in a subprocess, waits until it is simulating (its
progress line) or writing (its temporary folder exists), sends the signal, and checks
the exit code, the one line, and the output place: the previous run byte for byte, no
half-written run, no temporary folder.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from input_cases import assert_refused

PY_LOOP = ["--step", "python"]  # the Python loop reports progress; a long enough run


def _start(out: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "stance.cli", "simulate", "--out", str(out), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=out.parent,
    )


def _wait_for_line(p: subprocess.Popen[str], text: str, timeout: float = 60) -> list[str]:
    """Read stderr until a line contains ``text``; the lines read so far."""
    assert p.stderr is not None
    lines = []
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        line = p.stderr.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    p.kill()
    raise AssertionError(f"never saw {text!r}: {lines}")


def _wait_for_handlers(p: subprocess.Popen[str], timeout: float = 60) -> None:
    """Wait until the child catches SIGTERM (the command line's handlers are in: SIGTERM's bit
    in ``SigCgt`` of /proc/PID/status, Linux). Before that the interpreter is still starting,
    and a signal there meets Python's defaults, not stance: on a loaded machine a fixed
    0.1-0.2 s after the start is often that early. Without /proc: 0.2 s."""
    status = Path(f"/proc/{p.pid}/status")
    if not status.exists():
        time.sleep(0.2)
        return
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        caught = [ln for ln in status.read_text().splitlines() if ln.startswith("SigCgt:")]
        if caught and int(caught[0].split()[1], 16) >> (signal.SIGTERM - 1) & 1:
            return
        assert p.poll() is None, "the command ended before it caught any signal"
        time.sleep(0.001)
    raise AssertionError("the command line's signal handlers never came in")


def _wait_for_temp(p: subprocess.Popen[str], parent: Path, name: str, timeout: float = 60):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        temps = list(parent.glob(f".{name}.tmp-{p.pid}-*"))
        if temps:
            return temps[0]
        assert p.poll() is None, "it ended before writing"
        time.sleep(0.002)
    p.kill()
    raise AssertionError("no temporary folder appeared")


def snapshot(root: Path) -> dict[str, bytes]:
    return {str(f.relative_to(root)): f.read_bytes() for f in root.rglob("*") if f.is_file()}


def _siblings(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir())


@pytest.mark.parametrize(
    "sig, code",
    [(signal.SIGTERM, 143), (signal.SIGHUP, 129), (signal.SIGINT, 130)],
    ids=["SIGTERM", "SIGHUP", "SIGINT"],
)
def test_a_signal_while_simulating_leaves_nothing(sig, code, tmp_path):
    out = tmp_path / "run"
    p = _start(out, *PY_LOOP, "--no-figures", "--duration", "5", "--tf", "5")
    _wait_for_line(p, "simulating")
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert_refused(p.returncode, err, code, "terminated" if code != 130 else "interrupted")
    assert _siblings(tmp_path) == []  # no run, no temporary folder


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_a_signal_while_writing_keeps_the_previous_run(sig, code, tmp_path):
    """The temporary folder exists (figures are being drawn) when the signal comes: it is
    removed, and the previous run at --out is untouched."""
    out = tmp_path / "run"
    quick = ["--duration", "0.1", "--tf", "0.1", "--quiet"]
    first = subprocess.run(  # the previous run (without figures: quicker)
        [sys.executable, "-m", "stance.cli", "simulate", "--out", str(out), *quick, "--no-figures"],
        capture_output=True,
        text=True,
    )
    assert first.returncode in (0, 1), first.stderr
    before = snapshot(out)
    # a full second with figures: the animation alone keeps the temporary folder there for
    # seconds, so the signal lands while it is being written even on a busy machine
    p = _start(out, "--duration", "1.0", "--tf", "1.0", "--quiet")
    _wait_for_temp(p, tmp_path, "run")
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert_refused(p.returncode, err, code, signal.Signals(sig).name)
    assert snapshot(out) == before
    assert _siblings(tmp_path) == ["run"]


def test_the_next_run_removes_what_a_sigkill_left(tmp_path):
    out = tmp_path / "run"
    p = _start(out, "--duration", "0.1", "--tf", "0.1", "--quiet")
    temp = _wait_for_temp(p, tmp_path, "run")
    while not (temp / "log.npz").exists():  # killed mid-write (an empty one would go too)
        assert p.poll() is None
        time.sleep(0.002)
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=60)
    assert temp.is_dir() and (temp / ".stance-run").is_file()  # SIGKILL cannot clean up
    r = subprocess.run(
        [sys.executable, "-m", "stance.cli", "simulate", "--out", str(out), "--quiet"]
        + ["--no-figures", "--duration", "0.05", "--tf", "0.05"],
        capture_output=True,
        text=True,
    )
    assert r.returncode in (0, 1), r.stderr
    assert _siblings(tmp_path) == ["run"] and (out / "summary.json").is_file()


def test_handlers_are_restored_after_a_command():
    from stance.cli import main

    before = signal.getsignal(signal.SIGTERM)
    assert main(["model", "show"]) == 0
    assert signal.getsignal(signal.SIGTERM) is before
    assert os.getpid() > 0


@pytest.mark.parametrize("library", ["replaces", "swallows"])
def test_a_signal_a_library_mishandles_still_leaves_nothing(library, tmp_path, capsys, monkeypatch):
    """numpy closing a half-written .npz turns the signal's exception into a ValueError (seen
    with SIGTERM during log.npz); other code may swallow it. Either way: the signal's exit
    code, one line, no run, no temporary folder."""
    import numpy as np

    import stance.sim_cli as sim_cli
    from stance.cli import main

    def rows(log, every):
        try:
            os.kill(os.getpid(), signal.SIGTERM)  # the handler raises Terminated here
            time.sleep(5)
        except BaseException:
            if library == "replaces":
                raise ValueError("Can't close the ZIP file") from None
        return ["time"], np.zeros((1, 1))

    monkeypatch.setattr(sim_cli, "joint_trajectory_rows", rows)
    out = tmp_path / "run"
    argv = ["simulate", "--quiet", "--no-figures", "--duration", "0.02", "--tf", "0.02"]
    rc = main([*argv, "--out", str(out)])
    assert_refused(rc, capsys.readouterr().err, 143, "terminated by SIGTERM")
    assert _siblings(tmp_path) == []
    # the signal ended that command and nothing after it: a process that goes on to write
    # an output (a test session's next test did) is not stopped by a stale note of it
    from stance.errors import pending_signal, raise_if_signalled

    assert pending_signal() is None
    raise_if_signalled()


def test_a_signal_another_thread_takes_while_the_folder_is_made_leaves_nothing(
    tmp_path, capsys, monkeypatch
):
    """The kernel gives a process's signal to any thread that does not block it (OpenBLAS's
    workers, here a helper's) and Python runs the handler in the main thread at once, mask
    or no mask: seen as a temporary folder left behind when SIGTERM came as it was made.
    The signal comes from another thread just after the folder exists, before it is noted:
    the hold defers it, and the run is cleaned up (exit 143, nothing left)."""
    import tempfile
    import threading

    from stance.cli import main

    go, sent = threading.Event(), threading.Event()

    def sender() -> None:
        go.wait(60)
        os.kill(os.getpid(), signal.SIGTERM)
        sent.set()

    real_mkdtemp = tempfile.mkdtemp

    def mkdtemp(*args, **kwargs):
        made = real_mkdtemp(*args, **kwargs)
        go.set()
        assert sent.wait(60)
        from stance.errors import pending_signal

        deadline = time.monotonic() + 60
        while pending_signal() is None:  # the handler runs in this thread, here
            assert time.monotonic() < deadline, "the signal's handler never ran"
            time.sleep(0.001)
        return made

    thread = threading.Thread(target=sender, daemon=True)
    thread.start()
    monkeypatch.setattr(tempfile, "mkdtemp", mkdtemp)
    out = tmp_path / "run"
    argv = ["simulate", "--quiet", "--no-figures", "--duration", "0.02", "--tf", "0.02"]
    rc = main([*argv, "--out", str(out)])
    thread.join(60)
    assert_refused(rc, capsys.readouterr().err, 143, "terminated by SIGTERM")
    assert _siblings(tmp_path) == []


@pytest.mark.parametrize("delay", [0.0, 0.05, 0.1])
def test_ctrl_c_while_the_command_line_is_imported_is_one_line(delay, tmp_path):
    """Ctrl-C 0-0.1 s after the command line's handlers are in (the subcommands' modules
    are being imported, 0.3-1 s, before the command's own handlers): ``stance:
    interrupted``, exit 130, nothing written. Late for a fast machine's imports, the
    signal meets the run itself: the same answer. (Later, 0.3-0.4 s in on a 2-core EPYC,
    about 1 try in 10 prints the line but exits by SIGINT, -2: a known bug of its own.)"""
    out = tmp_path / "run"
    p = subprocess.Popen(
        [sys.executable, "-m", "stance.cli", "simulate", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # as a terminal's
    )
    _wait_for_handlers(p)
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert (p.returncode, err) == (130, "stance: interrupted\n")
    assert _siblings(tmp_path) == []


def test_ctrl_c_while_the_parser_is_built_is_one_line(monkeypatch, capsys):
    import stance.cli as cli

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "build_parser", interrupted)
    assert cli.main(["simulate"]) == 130
    assert capsys.readouterr().err == "stance: interrupted\n"


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_a_signal_while_the_command_line_is_imported_is_one_line(sig, code, tmp_path):
    p = subprocess.Popen(
        [sys.executable, "-m", "stance.cli", "simulate", "--out", str(tmp_path / "run")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    _wait_for_handlers(p)
    time.sleep(0.2)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert_refused(p.returncode, err, code, "terminated")
    assert _siblings(tmp_path) == []


def test_sigterm_while_view_builds_its_page_leaves_no_part_of_it(tmp_path):
    """SIGTERM right after ``building the page``: the command ends with 143 and no page, or
    (a fast machine's page already written) the whole page; never a part, never a
    temporary file."""
    run = tmp_path / "run"
    assert subprocess.run(
        [sys.executable, "-m", "stance.cli", "simulate", "--out", str(run), "--no-figures",
         "--quiet", "--duration", "0.3"], capture_output=True,
    ).returncode == 0  # fmt: skip
    page = tmp_path / "page.html"
    p = subprocess.Popen(
        [sys.executable, "-m", "stance.cli", "view", str(run), "--html", str(page)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    _wait_for_line(p, "building the page")
    p.send_signal(signal.SIGTERM)
    p.communicate(timeout=60)
    assert sorted(_siblings(tmp_path)) in (["run"], ["page.html", "run"])
    if p.returncode == 143:
        assert not page.exists()
    else:
        assert page.read_text().rstrip().endswith("</html>")
