"""The search of ``stance tune``: an Optuna study whose trials run where a sweep's runs do.

The study (Optuna's NSGA-II, two objectives maximised, the constraints of
:mod:`stance.tune.trial` through its ``constraints_func``: a trial that breaks one is
dominated by every one that breaks none) lives in ``DIR/study.journal`` (Optuna's journal
file storage: no database), so ``--resume`` continues it: the trials it holds count
towards ``--trials``, and trials an interruption left running are marked failed (their
values are asked again as new trials by the sampler). Trials go out in waves of as many as the executor has
workers (:func:`stance.sweep.api.make_executor`: this process, a local Dask cluster, or a
scheduler's), each told to the study as its wave ends; every finished trial's row is kept in
the study (its ``row`` attribute) and ``DIR/trials.parquet`` is written again from the study
after each wave, so the table and the study never disagree.
"""

from __future__ import annotations

import math
import os
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

from stance.errors import ScenarioError
from stance.sweep.runner import Batch
from stance.tune.space import suggest
from stance.tune.trial import OBJECTIVES, TuneJob

STUDY = "stance-tune"
JOURNAL = "study.journal"
TABLE = "trials.parquet"
FLOOR = -1.0  # [m/s, m] the least objective told to the study (the row keeps -inf)


def _constraints(trial: Any) -> list[float]:
    return list(trial.user_attrs.get("constraints", [1.0]))


def open_study(folder: Path, job: TuneJob, population: int, seed: int, resume: bool):
    """The study in ``folder`` (created, or with ``resume`` loaded: refused if absent or if
    its search space differs from ``job``'s)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    path = folder / JOURNAL
    if resume and not path.is_file():
        raise ScenarioError(f"--resume: {path}: no study there; valid: a folder stance tune wrote")
    if not resume and path.exists():
        raise ScenarioError(
            f"{path}: a study is there; give --resume to continue it or another --out"
        )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # optuna's ExperimentalWarning (constraints_func)
        sampler = optuna.samplers.NSGAIISampler(
            population_size=population, seed=seed, constraints_func=_constraints
        )
    storage = JournalStorage(JournalFileBackend(str(path)))
    space = {d.name: [d.low, d.high, d.log] for d in job.dims}
    if resume:
        study = optuna.load_study(study_name=STUDY, storage=storage, sampler=sampler)
        stored = study.user_attrs.get("space")
        if stored != space:
            raise ScenarioError(
                f"--resume {folder}: its study searched {stored}; this command asks {space}; "
                "valid: the same --space (or a new --out)"
            )
        for t in study.get_trials(deepcopy=False):
            if t.state == optuna.trial.TrialState.RUNNING:
                study.tell(t.number, state=optuna.trial.TrialState.FAIL)
        return study
    study = optuna.create_study(
        study_name=STUDY, storage=storage, sampler=sampler, directions=["maximize", "maximize"]
    )
    study.set_user_attr("space", space)
    study.set_user_attr("perturbations", {p.name: p.describe() for p in job.perturbations})
    study.set_user_attr("constraints", list(job.constraint_names))
    return study


def rows(study) -> list[dict[str, Any]]:
    """Every finished trial's row, in trial order."""
    return [t.user_attrs["row"] for t in study.get_trials(deepcopy=False) if "row" in t.user_attrs]


def write_table(study, folder: Path) -> Any:
    """``DIR/trials.parquet`` from the study's rows (written aside, then moved in place)."""
    import pandas as pd

    frame = pd.DataFrame(rows(study))
    tmp = folder / f".{TABLE}.tmp"
    frame.to_parquet(tmp, index=False)
    os.replace(tmp, folder / TABLE)
    return frame


def _tell(study, trial, row: dict[str, Any], job: TuneJob) -> None:
    import optuna

    trial.set_user_attr("row", _json_safe(row))
    if row["status"] != "ok":
        study.tell(trial, state=optuna.trial.TrialState.FAIL)
        return
    trial.set_user_attr("constraints", [float(row[c]) for c in job.constraint_names])
    # told finite: a walk with no ZMP margin at all (refused, or never loaded) at FLOOR
    study.tell(trial, [max(float(row[k]), FLOOR) for k in OBJECTIVES])


def _json_safe(row: dict[str, Any]) -> dict[str, Any]:
    """Plain Python values (Optuna's journal stores JSON); NaN and infinities kept."""
    out: dict[str, Any] = {}
    for k, v in row.items():
        if hasattr(v, "item"):
            v = v.item()
        out[k] = v
    return out


def run_study(
    study,
    job: TuneJob,
    executor,
    trials: int,
    folder: Path,
    progress: bool = True,
    on_wave: Callable[[Any], None] | None = None,
):
    """Ask, run and tell trials until the study has ``trials`` finished ones; the table
    after every wave. Returns the table."""
    frame = write_table(study, folder)
    done = len(rows(study))
    while done < trials:
        wave = [study.ask() for _ in range(min(executor.workers, trials - done))]
        batches = []
        for t in wave:
            values = suggest(t, job.dims)
            batches.append(Batch(t.number, ((t.number, tuple(values.values())),)))
        by_number = {t.number: t for t in wave}
        for b, out in executor.results(job, batches):
            _tell(study, by_number[b.index], out[0], job)
            done += 1
            if progress:
                _progress(done, trials, out[0])
        frame = write_table(study, folder)
        if on_wave is not None:
            on_wave(frame)
    return frame


def _progress(done: int, trials: int, row: dict[str, Any]) -> None:
    if row["status"] != "ok":
        what = f"error: {row['error']}"
    else:
        speed, margin = row["speed_mps"], row["zmp_margin_m"]
        ok = "feasible" if row["feasible"] else "infeasible"
        m = f"{1000 * margin:.1f} mm" if math.isfinite(margin) else "-"
        what = f"{speed:.3f} m/s, ZMP margin {m}, {ok}"
    print(f"  tune: trial {row['trial']} ({done}/{trials}): {what}", file=sys.stderr, flush=True)
