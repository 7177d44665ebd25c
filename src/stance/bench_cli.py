"""``stance bench [--json] [--short] [--profile] [--walk [--walk-steps N]]``: our step
against MuJoCo and Pinocchio, and with ``--walk`` the walk's simulated seconds per wall
second in each engine beside bare ``mj_step``.

See :mod:`stance.fast.bench` and :mod:`stance.walk.bench` for what is measured. The exit
code says whether the compiled step agrees with the Python one (1e-10 on the paper's
scenario, and on the benchmarked walk with ``--walk``), never whether it is fast: timing does
not fail a run.
"""

from __future__ import annotations

import argparse
import json
from typing import Any


def _us(x: float | None) -> str:
    return "-" if x is None else f"{x:9.2f} us"


def _x(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def print_report(r: dict[str, Any]) -> None:
    m = r["machine"]
    print(
        f"stance bench ({'short' if r['short'] else 'full'}, {r['rounds']} rounds) on {m['cpu']}: "
        f"robot {r.get('robot', 'bioloid')!r} ({r.get('dof', 24)} DoF)"
    )
    print(
        f"  {m['cores']} cores, Python {m['python']}, Pinocchio {m['pinocchio']}, MuJoCo {m['mujoco']}"
    )
    if r["compiled_unavailable"]:
        print(f"  compiled step: {r['compiled_unavailable']} -- timing the Python step")
    rows = [
        (f"(a) our closed-loop step [{r['engine']}]", r["ours_step_us"]),
        (f"(b) our dynamics alone [{r['engine']}]", r["ours_dynamics_us"]),
        ("    our step, inverse-dynamics law [compiled]", r.get("ours_id_step_us")),
        ("    our step, lift-foot (schedule) [compiled]", r.get("ours_lift_step_us")),
        ("(c) MuJoCo mj_step from Python", r["mujoco_step_us"]),
        ("(d) Pinocchio constraintDynamics from Python", r["pinocchio_constraint_us"]),
        ("    Python closed-loop step", r["python_step_us"]),
        ("    Python dynamics alone", r["python_dynamics_us"]),
        (
            "    compiled dynamics, one Python call a step",
            r["compiled_dynamics_per_python_call_us"],
        ),
        ("    MuJoCo mj_step(nstep) C loop", r["mujoco_nstep_us"]),
    ]
    for name, val in rows:
        print(f"  {name:<46} {_us(val)}")
    print(f"  ratio a/c (vs MuJoCo)                          {_x(r['ratio_vs_mujoco'])}")
    print(
        f"  ratio b/d (dynamics vs Pinocchio)              {_x(r['ratio_dynamics_vs_pinocchio'])}"
    )
    print(f"  ratio a / MuJoCo's C loop                      {_x(r['ratio_vs_mujoco_nstep'])}")
    print(f"  ratio inverse dynamics / MuJoCo                {_x(r.get('ratio_id_vs_mujoco'))}")
    print(f"  ratio lift-foot / MuJoCo                       {_x(r.get('ratio_lift_vs_mujoco'))}")
    goal = r.get("qp_law_goal_ratio")
    if r.get("ratio_qp_law_vs_mujoco") is not None:
        met = "met" if r["qp_law_goal_met"] else "NOT met"
        print(
            f"  QP law a tick [compiled] / MuJoCo              {_x(r['ratio_qp_law_vs_mujoco'])}"
            f" ({_us(r['qp_law_us'])}; goal <= {goal:g} x: {met})"
        )
    if r.get("ratio_python_qp_law_vs_mujoco") is not None:
        print(
            f"  QP law a tick [Python] / MuJoCo                "
            f"{_x(r['ratio_python_qp_law_vs_mujoco'])} ({_us(r['python_qp_law_us'])})"
        )
    if r.get("ratio_qp_step_vs_mujoco") is not None:
        print(
            f"  our step, QP law [compiled] / MuJoCo           {_x(r['ratio_qp_step_vs_mujoco'])}"
            f" ({_us(r['ours_qp_step_us'])}; one QP a tick: the law's, its solve the joint reference)"
        )
    print(f"  MuJoCo contacts at the end                     {r['mujoco_contacts']}")
    laws = (("agreement", "paper's law"), ("agreement_id", "inverse dynamics"))
    for key, law in (*laws, ("agreement_qp", "QP law")):
        ag = r.get(key)
        if ag is None:
            continue
        verdict = "agree" if ag["agree"] else "DISAGREE"
        print(
            f"  compiled vs Python ({law}) over {ag['duration_s']} s: max |diff| "
            f"{ag['max_abs_diff']:.2e} (tolerance {ag['tolerance']:.0e}), events equal "
            f"{ag['events_equal']}: {verdict}"
        )
    for key, val in (r.get("cold_start") or {}).items():
        shown = "   failed" if val is None else f"{val:9.2f} s"
        print(f"  cold start {key:<36} {shown}")
    if "walk_steps" in r:
        print(f"  the walk, {r['walk_steps']} footsteps, simulated s per wall s:")
        for name, label in (
            ("stance", "our engine, QP torques"),
            ("stance_python", "our engine, QP torques, Python loop"),
            ("mujoco_servo", "MuJoCo, servos at the player's rate"),
            ("bare_mujoco", "bare mj_step, same scene"),
        ):
            run = r["walk"][name]
            step = f" [{run['step']}]" if "step" in run else ""
            fell = " (fell)" if run.get("fell") else ""
            print(f"    {label + step:<52} {run['sim_s_per_wall_s']:8.3f}{fell}")
        par = r["walk_parity"]
        if par["agree"] is None:
            print(f"  compiled vs Python (walk): not run: {par['reason']}")
        else:
            verdict = "agree" if par["agree"] else "DISAGREE"
            print(
                f"  compiled vs Python (the walk): max |diff| "
                f"{par['max_abs_diff']:.2e} ({par['worst_array']}; tolerance "
                f"{par['tolerance']:.0e}), events equal {par['events_equal']}: {verdict}"
            )
    prof = r.get("profile")
    if prof:
        print("  compiled step profile [us]: " + ", ".join(f"{k} {v}" for k, v in prof.items()))


def _bench(args: argparse.Namespace) -> int:
    from stance.fast.bench import profile, run
    from stance.fast.library import available

    if args.robot is not None:
        from stance.model.build import RobotModel
        from stance.sim_cli import print_notes

        print_notes(RobotModel.load(args.robot))
    r = run(short=args.short, robot_file=args.robot)
    if args.profile and available() and args.robot is None:
        r["profile"] = profile()
    if args.walk:
        from stance.walk.bench import walk_keys

        say = None if args.json else print
        if say is not None:
            print(f"stance bench: the walk ({args.walk_steps} footsteps) in each engine ...")
        r |= walk_keys(args.walk_steps, say=say)
    if args.json:
        print(json.dumps(r, indent=2))
    else:
        print_report(r)
    keys = ("agreement", "agreement_id", "agreement_qp")
    agree = [r[key]["agree"] for key in keys if r.get(key)]
    if args.walk and r["walk_parity"]["agree"] is not None:
        agree.append(r["walk_parity"]["agree"])
    return 0 if all(agree) else 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="time our step against MuJoCo and Pinocchio",
        description="Median time per step of our closed-loop step and dynamics against "
        "MuJoCo's mj_step and Pinocchio's constraintDynamics on the paper's scenario, and "
        "the numerical agreement of the compiled step with the Python one.",
    )
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--short", action="store_true", help="a quick run (CI): a few rounds")
    p.add_argument("--profile", action="store_true", help="add the compiled step's profile")
    p.add_argument(
        "--robot",
        default=None,
        metavar="FILE",
        help="another robot file (GRyMA or URDF): the paper's scenario from its own posture",
    )
    p.add_argument(
        "--walk",
        action="store_true",
        help="add the walk in each engine (simulated s per wall s, beside bare mj_step) and "
        "the compiled walk's agreement with the Python loop (minutes)",
    )
    p.add_argument(
        "--walk-steps",
        type=_steps,
        default=20,
        metavar="N",
        help="footsteps of the benchmarked walk (default 20; at least 2)",
    )
    p.set_defaults(func=_bench)


def _steps(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 2:
        raise argparse.ArgumentTypeError(f"{text!r}: a whole number of footsteps, 2 or more")
    return n
