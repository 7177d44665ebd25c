"""What a sweep runs: its axes, its list of runs, and the definition ``--resume`` compares.

Axes: ``KEY=START:STOP:COUNT`` (both ends included), ``KEY=v1,v2,...`` or ``KEY=v`` (one
value: a fixed override, recorded as a column); random axes ``KEY=LOW:HIGH``, sampled
uniformly ``samples`` times with ``seed``. The runs are the grid's points in C order (the
last axis varies fastest), and, with random axes, each grid point with each of the same
``samples`` draws (a paired design). Every run's scenario is built and validated, and its
budget checked, before the first one starts (:func:`prepare`).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from stance.budgets import MAX_RUNS, MAX_STEPS, check_grid, check_samples, check_simulation
from stance.errors import BudgetError, ScenarioError, StanceError
from stance.model.build import RobotModel
from stance.motions import MOTION_TABLE, check_key
from stance.perturb import check_perturbation
from stance.scenario import Scenario
from stance.sweep.keys import Key, apply, parse_value, resolve_key, typed

STEPS = ("auto", "compiled", "python")


def grid_count(text: str, name: str) -> tuple[float, float, int]:
    """``START:STOP:COUNT`` or a single number -> (start, stop, count), nothing allocated."""
    parts = text.split(":")
    try:
        if len(parts) == 1:
            x = float(parts[0])
            if math.isfinite(x):
                return x, x, 1
        elif len(parts) == 3:
            start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
            if count >= 1 and math.isfinite(start) and math.isfinite(stop):
                return start, stop, count
    except ValueError:
        pass
    raise ScenarioError(
        f"--{name} {text!r}: valid: a number or START:STOP:COUNT with finite START, STOP "
        "and a whole COUNT >= 1 (e.g. 0:0.06:7)"
    )


def parse_grid(text: str, name: str, max_count: int = MAX_RUNS) -> np.ndarray:
    """``START:STOP:COUNT`` or a single number -> values (COUNT,); COUNT is checked against
    ``max_count`` (--max-runs) before anything is allocated."""
    start, stop, count = grid_count(text, name)
    if count > max_count:
        raise BudgetError(
            f"--{name} {text!r}: {count:,} points, over the cap of {max_count:,} grid points "
            "(--max-runs); valid: a smaller COUNT, or --max-runs N to allow more"
        )
    return np.linspace(start, stop, count)


@dataclass(frozen=True)
class Axis:
    key: Key
    values: tuple[Any, ...]
    flag: str = "--grid"  # how it was given: "--grid dx", "--dx"


@dataclass(frozen=True)
class RandomAxis:
    key: Key
    low: float
    high: float


def _split(spec: str, flag: str) -> tuple[Key, str]:
    name, eq, text = spec.partition("=")
    if not eq or not name.strip() or not text.strip():
        raise ScenarioError(
            f"{flag} {spec!r}: valid: KEY=START:STOP:COUNT, KEY=v1,v2,... or KEY=v "
            "(e.g. dx=0:0.06:7, law=paper,qp)"
        )
    return resolve_key(name.strip(), flag), text.strip()


def parse_axis(spec: str, max_count: int = MAX_RUNS, flag: str = "--grid") -> Axis:
    """``KEY=START:STOP:COUNT`` (numbers), ``KEY=v1,v2,...`` or ``KEY=v`` -> Axis."""
    key, text = _split(spec, flag)
    label = f"{flag} {key.name}"
    if ":" in text and key.kind in ("float", "int"):
        try:
            start, stop, count = grid_count(text, key.name)
            if text.count(":") != 2:
                raise ScenarioError(text)
        except ScenarioError:
            raise ScenarioError(
                f"{label}={text}: valid: START:STOP:COUNT with finite START, STOP and a whole "
                "COUNT >= 1 (e.g. 0:0.06:7), or v1,v2,..."
            ) from None
        if count > max_count:
            raise BudgetError(
                f"{label}={text}: {count:,} points, over the cap of {max_count:,} runs "
                "(--max-runs); valid: a smaller COUNT, or --max-runs N to allow more"
            )
        values = [float(x) for x in np.linspace(start, stop, count)]
        if key.kind == "int":
            values = [parse_value(key, repr(x), flag) for x in values]
        return Axis(key, tuple(values), label)
    parts = text.split(",")
    if len(parts) > max_count:
        raise BudgetError(f"{label}: {len(parts):,} values, over the cap of {max_count:,} runs")
    return Axis(key, tuple(parse_value(key, p, flag) for p in parts), label)


def parse_random(spec: str) -> RandomAxis:
    """``KEY=LOW:HIGH`` (a number-valued key) -> RandomAxis."""
    key, text = _split(spec, "--random")
    parts = text.split(":")
    try:
        low, high = (float(p) for p in parts) if len(parts) == 2 else (math.nan, math.nan)
    except ValueError:
        low = high = math.nan
    if key.kind != "float" or not (math.isfinite(low) and math.isfinite(high) and low <= high):
        raise ScenarioError(
            f"--random {spec!r}: valid: KEY=LOW:HIGH with finite LOW <= HIGH, KEY a "
            "number-valued key (e.g. dx=0:0.06)"
        )
    return RandomAxis(key, low, high)


def axis_from_values(name: str, values: Any, max_count: int = MAX_RUNS) -> Axis:
    """An Axis from Python: a spec string (``"0:0.06:7"``, ``"paper,qp"``) or values."""
    if isinstance(values, str):
        return parse_axis(f"{name}={values}", max_count, flag="grid")
    key = resolve_key(name, "grid")
    vals = list(np.atleast_1d(np.asarray(values, dtype=object)))
    if not 1 <= len(vals) <= max_count:
        raise BudgetError(f"grid {name}: {len(vals):,} values; valid: 1 to {max_count:,}")
    return Axis(key, tuple(typed(key, v, "grid") for v in vals), f"grid {name}")


@dataclass(frozen=True)
class Definition:
    """A sweep: the base scenario, its axes, and what each run does."""

    scenario: Scenario
    axes: tuple[Axis, ...] = ()
    randoms: tuple[RandomAxis, ...] = ()
    samples: int = 0
    seed: int = 0
    simulate: bool = True
    check: bool = False
    step: str = "auto"

    def __post_init__(self) -> None:
        names = [a.key.canonical for a in self.axes] + [r.key.canonical for r in self.randoms]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ScenarioError(f"sweep: {', '.join(twice)} given twice; valid: each key once")
        if self.randoms and self.samples < 1:
            raise ScenarioError("--random needs --samples N (N >= 1 draws)")
        if not (self.simulate or self.check):
            raise ScenarioError("sweep: nothing to do; valid: simulate, check, or both")
        if self.step not in STEPS:
            raise ScenarioError(f"sweep: step {self.step!r}; valid: {', '.join(STEPS)}")
        self._check_motions()

    def _check_motions(self) -> None:
        """An axis on a key that a run's motion does not read (another motion's table), or
        on a push's time without a push, would vary nothing: refused naming what applies
        (:mod:`stance.motions`)."""
        varied = [a for a in self.axes if a.key.canonical == "scenario.motion"]
        motions = [str(m) for m in varied[0].values] if varied else [self.scenario.motion]
        flags = [(a.key, a.flag) for a in self.axes]
        flags += [(r.key, f"--random {r.key.name}") for r in self.randoms]
        for key, flag in flags:
            for motion in dict.fromkeys(motions):
                if key.field is not None and motion in MOTION_TABLE:  # else: refused later
                    check_key(motion, key.canonical, flag, self.scenario.name)
        pushed = any(self.scenario.push_impulse) or any(k.field == "push_impulse" for k, _ in flags)
        for key, flag in flags:
            if key.field in ("push_time", "push_duration") and not pushed:
                raise ScenarioError(
                    f"{flag}: there is no push to time (scenario {self.scenario.name!r} has a "
                    "zero push.impulse); valid: with a push, e.g. --grid push.impulse.1=0.05"
                )

    @property
    def columns(self) -> list[str]:
        return [a.key.name for a in self.axes] + [r.key.name for r in self.randoms]

    @property
    def keys(self) -> list[Key]:
        return [a.key for a in self.axes] + [r.key for r in self.randoms]

    def counts(self) -> dict[str, int]:
        out = {a.flag: len(a.values) for a in self.axes}
        return out | ({"--samples": self.samples} if self.randoms else {})

    @property
    def n_runs(self) -> int:
        return math.prod(self.counts().values())

    def runs(self) -> list[tuple[Any, ...]]:
        """Each run's values, in :attr:`columns` order (see the module docstring)."""
        grid = list(itertools.product(*(a.values for a in self.axes)))
        if not self.randoms:
            return grid
        u = np.random.default_rng(self.seed).uniform(size=(self.samples, len(self.randoms)))
        lows = np.array([r.low for r in self.randoms])
        draws = lows + u * (np.array([r.high for r in self.randoms]) - lows)
        return [g + tuple(float(x) for x in d) for g in grid for d in draws]

    def as_json(self) -> dict[str, Any]:
        """What makes two sweeps the same sweep (``--resume`` compares it), JSON-ready."""
        doc = {
            "scenario": dataclasses.asdict(self.scenario),
            "grid": [{"key": a.key.name, "values": list(a.values)} for a in self.axes],
            "random": [{"key": r.key.name, "low": r.low, "high": r.high} for r in self.randoms],
            "samples": self.samples if self.randoms else 0,
            "seed": self.seed if self.randoms else 0,
            "simulate": self.simulate,
            "check": self.check,
            "step": self.step,
        }
        return json.loads(json.dumps(doc))


