"""``stance sweep``: a scenario over a grid of any of its keys, in this process or on Dask.

    stance sweep [SCENARIO.toml|NAME] --grid KEY=START:STOP:COUNT ... [--grid KEY=v1,v2,...]
                 [--random KEY=LOW:HIGH --samples N --seed S] [--simulate] [--check] [--walk]
                 [--workers [N]] [--scheduler ADDRESS] [--out DIR] [--resume] [--csv]
                 [--map OUTCOME]

KEY: any scenario key by its file name (trajectory.dx, control.kp, contact.kd,
scenario.engine, qp.torso_height, lift.height, ...), an alias (dx, dy, dz, lower, t_f,
duration, dt, law, engine, actuation, robot), or a model perturbation:
robot.<joint>.mass_scale, robot.<joint>.damping_scale, robot.<joint>.armature_scale,
robot.friction_scale. A one-value --grid KEY=v is a fixed override (e.g. --grid
contact.joint_limits=false).

Each run is checked (stance check: reach, singularity, joint limits) or, with --simulate,
simulated (--check: both). The runs go one after the other in this process, or with
--workers N to a local Dask cluster of N processes (one per core without N), or with
--scheduler tcp://host:port to an existing one. The results go to DIR/sweep.parquet (one
row per run; sweep.csv with --csv) and the map of an outcome to DIR/sweep.png; they are
written as tasks finish, so an interrupted sweep keeps them and --resume runs the rest.

The legacy form --dx START:STOP:COUNT --dy START:STOP:COUNT is --grid dx=... --grid dy=...;
without any axis a weight shift sweeps --dx 0:0.06:7 --dy 0:0.04:5.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from stance.budgets import MAX_RUNS, MAX_RUNS_CEILING
from stance.errors import ScenarioError

LEGACY = {"dx": "0:0.06:7", "dy": "0:0.04:5"}
OVERRIDES = (
    "law",
    "dz",
    "lower",
    "tf",
    "duration",
    "dt",
    "control_dt",
    "robot",
    "engine",
    "actuation",
    "toward",
)


def _definition(args: argparse.Namespace):
    """The sweep the command line asks for (or, for --resume with no axis, the folder's)."""
    from stance.sim_cli import scenario_from_args
    from stance.sweep.api import walk_scenario
    from stance.sweep.keys import resolve_key
    from stance.sweep.plan import Axis, Definition, parse_axis, parse_grid, parse_random

    given = args.grid or args.random or args.dx is not None or args.dy is not None
    if args.walk:
        name = walk_scenario()
        if args.scenario not in (None, name):
            raise ScenarioError(f"--walk runs the {name!r} scenario; give no SCENARIO with it")
        args.scenario = name
    if args.resume and not given:
        if args.scenario is not None or any(getattr(args, k, None) is not None for k in OVERRIDES):
            raise ScenarioError(
                "--resume with no axis takes the folder's sweep: give no SCENARIO or override "
                "(or the whole sweep again)"
            )
        return None
    legacy = {"dx": args.dx, "dy": args.dy}
    args.dx = args.dy = None
    base = scenario_from_args(args)
    if not given:
        if base.motion != "weight-shift":
            raise ScenarioError(
                f"sweep: no axis for the {base.motion!r} motion; valid: --grid KEY=... "
                "(e.g. --grid lift.height=0.01:0.03:3)"
            )
        legacy = dict(LEGACY)
    axes = [
        Axis(
            resolve_key(k, f"--{k}"),
            tuple(float(x) for x in parse_grid(v, k, args.max_runs)),
            f"--{k}",
        )
        for k, v in legacy.items()
        if v is not None
    ]
    axes += [parse_axis(spec, args.max_runs) for spec in args.grid]
    randoms = tuple(parse_random(spec) for spec in args.random)
    if args.samples and not randoms:
        raise ScenarioError("--samples N draws the --random axes; give --random KEY=LOW:HIGH")
    check = args.check or not args.simulate
    return Definition(
        base, tuple(axes), randoms, args.samples or 0, args.seed, args.simulate, check, args.step
    )


def _outcome(name: str | None, check: bool) -> str:
    """The --map outcome, refused at once when no run could have it."""
    from dataclasses import fields

    from stance.run.summary import Summary
    from stance.sweep.maps import OUTCOMES, default_outcome

    name = name or default_outcome(check)
    col = OUTCOMES.get(name, name)
    if col == "feasible" and not check:
        raise ScenarioError("--map feasible is stance check's verdict; add --check")
    known = {f.name for f in fields(Summary)} | {"feasible", "first_failure_t", "fell"}
    if col.split(".")[0] not in known and col not in OUTCOMES.values():
        raise ScenarioError(
            f"--map {name}: unknown outcome; valid: {', '.join(OUTCOMES)} or a summary key "
            "(e.g. torso_tracking_max_m, foot_slip_max_m.left)"
        )
    return col


def _report(frame: Any, d: Any, out: Path) -> int:
    """The closing lines (and a line per run for small sweeps); the exit code."""
    from stance.sweep.plan import describe

    n = len(frame)
    bad = frame[frame["status"] != "ok"] if n else frame
    if d.check and not d.simulate:
        ok = int(frame["feasible"].fillna(False).astype(bool).sum()) if "feasible" in frame else 0
        print(f"{ok} of {n} grid points feasible; results in {out}")
    else:
        done = (
            int(frame["completed"].fillna(False).astype(bool).sum()) if "completed" in frame else 0
        )
        outside = sum(_outside(v) for v in frame.get("within_limits", []))
        beyond = f" ({outside} of them outside the robot's limits)" if outside else ""
        print(f"{n} runs: {done} completed{beyond}, {len(bad)} failed to run; results in {out}")
    if n <= 40:
        for _, r in frame.iterrows():
            line = f"  {describe(d.columns, tuple(r[c] for c in d.columns))}"
            if r["status"] != "ok":
                print(f"{line}  {r['status'].upper()}: {r['error']}")
                continue
            if d.check:
                when = f"t={r['first_failure_t']:.3f} " if r["first_failure"] else ""
                line += f"  {'ok ' if r['feasible'] else 'NO '}{when}{r['first_failure']}"
            if d.simulate:
                line += (
                    f"  {'completed' if r['completed'] else 'stopped'}"
                    f"{' OUTSIDE LIMITS' if _outside(r.get('within_limits')) else ''}, rms "
                    f"{r['torso_tracking_rms_m'] * 1e3:7.3f} mm, ZMP margin "
                    f"{r['zmp_min_margin_m'] * 1e3:6.1f} mm"
                )
            print(line)
    if len(bad):
        print(
            f"stance: {len(bad)} run{'s' if len(bad) != 1 else ''} failed (their rows say "
            "why: status, error)",
            file=sys.stderr,
        )
        return 1
    return 0


def _outside(within: Any) -> bool:
    """A walk's row that left the robot's limits (``within_limits`` false; other rows: None
    or NaN)."""
    import numpy as np

    return isinstance(within, bool | np.bool_) and not within


def _sweep(args: argparse.Namespace) -> int:
    from stance.sweep.api import make_executor, run_sweep
    from stance.sweep.maps import plot_map
    from stance.sweep.plan import from_json, prepare
    from stance.sweep.store import SweepFolder

    if args.workers is not None and args.scheduler is not None:
        raise ScenarioError("give --workers N (a local cluster) or --scheduler ADDRESS, not both")
    check_cluster_options(args.workers, args.scheduler)  # input errors before any work
    d = _definition(args)
    folder = None
    if d is None:  # --resume with no axis: the folder's own sweep
        if args.out is None:
            raise ScenarioError("--resume with no axis needs --out DIR (the sweep's folder)")
        folder = SweepFolder.resume(args.out, None)
        d = from_json(folder.stored_definition or {})  # read back in resume() already
    out = Path(args.out) if args.out is not None else Path("runs") / f"{d.scenario.name}-sweep"
    if not args.quiet and 10_000 < d.n_runs <= args.max_runs:  # ~0.3 ms a run (2-core EPYC)
        print(f"sweep: checking {d.n_runs:,} runs before the first starts ...",
              file=sys.stderr, flush=True)  # fmt: skip
    runs = prepare(d, args.max_runs, args.max_steps)
    outcome = _outcome(args.map, d.check)
    if args.resume and folder is None:
        folder = SweepFolder.resume(out, d.as_json())  # refused if it is another sweep
    elif not args.resume:
        SweepFolder.check(out, overwrite=args.overwrite)  # before the cluster starts
    executor = make_executor(args.workers, args.scheduler)
    quiet = args.quiet
    try:
        if not quiet:
            _announce(executor, d, len(runs))
        if folder is None:
            folder = SweepFolder.create(out, d.as_json(), len(runs), overwrite=args.overwrite)
        title = f"{d.scenario.name}: {d.scenario.law} law, {d.scenario.engine} engine"

        def figure(frame: Any, path: Path) -> None:
            if outcome in frame:
                plot_map(frame, d.columns, outcome, path, title)
            else:
                print(f"  note: no {outcome} in these results: no map", file=sys.stderr)

        try:
            frame = run_sweep(d, runs, executor, folder, args.batch, not quiet, args.csv, figure)
        except KeyboardInterrupt:
            kept = len(folder.rows())
            print(
                f"\nstance: sweep interrupted: {kept} of {len(runs)} runs kept in {out}; "
                "--resume runs the rest",
                file=sys.stderr,
            )
            raise
    finally:
        executor.close()
    return _report(frame, d, out)


def _announce(executor: Any, d: Any, n: int) -> None:
    from stance.sweep.execute import DaskExecutor

    print(f"  sweep: {n} runs {executor.describe()}", file=sys.stderr)
    if isinstance(executor, DaskExecutor):
        if executor.dashboard:
            print(f"  Dask dashboard: {executor.dashboard}", file=sys.stderr)
        info = executor.probe()
        versions = sorted({w["stance"] for w in info.values()})
        no_lib = [w for w in info.values() if w["compiled"] is not None]
        print(
            f"  workers: stance {', '.join(versions)}; compiled step on "
            f"{len(info) - len(no_lib)} of {len(info)}",
            file=sys.stderr,
        )
        if no_lib and d.step != "python":
            print(f"  note: {no_lib[0]['worker']}: {no_lib[0]['compiled']}", file=sys.stderr)


def max_runs(text: str) -> int:
    """--max-runs: a whole number in 1..MAX_RUNS_CEILING (each run is built and checked
    before the first starts, about 0.3 ms each: 1e8 would take hours)."""
    from stance.argtypes import positive_int

    n = positive_int(text)
    if n > MAX_RUNS_CEILING:
        raise argparse.ArgumentTypeError(
            f"got {text!r}; valid: 1 .. {MAX_RUNS_CEILING:,} (split a larger sweep into "
            "several --out folders)"
        )
    return n


def check_cluster_options(workers: int | None, scheduler: str | None) -> None:
    """--workers at most twice the CPUs this process may use (each a Python process with
    its own simulations; a bigger pool is a cluster's: --scheduler); --scheduler an
    address Dask can parse (a bad one is an input error, exit 2; an address that does not
    answer is a run-time fault, exit 1)."""
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    cap = 2 * (cpus or 1)
    if workers is not None and workers > cap:
        raise ScenarioError(
            f"--workers {workers}: more processes than this machine's {cpus} CPUs can run; "
            f"valid: 1 .. {cap} (for more, start a cluster and give --scheduler ADDRESS)"
        )
    if scheduler is not None:
        from distributed.comm.addressing import parse_address, parse_host_port

        try:
            scheme, location = parse_address(scheduler)
            if scheme in ("tcp", "tls", "ws", "wss"):
                parse_host_port(location)
        except (ValueError, TypeError) as exc:
            raise ScenarioError(
                f"--scheduler {scheduler}: not an address ({exc}); valid: the address "
                "`dask scheduler` prints, e.g. tcp://host:8786"
            ) from None


def register(sub: argparse._SubParsersAction) -> None:
    from stance.argtypes import positive_int, seed
    from stance.sim_cli import add_out_arguments, add_scenario_arguments, add_step_argument

    p = sub.add_parser(
        "sweep",
        help="a scenario over a grid of any of its keys (check or simulate), on Dask",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_scenario_arguments(p)
    for a in p._actions:  # --dx/--dy take grids here
        if a.dest in ("dx", "dy"):
            a.type = str
            a.help = f"legacy grid START:STOP:COUNT [m], as --grid {a.dest}=..."
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=VALUES",
        help="an axis: KEY=START:STOP:COUNT, KEY=v1,v2,... or KEY=v (repeat)",
    )
    p.add_argument(
        "--random",
        action="append",
        default=[],
        metavar="KEY=LOW:HIGH",
        help="a random axis, uniform in [LOW, HIGH] (repeat; with --samples)",
    )
    p.add_argument(
        "--samples",
        type=positive_int,
        default=None,
        metavar="N",
        help="draws of the random axes (each with every grid point)",
    )
    p.add_argument("--seed", type=seed, default=0, metavar="S", help="of the draws (default 0)")
    p.add_argument("--simulate", action="store_true", help="simulate each run")
    p.add_argument("--check", action="store_true", help="also check each run (stance check)")
    p.add_argument("--walk", action="store_true", help="sweep the walking scenario (issue 13)")
    p.add_argument(
        "--workers",
        type=positive_int,
        nargs="?",
        const=os.cpu_count() or 1,
        default=None,
        metavar="N",
        help="run on a local Dask cluster of N processes (default: one per core)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on the Dask cluster of this scheduler (tcp://host:port)",
    )
    p.add_argument(
        "--batch",
        type=positive_int,
        default=None,
        metavar="N",
        help="runs per Dask task (default: min(50, ceil(runs / (8 workers))))",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="finish the sweep in --out: run only the runs without a row",
    )
    p.add_argument("--csv", action="store_true", help="also write sweep.csv")
    p.add_argument(
        "--map",
        default=None,
        metavar="OUTCOME",
        help="outcome of sweep.png: feasible, contacts-feasible, completed, "
        "zmp-margin, tracking-rms, fell, speed, or a summary key (default: "
        "feasible when checking, else zmp-margin)",
    )
    p.add_argument(
        "--max-runs",
        type=max_runs,
        default=MAX_RUNS,
        metavar="N",
        help=f"refuse a sweep of more than N runs (default {MAX_RUNS:,}, at most "
        f"{MAX_RUNS_CEILING:,})",
    )
    add_out_arguments(p, "runs/<scenario>-sweep/")
    p.add_argument("--quiet", action="store_true")
    add_step_argument(p)
    p.set_defaults(func=_sweep)
