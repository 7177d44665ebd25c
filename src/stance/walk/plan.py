"""The walk's plan (``[scenario] motion = "walk"``, the ``[walk]`` table): footsteps, the
contact schedule they make, the ZMP and CoM references, swing feet, load shares.

Parameters of the ``[walk]`` table (:class:`~stance.walk.footsteps.Gait`): ``steps``,
``stride`` [m] (one value or one per step), ``lateral`` [m], ``turn`` [rad] per step,
``step_time`` [s], ``dsp_ratio``, ``first_step``, ``start_time``, ``end_time`` [s],
``swing_height`` [m], ``clearance`` [m], ``zmp_margin`` [m], ``preview`` [s].

The ZMP margin (stated): the LIPM's own ZMP (what the planned CoM gives on the cart-table)
must stay at least ``zmp_margin`` inside the planned support polygon (the soles the
schedule has on the floor, where the footsteps put them) at every sample, or the walk is
refused naming the time; the summary's ``plan.planned_zmp_margin_m`` gives its minimum.

Reach and speed (stated): a leg reaches its ankle ``sqrt(L^2 - H^2)`` ahead of its hip, with
``L = (1 - 0.05) reach`` and H the hip's height above the ankle at the start posture: the
feet can be ``2 sqrt(L^2 - H^2)`` apart with the torso between them (``max_stride``); the
swing foot's average speed is at most ``0.7 x`` the QP's joint speed bound times the leg's
reach (its joints' rates scale with it; the summary reports the joints' actual peak against
their limit). For a robot on servos that bound is the one servo model's: ``robot play``'s
loaded speed (:func:`stance.servo.loaded_speed`, the AX-12A at 9 V: 3.24 rad/s) less
``[qp] speed_margin`` (``stance.run.setup.qp_speed_limits``; the shipped walk: 0.8 x 3.24 =
2.59 rad/s); else the robot file's velocity limits. The 0.7 is a heuristic, not a
derivation: it is the clip of earlier releases (0.4 x the 4.63 rad/s no-load speed, 1.85
rad/s) restated on the QP's bound (0.7 x 2.59 = 1.81 rad/s); what holds the joints is the
QP's bound itself.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from stance import servo
from stance.errors import ScenarioError
from stance.legs import leg_extension, leg_geometry
from stance.model.build import RobotModel
from stance.run.plan import Plan
from stance.run.schedule import ContactSchedule, Phase
from stance.scenario import Scenario
from stance.trajectory import TorsoTrajectory
from stance.walk.footsteps import Gait, plan_footsteps, sole_polygon
from stance.walk.references import WalkReferences
from stance.zmp import convex_hull, signed_margins

REACH_USE = 0.95  # the fraction of a leg's reach a walk may use
SPEED_USE = 0.7  # the fraction of the QP's joint speed bound x reach the swing may average


def gait_of(s: Scenario) -> Gait:
    return Gait(
        steps=int(s.walk_steps),
        stride=tuple(s.walk_stride),
        lateral=s.walk_lateral,
        turn=s.walk_turn,
        step_time=s.walk_step_time,
        dsp_ratio=s.walk_dsp_ratio,
        first_step=s.walk_first_step,
        start_time=s.walk_start_time,
        end_time=s.walk_end_time,
        clearance=s.walk_clearance,
    )


def sole_poses(robot: RobotModel, q: np.ndarray) -> dict[str, tuple[float, float, float]]:
    """Each sole's centre (x, y) and yaw at q."""
    pin.framesForwardKinematics(robot.model, robot.data, q)
    out = {}
    for f, ids in robot.feet.items():
        M = robot.data.oMf[ids.sole_frame]
        yaw = float(np.arctan2(M.rotation[1, 0], M.rotation[0, 0]))
        out[f] = (float(M.translation[0]), float(M.translation[1]), yaw)
    return out


def limits(robot: RobotModel, q0: np.ndarray, speed: float) -> tuple[float, float]:
    """(max_stride [m], max average swing-foot speed [m/s]) (see the module docstring)."""
    strides, speeds = [], []
    for f in robot.feet:
        g = leg_geometry(robot, f)
        d = leg_extension(robot, q0, g)
        pin.forwardKinematics(robot.model, robot.data, q0)
        H = robot.data.oMi[g.hip_id].translation[2] - robot.data.oMi[g.ankle_id].translation[2]
        L = REACH_USE * g.reach
        strides.append(2.0 * np.sqrt(max(L * L - H * H, 0.0)))
        speeds.append(SPEED_USE * speed * g.reach)
        del d
    return min(strides), min(speeds)


