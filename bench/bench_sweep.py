"""Sweeps on Dask against bare in-process runs (issue 15), in one run.

    .venv/bin/python bench/bench_sweep.py               # the full benchmark (about 2 min)
    .venv/bin/python bench/bench_sweep.py --out r.json  # ... and written as JSON
    .venv/bin/python bench/bench_sweep.py --short       # a quick run (seconds)

The paper's scenario (paper law, compiled step, ``contact.joint_limits = false``: the
compiled loop does not hold joints at limits) over a 2-D grid of (dx, dy). Measured:

1. ``ratio_cluster_1_worker``: the per-run cost through a 1-worker LocalCluster (tasks,
   transfer, the Parquet writer in this process) over a bare in-process loop of
   :func:`stance.sim.simulate` on the same runs, in interleaved rounds, the median of the
   rounds' ratios (a machine that gets busier during the run does not favour one side);
2. ``speedup_2_vs_1``: the wall time of the same runs on 1 worker over 2 workers (clusters
   started beforehand, not counted), beside ``speedup_bare_2_vs_1``, the same for two plain
   processes without Dask (what the machine gives two processes at that moment: on a
   shared machine the cores others use are not ours); the four in interleaved rounds,
   each speed-up the median of the rounds';
3. ``sweep_wall_s``: ``--runs`` runs on 2 workers end to end as ``stance sweep --workers 2``
   does it (cluster start, tasks, Parquet, the map), and the per-run cost there against the
   bare one (``ratio_cluster_2_workers`` = wall x 2 / runs over the bare per-run time;
   ``..._after_start``: without the cluster's start, ``sweep_cluster_start_s``);

and the machine's load average and the cores busy with others' work (``/proc/stat`` over 3
s while the benchmark waits) before and after: on a shared machine the cores others use
are not ours (a 2-core machine with one core busy elsewhere gives 2 workers one core).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from stance.model.build import RobotModel
from stance.scenario import load_scenario
from stance.sim import simulate
from stance.sweep.api import run_sweep
from stance.sweep.execute import DaskExecutor
from stance.sweep.plan import Definition, axis_from_values, prepare


def busy_cores(seconds: float = 3.0) -> float | None:
    """Cores busy [-] over ``seconds`` while this benchmark waits (others' work), from
    /proc/stat (Linux; None elsewhere)."""

    def ticks() -> list[int]:
        with open("/proc/stat") as fh:
            return [int(x) for x in fh.readline().split()[1:]]

    try:
        a = ticks()
        time.sleep(seconds)
        b = ticks()
    except OSError:
        return None
    d = [y - x for x, y in zip(a, b, strict=False)]
    hz = os.sysconf("SC_CLK_TCK")
    return (d[0] + d[1] + d[2]) / hz / seconds  # user, nice, system


def definition(n: int) -> Definition:
    """About ``n`` runs of the paper's weight shift over (dx, dy)."""
    nx = max(1, int(round(np.sqrt(n * 1.6))))
    ny = max(1, int(np.ceil(n / nx)))
    base = load_scenario("paper")
    axes = (
        axis_from_values("dx", f"0:0.05:{nx}"),
        axis_from_values("dy", f"0:0.03:{ny}"),
        axis_from_values("contact.joint_limits", [False]),
    )
    return Definition(base, axes, simulate=True, step="compiled")


def bare(d: Definition, runs: list, robot: RobotModel) -> float:
    """Wall time [s] of the runs in a plain loop of simulate() in this process."""
    from stance.sweep.keys import apply

    t0 = time.perf_counter()
    for values in runs:
        s, _, _ = apply(d.scenario, dict(zip(d.keys, values, strict=True)))
        simulate(s, robot, step="compiled")
    return time.perf_counter() - t0


def _bare_part(job: tuple) -> float:
    """A bare loop in a child process (for the machine's own 2-process speed-up)."""
    d, runs = job
    return bare(d, runs, RobotModel.load())


def bare_two_processes(pool, d: Definition, runs: list) -> float:
    """Wall time [s] of the runs split over the two plain processes of ``pool``."""
    t0 = time.perf_counter()
    pool.map(_bare_part, [(d, runs[0::2]), (d, runs[1::2])])
    return time.perf_counter() - t0


def through(executor: DaskExecutor, d: Definition, runs: list, folder_root: Path) -> float:
    """Wall time [s] of the runs on ``executor``, written to a fresh sweep folder."""
    from stance.sweep.store import SweepFolder

    out = Path(tempfile.mkdtemp(dir=folder_root)) / "sweep"
    t0 = time.perf_counter()
    folder = SweepFolder.create(out, d.as_json(), len(runs))
    frame = run_sweep(d, runs, executor, folder)
    wall = time.perf_counter() - t0
    assert len(frame) == len(runs) and (frame["status"] == "ok").all(), frame["error"].dropna()
    return wall


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--runs", type=int, default=1000, help="runs of the end-to-end sweep")
    p.add_argument("--rounds", type=int, default=3, help="interleaved rounds of each ratio")
    p.add_argument("--round-runs", type=int, default=60, help="runs per round")
    p.add_argument("--speedup-runs", type=int, default=120, help="runs of the 1 vs 2 test")
    p.add_argument("--short", action="store_true", help="a quick run (20 runs)")
    p.add_argument("--out", type=Path, default=None, help="write the results as JSON here")
    args = p.parse_args(argv)
    if args.short:
        args.runs, args.rounds, args.round_runs, args.speedup_runs = 20, 1, 10, 10
    from stance.fast.library import unavailable_reason

    if unavailable_reason() is not None:
        print(f"bench_sweep: the compiled step is needed: {unavailable_reason()}")
        return 1
    r: dict = {"cores": os.cpu_count(), "load_before": list(os.getloadavg())}
    r["busy_cores_before"] = busy_cores()  # what others use of the machine when we start
    robot = RobotModel.load()
    root = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    d = definition(args.round_runs)
    runs = prepare(d)[: args.round_runs]
    bare(d, runs[:3], robot)  # warm: imports, the library
    ratios, bare_per_run = [], []
    one = DaskExecutor.local(1, dashboard=False)
    try:
        through(one, d, runs[:3], root)  # warm: the worker's imports
        for _ in range(args.rounds):
            tb = bare(d, runs, robot) / len(runs)
            tc = through(one, d, runs, root) / len(runs)
            ratios.append(tc / tb)
            bare_per_run.append(tb)
        r["bare_per_run_s"] = statistics.median(bare_per_run)
        r["ratio_cluster_1_worker"] = statistics.median(ratios)
        r["ratio_rounds"] = ratios
    finally:
        one.close()
    # 1 vs 2 workers, and 1 vs 2 plain processes, in interleaved rounds (clusters and pool
    # started beforehand): the machine's own speed-up at the same moments is the reference
    import multiprocessing

    ds = definition(args.speedup_runs)
    sruns = prepare(ds)[: args.speedup_runs]
    r["speedup_runs"] = len(sruns)
    one, two = DaskExecutor.local(1, dashboard=False), DaskExecutor.local(2, dashboard=False)
    pool = multiprocessing.get_context("spawn").Pool(2)
    walls: dict[str, list[float]] = {"dask_1": [], "dask_2": [], "bare_1": [], "bare_2": []}
    try:
        through(one, d, runs[:3], root), through(two, d, runs[:4], root)  # warm
        pool.map(_bare_part, [(d, runs[:2]), (d, runs[:2])])
        for _ in range(args.rounds):
            walls["dask_1"].append(through(one, ds, sruns, root))
            walls["dask_2"].append(through(two, ds, sruns, root))
            walls["bare_1"].append(bare(ds, sruns, robot))
            walls["bare_2"].append(bare_two_processes(pool, ds, sruns))
    finally:
        pool.close()
        pool.join()
        one.close()
        two.close()
    ratio = statistics.median
    r["speedup_2_vs_1"] = ratio(
        a / b for a, b in zip(walls["dask_1"], walls["dask_2"], strict=True)
    )
    r["speedup_bare_2_vs_1"] = ratio(
        a / b for a, b in zip(walls["bare_1"], walls["bare_2"], strict=True)
    )
    r["speedup_walls_s"] = walls
    dn = definition(args.runs)
    t0 = time.perf_counter()
    from stance.sweep.maps import plot_map
    from stance.sweep.store import SweepFolder

    nruns = prepare(dn)[: args.runs]
    folder = SweepFolder.create(root / "end-to-end", dn.as_json(), len(nruns))
    executor = DaskExecutor.local(2)
    r["sweep_cluster_start_s"] = time.perf_counter() - t0
    try:
        frame = run_sweep(
            dn,
            nruns,
            executor,
            folder,
            figure=lambda f, path: plot_map(f, dn.columns, "zmp_min_margin_m", path, "paper"),
        )
    finally:
        executor.close()
    wall = time.perf_counter() - t0
    r |= {
        "sweep_runs": len(frame),
        "sweep_ok": int((frame["status"] == "ok").sum()),
        "sweep_wall_s": wall,
        "sweep_worker_mean_run_s": float(frame["run_seconds"].mean()),
        "ratio_cluster_2_workers": wall * 2 / len(frame) / r["bare_per_run_s"],
        "ratio_cluster_2_workers_after_start": (wall - r["sweep_cluster_start_s"])
        * 2
        / len(frame)
        / r["bare_per_run_s"],
        "load_after": list(os.getloadavg()),
    }
    r["busy_cores_after"] = busy_cores()
    shutil.rmtree(root)  # this benchmark's own temporary folder
    for k, v in r.items():
        print(f"  {k:<28} {v if not isinstance(v, float) else f'{v:.4g}'}")
    if args.out is not None:
        from stance.output_files import write_text

        write_text(args.out, json.dumps(r, indent=2) + "\n", "--out", overwrite=True)
        print(f"results in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
