"""The joint-trajectory CSV that ``stance simulate`` writes and ``stance robot play`` reads.

Format: a header ``time,<joint>,<joint>,...`` with every joint name of the robot
file (any order), then one row per control step: time [s], joint angles [rad].
Blank lines and lines starting with ``#`` are ignored, but one: ``# servo_bus:
compliance_margin = 1, compliance_slope = 16, punch = 32`` (any of the three) says the
servo settings the file's goals were planned with (a walk's compliance feedforward
assumes them; ``robot play`` writes them before anything moves), and one more: ``#
simulated: goal_rate_hz = 38`` says the rate the goals were simulated at (0: not at a
player's rate, e.g. a goal every step; ``robot play`` warns when it plays slower). A UTF-8
byte-order mark is allowed. Rows are named by their line number in the file (lines end at
``\\n``; the header is line 1 when there are no comments) and fields by their
column number (1 = time) and name.

The reader is total: any bytes give a :class:`JointTrajectory` or one
:class:`TrajectoryFileError` line naming the file, the line and column, and
what would be valid. It never holds more than the file (``MAX_CSV_BYTES``)
and one float per field; a field longer than ``MAX_FIELD_CHARS`` or a line with
more fields than the header is refused before it is split.

Only the format is checked here (columns, numbers, finite values, strictly
increasing time); whether a motion is safe to play is
:func:`stance.hardware.schedule.check_trajectory`.
"""

from __future__ import annotations

import codecs
import os
import re
import stat
from array import array
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stance.errors import TrajectoryFileError

MAX_CSV_BYTES = 128 * 2**20  # 10 min of an 18-joint robot at 1 kHz is about 120 MB
MAX_FIELD_CHARS = 64  # longer than any float repr
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_NONFINITE = {"nan", "inf", "infinity"}
_VALID_NUMBER = "valid: a finite decimal number such as -0.125 or 1e-3"


@dataclass(frozen=True)
class JointTrajectory:
    """Joint angles over time, columns in the robot file's joint order."""

    source: str
    joint_names: tuple[str, ...]
    t: np.ndarray  # (N,) [s]
    q: np.ndarray  # (N, n) [rad]
    lines: np.ndarray  # (N,) line number of each row in the file
    servo_bus: dict[str, int] | None = None  # the ``# servo_bus:`` settings, if the file has them
    simulated_rate_hz: float | None = None  # ``# simulated: goal_rate_hz``; 0: not at a rate

    @property
    def rate(self) -> float:
        """The file's own rate: 1 / median step [Hz] (0 for a single row)."""
        return 0.0 if len(self.t) < 2 else float(1.0 / np.median(np.diff(self.t)))

    @property
    def duration(self) -> float:
        """Time from the first to the last row [s]."""
        return float(self.t[-1] - self.t[0])


SERVO_SETTINGS = {  # the ``# servo_bus:`` keys: AX-12A control-table values (e-manual ranges)
    "compliance_margin": (0, 255),
    "compliance_slope": (0, 254),
    "punch": (0, 1023),
}
SERVO_LINE = "# servo_bus:"


def servo_line(settings: dict[str, int]) -> str:
    """The comment line that carries ``settings`` (the inverse of :func:`_servo_settings`)."""
    return SERVO_LINE + " " + ", ".join(f"{k} = {int(v)}" for k, v in settings.items())


def _servo_settings(src: str, line_no: int, line: str) -> dict[str, int]:
    """``key = value, ...`` of a ``# servo_bus:`` line, every key known and in its range."""
    out: dict[str, int] = {}
    valid = ", ".join(f"{k} {lo}..{hi}" for k, (lo, hi) in SERVO_SETTINGS.items())
    for item in line[len(SERVO_LINE) :].split(","):
        key, eq, value = (x.strip() for x in item.partition("="))
        if not eq or key not in SERVO_SETTINGS or key in out:
            raise _fail(src, f"line {line_no}", f"servo_bus: {item.strip()!r}; valid: {valid}")
        lo, hi = SERVO_SETTINGS[key]
        if not (re.fullmatch(r"\d{1,4}", value) and lo <= int(value) <= hi):
            raise _fail(src, f"line {line_no}", f"servo_bus: {key} = {value!r}; valid: {valid}")
        out[key] = int(value)
    return out


