"""A sweep from Python, and the loop that both the library and ``stance sweep`` run.

    from stance.sweep import sweep
    df = sweep("paper", grid={"dx": "0:0.06:7", "dy": "0:0.04:5",
                              "contact.joint_limits": False}, workers=2)

returns a pandas DataFrame, one row per run (columns: :mod:`stance.sweep.runner`). With
``out=DIR`` the rows are also written as they come (:mod:`stance.sweep.store`), so an
interrupted sweep keeps them and ``resume=True`` runs only the missing ones.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from stance.budgets import MAX_RUNS, MAX_STEPS
from stance.errors import ScenarioError
from stance.scenario import Scenario, load_scenario, shipped_scenarios
from stance.sweep.execute import (
    BatchFn,
    DaskExecutor,
    Executor,
    InProcess,
    batch_size,
    make_batches,
)
from stance.sweep.plan import Definition, RandomAxis, axis_from_values, prepare, resolve_key
from stance.sweep.runner import Job, run_batch
from stance.sweep.store import DONE, SweepFolder, check_kept


def walk_scenario() -> str:
    """The shipped scenario of the walking motion (issue 13), or a one-line refusal."""
    from stance.scenario import MOTIONS

    if "walk" in MOTIONS:
        for name, path in shipped_scenarios().items():
            if load_scenario(path).motion == "walk":
                return name
    raise ScenarioError(
        "--walk: the walking motion (issue 13) is not in stance yet; valid for now: a "
        "shipped scenario (paper, lift-foot) or a scenario file, with --grid on its keys"
    )


class Progress:
    """One line on stderr: runs done, failed, time, and the time left (a line per 10 %
    when stderr is not a terminal)."""

    def __init__(self, total: int, before: int, enabled: bool):
        self.total, self.done, self.enabled = total, before, enabled
        self.before, self.failed, self.t0 = before, 0, time.perf_counter()
        self.tty = sys.stderr.isatty()
        self.shown = -1

    def update(self, rows: list[dict[str, Any]]) -> None:
        self.done += len(rows)
        self.failed += sum(r.get("status") != "ok" for r in rows)
        if not self.enabled:
            return
        pct = int(100 * self.done / max(self.total, 1))
        if not self.tty and pct // 10 == self.shown // 10 and self.done < self.total:
            return
        self.shown = pct
        wall = time.perf_counter() - self.t0
        rate = (self.done - self.before) / wall if wall > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float("nan")
        bar = "#" * (pct // 4) + "." * (25 - pct // 4)
        end = "\r" if self.tty and self.done < self.total else "\n"
        print(
            f"  sweep [{bar}] {self.done}/{self.total} runs, {self.failed} failed, "
            f"{wall:.1f} s, about {left:.0f} s left",
            end=end,
            file=sys.stderr,
            flush=True,
        )


def run_sweep(
    d: Definition,
    runs: list[tuple[Any, ...]],
    executor: Executor,
    folder: SweepFolder | None = None,
    batch: int | None = None,
    progress: bool = False,
    csv: bool = False,
    figure: Any = None,
):
    """Run what is missing of ``d`` (``runs`` from :func:`prepare`) on ``executor``; the rows
    go to ``folder`` as each task finishes. Returns every row as a DataFrame."""
    import pandas as pd

    job = Job(d.scenario, tuple(d.keys), d.simulate, d.check, d.step)
    have: set[int] = set()
    if folder is not None:
        try:
            old = folder.rows()
            check_kept(old, d.columns, runs, _result_columns(d), folder.path)
        except BaseException:
            folder.close()
            raise
        if len(old):
            have = set(old.loc[old["status"].isin(DONE), "run"].astype(int))
    todo = [(i, v) for i, v in enumerate(runs) if i not in have]
    batches = make_batches(todo, batch_size(len(todo), executor.workers, batch))
    bar = Progress(len(runs), len(have), progress)
    kept: list[dict[str, Any]] = []
    for _, rows in executor.results(job, batches):
        if folder is not None:
            folder.write_rows(rows)
        else:
            kept.extend(rows)
        bar.update(rows)
    if folder is not None:
        return folder.finish(csv=csv, figure=figure)
    frame = pd.DataFrame(kept)
    return frame.sort_values("run", kind="stable").reset_index(drop=True) if len(frame) else frame


def _result_columns(d: Definition) -> list[str]:
    """The columns a run that went has (what the closing report reads)."""
    check = ["feasible", "first_failure_t", "first_failure"] if d.check else []
    return check + (["completed", "torso_tracking_rms_m", "zmp_min_margin_m"] if d.simulate else [])


def make_executor(
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    fn: BatchFn = run_batch,
) -> Executor:
    """This process (nothing given), a LocalCluster of ``workers`` processes, the cluster of
    ``scheduler`` (an address), or a Dask ``client`` of yours (left open); each batch run by
    ``fn`` (a sweep's runs; ``stance tune`` gives its trials')."""
    if client is not None:
        return DaskExecutor(client, owns_client=False, fn=fn)
    if scheduler is not None:
        return DaskExecutor.connect(scheduler, fn=fn)
    if workers is not None:
        return DaskExecutor.local(workers, fn=fn)
    return InProcess(fn)


def sweep(
    scenario: Scenario | str | Path | None = None,
    grid: Mapping[str, Any] | None = None,
    random: Mapping[str, tuple[float, float]] | None = None,
    samples: int = 0,
    seed: int = 0,
    *,
    simulate: bool = True,
    check: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    out: str | Path | None = None,
    resume: bool = False,
    overwrite: bool = False,
    csv: bool = False,
    outcome: str | None = None,
    step: str = "auto",
    batch: int | None = None,
    progress: bool = False,
    max_runs: int = MAX_RUNS,
    max_steps: int = MAX_STEPS,
):
    """Run ``scenario`` (a Scenario, a file, a shipped name; None: the paper's) over
    ``grid`` (key -> ``"START:STOP:COUNT"``, ``"v1,v2"`` or a list of values) and ``random``
    (key -> (low, high), ``samples`` draws with ``seed``): simulate each run (and/or
    ``check`` it), in this process, on ``workers`` local processes, at ``scheduler`` or on
    ``client``'s cluster. With ``out``, the rows also go to that folder as they come, with
    the map of ``outcome`` (:data:`stance.sweep.maps.OUTCOMES` or a column). Returns a
    pandas DataFrame, one row per run."""
    from stance.sweep.maps import OUTCOMES, default_outcome, plot_map

    base = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    axes = tuple(axis_from_values(k, v, max_runs) for k, v in (grid or {}).items())
    randoms = tuple(
        RandomAxis(resolve_key(k, "random"), float(lo), float(hi))
        for k, (lo, hi) in (random or {}).items()
    )
    d = Definition(base, axes, randoms, samples, seed, simulate, check, step)
    runs = prepare(d, max_runs, max_steps)
    folder = None
    if out is not None:
        folder = (
            SweepFolder.resume(out, d.as_json())
            if resume
            else SweepFolder.create(out, d.as_json(), len(runs), overwrite=overwrite)
        )
    column = OUTCOMES.get(outcome or default_outcome(check), outcome or "")

    def figure(frame, path) -> None:
        if column in frame:
            plot_map(frame, d.columns, column, path, f"{base.name}: {base.law} law")

    executor = make_executor(workers, scheduler, client)
    try:
        return run_sweep(d, runs, executor, folder, batch, progress, csv, figure)
    finally:
        executor.close()