def from_json(doc: dict[str, Any]) -> Definition:
    """The Definition :meth:`Definition.as_json` wrote (``--resume`` with no axes)."""
    sc: dict[str, Any] = {
        k: tuple(v) if isinstance(v, list) else v for k, v in doc["scenario"].items()
    }
    axes = []
    for a in doc["grid"]:
        key = resolve_key(a["key"], "sweep.json")
        axes.append(Axis(key, tuple(a["values"]), f"--grid {key.name}"))
    randoms = [
        RandomAxis(resolve_key(r["key"], "sweep.json"), r["low"], r["high"]) for r in doc["random"]
    ]
    return Definition(
        Scenario(**sc),
        tuple(axes),
        tuple(randoms),
        doc["samples"],
        doc["seed"],
        doc["simulate"],
        doc["check"],
        doc["step"],
    )


def describe(columns: list[str], values: tuple[Any, ...]) -> str:
    return ", ".join(f"{c}={_short(v)}" for c, v in zip(columns, values, strict=True))


def _short(v: Any) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def prepare(
    d: Definition, max_runs: int = MAX_RUNS, max_steps: int = MAX_STEPS
) -> list[tuple[Any, ...]]:
    """The runs of ``d``, every one built and validated (scenario, budget, perturbations)
    before any runs: a refusal names the run and the key (ScenarioError / BudgetError)."""
    from stance.checks import SAMPLE_STEP

    check_grid(d.counts(), max_runs)  # before the run list is made
    runs = d.runs()
    robots: dict[str | None, RobotModel] = {}
    keys = d.keys
    for i, values in enumerate(runs):
        try:
            designed, world, scales = apply(d.scenario, dict(zip(keys, values, strict=True)))
            if d.simulate:
                check_simulation(world, max_steps)
            if d.check:
                check_samples(designed, SAMPLE_STEP, max_steps)
            if scales:
                if designed.robot not in robots:
                    robots[designed.robot] = RobotModel.load(designed.robot)
                for (joint, quantity), scale in scales.items():
                    check_perturbation(robots[designed.robot], joint, quantity, scale)
            elif designed.robot not in robots:
                robots[designed.robot] = RobotModel.load(designed.robot)  # loads at all?
        except StanceError as exc:
            what = f"run {i} of {len(runs)} ({describe(d.columns, values)})" if keys else "sweep"
            raise type(exc)(f"{what}: {exc}") from None
    return runs