SIMULATED_LINE = "# simulated:"
SIMULATED_KEY = "goal_rate_hz"
MAX_SIMULATED_RATE = 100_000  # [Hz] above any bus: one goal packet takes longer than 10 us
_VALID_SIMULATED = (
    f"valid: {SIMULATED_KEY} = 0 (goals not simulated at a player's rate) or a rate in "
    f"[1, {MAX_SIMULATED_RATE}] Hz"
)


def simulated_line(rate_hz: float) -> str:
    """The comment line that says the rate [Hz] the file's goals were simulated at (0: not
    at a player's rate), written so that it reads back as the same float."""
    text = repr(float(rate_hz))
    return f"{SIMULATED_LINE} {SIMULATED_KEY} = {text.removesuffix('.0')}"


def _simulated_rate(src: str, line_no: int, line: str) -> float:
    """The rate of a ``# simulated:`` line: 0, or a plain number in [1, MAX_SIMULATED_RATE]."""
    item = line[len(SIMULATED_LINE) :].strip()
    key, eq, value = (x.strip() for x in item.partition("="))
    if not eq or key != SIMULATED_KEY:
        raise _fail(src, f"line {line_no}", f"simulated: {item[:60]!r}; {_VALID_SIMULATED}")
    ok = len(value) <= MAX_FIELD_CHARS and re.fullmatch(r"\d+(?:\.\d*)?", value)
    rate = float(value) if ok else -1.0
    if not (rate == 0 or 1 <= rate <= MAX_SIMULATED_RATE):
        raise _fail(
            src, f"line {line_no}", f"simulated: {key} = {value[:60]!r}; {_VALID_SIMULATED}"
        )
    return rate


def _fail(path: str, where: str, msg: str) -> TrajectoryFileError:
    return TrajectoryFileError(f"{path}: {where}: {msg}")


