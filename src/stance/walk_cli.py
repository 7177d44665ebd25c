"""``stance walk``: plan a walk, simulate it and write its results (issue 13).

The shipped ``walk`` scenario is the default; the options override its ``[walk]`` table
and its law, engine and actuation. Unless ``--duration`` is given, the run lasts the walk:
the double support before the first step, the steps, the double support after the last.
Results as ``stance simulate`` (summary.json with the walk's entries, log.npz,
joint_trajectory.csv, figures: footprints.png and gait.png beside the run's own).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any

from stance.argtypes import finite_float, goal_rate, positive_int
from stance.budgets import MAX_STEPS, check_simulation
from stance.errors import ScenarioError
from stance.model.build import RobotModel
from stance.outputs import check_output_folder
from stance.scenario import ACTUATIONS, ENGINES, Scenario, load_scenario
from stance.sim_cli import add_out_arguments, print_notes, write_run
from stance.walk.footsteps import Gait
from stance.walk.plan import gait_of
from stance.walk.stumbles import SEVERE

WALK_LAWS = ("qp", "inverse-dynamics")  # the laws that follow a walk's references


def walk_duration(g: Gait) -> float:
    """[s] the start's double support, every step, the end's double support."""
    return g.duration


def _strides(text: str) -> tuple[float, ...]:
    """``0.05`` or ``0.03,0.05,0.05,0.08``: one stride, or one per step [m]."""
    try:
        values = tuple(finite_float(x) for x in text.split(","))
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"got {text!r}; valid: a stride [m], or a comma-separated list, one per step"
        ) from None
    return values


def _vector3(text: str) -> tuple[float, float, float]:
    """``x,y,z``: an impulse [N s] in world axes."""
    parts = text.split(",")
    try:
        if len(parts) != 3:
            raise argparse.ArgumentTypeError(text)
        x, y, z = (finite_float(p) for p in parts)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"got {text!r}; valid: three numbers x,y,z [N s], e.g. 0,0.05,0"
        ) from None
    return x, y, z


def scenario_of(args: argparse.Namespace) -> Scenario:
    s = load_scenario(args.scenario or "walk")
    if s.motion != "walk":
        raise ScenarioError(
            f"{s.source}: scenario.motion is {s.motion!r}; valid: a walk scenario "
            '(motion = "walk", e.g. the shipped "walk"), or use stance simulate'
        )
    if not any(s.push_impulse) and args.push is None:  # a push's time without a push
        for flag, value in (
            ("--push-time", args.push_time),
            ("--push-duration", args.push_duration),
        ):
            if value is not None:
                raise ScenarioError(
                    f"{flag} {value:g}: there is no push to time (the scenario's push.impulse "
                    "is zero); valid: with --push X,Y,Z (an impulse [N s])"
                )
    over: dict[str, Any] = {
        "walk_steps": args.steps,
        "walk_stride": args.stride,
        "walk_lateral": args.lateral,
        "walk_turn": args.turn,
        "walk_step_time": args.step_time,
        "walk_dsp_ratio": args.dsp_ratio,
        "walk_swing_height": args.swing_height,
        "walk_leg_length": args.leg_length,
        "law": args.law,
        "engine": args.engine,
        "actuation": args.actuation,
        "goal_rate": args.goal_rate,
        "robot": args.robot,
        "control_dt": args.control_dt,
        "walk_adapt": None if args.adapt is None else args.adapt == "on",
    }
    push = {"push_impulse": args.push, "push_time": args.push_time}
    push["push_duration"] = args.push_duration
    try:
        s = s.with_overrides(**over)
        # the push is checked against the run's duration: the walk's, once its steps are known
        duration = args.duration if args.duration is not None else walk_duration(gait_of(s))
        return s.with_overrides(duration=duration, **push)
    except ScenarioError as exc:
        msg = str(exc).replace(f"{s.source}: ", f"{s.source} (with command-line overrides): ")
        raise ScenarioError(msg) from None


def print_walk(summary: dict[str, Any]) -> None:
    """The walk's lines after the run's summary."""
    done, planned = summary.get("steps_completed"), summary.get("steps_planned")
    fell = summary.get("fell")
    plan = summary.get("plan", {})
    if plan.get("gait_scaling"):
        g = plan["gait_scaling"]
        print(
            f"  note: the walk is written for a {g['written_for_leg_m']:.3f} m leg, scaled to "
            f"this robot's {g['leg_length_m']:.3f} m (lengths x {g['length_scale']:.2f}, times "
            f"x {g['time_scale']:.2f}; stance.walk.scale)"
        )
    if plan.get("strides_clipped"):
        print(
            f"  note: strides clipped to {plan['stride_limit_m'] * 1e3:.1f} mm (the legs' reach "
            f"{plan['max_stride_m'] * 1e3:.1f} mm, the servos' speed: swing foot at most "
            f"{plan['max_swing_speed_mps']:.3f} m/s on average)"
        )
    print(f"  walk: {done} of {planned} steps", end="")
    if fell:
        print(f", fell at t = {summary['fall_time']:.3f} s ({summary['fall_reason']})")
    elif not summary.get("completed"):
        print(f", the run stopped at t = {summary['t_end']:.3f} s (above)")
    else:
        print(_no_fall(summary))
    print(
        f"    distance {summary['distance_m']:.3f} m, speed {summary['speed_mps']:.3f} m/s "
        f"({summary['speed_leg_lengths_per_s']:.2f} leg lengths/s; average "
        f"{summary['average_speed_mps']:.3f} m/s)"
    )
    per = summary["zmp_min_margin_m_per_phase"]
    print(
        "    ZMP min margin: "
        + ", ".join(f"{k} support {v * 1e3:.1f} mm" for k, v in per.items() if v is not None)
    )
    slip = summary["foot_slip_max_m_per_step"]
    clear = summary["swing_clearance_min_m"]
    print(
        f"    slip per step max {max(slip, default=0.0) * 1e3:.2f} mm; swing clearance min "
        f"{(clear or 0.0) * 1e3:.1f} mm; joint speed {summary['joint_speed_limit_ratio_max']:.2f}"
        f" of the limit; torque {summary['torque_limit_ratio_max']:.2f} of the limit"
    )
    budget = summary.get("continuous_torque")
    if budget:
        over = "over" if budget["rms_ratio_max"] > 1 else "within"
        print(
            f"    continuous torque: {budget['joint']} RMS {budget['rms_nm']:.3f} N m = "
            f"{budget['rms_ratio_max']:.2f} x the servos' budget of {budget['budget_nm']:.3f} "
            f"N m ({over} it; {budget['source']})"
        )
    events = summary.get("stumbles") or []
    worst: dict[str, dict[str, Any]] = {}  # the worst of each kind
    for e in events:
        if e["kind"] not in worst or e["severity"] > worst[e["kind"]]["severity"]:
            worst[e["kind"]] = e
    for e in sorted(worst.values(), key=lambda e: e["t"]):
        print(f"    stumble ({e['kind']}, {e['severity']:.1f} x its bound): {e['detail']}")
    if len(events) > len(worst):
        print(f"    ... {len(events) - len(worst)} more stumble events in summary.json (stumbles)")


def _no_fall(summary: dict[str, Any]) -> str:
    """The walk line's end for a walk that reached its end without a fall."""
    events = summary.get("stumbles") or []
    n_severe = sum(e["severity"] >= SEVERE for e in events)
    stumbles = (
        f"it stumbles: {n_severe} of {len(events)} stumble events at {SEVERE:g} x their bound "
        "or more (below)"
    )
    why = []
    if not summary.get("within_limits", True):
        why.append("outside its limits (above)")
    if summary.get("stumbled"):
        why.append(stumbles)
    if why:
        return ", no fall, but NOT a walk this robot can do: " + "; ".join(why)
    if events:
        return (
            f", no fall; {len(events)} mild stumble events, under {SEVERE:g} x their bound (below)"
        )
    return ", no fall"


