"""One trial of ``stance tune``: the scenario with the trial's values, walked once on each
perturbation, and what the search reads of those walks (a row).

Each walk is the scenario as it is given (the tuner's default: the shipped walk in MuJoCo on
the servos, the goals at the player's rate), with the trial's values and the
perturbation's (:func:`stance.sweep.keys.apply`: the plan made for the robot file's robot,
the simulated robot and world perturbed). The row holds, per perturbation ``P``:
``P.speed_mps``, ``P.steps_completed`` of ``steps_planned``, ``P.fell``, ``P.stumbled``,
``P.within_limits``, ``P.zmp_margin_m`` (the least of the walk's ZMP margins per phase kind,
:mod:`stance.walk.metrics`) and ``P.torque_rms_ratio`` (the worst joint's RMS torque over
the servos' continuous budget), and for the whole trial:

* the objectives: ``speed_mps``, the least of the perturbations' speeds (maximised), and
  ``zmp_margin_m``, the least of their ZMP margins (maximised);
* the constraints (each feasible at <= 0, Optuna's convention): ``falls``, the walks that
  fell or did not complete every step; ``stumbles``; ``outside_limits``, the walks beyond
  their actuators' limits or with the ZMP outside the soles (``within_limits`` false);
  ``unplayable``, 1 where ``stance robot play`` would refuse the plan's file at speed 1
  (:func:`stance.hardware.dry_run.dry_run`; the plan is the same on every perturbation, so
  the first walk's file is checked), with the refusal in ``play_refusal``; ``refused``,
  the perturbations whose walk the simulation refused (``P.refused`` says why: goals a
  slower bus cannot play, for one), each counting as a walk with no speed and no margin;
  and with a torque budget (``--torque-budget R``) ``over_budget``, the worst torque ratio
  less R.

Early stop (``--walk-all`` turns it off): where the first perturbation's walk breaks a
walk constraint (falls, stumbles or leaves its limits), the trial is infeasible whatever the
others do, so they are not walked (``skipped``); each counts as breaking every walk
constraint (pessimistic: the search's measure of how infeasible a trial is stays a count
over every perturbation), and the objectives are the walked one's.

A trial whose scenario is refused (a stride the planner cannot place, say, or a walk the
plan's own robot refuses) is a row with ``status`` "error" and its reason; the search sees
it failed.
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stance.errors import StanceError
from stance.sweep.keys import apply
from stance.sweep.runner import Batch, Job, robot_of, simulate_world, worker_name
from stance.tune.space import Dim, Perturbation

OBJECTIVES = ("speed_mps", "zmp_margin_m")  # both maximised
CONSTRAINTS = ("falls", "stumbles", "outside_limits", "unplayable", "refused")


@dataclass(frozen=True)
class TuneJob(Job):
    """What every trial shares: the base scenario (``scenario``), the search space, the
    perturbations and the torque budget (None: reported, not a constraint)."""

    dims: tuple[Dim, ...] = ()
    perturbations: tuple[Perturbation, ...] = ()
    torque_budget: float | None = None
    early_stop: bool = True  # the other perturbations not walked once the first one fails

    @property
    def constraint_names(self) -> tuple[str, ...]:
        return CONSTRAINTS + (("over_budget",) if self.torque_budget is not None else ())


def _walk_columns(summary: dict[str, Any]) -> dict[str, Any]:
    margins = [
        m for m in (summary.get("zmp_min_margin_m_per_phase") or {}).values() if m is not None
    ]
    torque = summary.get("continuous_torque") or {}
    return {
        "speed_mps": float(summary.get("speed_mps") or 0.0),
        "steps_completed": int(summary.get("steps_completed") or 0),
        "steps_planned": int(summary.get("steps_planned") or 0),
        "fell": bool(summary.get("fell")),
        "stumbled": bool(summary.get("stumbled")),
        "within_limits": bool(summary.get("within_limits")),
        "zmp_margin_m": float(min(margins)) if margins else float("-inf"),
        "torque_rms_ratio": float(torque.get("rms_ratio_max", float("nan"))),
    }


def _fell(c: dict[str, Any]) -> bool:
    return bool(c["fell"] or c["steps_completed"] < c["steps_planned"])


def _broken(c: dict[str, Any]) -> bool:
    """The walk breaks one of the walk's constraints (a fall, a stumble, a limit)."""
    return _fell(c) or c["stumbled"] or not c["within_limits"]


