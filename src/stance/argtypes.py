"""argparse value types that refuse what no command can use (NaN, inf, 0 runs).

A refused value is one line through the parser (exit 2):
``stance simulate: error: argument --dx: got 'nan'; valid: a finite number``.
"""

from __future__ import annotations

import argparse
import math


def finite_float(text: str) -> float:
    """A finite number (no nan, inf)."""
    try:
        x = float(text)
    except ValueError:
        x = math.nan
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"got {text!r}; valid: a finite number")
    return x


def positive_float(text: str) -> float:
    """A finite number > 0."""
    x = finite_float(text)
    if not x > 0:
        raise argparse.ArgumentTypeError(f"got {text!r}; valid: a number > 0")
    return x


def goal_rate(text: str) -> float | str:
    """``player`` (robot play's rate for the robot file's bus), 0 (every step) or >= 1 [Hz]."""
    if text == "player":
        return text
    try:
        x = float(text)
    except ValueError:
        x = math.nan
    if not (math.isfinite(x) and (x == 0 or x >= 1)):
        raise argparse.ArgumentTypeError(
            f"got {text!r}; valid: player, 0 (a new goal every step) or a rate >= 1 [Hz]"
        )
    return x


def positive_int(text: str) -> int:
    """A whole number >= 1 (``1e6`` is accepted: it is whole)."""
    try:
        x = float(text)
        ok = math.isfinite(x) and x == int(x) and x >= 1
    except ValueError:
        ok = False
    if not ok:
        raise argparse.ArgumentTypeError(f"got {text!r}; valid: a whole number >= 1")
    return int(x)


def seed(text: str) -> int:
    """A seed for numpy's generators: a whole number >= 0 (numpy refuses a negative one)."""
    try:
        x = int(text)
    except ValueError:
        x = -1
    if x < 0:
        raise argparse.ArgumentTypeError(f"got {text!r}; valid: a whole number >= 0")
    return x
