"""What a walk achieved, from its log (issue 13): steps completed, a fall and when, the
distance and speed (the torso's, in the floor plane), the ZMP's margin per phase kind, each step's slip, landing error and
swing clearance, the joints' speed against their limit.

A fall (stated): the torso tilting past :data:`FALL_TILT` (30 deg) from upright, the torso
dropping more than :data:`FALL_DROP` (a third of the leg's hip-to-sole length) below its
start height, or an engine's report of a part other than a sole touching the floor
(MuJoCo). A step is completed when the run reaches its touch-down with no fall, and then
through the double support after it (the last step: to the end of the run) with no fall.

A walk the robot cannot do (stated, :func:`limits_exceeded`): before any fall, the ZMP
farther than :data:`ZMP_OUTSIDE` (a twentieth of the leg's hip-to-sole length) outside the
support polygon, or no upward floor force (the ZMP undefined) for more than
:data:`ZMP_UNDEFINED` in all, or a joint's torque or speed above :data:`LIMIT_RATIO` times
its actuator's limit (:func:`stance.servo.actuator_limits`; a walk at the servos' speed
reaches 1.14 of it in MuJoCo). Such a walk is not done even when it does not fall
(``within_limits`` false; ``stance walk`` exits 1).

The ZMP's margin per phase kind (single support, double support: by the schedule): against
the support the floor actually gives the phase's feet, the convex hull of the sole corners
on the floor of those of them it presses (:func:`stance.zmp.floor_support_margin`; a foot
tilted onto an edge supports on that edge; a swing foot that strikes the floor pulls the
ZMP out of it), over the rows before any fall where the floor carries at least
:data:`MIN_LOAD` (a hundredth of the weight; with less, as in a brief flight, the ZMP is a
ratio of two small numbers, or undefined: ``limits_exceeded`` counts those), so that
neither is ever NaN (None where a phase kind has no such row).

Stumbles, a walk that staggers without falling (:mod:`stance.walk.stumbles`): ``stumbles``
(the events), ``stumbled`` (one of them at twice its bound or more: the walk is not done).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from stance.fast.margins import floor_support_margin as compiled_margin
from stance.legs import leg_length
from stance.model.build import RobotModel
from stance.servo import actuator_limits
from stance.walk.stumbles import landing_error, on_floor, severe, stumbles
from stance.zmp import MIN_NORMAL_FORCE, floor_support_margin

FALL_TILT = np.deg2rad(30.0)  # [rad]
FALL_DROP = 1.0 / 3.0  # of the leg's hip-to-sole length
ZMP_OUTSIDE = 0.05  # of the leg's hip-to-sole length (9.4 mm for the Bioloid)
ZMP_UNDEFINED = 0.01  # [s] in all, rows without an upward floor force
LIMIT_RATIO = 1.5  # a joint's torque or speed over its actuator's limit by this factor
MIN_LOAD = 0.01  # of the body weight: the floor's least push for a row's ZMP margin
GRAVITY = 9.81  # [m/s^2]


def tilt(rpy: np.ndarray) -> np.ndarray:
    """The angle [rad] between the torso's z axis and the vertical, from roll-pitch-yaw. (N,)"""
    r, p = rpy[:, 0], rpy[:, 1]
    return np.arccos(np.clip(np.cos(r) * np.cos(p), -1.0, 1.0))


def fall_time(log, robot: RobotModel, failure: str | None) -> tuple[float | None, str | None]:
    """(the first time the robot falls [s] or None, why)."""
    t = log["t"]
    drop = log["torso_pos"][0, 2] - log["torso_pos"][:, 2]
    tilted = np.flatnonzero(tilt(log["torso_rpy"]) > FALL_TILT)
    dropped = np.flatnonzero(drop > FALL_DROP * leg_length(robot))
    found = []
    if tilted.size:
        found.append((float(t[tilted[0]]), "the torso tilts past 30 deg"))
    if dropped.size:
        found.append((float(t[dropped[0]]), "the torso drops by a third of the leg length"))
    if failure and "fell" in failure:
        found.append((float(t[-1]), failure))
    if not found:
        return None, None
    return min(found)


