"""One run of a sweep where it runs (a Dask worker, or this process), and its row.

A row holds ``run`` (the run's index), the axes' values (columns named as the keys were
given), ``status`` (``ok``: it ran, though the simulation may have diverged or fallen, as its
summary says; ``error``: it raised, ``error`` holds the exception's type and message;
``lost``: its worker died each time it ran it, see :mod:`stance.sweep.execute`),
``run_seconds`` and ``worker`` (host:pid); then the check's columns (``feasible``,
``first_failure_t``, ``first_failure``, ``max_extension_<foot>_m``) and the summary's scalar
keys, dicts flattened (``foot_slip_max_m.left``), lists of numbers by element
(``torso_final_error_m.0``), other lists as JSON text (``events``, ``phases``), and ``fell``
(the run ended in a fall event).

A run without model perturbations is exactly :func:`stance.sim.simulate` (so its row equals
``stance simulate``'s summary). With ``robot.<joint>.*`` or ``robot.friction_scale`` the
simulated world differs from the one the controller was designed for: the setup (initial
posture, plan), the law and its gains are made on the nominal robot and scenario, the
engine and the recorder get the perturbed robot and the world's friction
(:func:`simulate_world`). Nothing here writes a file: rows go back to the caller.
"""

from __future__ import annotations

import json
import os
import socket
import threading
import time
from dataclasses import dataclass, replace
from typing import Any

from stance.errors import StanceError
from stance.model.build import RobotModel
from stance.scenario import Scenario
from stance.sweep.keys import Key, apply


@dataclass(frozen=True)
class Job:
    """What every run of a sweep shares (sent with each batch; a few hundred bytes)."""

    scenario: Scenario
    keys: tuple[Key, ...]
    simulate: bool = True
    check: bool = False
    step: str = "auto"

    @property
    def columns(self) -> list[str]:
        return [k.name for k in self.keys]


@dataclass(frozen=True)
class Batch:
    """Runs that go to a worker as one task: ``(run index, values)`` each."""

    index: int
    runs: tuple[tuple[int, tuple[Any, ...]], ...]


_cache = threading.local()  # robots per thread: a RobotModel's pinocchio Data is not shared


def robot_of(path: str | None) -> RobotModel:
    models = getattr(_cache, "robots", None)
    if models is None:
        models = _cache.robots = {}
    if path not in models:
        models[path] = RobotModel.load(path)
    return models[path]


def simulate_world(
    designed: Scenario,
    world: Scenario,
    robot: RobotModel,
    scales: dict[tuple[str, str], float],
    step: str = "auto",
):
    """A run whose simulated robot is ``robot`` perturbed by ``scales`` in the world of
    ``world`` (its friction), under the setup and law made for ``designed`` on ``robot``."""
    from stance.perturb import perturbed
    from stance.run.loop import choose_engine, closed_loop
    from stance.run.setup import make_law, make_setup

    wall0 = time.perf_counter()
    nominal = make_setup(designed, robot)
    law = make_law(nominal)
    plant = replace(nominal, scenario=world, robot=perturbed(nominal.robot, scales))
    engine = choose_engine(plant, law, step)
    try:
        return closed_loop(plant, engine, law, False, None, wall0)
    finally:
        engine.close()


def check_columns(s: Scenario, robot: RobotModel) -> dict[str, Any]:
    from stance.checks import check_scenario

    rep = check_scenario(s, robot)
    first = rep.findings[0] if rep.findings else None
    return {
        "feasible": rep.feasible,
        "first_failure_t": first.t if first else None,
        "first_failure": f"{first.kind}: {first.detail}" if first else "",
    } | {f"max_extension_{f}_m": float(max(e)) for f, e in rep.extension.items()}


_SCALARS = (bool, int, float, str)


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """A summary's scalar leaves as columns (see the module docstring)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        name = prefix + str(k)
        if hasattr(v, "item") and not isinstance(v, list | tuple | dict):
            v = v.item()  # a numpy scalar
        if isinstance(v, dict):
            out |= flatten(v, name + ".")
        elif v is None or isinstance(v, _SCALARS):
            out[name] = v
        elif isinstance(v, list | tuple) and v and all(isinstance(x, _SCALARS) for x in v):
            out |= {f"{name}.{i}": x for i, x in enumerate(v)}
        else:
            out[name] = json.dumps(v, default=str)
    return out


def summary_columns(summary: dict[str, Any]) -> dict[str, Any]:
    fell = any(e.get("kind") == "fall" for e in summary.get("events", []))
    fell = fell or bool(summary.get("fell"))  # a walk's fall (stance.walk.metrics) is no event
    return flatten(summary) | {"fell": fell}


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def run_one(job: Job, index: int, values: tuple[Any, ...]) -> dict[str, Any]:
    """The row of one run (never raises but for KeyboardInterrupt / SystemExit)."""
    from stance.sim import simulate

    t0 = time.perf_counter()
    row: dict[str, Any] = {"run": index} | dict(zip(job.columns, values, strict=True))
    row |= {"status": "ok", "error": None}
    cols: dict[str, Any] = {}
    try:
        designed, world, scales = apply(job.scenario, dict(zip(job.keys, values, strict=True)))
        robot = robot_of(designed.robot)
        if job.check:
            cols |= check_columns(designed, robot)
        if job.simulate:
            if scales or world is not designed:
                run = simulate_world(designed, world, robot, scales, job.step)
            else:
                run = simulate(designed, robot, step=job.step)
            cols |= summary_columns(run.summary)
    except StanceError as exc:
        row |= {"status": "error", "error": f"{type(exc).__name__}: {exc}"}
    except Exception as exc:  # a bug, or a library's error: the row says which
        where = _origin(exc)
        row |= {"status": "error", "error": f"{type(exc).__name__}: {exc}{where}"}
    row |= {k: v for k, v in cols.items() if k not in row}
    row["run_seconds"] = time.perf_counter() - t0
    row["worker"] = worker_name()
    return row


def _origin(exc: BaseException) -> str:
    tb = exc.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    if tb is None:
        return ""
    return f" (at {os.path.basename(tb.tb_frame.f_code.co_filename)}:{tb.tb_lineno})"


def run_batch(job: Job, batch: Batch) -> list[dict[str, Any]]:
    """The rows of a batch, in its order (the task a worker runs)."""
    return [run_one(job, i, values) for i, values in batch.runs]


def probe() -> dict[str, Any]:
    """What a worker has: stance's version, whether the compiled step loads there."""
    from stance import __version__
    from stance.fast.library import unavailable_reason

    return {"stance": __version__, "compiled": unavailable_reason(), "worker": worker_name()}
