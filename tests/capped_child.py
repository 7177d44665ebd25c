"""A stance command in a child process under a memory cap, and the child's own peak memory.

The budget tests (issue 10's blow-ups) show what a budget is for: the command exits 2 with
its message before anything large is allocated. They do not time it (issue 22: a loaded or
slower machine stretches any duration). Two memory facts show it instead:

* the child runs with its address space capped at :data:`ADDRESS_SPACE_CAP` (4 GiB), so a
  command that tried to allocate what it was asked for would die of a ``MemoryError``;
* the child's peak resident memory, read with ``os.wait4`` for that child alone, stays under
  :data:`PEAK_RSS_BOUND`. The imports (numpy, Pinocchio, MuJoCo, proxsuite) take 120-140 MiB
  (measured on a 2-core AMD EPYC, Python 3.11); the refused requests would need gigabytes to
  terabytes. 1 GiB is about 8x the imports (room for other BLAS builds and thread counts) and
  a quarter of the cap.
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

ADDRESS_SPACE_CAP = 4 << 30  # [bytes]
PEAK_RSS_BOUND = 1 << 30  # [bytes]
HANG_GUARD_S = 300.0  # a hung child is killed after this; never reached by a working command


@dataclass(frozen=True)
class Capped:
    returncode: int
    stdout: str
    stderr: str
    peak_rss: int  # [bytes] the child's own peak resident set


def _cap_address_space() -> None:  # in the child, before exec
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE_CAP, ADDRESS_SPACE_CAP))


def run_capped(argv: list[str], cwd: Path | None = None) -> Capped:
    """``python -m stance.cli *argv`` under the cap; its exit code, output and peak memory."""
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "stance.cli", *argv],
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=err,
            text=True,
            cwd=cwd,
            preexec_fn=_cap_address_space,
        )
        guard = threading.Timer(HANG_GUARD_S, lambda: os.kill(proc.pid, signal.SIGKILL))
        guard.start()
        try:
            _, status, usage = os.wait4(proc.pid, 0)  # this child's rusage, no other's
        finally:
            guard.cancel()
        proc.returncode = os.waitstatus_to_exitcode(status)  # reaped here, not by Popen
        out.seek(0)
        err.seek(0)
        # ru_maxrss is in KiB on Linux
        return Capped(proc.returncode, out.read(), err.read(), usage.ru_maxrss * 1024)