def limits_exceeded(log, robot: RobotModel, t_ok: float) -> list[dict[str, Any]]:
    """The robot's limits the walk exceeds by far before ``t_ok`` (see the module
    docstring): one entry per limit, with its worst value, its tolerance and a line."""
    t = log["t"]
    ok = t <= t_ok + 1e-12
    out: list[dict[str, Any]] = []
    margin = log["zmp_margin"][ok]
    tol = ZMP_OUTSIDE * leg_length(robot)
    outside = np.flatnonzero(margin < -tol)
    if outside.size:
        worst = float(-np.nanmin(margin))
        out.append({
            "limit": "zmp", "t": float(t[ok][outside[0]]), "worst": worst, "tolerance": tol,
            "detail": f"the ZMP leaves the support polygon by up to {worst * 1e3:.1f} mm (from "
            f"t = {t[ok][outside[0]]:.3f} s; tolerance {tol * 1e3:.1f} mm)",
        })  # fmt: skip
    undefined = np.flatnonzero(~np.isfinite(margin))
    lost = undefined.size * float(log.meta.get("dt", t[1] - t[0] if len(t) > 1 else 0.0))
    if lost > ZMP_UNDEFINED:
        out.append({
            "limit": "floor force", "t": float(t[ok][undefined[0]]), "worst": lost,
            "tolerance": ZMP_UNDEFINED,
            "detail": f"no upward floor force (the ZMP undefined) for {lost:.3f} s in all (from "
            f"t = {t[ok][undefined[0]]:.3f} s; tolerance {ZMP_UNDEFINED:g} s)",
        })  # fmt: skip
    from stance.run.summary import torque_ratios  # the summary's: the servo line too

    torque, speed, _ = actuator_limits(robot)
    limits = np.asarray(log.meta.get("torque_limits", torque), dtype=float)
    names = list(log.meta.get("joint_names") or [j.name for j in robot.description.joints])
    rates = [("joint speed", np.abs(log["v"][ok, 6:]) / speed, speed, "rad/s")]
    if "tau" in log.arrays:  # |tau| / limits, or |tau + K_emf v'| / (L tau_s) on the line
        line = log.meta.get("torque_line")
        bound = limits if line is None else np.asarray(line["max_torque"], dtype=float)
        tau_ratio = torque_ratios(log, limits)
        if tau_ratio is not None:
            rates.insert(0, ("torque", tau_ratio[ok], bound, "N m"))
    for what, ratio, limit, unit in rates:
        values = ratio * limit
        if not ratio.size or not ratio.max() > LIMIT_RATIO:
            continue
        row, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        over = np.flatnonzero((ratio > LIMIT_RATIO).any(axis=1))
        out.append({
            "limit": what, "t": float(t[ok][over[0]]), "worst": float(ratio[row, j]),
            "tolerance": LIMIT_RATIO, "joint": names[j],
            "detail": f"{what} up to {ratio[row, j]:.2f} x its limit ({names[j]}: "
            f"{abs(values[row, j]):.3g} of {limit[j]:.3g} {unit} at t = {t[ok][row]:.3f} s; "
            f"tolerance {LIMIT_RATIO:g} x)",
        })  # fmt: skip
    return out


def _window(t: np.ndarray, a: float, b: float) -> np.ndarray:
    return (t >= a - 1e-12) & (t <= b + 1e-12)


def _speed(t: np.ndarray, torso: np.ndarray, steps: list[dict], t_ok: float) -> float:
    """The walking speed [m/s]: the torso's travel per second over whole gait cycles (two
    steps each, lift-off to lift-off, so that its sway cancels) from the second step's
    lift-off, the reduced first step and the closing last step left out; over what the run
    reached before any fall; over the whole walk when it has fewer than four steps."""
    if len(steps) >= 4:
        last = len(steps) - 1 if (len(steps) - 2) % 2 == 0 else len(steps) - 2
        a, b = steps[1]["t_lift"], steps[last]["t_lift"]
    else:
        a, b = steps[0]["t_lift"], steps[-1]["t_land"]
    b = min(b, t_ok)
    if b <= a:
        return 0.0
    i, j = (int(np.searchsorted(t, x - 1e-12)) for x in (a, b))
    j = min(j, len(t) - 1)
    return float(np.linalg.norm(torso[j, :2] - torso[i, :2]) / (t[j] - t[i]))


def phase_margins(log, t_ok: float, weight: float) -> dict[str, float | None]:
    """The ZMP's least margin [m] per phase kind, single and double support (see the module
    docstring), before ``t_ok`` [s]; ``weight`` the body weight [N]."""
    t, fz = log["t"], log["wrenches"][:, :, 2]
    rows = (t <= t_ok + 1e-12) & (fz.sum(axis=1) >= MIN_LOAD * weight)
    loaded = (fz > MIN_NORMAL_FORCE) & (log["contact_active"] > 0) & rows[:, None]
    args = (log["zmp"], log["sole_corners"], on_floor(log["sole_height"]), loaded)
    margin = compiled_margin(*args)  # the library's, the same operations, where built
    if margin is None:
        margin = floor_support_margin(*args)
    n_active = log["contact_active"].sum(axis=1)
    out: dict[str, float | None] = {}
    for kind, mask in (("single", n_active == 1), ("double", n_active >= 2)):
        m = mask & np.isfinite(margin)
        out[kind] = float(margin[m].min()) if m.any() else None
    return out


