"""``stance tune``: search a walk's keys for speed and balance margin on perturbed robots.

    stance tune [SCENARIO.toml|NAME] --trials N [--space KEY=LOW:HIGH[:log] ...]
                [--perturb NAME:KEY=VALUE,... ...] [--torque-budget R] [--population P]
                [--seed S] [--workers [W] | --scheduler ADDRESS] [--out DIR] [--resume]

Each trial walks the scenario (the shipped walk without SCENARIO) in MuJoCo on the servos,
the goals at robot play's rate, once on each perturbation, and is kept where none falls or
stumbles, none leaves its actuators' limits and robot play takes its file at speed 1. The
search (Optuna's NSGA-II) maximises the slowest perturbation's speed and the least ZMP
margin. KEY: any numeric scenario key (stance sweep's); without --space the walk's stride,
step time, swing height and double-support share; without --perturb the shipped
perturbations (the plan's robot, a base 10 % heavier, a floor 30 % more slippery, the goals
at 19 Hz: robot play's estimate for a USB adapter). Results in DIR: trials.parquet (a row per trial, as trials finish), pareto.png,
best.toml (the fastest feasible trial of the front, a scenario file `stance walk` takes)
and study.journal (--resume continues it to --trials).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from stance.errors import ScenarioError


def base_scenario(args: argparse.Namespace):
    """The tuned scenario: SCENARIO (or the walk) in MuJoCo on the servos at the player's
    rate, the duration its walk's."""
    from stance.scenario import load_scenario
    from stance.walk.plan import gait_of
    from stance.walk_cli import walk_duration

    s = load_scenario(args.scenario or "walk")
    if s.motion != "walk":
        raise ScenarioError(f"{args.scenario}: motion {s.motion!r}; valid: a walk scenario")
    s = s.with_overrides(engine="mujoco", actuation="servo")
    if args.steps is not None:
        s = s.with_overrides(walk_steps=args.steps)
    return s.with_overrides(duration=walk_duration(gait_of(s)))


def _tune(args: argparse.Namespace) -> int:
    from stance.sweep.api import make_executor
    from stance.sweep.cli import check_cluster_options
    from stance.tune.report import pareto, plot_front, write_best
    from stance.tune.space import parse_perturbations, parse_space
    from stance.tune.study import JOURNAL, open_study, run_study
    from stance.tune.trial import TuneJob, run_trials

    if args.workers is not None and args.scheduler is not None:
        raise ScenarioError("give --workers N (a local cluster) or --scheduler ADDRESS, not both")
    check_cluster_options(args.workers, args.scheduler)
    dims = parse_space(args.space)
    perturbations = parse_perturbations(args.perturb)
    s = base_scenario(args)
    job = TuneJob(
        scenario=s,
        keys=tuple(d.key for d in dims),
        step=args.step,
        dims=dims,
        perturbations=perturbations,
        torque_budget=args.torque_budget,
        early_stop=not args.walk_all,
    )
    out = Path(args.out) if args.out is not None else Path("runs") / f"{s.name}-tune"
    if out.exists() and not out.is_dir():
        raise ScenarioError(f"--out {out}: not a folder; valid: a folder (made if absent)")
    if out.is_dir() and not (out / JOURNAL).exists() and any(out.iterdir()):
        raise ScenarioError(
            f"--out {out}: holds other files and no study; valid: a new or empty folder, or "
            "a folder stance tune wrote (with --resume)"
        )
    out.mkdir(parents=True, exist_ok=True)
    study = open_study(out, job, args.population, args.seed, args.resume)
    executor = make_executor(args.workers, args.scheduler, fn=run_trials)
    quiet = args.quiet
    if not quiet:
        print(
            f"  tune: {args.trials} trials of {s.name} ({s.walk_steps} steps) on "
            f"{len(perturbations)} robots ({', '.join(p.name for p in perturbations)}), "
            f"{executor.describe()}",
            file=sys.stderr,
        )
    try:
        try:
            frame = run_study(study, job, executor, args.trials, out, progress=not quiet)
        except KeyboardInterrupt:
            print(f"\nstance: tune interrupted; {out}: --resume continues", file=sys.stderr)
            raise
    finally:
        executor.close()
    title = f"{s.name}: {len(frame)} trials, {len(perturbations)} robots each"
    plot_front(frame, out / "pareto.png", title)
    front = pareto(frame)
    print(f"tune: {len(frame)} trials in {out / 'trials.parquet'}; figure {out / 'pareto.png'}")
    if front.empty:
        print("tune: no trial met every constraint; no best.toml (see trials.parquet)")
        return 1
    best: dict[str, Any] = front.iloc[0].to_dict()
    write_best(job, best, out / "best.toml")
    values = ", ".join(f"{d.name} = {best[d.name]:.4g}" for d in dims)
    print(f"tune: {len(front)} on the front; the fastest: trial {best['trial']}, "
          f"{best['speed_mps']:.4f} m/s, ZMP margin {1000 * best['zmp_margin_m']:.1f} mm "
          f"({values})")  # fmt: skip
    for p in perturbations:  # how robust it is: each robot's walk
        print(f"    {p.name}: {best[f'{p.name}.speed_mps']:.4f} m/s, ZMP margin "
              f"{1000 * best[f'{p.name}.zmp_margin_m']:.1f} mm, torque "
              f"{best[f'{p.name}.torque_rms_ratio']:.2f} x the continuous budget "
              f"({p.describe()})")  # fmt: skip
    found = int(frame.loc[frame["trial"] == best["trial"]].index[0]) + 1
    print(f"  found at trial {found} of {len(frame)}")
    print(f"  written: {out / 'best.toml'} (stance walk {out / 'best.toml'})")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from stance.argtypes import positive_float, positive_int, seed
    from stance.sim_cli import add_step_argument

    p = sub.add_parser(
        "tune",
        help="search a walk's keys for speed and balance on perturbed robots (Optuna, Dask)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", nargs="?", help="a walk scenario file or name (default: walk)")
    p.add_argument("--trials", type=positive_int, required=True, metavar="N",
                   help="the study's trials in all (--resume: to this count)")  # fmt: skip
    p.add_argument("--space", action="append", metavar="KEY=LOW:HIGH[:log]",
                   help="a search dimension (repeatable; default: the walk's four)")  # fmt: skip
    p.add_argument("--perturb", action="append", metavar="NAME:KEY=VALUE,...",
                   help="a robot every trial walks on (repeatable; default: four shipped)")  # fmt: skip
    p.add_argument("--steps", type=positive_int, metavar="N",
                   help="footsteps of each walk (default: the scenario's)")  # fmt: skip
    p.add_argument("--torque-budget", type=positive_float, metavar="R",
                   help="also keep the worst RMS torque within R x the servos' budget")  # fmt: skip
    p.add_argument("--walk-all", action="store_true",
                   help="walk every perturbation even where the first one fails")  # fmt: skip
    p.add_argument("--population", type=positive_int, default=16, metavar="P",
                   help="NSGA-II's population (default 16)")  # fmt: skip
    p.add_argument("--seed", type=seed, default=0, metavar="S", help="the sampler's (default 0)")
    p.add_argument("--workers", type=positive_int, nargs="?", const=os.cpu_count() or 1, metavar="W",
                   help="a local Dask cluster of W processes (one per core without W)")  # fmt: skip
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask cluster's scheduler")
    p.add_argument("--out", metavar="DIR", help="results folder (default runs/NAME-tune)")
    p.add_argument("--resume", action="store_true", help="continue the study in --out")
    p.add_argument("--quiet", action="store_true")
    add_step_argument(p)
    p.set_defaults(func=_tune)
