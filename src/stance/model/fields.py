"""Typed, range-checked access to the tables of a robot file, and the rules for names.

Each failure is one :class:`~stance.errors.DescriptionError` line naming the file and the
field (``joint[3] (r_knee).mass: must be > 0, got -0.07 (valid: (0, 1e+04] kg)``).
"""

from __future__ import annotations

import math
import re
from typing import Any

from stance.errors import DescriptionError

NAME_RULE = "a letter or '_', then letters, digits, '_', '-' or '.', at most 64 characters"
NAME_PATTERN = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]{0,63}")
RESERVED_NAMES = ("universe", "root")  # Pinocchio's world frame and stance's free flyer

DEFAULT_CROUCH = 0.1  # [-] the standing posture's hip-to-ankle shortening (stance.model.posture)

# Physical ranges per field: (low, high, low included, unit). Lengths are positions in
# a link frame; a humanoid of any size fits in 10 m.
LENGTH = 10.0  # [m]
RANGES: dict[str, tuple[float, float, bool, str]] = {
    "mass": (0.0, 1e4, False, "kg"),
    "inertia": (-1e4, 1e4, True, "kg m^2"),
    "length": (-LENGTH, LENGTH, True, "m"),
    "sole_size": (0.0, LENGTH, False, "m"),
    "sole_thickness": (0.0, 1.0, True, "m"),
    "revolute_limit": (-4 * math.pi, 4 * math.pi, True, "rad"),
    "prismatic_limit": (-LENGTH, LENGTH, True, "m"),
    "velocity": (0.0, 1e4, False, "rad/s or m/s"),
    "effort": (0.0, 1e6, False, "N m or N"),
    "damping": (0.0, 1e4, True, "N m s/rad"),
    "armature": (0.0, 1e3, True, "kg m^2"),
    "protocol": (1.0, 2.0, True, ""),
    "baudrate": (1.0, 1e8, True, "bit/s"),
    "resolution_deg": (0.0, 360.0, False, "deg/tick"),
    "tick": (0.0, 65535.0, True, "tick"),
    "stall_torque": (0.0, 1e4, False, "N m"),
    "voltage": (0.0, 1e3, False, "V"),
    "rpm": (0.0, 1e5, False, "rpm"),
    "gear_ratio": (0.0, 1e5, False, ""),
    "friction": (0.0, 1e4, True, "N m"),
    "fraction": (0.0, 1.0, False, ""),
    "backlash": (0.0, 0.2, True, "rad"),
    "return_delay_us": (0.0, 508.0, True, "us"),  # Return Delay Time (5): 0..254 x 2 us
    "latency_ms": (0.0, 255.0, True, "ms"),  # a USB adapter's latency timer: 1..255 ms
    "sole_friction": (0.0, 10.0, False, ""),
    "crouch": (0.0, 0.49, True, "of the leg's reach"),
}


def is_number(x: Any) -> bool:
    """A finite int or float (not a bool; an int too large for a float is not finite)."""
    if isinstance(x, bool) or not isinstance(x, int | float):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:
        return False


def interval(spec: tuple[float, float, bool, str]) -> str:
    lo, hi, lo_in, unit = spec
    return f"{'[' if lo_in else '('}{lo:g}, {hi:g}]" + (f" {unit}" if unit else "")


def out_of_range(v: float, range_: str) -> str | None:
    """Why ``v`` is outside ``RANGES[range_]`` (a phrase), or None."""
    lo, hi, lo_in, _ = spec = RANGES[range_]
    if lo_in and not lo <= v or not lo_in and not lo < v:
        return f"must be {'>=' if lo_in else '>'} {lo:g}, got {v!r} (valid: {interval(spec)})"
    if not v <= hi:
        return f"must be <= {hi:g}, got {v!r} (valid: {interval(spec)})"
    return None


class TableReader:
    """Typed access to one TOML table with error messages that name file and field."""

    def __init__(self, table: Any, where: str, source: str):
        self.source = source
        self.where = where
        if not isinstance(table, dict):
            self.fail(where, "must be a table")
        self.table: dict[str, Any] = table

    def fail(self, fieldname: str, msg: str) -> None:
        raise DescriptionError(f"{self.source}: {fieldname}: {msg}")

    def key(self, k: str) -> str:
        return f"{self.where}.{k}" if self.where else k

    def check_keys(self, allowed: set[str]) -> None:
        for k in self.table:
            if k not in allowed:
                self.fail(self.key(k), f"unknown key (valid: {', '.join(sorted(allowed))})")

    def tables(self, k: str) -> list[Any]:
        """An optional array of tables ``[[k]]`` (empty when absent)."""
        v = self.get(k, [])
        if not isinstance(v, list):
            self.fail(self.key(k), f"must be an array of tables ([[{k}]]), got {v!r}")
        return v

    def has(self, k: str) -> bool:
        return k in self.table

    def get(self, k: str, default: Any = ..., what: str = "a value") -> Any:
        if k not in self.table:
            if default is ...:
                self.fail(self.key(k), f"missing (valid: {what})")
            return default
        return self.table[k]

    def string(self, k: str, default: Any = ...) -> str:
        v = self.get(k, default, "a non-empty string")
        if not isinstance(v, str) or not v:
            self.fail(self.key(k), f"must be a non-empty string, got {short(v)}")
        return v

    def name(self, k: str, default: Any = ...) -> str:
        """A name: a printable identifier (:data:`NAME_RULE`), not a reserved one."""
        v = self.string(k, default)
        if not NAME_PATTERN.fullmatch(v):
            self.fail(self.key(k), f"got {short(v)}; valid: {NAME_RULE}")
        if v in RESERVED_NAMES:
            self.fail(self.key(k), f"{v!r} is reserved (by Pinocchio and stance); choose another")
        return v

    def number(
        self,
        k: str,
        default: Any = ...,
        *,
        minimum: float | None = None,
        positive: bool = False,
        range_: str | None = None,
    ) -> float:
        v = self.get(k, default, "a finite number")
        if not is_number(v):
            self.fail(self.key(k), f"must be a finite number, got {short(v)}")
        if positive and v <= 0:
            self.fail(self.key(k), f"must be > 0, got {v!r}")
        if minimum is not None and v < minimum:
            self.fail(self.key(k), f"must be >= {minimum}, got {v!r}")
        if range_ is not None:
            self.within(k, v, range_)
        return float(v)

    def within(self, k: str, v: float, range_: str) -> None:
        msg = out_of_range(v, range_)
        if msg:
            self.fail(self.key(k), msg)

    def integer(self, k: str, default: Any = ..., range_: str | None = None) -> int:
        v = self.get(k, default, "an integer")
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(self.key(k), f"must be an integer, got {short(v)}")
        if range_ is not None:
            self.within(k, v, range_)
        return int(v)

    def vector(
        self, k: str, n: int, default: Any = ..., range_: str | None = None
    ) -> tuple[float, ...]:
        v = self.get(k, default, f"a list of {n} finite numbers")
        ok = isinstance(v, list) and len(v) == n and all(is_number(x) for x in v)
        if not ok:
            self.fail(self.key(k), f"must be a list of {n} finite numbers, got {short(v)}")
        if range_ is not None:
            for x in v:
                msg = out_of_range(x, range_)
                if msg:
                    self.fail(self.key(k), f"an entry {msg}")
        return tuple(float(x) for x in v)


def short(v: Any, n: int = 60) -> str:
    """``repr(v)`` cut to ``n`` characters (a message stays one short line)."""
    r = repr(v)
    return r if len(r) <= n else r[: n - 3] + "..."
