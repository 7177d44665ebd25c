"""Command-line values of the robot commands, checked before the port is opened.

Every check raises :class:`~stance.errors.OptionError` (exit 2) with one line
naming the flag, the value and what would be valid. The bounds that are
safety thresholds are documented in ``docs/hardware.md`` ("Thresholds"):

* ``RAMP_SPEED_CAP``: the ramp to the first row (and ``goto``) moves at most
  0.5 rad/s (29 deg/s, slow enough to catch a falling robot by hand) unless
  ``--force``; even then never above the servos' speed limit;
* ``MIN_RAMP_SPEED``: 0.05 rad/s, so that a ramp over the whole range stays
  under a minute (and its rows within the budget).
"""

from __future__ import annotations

import math
import os
import stat
import tempfile
from collections.abc import Sequence
from pathlib import Path

from stance.errors import OptionError
from stance.hardware import protocol as p
from stance.hardware.budget import MIN_RATE, max_rate
from stance.hardware.servo_map import ServoMap
from stance.output_files import Recognise, check_replace

RAMP_SPEED_CAP = 0.5  # [rad/s] without --force
MIN_RAMP_SPEED = 0.05  # [rad/s]
MAX_SPEED_SCALE = 100.0  # play at most 100 x faster than the file (the speed check decides)
MAX_REPLY_TIMEOUT_MS = 1000.0  # [ms]
MAX_LATE_MS = 10_000.0  # [ms]
MAX_IMPORT_DURATION = 600.0  # [s] an imported motion plays at most this long without --max-duration
MAX_IMPORT_DURATION_CAP = 86_400.0  # [s] --max-duration itself: at most a day


def number(
    value: float, flag: str, lo: float, hi: float, unit: str, lo_open: bool = False
) -> float:
    """``value`` finite and within ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``)."""
    ok = math.isfinite(value) and (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        left = "(" if lo_open else "["
        raise OptionError(f"{flag} {value:g}: valid: {left}{lo:g}, {hi:g}] {unit}".rstrip())
    return value


def check_baudrate(value: int, flag: str = "--baudrate") -> int:
    if value not in p.SDK_BAUDRATES:
        raise OptionError(
            f"{flag} {value}: not a rate the SDK can set (valid: "
            f"{', '.join(str(b) for b in p.SDK_BAUDRATES)}; the AX default is 1000000)"
        )
    return value


def check_reply_timeout_ms(value: float | None) -> float | None:
    if value is None:
        return None
    return number(value, "--reply-timeout-ms", 0.0, MAX_REPLY_TIMEOUT_MS, "ms", lo_open=True)


def check_rate(value: float | None, smap: ServoMap) -> float | None:
    """``None`` (the default: the bus's sustainable rate) or within ``[1 Hz, max_rate]``."""
    if value is None:
        return None
    top = math.floor(max_rate(smap))
    if math.isfinite(value) and value > top:
        raise OptionError(
            f"--rate {value:g}: above {top} Hz, the most the bus carries (one SYNC_WRITE of "
            f"goal and speed to {len(smap.channels)} servos at {smap.baudrate} bit/s takes "
            f"{1e3 / max_rate(smap):.2f} ms); valid: [{MIN_RATE:g}, {top}] Hz"
        )
    return number(value, "--rate", MIN_RATE, top, "Hz")


def check_motion_duration(seconds: float, cap: float | None, what: str) -> None:
    """A motion of ``seconds`` within ``--max-duration`` (default ``MAX_IMPORT_DURATION``)."""
    if cap is None:
        cap = MAX_IMPORT_DURATION
    else:
        number(cap, "--max-duration", 0.0, MAX_IMPORT_DURATION_CAP, "s", lo_open=True)
    if not seconds <= cap:
        raise OptionError(
            f"{what}: the pages play {seconds:.6g} s, above the {cap:g} s allowed "
            f"(--max-duration, default {MAX_IMPORT_DURATION:g} s: a RoboPlus motion lasts "
            f"seconds; valid: fewer pages or repeats, or --max-duration {math.ceil(seconds)} "
            "to import it anyway)"
        )


def check_speed_scale(value: float) -> float:
    return number(value, "--speed-scale", 0.0, MAX_SPEED_SCALE, "(1 = the file's speed)", True)


def check_ramp_speed(
    value: float, smap: ServoMap, force: bool, flag: str = "--ramp-speed"
) -> float:
    """At most ``RAMP_SPEED_CAP`` without ``--force``; never above the slowest joint's limit."""
    hard = float(min(smap.velocity))
    if math.isfinite(value) and value > RAMP_SPEED_CAP and not force:
        raise OptionError(
            f"{flag} {value:g}: above the {RAMP_SPEED_CAP:g} rad/s a ramp may move without "
            f"--force (valid: [{MIN_RAMP_SPEED:g}, {RAMP_SPEED_CAP:g}] rad/s; with --force up "
            f"to {hard:.2f} rad/s, the servos' speed limit)"
        )
    return number(value, flag, MIN_RAMP_SPEED, hard if force else RAMP_SPEED_CAP, "rad/s")


def check_max_late_ms(value: float) -> float:
    return number(value, "--max-late-ms", 0.0, MAX_LATE_MS, "ms", lo_open=True)


def check_output_file(
    path: str | Path,
    flag: str,
    *,
    overwrite: bool = False,
    recognise: Recognise | None = None,
    inputs: Sequence[str | Path] = (),
) -> Path:
    """A file stance may create or replace, by :mod:`stance.outputs`' rules: refuse folders,
    device nodes, FIFOs, missing or unwritable folders; an existing regular file unless
    ``recognise`` says stance wrote it or ``overwrite``; and, even with ``overwrite``, one of
    the command's own ``inputs`` (a log onto the trajectory it plays). One line naming
    ``flag``; nothing is left behind.
    """
    out = Path(path)
    try:
        st = os.stat(out)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise OptionError(f"{flag} {out}: cannot look at it ({exc.strerror})") from None
    if st is not None and not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "a device node, FIFO or socket"
        raise OptionError(f"{flag} {out}: {kind} (valid: a regular file, new or to replace)")
    if st is not None:
        for src in inputs:
            if _same_file(out, Path(src)):
                raise OptionError(
                    f"{flag} {out}: is this command's input {src}; an input is never "
                    "replaced (choose another name)"
                )
        check_replace(out, f"{flag} {out}", overwrite, recognise)  # stance.outputs' rule
    folder = out.parent
    if not folder.is_dir():
        raise OptionError(f"{flag} {out}: folder {folder} does not exist (create it first)")
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=f".{out.name}.probe-")
    except OSError as exc:
        raise OptionError(
            f"{flag} {out}: cannot write in folder {folder} ({exc.strerror})"
        ) from None
    os.close(fd)
    os.unlink(probe)
    return out


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False