def _read(src: str) -> bytes:
    """The file's bytes: a regular file, at most MAX_CSV_BYTES."""
    try:
        st = os.stat(src)
    except FileNotFoundError:
        raise TrajectoryFileError(
            f"{src}: no such file (give the joint_trajectory.csv written by stance simulate)"
        ) from None
    except OSError as exc:
        raise TrajectoryFileError(f"{src}: cannot read it ({exc.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise TrajectoryFileError(f"{src}: {kind} (valid: a CSV file)")
    if st.st_size > MAX_CSV_BYTES:
        raise TrajectoryFileError(
            f"{src}: {st.st_size / 2**20:.0f} MiB, more than the {MAX_CSV_BYTES >> 20} MiB "
            "a joint-trajectory file may have (split the motion or lower its rate)"
        )
    try:
        with open(src, "rb") as fh:
            return fh.read(MAX_CSV_BYTES + 1)[:MAX_CSV_BYTES]
    except OSError as exc:
        raise TrajectoryFileError(f"{src}: cannot read it ({exc.strerror})") from None


def text_position(data: bytes) -> tuple[str, int] | None:
    """The UTF-8 text of ``data`` (a byte-order mark dropped), or the first byte that is not
    UTF-8 as (\"line L, character C\", its offset). The offset is the file's own: Python's
    utf-8-sig decoder reports positions 3 bytes off for some inputs, so the mark is taken
    off by hand and the rest decoded as plain UTF-8."""
    skip = len(codecs.BOM_UTF8) if data.startswith(codecs.BOM_UTF8) else 0
    try:
        data[skip:].decode("utf-8")
    except UnicodeDecodeError as exc:
        at = skip + exc.start
        line = data.count(b"\n", 0, at) + 1
        column = at - (data.rfind(b"\n", 0, at) + 1) + 1
        return f"line {line}, character {column}", at
    return None


def _decode(src: str, data: bytes) -> str:
    bad = text_position(data)
    if bad is not None:
        raise _fail(
            src,
            bad[0],
            f"byte 0x{data[bad[1]]:02X} is not UTF-8 text (valid: a plain-text CSV)",
        ) from None
    return data.decode("utf-8-sig")


def _header(path: str, line_no: int, line: str, joint_names: Sequence[str]) -> list[int]:
    """Column of each joint of ``joint_names`` in the file (0 = time)."""
    where = f"line {line_no}"
    if line.count(",") > 2 * len(joint_names) + 1:
        raise _fail(
            path,
            where,
            f"{line.count(',') + 1} columns (valid: time and the robot's "
            f"{len(joint_names)} joints)",
        )
    cols = [c.strip() for c in line.split(",")]
    if cols[0] != "time":
        raise _fail(path, where, f"first column is {cols[0][:40]!r}; valid: 'time'")
    names = cols[1:]
    seen: set[str] = set()
    for k, name in enumerate(names, start=2):
        if not name:
            raise _fail(path, f"{where}, column {k}", "empty column name (valid: a joint name)")
        if name in seen:
            raise _fail(path, where, f"column {name!r} appears twice")
        seen.add(name)
    unknown = [n for n in names if n not in joint_names]
    if unknown:
        shown = ", ".join(repr(n) if not n.isprintable() else n for n in unknown[:5])
        more = f" and {len(unknown) - 5} more" if len(unknown) > 5 else ""
        raise _fail(
            path,
            where,
            f"unknown column(s) {shown}{more} (valid: time and the robot's joints: "
            f"{', '.join(joint_names)})",
        )
    missing = [n for n in joint_names if n not in seen]
    if missing:
        raise _fail(path, where, f"missing column(s) {', '.join(missing)}")
    return [names.index(n) + 1 for n in joint_names]


def _number(path: str, where: str, name: str, text: str) -> float:
    field = text.strip(" \t")
    if len(field) > MAX_FIELD_CHARS:
        raise _fail(
            path, where, f"{name} is {len(field)} characters long, not a number ({_VALID_NUMBER})"
        )
    if field.lower().lstrip("+-") in _NONFINITE:
        raise _fail(path, where, f"{name} = {field} (must be finite; {_VALID_NUMBER})")
    if not _NUMBER.fullmatch(field):
        raise _fail(path, where, f"{name} = {field!r} is not a number ({_VALID_NUMBER})")
    v = float(field)
    if v in (float("inf"), float("-inf")):
        raise _fail(path, where, f"{name} = {field} overflows (must be finite; {_VALID_NUMBER})")
    return v


def load_joint_trajectory(path: str | Path, joint_names: Sequence[str]) -> JointTrajectory:
    """Read and check a joint-trajectory CSV against the robot's joint names."""
    src = str(path)
    text = _decode(src, _read(src))
    order: list[int] | None = None
    header: list[str] = []
    values = array("d")
    lines = array("l")
    servo_bus: dict[str, int] | None = None
    simulated: float | None = None
    for line_no, raw in enumerate(text.split("\n"), start=1):
        line = raw.strip()
        if line.startswith(SERVO_LINE):
            if servo_bus is not None:
                raise _fail(src, f"line {line_no}", "a second servo_bus line; valid: one")
            servo_bus = _servo_settings(src, line_no, line)
            continue
        if line.startswith(SIMULATED_LINE):
            if simulated is not None:
                raise _fail(src, f"line {line_no}", "a second simulated line; valid: one")
            simulated = _simulated_rate(src, line_no, line)
            continue
        if not line or line.startswith("#"):
            continue
        if order is None:
            order = _header(src, line_no, line, joint_names)
            header = [c.strip() for c in line.split(",")]
            continue
        n_fields = line.count(",") + 1
        if n_fields != len(header):
            raise _fail(src, f"line {line_no}", f"{n_fields} fields, the header has {len(header)}")
        for col, (name, field) in enumerate(zip(header, line.split(","), strict=True), 1):
            values.append(_number(src, f"line {line_no}, column {col}", name, field))
        lines.append(line_no)
    if order is None:
        raise TrajectoryFileError(f"{src}: empty file (expected a header time,<joints>)")
    if not lines:
        raise TrajectoryFileError(f"{src}: no data rows after the header")
    data = np.frombuffer(values, dtype=float).reshape(len(lines), len(header))
    t = data[:, 0].copy()
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0)) + 1
        raise _fail(
            src,
            f"line {lines[k]}, column 1",
            f"time {t[k]:g} s does not increase (previous row: {t[k - 1]:g} s); "
            "time must be strictly increasing",
        )
    return JointTrajectory(
        source=src,
        joint_names=tuple(joint_names),
        t=t,
        q=data[:, order].copy(),
        lines=np.array(lines),
        servo_bus=servo_bus,
        simulated_rate_hz=simulated,
    )


def write_joint_trajectory(
    path: str | Path, t: np.ndarray, q: np.ndarray, joint_names: Sequence[str]
) -> None:
    """Write the format :func:`load_joint_trajectory` reads. ``t`` (N,) [s], ``q`` (N, n) [rad]."""
    q = np.asarray(q, dtype=float)
    with Path(path).open("w") as fh:
        fh.write(",".join(["time", *joint_names]) + "\n")
        for tk, qk in zip(t, q, strict=True):
            fh.write(",".join([f"{tk:.6f}"] + [f"{v:.9g}" for v in qk]) + "\n")