def continuous_torque(log, robot: RobotModel, rows: np.ndarray) -> dict[str, Any] | None:
    """Each joint's RMS torque over ``rows`` against the servos' continuous budget
    (``[servo_bus] continuous_torque_fraction`` of the stall torque at the supply voltage:
    the AX-12A e-manual's 1/5), the worst joint; None for a robot without servos. Reported,
    not a limit: a servo over it heats, it does not stop (its own 70 deg C alarm does)."""
    bus = getattr(robot.description, "servo_bus", None)
    arrays = getattr(log, "arrays", log)
    if bus is None or not rows.any() or "tau" not in arrays:  # a log without torques
        return None
    stall = float(actuator_limits(robot)[0][0])
    limit = bus.continuous_torque_fraction * stall
    rms = np.sqrt(np.mean(log["tau"][rows, 6:] ** 2, axis=0))
    j = int(np.argmax(rms))
    return {
        "budget_nm": limit,
        "source": "1/5 of stall: the AX-12A e-manual's load for stable motions"
        if bus.continuous_torque_fraction == 0.2
        else f"{bus.continuous_torque_fraction:g} of stall (servo_bus.continuous_torque_fraction)",
        "rms_ratio_max": float(rms[j] / limit),
        "joint": robot.joint_names[j],
        "rms_nm": float(rms[j]),
    }


def walk_metrics(
    log, robot: RobotModel, notes: dict[str, Any], failure: str | None, duration: float
) -> dict[str, Any]:
    """The walk's entries of summary.json (see the module docstring); ``notes``: the walk
    plan's (its footsteps), ``duration`` [s] the scenario's."""
    t, feet = log["t"], list(log.meta["feet"])
    steps = notes["steps"]
    t_fall, why = fall_time(log, robot, failure)
    t_ok = t[-1] if t_fall is None else t_fall
    done = 0
    per_step = []
    # the run's last row is the duration in whole steps (rounded: within half a step of it)
    late = 0.5 * float(log.meta.get("dt", 0.0)) + 1e-9
    for i, st in enumerate(steps):
        last = i + 1 == len(steps)
        after = duration if last else steps[i + 1]["t_lift"]
        k = feet.index(st["foot"])
        swing = _window(t, st["t_lift"], st["t_land"])
        stance = _window(t, st["t_land"], after)
        reached = t_ok >= after - (late if last else 1e-9)
        row = {"foot": st["foot"], "t_land": st["t_land"], "reached": bool(reached)}
        if row["reached"]:
            done += 1
        if swing.any():
            row["swing_clearance_m"] = float(log["sole_height"][swing, k].min(axis=1).max())
        if stance.any() and t[-1] >= st["t_land"]:
            row["landing_error_m"] = landing_error(log, t, k, st)[1]
            row["slip_m"] = float(log["sole_slip"][stance, k].max())
        per_step.append(row)
    start = log["torso_pos"][0, :2]
    end = log["torso_pos"][min(int(np.searchsorted(t, t_ok - 1e-12)), len(t) - 1), :2]
    distance = float(np.linalg.norm(end - start))
    speed = _speed(t, log["torso_pos"], steps, t_ok)
    t0, t1 = steps[0]["t_lift"], min(steps[-1]["t_land"], t_ok)
    average = distance / (t1 - t0) if t1 > t0 else 0.0
    weight = float(log.meta.get("total_mass", robot.total_mass)) * GRAVITY
    margins = phase_margins(log, t_ok, weight)
    events = stumbles(log, steps, float(t_ok), weight, leg_length(robot))
    vmax = actuator_limits(robot)[1]
    ok_rows = t <= t_ok
    ratio = np.abs(log["v"][ok_rows, 6:]) / vmax
    exceeded = limits_exceeded(log, robot, float(t_ok))
    budget = continuous_torque(log, robot, ok_rows)
    clear = [r["swing_clearance_m"] for r in per_step if "swing_clearance_m" in r]
    slip = [r["slip_m"] for r in per_step if "slip_m" in r]
    return {
        "steps_planned": len(steps),
        "steps_completed": done,
        "fell": t_fall is not None,
        "fall_time": t_fall,
        "fall_reason": why,
        "distance_m": distance,
        "speed_mps": speed,
        "speed_leg_lengths_per_s": speed / leg_length(robot),
        "average_speed_mps": average,
        "zmp_min_margin_m_per_phase": margins,
        "foot_slip_max_m_per_step": slip,
        "swing_clearance_min_m": min(clear) if clear else None,
        "landing_error_max_m": max(
            (r["landing_error_m"] for r in per_step if "landing_error_m" in r), default=None
        ),
        "joint_speed_limit_ratio_max": float(ratio.max()) if ratio.size else 0.0,
        "continuous_torque": budget,
        "within_limits": not exceeded,
        "limits_exceeded": exceeded,
        "stumbled": bool(severe(events)),
        "stumble_severity_max": max((e["severity"] for e in events), default=0.0),
        "stumbles": events,
        "steps": per_step,
    }