def play_refusal(run, robot) -> str | None:
    """Why ``stance robot play`` would refuse the run's ``joint_trajectory.csv`` at speed 1
    (its dry run, the same file ``stance walk`` writes), or None: it plays."""
    from stance.hardware.dry_run import dry_run
    from stance.hardware.servo_map import ServoMap
    from stance.hardware.trajectory_file import load_joint_trajectory
    from stance.sim_cli import write_trajectory

    desc = robot.description
    if not getattr(desc, "servos", None):
        return "the robot file maps no joint to a servo ([servos])"
    smap = ServoMap.from_description(desc)
    with tempfile.TemporaryDirectory(prefix="stance-tune-") as tmp:
        path = Path(tmp) / "joint_trajectory.csv"
        write_trajectory(run, path)
        try:
            dry_run(load_joint_trajectory(path, smap.joint_names), smap)
        except StanceError as exc:
            return str(exc).replace(str(path), "joint_trajectory.csv")
    return None


def evaluate(job: TuneJob, number: int, values: tuple[Any, ...]) -> dict[str, Any]:
    """The row of trial ``number`` (never raises but for KeyboardInterrupt / SystemExit)."""
    from stance.sim import simulate

    t0 = time.perf_counter()
    row: dict[str, Any] = {"trial": number}
    row |= {d.name: v for d, v in zip(job.dims, values, strict=True)}
    row |= {"status": "ok", "error": None}
    params = {d.key: v for d, v in zip(job.dims, values, strict=True)}
    walks: dict[str, dict[str, Any]] = {}
    refused: dict[str, str] = {}
    skipped: list[str] = []
    try:
        for i, p in enumerate(job.perturbations):
            designed, world, scales = apply(job.scenario, params | dict(p.values))
            robot = robot_of(designed.robot)
            try:
                if scales or world is not designed:
                    run = simulate_world(designed, world, robot, scales, job.step)
                else:
                    run = simulate(designed, robot, step=job.step)
            except StanceError as exc:  # this robot's bus cannot play the goals, say
                if not job.perturbations[0].values and p is job.perturbations[0]:
                    raise  # the plan's own robot: the trial itself is refused
                refused[p.name] = f"{type(exc).__name__}: {exc}"
                continue
            walks[p.name] = _walk_columns(run.summary)
            if "play_refusal" not in row:
                row["play_refusal"] = play_refusal(run, robot)
            if job.early_stop and len(walks) == 1 and _broken(walks[p.name]):
                skipped = [q.name for q in job.perturbations[i + 1 :]]  # not yet tried
                break
        if not walks:
            raise StanceError(
                f"every perturbation refused the walk; the first: {next(iter(refused.values()))}"
            )
    except StanceError as exc:
        row |= {"status": "error", "error": f"{type(exc).__name__}: {exc}"}
    except Exception as exc:  # a bug, or a library's error: the row says which
        row |= {"status": "error", "error": f"{type(exc).__name__}: {exc}"}
    for name, cols in walks.items():
        row |= {f"{name}.{k}": v for k, v in cols.items()}
    row |= {f"{name}.refused": why for name, why in refused.items()}
    if row["status"] == "ok":
        w = list(walks.values())
        row["speed_mps"] = 0.0 if refused else min(c["speed_mps"] for c in w)
        row["zmp_margin_m"] = -math.inf if refused else min(c["zmp_margin_m"] for c in w)
        row["refused"] = len(refused)
        # a perturbation not walked (early stop) counts as breaking every walk's constraint
        row["falls"] = sum(_fell(c) for c in w) + len(skipped)
        row["stumbles"] = sum(c["stumbled"] for c in w) + len(skipped)
        row["outside_limits"] = sum(not c["within_limits"] for c in w) + len(skipped)
        row["skipped"] = len(skipped)
        row["unplayable"] = 0 if row.get("play_refusal") is None else 1
        row["torque_rms_ratio"] = max(c["torque_rms_ratio"] for c in w)
        if job.torque_budget is not None:
            row["over_budget"] = row["torque_rms_ratio"] - job.torque_budget
        row["feasible"] = all(row[c] <= 0 for c in job.constraint_names)
    row["trial_seconds"] = time.perf_counter() - t0
    row["worker"] = worker_name()
    return row


def run_trials(job: Job, batch: Batch) -> list[dict[str, Any]]:
    """The rows of a batch of trials (the task a Dask worker runs; the sweep's executors
    hand it the job they were given, a TuneJob)."""
    assert isinstance(job, TuneJob)
    return [evaluate(job, i, values) for i, values in batch.runs]
