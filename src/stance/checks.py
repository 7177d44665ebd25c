"""Feasibility of a scenario before any simulation: ``stance check``.

A weight shift is sampled over its t_f (it stands still after it), another motion (a lift,
a walk) over its whole duration (:func:`stance.budgets.checked_span`).

The torso reference of eq. (5) fixes each foot's desired pose relative to the torso
(``x0 - Delta(t)``, see :mod:`stance.control.operational`). For samples along the
trajectory we solve each leg's inverse kinematics for that pose (Newton steps with a
lightly damped pseudo-inverse, warm-started from the previous sample) and report:

* reach: the hip-to-ankle distance against the leg's reach (thigh + shank); a pose
  the leg cannot reach (IK residual above ``ik_tol``) is a failure;
* singularity: ``sigma_min(J_a)`` below the scenario's damping threshold, where the
  controller's damped least squares engages and tracking degrades;
* joint limits of the robot file, violated by the IK solution.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from stance.budgets import checked_span
from stance.kinematics import foot_jacobian, solve_leg_ik
from stance.legs import leg_extension, leg_geometry
from stance.model.build import RobotModel
from stance.scenario import Scenario

SAMPLE_STEP = 0.005  # [s] stance check samples the reference this often


@dataclass(frozen=True)
class Finding:
    t: float  # [s] first time it happens
    foot: str
    kind: str  # "reach", "singularity", "joint limit"
    detail: str


@dataclass
class CheckReport:
    feasible: bool
    findings: list[Finding] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    extension: dict[str, list[float]] = field(default_factory=dict)  # [m]
    reach: dict[str, float] = field(default_factory=dict)
    sigma_min: dict[str, list[float]] = field(default_factory=dict)
    ik_residual: dict[str, list[float]] = field(default_factory=dict)
    move: tuple[float, float] | None = (0.0, 0.0)  # [m] the torso's dx, dy (``toward``
    # resolved); None: a motion that is no weight shift (its [trajectory] is not read)

    def as_dict(self) -> dict[str, Any]:
        return {
            "feasible": self.feasible,
            "findings": [asdict(f) for f in self.findings],
            "reach_m": self.reach,
            "max_extension_m": {k: max(v) for k, v in self.extension.items()},
            "min_sigma": {k: min(v) for k, v in self.sigma_min.items()},
            "max_ik_residual": {k: max(v) for k, v in self.ik_residual.items()},
            "torso_move_m": list(self.move) if self.move is not None else None,
        }


def check_scenario(
    s: Scenario,
    robot: RobotModel | None = None,
    step: float = SAMPLE_STEP,
    ik_tol: float = 1e-5,
    first_only: bool = False,
) -> CheckReport:
    """Sample the reference every ``step`` seconds over [0, t_f] and check each leg.
    ``first_only``: stop at the first finding (a yes/no verdict, as :func:`suggest` asks:
    an unreachable sample costs the IK's whole iteration budget, and every later one too)."""
    from stance.run.setup import make_controller, make_setup

    setup = make_setup(s, robot)  # it checks the initial posture (setup_checks)
    robot, q0 = setup.robot, setup.q0
    ctrl = make_controller(setup, "commanded")
    times = np.arange(0.0, checked_span(s) + 1e-12, step)
    move = (setup.scenario.dx, setup.scenario.dy) if s.motion == "weight-shift" else None
    report = CheckReport(True, times=times.tolist(), move=move)
    first: dict[tuple[str, str], Finding] = {}
    for foot in robot.feet:
        geom = leg_geometry(robot, foot)
        report.reach[foot] = geom.reach
        ext, sig, res = [], [], []
        q = q0.copy()
        for t in times:
            x_d, _, _ = ctrl.foot_reference(foot, float(t))
            q, r = solve_leg_ik(robot, q, foot, x_d)
            e = leg_extension(robot, q, geom)
            _, J = foot_jacobian(robot, q, foot)
            smin = float(np.linalg.svd(J, compute_uv=False)[-1])
            ext.append(e)
            sig.append(smin)
            res.append(r)
            key_r = (foot, "reach")
            if (r > ik_tol or e >= geom.reach - 1e-4) and key_r not in first:
                what = "unreachable" if r > ik_tol else "straight"
                first[key_r] = Finding(
                    float(t),
                    foot,
                    "reach",
                    f"{foot} leg {what}: hip-ankle {e:.4f} m of reach "
                    f"{geom.reach:.4f} m (IK residual {r * 1e3:.2f} mm)",
                )
            if smin < s.dls_threshold and (foot, "singularity") not in first:
                first[(foot, "singularity")] = Finding(
                    float(t),
                    foot,
                    "singularity",
                    f"{foot} leg: sigma_min(J_a) = {smin:.4f} < {s.dls_threshold} "
                    "(damped least squares engages)",
                )
            for i in robot.feet[foot].leg_q:
                j = robot.description.joints[i - 7]
                if (
                    not (j.lower - 1e-9 <= q[i] <= j.upper + 1e-9)
                    and (foot, "limit-" + j.name) not in first
                ):
                    first[(foot, "limit-" + j.name)] = Finding(
                        float(t),
                        foot,
                        "joint limit",
                        f"{j.name} = {q[i]:+.4f} rad outside [{j.lower:+.3f}, {j.upper:+.3f}]",
                    )
            if first_only and first:
                break
        report.extension[foot] = ext
        report.sigma_min[foot] = sig
        report.ik_residual[foot] = res
        if first_only and first:
            break
    report.findings = sorted(first.values(), key=lambda f: f.t)
    report.feasible = not report.findings
    return report


@dataclass(frozen=True)
class WayOut:
    """What makes an infeasible weight shift feasible, by inverse kinematics (issue 12)."""

    lower: float | None  # [m] the smallest lowering of the torso, None if none (LOWER_MAX)
    scale: float  # the largest fraction of (dx, dy) reachable at the scenario's height
    dx: float  # [m] that displacement
    dy: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


LOWER_MAX = 0.3  # [fraction of the shortest leg's reach] the deepest lowering tried
LOWER_STEP = 2e-3  # [m] the lowering is scanned in these steps, then refined
LOWER_TOL = 5e-4  # [m] the lowering is found to this
SCALE_TOL = 0.01  # the displacement's fraction is found to this


def suggest(s: Scenario, robot: RobotModel | None = None) -> WayOut:
    """The way out of an infeasible weight shift, each found by bisection on ``check``:
    the smallest lowering of the torso over t_f (``[trajectory] lower``) that makes the
    scenario feasible (scanned upward in LOWER_STEP, then bisected: feasibility is not
    monotonic, a lowering too deep fails on the knees' limits), and the largest fraction of
    its displacement feasible at its own height (bisected). Feasible means what :func:`check_scenario` says: every sample reachable with the
    legs' smallest singular value at least the damping threshold (the margin), within the
    joint limits."""
    robot = robot or RobotModel.load(s.robot)
    reach = min(leg_geometry(robot, f).reach for f in robot.feet)

    def ok(**kw: float) -> bool:
        return check_scenario(s.with_overrides(**kw), robot, first_only=True).feasible

    lower: float | None = None
    lo = 0.0
    for hi in np.arange(LOWER_STEP, LOWER_MAX * reach + 1e-12, LOWER_STEP):
        if ok(lower=s.lower + hi):  # the first feasible lowering (too deep fails again:
            while hi - lo > LOWER_TOL:  # knees and ankles reach their limits)
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if ok(lower=s.lower + mid) else (mid, hi)
            lower = s.lower + float(hi)
            break
        lo = hi
    lo_f, hi_f = 0.0, 1.0
    while hi_f - lo_f > SCALE_TOL:
        mid = 0.5 * (lo_f + hi_f)
        lo_f, hi_f = (mid, hi_f) if ok(dx=s.dx * mid, dy=s.dy * mid) else (lo_f, mid)
    return WayOut(lower, lo_f, s.dx * lo_f, s.dy * lo_f)


def _check(args: argparse.Namespace) -> int:
    from stance.budgets import check_samples
    from stance.sim_cli import print_notes, scenario_from_args

    s = scenario_from_args(args)
    check_samples(s, SAMPLE_STEP, args.max_steps)
    robot = RobotModel.load(s.robot)
    print_notes(robot)
    rep = check_scenario(s, robot)
    way = suggest(s, robot) if not rep.feasible and s.motion == "weight-shift" else None
    if args.json:
        extra = {"way_out": way.as_dict()} if way is not None else {}
        print(json.dumps({"scenario": s.name, **rep.as_dict(), **extra}, indent=2))
    else:
        print(f"scenario {s.name!r} on {robot.name!r}: {_what(s, rep)}")
        for foot in rep.reach:
            print(
                f"  {foot:>6} leg: max hip-ankle {max(rep.extension[foot]):.4f} m of reach "
                f"{rep.reach[foot]:.4f} m, min sigma(J_a) {min(rep.sigma_min[foot]):.4f}"
            )
        for f in rep.findings:
            print(f"  t = {f.t:.3f} s  {f.kind:<12} {f.detail}")
        print("  feasible" if rep.feasible else "  NOT feasible")
        if way is not None:
            if way.lower is not None:
                print(
                    f"  way out: lower the torso by {way.lower * 1e3:.1f} mm over t_f "
                    f"(--lower {way.lower:.4f}, [trajectory] lower), or"
                )
            print(
                f"  way out: at this height, move it by {way.scale:.2f} of the displacement, "
                f"(dx, dy) = ({way.dx:.4f}, {way.dy:.4f}) m (--dx {way.dx:.4f} --dy {way.dy:.4f})"
            )
    return 0 if rep.feasible else 1


def _what(s: Scenario, rep: CheckReport) -> str:
    """What was checked: the motion, over the time sampled."""
    span = f"{checked_span(s):g} s"
    if rep.move is not None:
        return f"torso by ({rep.move[0]:.4g}, {rep.move[1]:.4g}, {s.dz}) m in {span}"
    if s.motion == "lift-foot":
        return f"the {s.lift_foot} foot lifted {s.lift_height:g} m, the motion over {span}"
    if s.motion == "walk":
        return f"a walk of {s.walk_steps} steps, over {span}"
    return f"the {s.motion} motion over {span}"


def register(sub: argparse._SubParsersAction) -> None:
    from stance.sim_cli import add_scenario_arguments

    p = sub.add_parser(
        "check",
        help="check a scenario's reach, singularity and joint limits",
        description="Feasibility of a scenario before simulating it: exit 0 "
        "when feasible, 1 when not.",
    )
    add_scenario_arguments(p)
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=_check)