def _walk(args: argparse.Namespace) -> int:
    from stance.sim import simulate
    from stance.sim_cli import print_summary, run_done

    s = scenario_of(args)
    if s.law not in WALK_LAWS:
        raise ScenarioError(
            f"--law {s.law}: a walk needs a law that tracks its world references; valid: "
            f"{', '.join(WALK_LAWS)}"
        )
    check_simulation(s, args.max_steps)
    name = f"walk-{'servo' if s.actuation == 'servo' else s.law}"
    out = (
        Path(args.out)
        if args.out is not None
        else Path("runs") / (name + ("-mujoco" if s.engine == "mujoco" else ""))
    )
    check_output_folder(out, "walk", overwrite=args.overwrite)
    robot = RobotModel.load(s.robot)
    print_notes(robot)
    run = simulate(s, robot, progress=not args.quiet)
    if not args.quiet:
        print(f"  writing results to {out} ...", file=sys.stderr, flush=True)
    write_run(run, out, robot, figures=not args.no_figures, overwrite=args.overwrite, kind="walk")
    print_summary(run.summary, out)
    print_walk(run.summary)
    print(f"  see it in 3-D: stance view {shlex.quote(str(out))}")
    return 0 if run_done(run.summary) else 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "walk",
        help="walk: footsteps, LIPM preview control, the QP law (default: the walk scenario)",
        description="Plan a walk (footsteps, the CoM by LIPM preview control, swing feet), "
        "simulate it under the QP law and write summary.json, log.npz, joint_trajectory.csv "
        "and figures into --out. Lengths and times are for the scenario's walk.leg_length "
        "(the shipped walk: the Bioloid's 0.187 m leg): a robot with another leg walks them "
        "scaled by Froude similarity (stance.walk.scale); --leg-length 0 takes them as given. "
        "Exit 1 when the walk falls, stops, or leaves the robot's limits by far (the ZMP "
        "outside the support, torques or joint speeds over 1.5 x their limits: "
        "stance.walk.metrics), or stumbles (a swing foot striking the floor, a landing off its "
        "footprint, the torso rocking, a stance foot off the floor, at twice their bounds: "
        "stance.walk.stumbles).",
    )
    p.add_argument(
        "scenario", nargs="?", default=None, help="walk scenario (TOML or a shipped name)"
    )
    p.add_argument(
        "--steps", type=positive_int, default=None, help="footsteps, the closing one included"
    )
    p.add_argument(
        "--stride",
        type=_strides,
        default=None,
        metavar="DX",
        help="forward per step [m] (or a list)",
    )
    p.add_argument(
        "--lateral",
        type=finite_float,
        default=None,
        metavar="DY",
        help="sideways per step [m] (+ left)",
    )
    p.add_argument(
        "--turn",
        type=finite_float,
        default=None,
        metavar="DYAW",
        help="heading change per step [rad] (+ left)",
    )
    p.add_argument("--step-time", type=finite_float, default=None, metavar="T", help="one step [s]")
    p.add_argument(
        "--dsp-ratio",
        type=finite_float,
        default=None,
        metavar="R",
        help="double-support fraction of a step",
    )
    p.add_argument(
        "--swing-height", type=finite_float, default=None, help="swing foot clearance [m]"
    )
    p.add_argument(
        "--leg-length",
        type=finite_float,
        default=None,
        metavar="L",
        help="the leg [m] the gait is written for (0: this robot's, no scaling)",
    )
    p.add_argument("--law", choices=WALK_LAWS, default=None, help="torque law (default: qp)")
    p.add_argument("--engine", choices=ENGINES, default=None, help="physics (default: scenario's)")
    p.add_argument("--actuation", choices=ACTUATIONS, default=None, help="torque or servo")
    p.add_argument(
        "--goal-rate",
        type=goal_rate,
        default=None,
        metavar="HZ",
        help="servo actuation: the goals at HZ as robot play sends them (default player: "
        "robot play's rate for the robot file's bus; 0: a new goal every step)",
    )
    p.add_argument("--robot", default=None, help="robot file (default: scenario's)")
    p.add_argument(
        "--duration",
        type=finite_float,
        default=None,
        help="simulated time [s] (default: the walk's)",
    )
    p.add_argument("--control-dt", type=finite_float, default=None, help="controller period [s]")
    p.add_argument(
        "--max-steps",
        type=positive_int,
        default=MAX_STEPS,
        metavar="N",
        help="refuse a run longer than N integration steps",
    )
    p.add_argument(
        "--push",
        type=_vector3,
        default=None,
        metavar="X,Y,Z",
        help="push the torso (at the base's centre of mass) with this impulse [N s], world axes",
    )
    p.add_argument("--push-time", type=finite_float, default=None, metavar="T", help="when [s]")
    p.add_argument(
        "--adapt",
        choices=("on", "off"),
        default=None,
        help="DCM step adjustment from the measured state ([walk] adapt; the Python loop)",
    )
    p.add_argument(
        "--push-duration", type=finite_float, default=None, metavar="D", help="over [s] (0.05)"
    )
    add_out_arguments(p, "runs/walk-<law>/")
    p.add_argument("--no-figures", action="store_true", help="skip figures and animation")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_walk)
