"""The command line of the physics twin (``stance robot emulate --physics``): its options,
and its pushes (``--push T:FX,FY,FZ:DURATION``), checked in one line each (exit 2).

Light on imports: the parser of every ``stance`` command is built with these options.
"""

from __future__ import annotations

import argparse
import math

from stance.errors import OptionError

PUSH_HELP = (
    "T:FX,FY,FZ:DURATION: a force [N] (world axes) on the torso for DURATION [s], T [s] "
    "after the host's first goal packet; repeatable"
)
MAX_PUSH = 1000.0  # [N] per axis; [s] for T and DURATION


def add_twin_arguments(g) -> None:  # type: ignore[no-untyped-def]
    """The twin's options into the argument group ``g``."""
    # fmt: off
    g.add_argument("--physics", action="store_true", help="the servos drive the robot "
                   "simulated in MuJoCo; byte timing on; a run folder is written at the end")
    g.add_argument("--scenario", default="walk", help="scenario (TOML or shipped name): "
                   "floor, MuJoCo settings, start posture (default: walk)")
    g.add_argument("--start-pose", default=None, metavar="FILE.csv|RUN_DIR",
                   help="start in a trajectory's first row, or a planned run's start")
    g.add_argument("--out", default="runs/twin", help="the run folder written at the end")
    g.add_argument("--overwrite", action="store_true", help="--out may replace another's run")
    g.add_argument("--linger", type=float, default=1.0, metavar="S", help="end S s after "
                   "the host that wrote to the servos closes the port (default 1)")
    g.add_argument("--stay", action="store_true", help="do not end when the host leaves")
    g.add_argument("--align", metavar="PLAY.json", help="t = 0 at the first row of this play log")
    g.add_argument("--plan", metavar="RUN_DIR", help="the walk planned (stance walk): its metrics")
    g.add_argument("--push", action="append", default=[], metavar="T:FX,FY,FZ:DURATION",
                   help=PUSH_HELP)
    # fmt: on


def parse_push(spec: str) -> tuple[float, float, tuple[float, float, float]]:
    """``T:FX,FY,FZ:DURATION`` -> (T [s], DURATION [s], force [N]); an OptionError naming
    what is wrong and what is valid."""
    parts = spec.split(":")
    try:
        if len(parts) != 3:
            raise ValueError("three fields separated by ':'")
        t, duration = float(parts[0]), float(parts[2])
        force = tuple(float(x) for x in parts[1].split(","))
        if len(force) != 3:
            raise ValueError("three force components FX,FY,FZ")
        values = (t, duration, *force)
        if not all(math.isfinite(v) and abs(v) <= MAX_PUSH for v in values):
            raise ValueError(f"finite numbers of at most {MAX_PUSH:g} in size")
        if t < 0 or duration <= 0:
            raise ValueError("T >= 0 and DURATION > 0")
    except ValueError as exc:
        raise OptionError(f"--push {spec!r}: {exc}; valid: {PUSH_HELP}") from None
    return t, duration, (force[0], force[1], force[2])


def check_pushes(args: argparse.Namespace) -> list[tuple[float, float, tuple[float, ...]]]:
    """Every ``--push`` of ``args``, parsed (one line for the first bad one)."""
    return [parse_push(s) for s in getattr(args, "push", [])]