def top_speed(robot: RobotModel, margin: float) -> np.ndarray:
    """The QP's joint speed bound (n,) [rad/s]: on servos, ``robot play``'s loaded speed
    (:func:`stance.servo.loaded_speed`) times ``1 - margin`` (``[qp] speed_margin``), else
    the actuators' limits (as ``stance.run.setup.qp_speed_limits``)."""
    if getattr(robot.description, "servo_bus", None) is not None:
        return servo.loaded_speed(robot.description) * (1.0 - margin)
    return servo.actuator_limits(robot)[1]


def _size(sole) -> tuple[float, float]:
    return float(sole[0]), float(sole[1])


def planned_zmp_margin(
    refs: WalkReferences, phases: list[Phase], size: dict[str, tuple[float, float]]
) -> tuple[float, float]:
    """(the smallest signed distance [m] of the LIPM's ZMP to the planned support polygon,
    the time [s] it happens): per phase, the hull of the soles the schedule has on the
    floor, where the plan puts them."""
    t = refs.times
    zmp = np.column_stack([refs.zmp_x, refs.zmp_y])
    ends = [p.t_start for p in phases[1:]] + [np.inf]
    worst, when = np.inf, 0.0
    for ph, end in zip(phases, ends, strict=True):
        rows = np.flatnonzero((t >= ph.t_start) & (t < end))
        if rows.size == 0:
            continue
        mid = 0.5 * (ph.t_start + min(end, t[-1]))
        soles = [sole_polygon(refs._rest(f, mid), size[f]) for f in ph.contacts]
        hull = convex_hull(np.vstack(soles))
        margins = signed_margins(zmp[rows], hull)
        k = int(np.argmin(margins))  # the first of the least, as the loop over rows found it
        if margins[k] < worst:
            worst, when = float(margins[k]), float(t[rows[k]])
    return float(worst), when


def plan(robot: RobotModel, q0: np.ndarray, s: Scenario) -> Plan:
    """The walk's plan (see the module docstring)."""
    gait = gait_of(s)
    speed = float(np.min(top_speed(robot, s.qp_speed_margin)))  # [rad/s]
    start = sole_poses(robot, q0)
    size = {f: _size(robot.description.foot(f).sole_size) for f in robot.feet}
    max_stride, max_speed = limits(robot, q0, speed)
    steps = plan_footsteps(gait, start, size, max_stride, max_speed)
    t_end = steps[-1].t_land + gait.end_time  # a shorter duration runs part of the walk
    refs = WalkReferences(
        robot,
        q0,
        steps,
        start,
        t_end,
        s.walk_swing_height,
        s.floor_z,
        s.control_dt,
        size,
        gait.clearance,
        s.walk_preview,
        horizon=s.duration,
        swing_accel=s.walk_swing_accel,
    )
    feet = tuple(robot.feet)
    phases, load = [Phase(0.0, feet)], {f: [(0.0, 1.0)] for f in feet}
    for i, st in enumerate(steps):
        phases.append(Phase(st.t_lift, (st.stance,)))
        phases.append(Phase(st.t_land, feet))
        before = steps[i - 1].t_land if i else 0.0
        load[st.foot] += [(before, 1.0), (st.t_lift, 0.0), (st.t_land, 0.0)]
        nxt = steps[i + 1].t_lift if i + 1 < len(steps) else t_end
        load[st.foot] += [(nxt, 1.0)]
    shares = {f: tuple(sorted(set(p), key=lambda x: x[0])) for f, p in load.items()}
    margin, when = planned_zmp_margin(refs, phases, size)
    if margin < s.walk_zmp_margin:
        where = (
            f"leaves the support polygon by {-margin * 1e3:.1f} mm"
            if margin < 0
            else f"comes {margin * 1e3:.1f} mm inside the support polygon"
        )
        raise ScenarioError(
            f"{s.source}: walk: the planned ZMP (LIPM preview) {where} at t = {when:.3f} s, "
            f"less than walk.zmp_margin = {s.walk_zmp_margin * 1e3:.1f} mm inside; valid: a "
            "longer step_time, start_time or dsp_ratio, shorter strides, or a smaller "
            "zmp_margin"
        )
    notes = {
        "steps": [
            {"foot": x.foot, "land": list(x.land), "t_lift": x.t_lift, "t_land": x.t_land}
            for x in steps
        ],
        "max_stride_m": max_stride,
        "stride_limit_m": min(max_stride, 0.5 * max_speed * gait.single),
        "strides_clipped": any(
            abs(gait.stride_of(i)) > min(max_stride, 0.5 * max_speed * gait.single) + 1e-12
            for i in range(gait.steps)
        ),
        "max_swing_speed_mps": max_speed,
        "planned_zmp_margin_m": margin,
        "zmp_reference": refs.zmp_ref[:: max(1, int(round(0.01 / s.control_dt)))].tolist(),
    }
    return Plan(
        "walk", TorsoTrajectory.still(), ContactSchedule(tuple(phases)), {}, shares, notes, refs
    )
