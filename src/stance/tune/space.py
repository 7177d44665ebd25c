"""What ``stance tune`` searches and over what robots: the search space and the perturbations.

A dimension is any scenario key a sweep may vary (:mod:`stance.sweep.keys`: ``walk.stride``,
``walk.step_time``, ``qp.com``, ``control.kp``, ...) that takes a number, with a range:
``KEY=LOW:HIGH`` (floats, uniform), ``KEY=LOW:HIGH:log`` (log-uniform) or, for a
whole-number key, whole numbers in the range. Without ``--space`` the walk's
(:data:`WALK_SPACE`): stride, step time, swing height, double-support share.

A perturbation is a named set of fixed values of the same keys, robot perturbations
included (``robot.<joint>.mass_scale``, ``robot.friction_scale``, ``control.goal_rate``):
``NAME:KEY=VALUE,KEY=VALUE``. Each trial walks once on each (``nominal`` is the plan's own
robot); without ``--perturb`` the shipped set (:data:`PERTURBATIONS`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from stance.errors import ScenarioError
from stance.sweep.keys import Key, parse_value, resolve_key


@dataclass(frozen=True)
class Dim:
    """One search dimension: ``key`` in [low, high]."""

    key: Key
    low: float
    high: float
    log: bool = False

    @property
    def integer(self) -> bool:
        return self.key.kind == "int"

    @property
    def name(self) -> str:
        return self.key.canonical


@dataclass(frozen=True)
class Perturbation:
    """A named robot and world the trials also walk on: fixed values of keys."""

    name: str
    values: tuple[tuple[Key, Any], ...]

    def describe(self) -> str:
        return ", ".join(f"{k.canonical}={v}" for k, v in self.values) or "the plan's own robot"


# the walk's search space (stance.scenarios/walk.toml ships 0.049 m, 0.6 s, 0.01 m, 0.2)
WALK_SPACE = (
    "walk.stride=0.02:0.07",
    "walk.step_time=0.35:1.0",
    "walk.swing_height=0.006:0.02",
    "walk.dsp_ratio=0.1:0.5",
)
# the robots and worlds every trial walks on: the plan's; a base body 10 % heavier than the
# robot file says (what a battery or a cable adds); the floor's friction 30 % lower; the
# goals at 19 Hz, the rate `stance robot play --dry-run` estimates for the Bioloid's bus over
# a USB adapter at 1 ms latency (the simulation's default, 38 Hz, takes the robot file's 0)
PERTURBATIONS = (
    "nominal:",
    "heavier:robot.root.mass_scale=1.1",
    "slippery:robot.friction_scale=0.7",
    "slow-bus:control.goal_rate=19",
)


def parse_dim(text: str) -> Dim:
    """``KEY=LOW:HIGH[:log]`` (one line naming what is wrong otherwise)."""
    flag = "--space"
    name, eq, rng = text.partition("=")
    if not eq or not name.strip():
        raise ScenarioError(f"{flag} {text}: valid: KEY=LOW:HIGH or KEY=LOW:HIGH:log")
    key = resolve_key(name.strip(), flag)
    if key.kind not in ("float", "int"):
        raise ScenarioError(f"{flag} {text}: {key.name} takes a {key.kind}; valid: a numeric key")
    parts = rng.split(":")
    log = len(parts) == 3 and parts[2].strip() == "log"
    if len(parts) != 2 and not log:
        raise ScenarioError(f"{flag} {text}: valid: KEY=LOW:HIGH or KEY=LOW:HIGH:log")
    low, high = (float(parse_value(key, x, flag)) for x in parts[:2])
    if not low < high:
        raise ScenarioError(f"{flag} {text}: LOW {low:g} must be below HIGH {high:g}")
    if log and not low > 0:
        raise ScenarioError(f"{flag} {text}: a log range needs LOW > 0")
    return Dim(key, low, high, log)


def parse_space(texts: list[str] | tuple[str, ...] | None) -> tuple[Dim, ...]:
    """The dimensions of ``--space`` (the walk's without any); a key given twice is refused."""
    dims = tuple(parse_dim(t) for t in (texts or WALK_SPACE))
    _once([d.name for d in dims], "--space {}: given twice; valid: each key once")
    return dims


def _once(names: list[str], refusal: str) -> None:
    """Refuse the first name given twice (``refusal`` formatted with it)."""
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ScenarioError(refusal.format(twice[0]))


def parse_perturbation(text: str) -> Perturbation:
    """``NAME:KEY=VALUE,KEY=VALUE`` (``NAME:`` alone: the plan's own robot)."""
    flag = "--perturb"
    name, colon, rest = text.partition(":")
    name = name.strip()
    if not colon or not name or not all(c.isalnum() or c in "-_" for c in name):
        raise ScenarioError(
            f"{flag} {text}: valid: NAME:KEY=VALUE,KEY=VALUE (NAME letters, digits, - or _)"
        )
    values = []
    for item in filter(None, (x.strip() for x in rest.split(","))):
        k, eq, v = item.partition("=")
        if not eq:
            raise ScenarioError(f"{flag} {text}: {item!r} is not KEY=VALUE")
        key = resolve_key(k.strip(), flag)
        values.append((key, parse_value(key, v, flag)))
    return Perturbation(name, tuple(values))


def parse_perturbations(texts: list[str] | tuple[str, ...] | None) -> tuple[Perturbation, ...]:
    ps = tuple(parse_perturbation(t) for t in (texts or PERTURBATIONS))
    _once([p.name for p in ps], "--perturb {}: named twice; valid: each name once")
    return ps


def suggest(trial: Any, dims: tuple[Dim, ...]) -> dict[str, float | int]:
    """The trial's values (Optuna's ``suggest_*`` by name)."""
    out: dict[str, float | int] = {}
    for d in dims:
        if d.integer:
            out[d.name] = trial.suggest_int(d.name, math.ceil(d.low), math.floor(d.high), log=d.log)
        else:
            out[d.name] = trial.suggest_float(d.name, d.low, d.high, log=d.log)
    return out
