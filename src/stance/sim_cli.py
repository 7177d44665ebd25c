"""``stance simulate``: run a scenario and write its results atomically into one folder."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path
from typing import Any

import numpy as np

from stance.argtypes import finite_float, goal_rate, positive_int
from stance.budgets import MAX_STEPS, check_simulation
from stance.errors import ScenarioError
from stance.hardware.trajectory_file import servo_line, simulated_line
from stance.model.build import RobotModel
from stance.motions import SCENARIO_FLAGS, check_flags
from stance.outputs import atomic_folder, check_output_folder
from stance.scenario import ACTUATIONS, ENGINES, LAWS, Scenario, load_scenario


def add_scenario_arguments(p: argparse.ArgumentParser) -> None:
    """SCENARIO and the overrides shared by ``simulate`` and ``check``."""
    p.add_argument(
        "scenario",
        nargs="?",
        default=None,
        help="scenario file (TOML) or the name of a shipped one (--list); default: the "
        "paper's experiment",
    )
    p.add_argument("--law", choices=LAWS, default=None, help="torque law (default: scenario's)")
    p.add_argument("--dx", type=finite_float, default=None, help="torso displacement x [m]")
    p.add_argument("--dy", type=finite_float, default=None, help="torso displacement y [m]")
    p.add_argument("--dz", type=finite_float, default=None, help="torso swing height z [m]")
    p.add_argument(
        "--lower",
        type=finite_float,
        default=None,
        help="the torso also goes down by this over t_f [m] (what stance check suggests "
        "when the path is out of reach)",
    )
    p.add_argument(
        "--toward",
        default=None,
        metavar="FOOT",
        help="move the torso over that foot's sole centre (left, right: the robot's feet), "
        "unloading the other foot; replaces --dx and --dy",
    )
    p.add_argument("--tf", type=finite_float, default=None, help="trajectory duration t_f [s]")
    p.add_argument("--duration", type=finite_float, default=None, help="simulated time [s]")
    p.add_argument("--dt", type=finite_float, default=None, help="integration step [s]")
    p.add_argument("--control-dt", type=finite_float, default=None, help="controller period [s]")
    p.add_argument(
        "--robot",
        default=None,
        help="robot file (TOML: a GRyMA table or a URDF's); default: scenario's. A scenario's "
        "initial.q is for its own robot: another robot starts from its own posture",
    )
    p.add_argument(
        "--max-steps",
        type=positive_int,
        default=MAX_STEPS,
        metavar="N",
        help="refuse a run longer than N steps (simulate: duration / dt; check: t_f / 5 ms "
        f"samples; default {MAX_STEPS:,}, about 320 MB of log for the Bioloid)",
    )
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default=None,
        help="physics: stance (feet welded, eq. 1-4) or mujoco (real foot contacts); "
        "default: scenario's",
    )
    p.add_argument(
        "--actuation",
        choices=ACTUATIONS,
        default=None,
        help="torque (the law) or servo (AX-12A servos track joint_trajectory.csv); "
        "default: scenario's",
    )
    p.add_argument(
        "--goal-rate",
        type=goal_rate,
        default=None,
        metavar="HZ",
        help="servo actuation: the servos' goals at HZ as robot play sends them; player (the "
        "default): robot play's rate for the robot file's bus; 0: a new goal every step",
    )


def add_out_arguments(p: argparse.ArgumentParser, default: str) -> None:
    """--out and --overwrite of a command that writes a run folder (see stance.outputs)."""
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help=f"output folder (default: {default}); an existing one is replaced only when it "
        "holds a previous run of this command",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="also replace a previous run of another stance command there (never a folder "
        "with files stance did not write)",
    )


def add_step_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--step",
        choices=("auto", "compiled", "python"),
        default="auto",
        help="implementation of the loop: auto (default) runs the whole loop compiled where "
        "stance.fast is built and covers the run (our engine under torques, MuJoCo on the "
        "servos), else MuJoCo's loop with the compiled law and substeps; compiled insists "
        "on the fused loop; python runs every step in Python (the reference)",
    )


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    s = load_scenario(args.scenario)
    given = {flag: getattr(args, flag[2:], None) for flag in SCENARIO_FLAGS}
    check_flags(s.motion, given, s.name, SCENARIO_FLAGS)  # a flag the motion never reads
    if args.toward is not None and (args.dx is not None or args.dy is not None):
        raise ScenarioError("--toward: replaces --dx and --dy; valid: give --toward or them")
    over = dict(
        toward=args.toward,
        law=args.law,
        dx=args.dx,
        dy=args.dy,
        dz=args.dz,
        lower=getattr(args, "lower", None),
        t_f=args.tf,
        duration=args.duration,
        dt=args.dt,
        control_dt=args.control_dt,
        robot=args.robot,
        engine=getattr(args, "engine", None),
        actuation=getattr(args, "actuation", None),
        goal_rate=getattr(args, "goal_rate", None),
    )
    if args.tf is not None and args.duration is None and args.tf > s.duration:
        over["duration"] = args.tf
    if args.dt is not None and args.control_dt is None and args.dt > 0:
        ratio = s.control_dt / args.dt  # keep the scenario's control period when it still fits
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            over["control_dt"] = args.dt
    try:
        return s.with_overrides(**over)
    except ScenarioError as exc:
        msg = str(exc).replace(f"{s.source}: ", f"{s.source} (with command-line overrides): ")
        raise ScenarioError(msg) from None


def print_notes(robot: RobotModel) -> None:
    """What loading the robot fixed (URDF pitfalls), one line each on stderr."""
    for note in robot.notes:
        print(f"stance: note: {robot.description.source}: {note}", file=sys.stderr)


def joint_trajectory_rows(log, every: int) -> tuple[list[str], np.ndarray]:
    """The joint trajectory servos track (``servo_goal``) at the controller rate: header and
    (m, 1 + n) rows."""
    idx = np.arange(0, len(log), every)
    goals = log["servo_goal"] if "servo_goal" in log.arrays else log["joint_ref"]
    rows = np.column_stack([log["t"][idx], goals[idx]])
    return ["time", *log.meta["joint_names"]], rows


def simulated_goal_rate(summary: dict[str, Any]) -> float:
    """The rate [Hz] the run's servo goals were simulated at, as robot play would send them
    (the summary's ``servo_goals``); 0 when they were not played at a rate: a new goal
    every step (``goal_rate = 0``, no servo map) or torque actuation (no goals played)."""
    info = summary.get("servo_goals")
    if isinstance(info, dict) and info.get("played") and info.get("rate_hz"):
        return float(info["rate_hz"])
    return 0.0


def write_trajectory(run, path: Path) -> None:
    """The run's ``joint_trajectory.csv`` (what ``stance robot play`` reads) at ``path``."""
    every = int(round(run.log.meta["control_dt"] / run.log.meta["dt"]))
    header, rows = joint_trajectory_rows(run.log, every)
    with open(path, "w") as fh:
        if isinstance(run.log.meta.get("servo_bus"), dict):
            fh.write(servo_line(run.log.meta["servo_bus"]) + "\n")
        fh.write(simulated_line(simulated_goal_rate(run.summary)) + "\n")
        fh.write(",".join(header) + "\n")
        for r in rows:
            fh.write(",".join(f"{x:.6f}" if i == 0 else f"{x:.8f}" for i, x in enumerate(r)) + "\n")


def write_run(
    run,
    out: str | Path,
    robot: RobotModel,
    figures: bool = True,
    overwrite: bool = False,
    kind: str = "simulate",
) -> list[str]:
    """Write summary.json, log.npz, joint_trajectory.csv and figures into ``out``, atomically
    and only where a run may go (:func:`stance.outputs.atomic_folder`). ``kind`` is the
    command the marker names ("simulate", "walk"): a run of another kind is replaced only
    with ``--overwrite``."""
    with atomic_folder(out, kind, overwrite=overwrite) as tmp:
        run.log.save(tmp / "log.npz")
        write_trajectory(run, tmp / "joint_trajectory.csv")
        names = ["summary.json", "log.npz", "joint_trajectory.csv"]
        if figures:
            from stance.report.figures import write_figures

            names += [p.name for p in write_figures(run.log, robot, tmp, run.summary["events"])]
        with open(tmp / "summary.json", "w") as fh:
            json.dump(run.summary, fh, indent=2, default=_json_default)
            fh.write("\n")
    return names


def _json_default(x: Any) -> Any:
    if isinstance(x, np.floating | np.integer):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(type(x))


def print_summary(summary: dict[str, Any], out: Path | None = None) -> None:
    rows = [
        ("completed", summary["completed"]),
        ("t_end [s]", f"{summary['t_end']:.3f}"),
        ("ZMP inside support", summary["zmp_inside_support"]),
        ("ZMP min margin [mm]", f"{summary['zmp_min_margin_m'] * 1e3:.2f}"),
        (
            "torso tracking RMS / max [mm]",
            f"{summary['torso_tracking_rms_m'] * 1e3:.3f} / "
            f"{summary['torso_tracking_max_m'] * 1e3:.3f}",
        ),
        ("contact position error max [mm]", f"{summary['contact_position_error_max_m'] * 1e3:.4f}"),
        (
            "min leg singular value",
            ", ".join(f"{k} {v:.4f}" for k, v in summary["min_leg_singular_value"].items()),
        ),
        *_foot_rows(summary),
        ("wall time [s]", f"{summary['wall_time_s']:.2f} ({summary.get('step', 'python')} loop)"),
    ]
    print(
        f"scenario {summary['scenario']!r}, law {summary['law']!r}, "
        f"engine {summary.get('engine', 'stance')!r}, "
        f"actuation {summary.get('actuation', 'torque')!r}"
    )
    for k, v in rows:
        print(f"  {k:<34} {v}")
    if summary["events"]:
        print("  events:")
        for e in summary["events"]:
            print(f"    t = {e['t']:.3f} s  {e['kind']:<16} {e['detail']}")
    if summary.get("failure"):
        print(f"  stopped: {summary['failure']}")
    for limit in summary.get("limits_exceeded") or []:  # a walk's (stance.walk.metrics)
        print(f"  outside the robot's limits: {limit['detail']}")
    if out is not None:
        print(f"  results in {out}")


def run_done(summary: dict[str, Any]) -> bool:
    """A run that is done (exit 0): it reached its end, and a walk did not fall, leave the
    robot's limits by far (``within_limits``, :mod:`stance.walk.metrics`) nor stumble
    (``stumbled``, :mod:`stance.walk.stumbles`): ``stance simulate`` of a walk as ``stance
    walk``."""
    return bool(
        summary["completed"]
        and not summary.get("fell")
        and summary.get("within_limits", True)
        and not summary.get("stumbled")
    )


def default_run_name(s: Scenario) -> str:
    """``<scenario>-<law>``, or ``<scenario>-servo`` for servo actuation, then
    ``-mujoco`` for the MuJoCo engine: ``paper-paper``, ``paper-servo-mujoco``."""
    name = f"{s.name}-{'servo' if s.actuation == 'servo' else s.law}"
    return name + ("-mujoco" if s.engine == "mujoco" else "")


def _foot_rows(summary: dict[str, Any]) -> list[tuple[str, Any]]:
    """Foot lift / slip [mm] and tipping per foot, where the summary has them."""
    if "foot_lift_max_m" not in summary:
        return []
    lift, slip = summary["foot_lift_max_m"], summary["foot_slip_max_m"]
    tip = summary.get("foot_tipping", {})
    return [
        (
            "foot lift / slip max [mm], tipping",
            ", ".join(
                f"{f} {lift[f] * 1e3:.3f} / {slip[f] * 1e3:.3f}{' tips' if tip.get(f) else ''}"
                for f in lift
            ),
        )
    ]


def list_scenarios() -> int:
    """Print the shipped scenarios, one a line: name, motion, what it is."""
    from stance.scenario import load_scenario, shipped_scenarios

    for name, path in shipped_scenarios().items():
        s = load_scenario(path)
        first = path.read_text().splitlines()[0].lstrip("# ").strip()
        print(f"{name:<12} {s.motion:<13} {first}")
    return 0


def _simulate(args: argparse.Namespace) -> int:
    from stance.sim import simulate

    if args.list:
        return list_scenarios()
    s = scenario_from_args(args)
    check_simulation(s, args.max_steps)  # before anything is allocated
    out = Path(args.out) if args.out is not None else Path("runs") / default_run_name(s)
    check_output_folder(out, "simulate", overwrite=args.overwrite)  # before the run, not after
    robot = RobotModel.load(s.robot)
    print_notes(robot)
    run = simulate(s, robot, progress=not args.quiet, step=args.step)
    if not args.quiet:
        what = "results" if args.no_figures else "results, figures and animation"
        print(f"  writing {what} to {out} ...", file=sys.stderr, flush=True)
    write_run(run, out, robot, figures=not args.no_figures, overwrite=args.overwrite)
    print_summary(run.summary, out)
    print(f"  see it in 3-D: stance view {shlex.quote(str(out))}")
    return 0 if run_done(run.summary) else 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="run a scenario (default: the paper's experiment)",
        description="Simulate the double-support phase and write summary.json, "
        "log.npz, joint_trajectory.csv and figures into --out.",
    )
    add_scenario_arguments(p)
    add_out_arguments(p, "runs/<scenario>-<law>/")
    p.add_argument("--no-figures", action="store_true", help="skip figures and animation")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--list", action="store_true", help="list the shipped scenarios and exit")
    add_step_argument(p)
    p.set_defaults(func=_simulate)
