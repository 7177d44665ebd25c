"""Stumbles (issue 25): a walk that staggers without falling, read off its log.

A walk can reach every touch-down without a fall and still stagger: the swing foot hitting
the floor, landing far from its footprint, the torso rocking, a stance foot coming off the
floor. Each is an event, from the log alone (the schedule's ``contact_active``, the floor's
wrenches on the feet, the sole corners' heights and places, the torso's roll and pitch),
before any fall (a fall is :mod:`stance.walk.metrics`' own):

``strike``
    a swing foot (not in contact by the schedule) that has left the floor pressed by the
    floor with more than :data:`STRIKE_FORCE` (half the body weight): the swing foot takes
    a share of the weight the plan gave the stance foot alone, before its touch-down. A
    foot that lands a few ms early carries much less (the shipped walk in MuJoCo: at most
    0.26 of the weight, 15 ms before its touch-down); one that has not yet left the floor
    after its lift-off is not a strike. Value: the largest force [N], once per swing. Only
    an engine with real foot contacts shows one: our own engine holds the feet on the
    schedule (a swing foot has no floor to hit there), MuJoCo does not.
``landing``
    a touch-down farther than :data:`LANDING_ERROR` (a tenth of the leg's hip-to-sole
    length: 18.7 mm on the Bioloid, a third of its sole's length; in leg lengths so that it
    scales with the robot, as the gait does) from its planned footprint: the sole's centre
    at the planned touch-down against the plan's. Value: the distance [m], once per step.
``roll`` / ``pitch``
    the torso's roll or pitch past :data:`TILT` (10 deg, a third of the 30 deg that is a
    fall; the shipped walk rocks by under 0.5 deg). Value: the largest angle [rad], once a
    stretch of rows past the bound.
``lift``
    a foot the schedule has on the floor with none of its sole corners on it (all higher
    than :data:`FLOOR_TOL`, 1 mm: a resting sole in MuJoCo sits within 0.1 mm) for longer
    than :data:`LIFT_TIME` (20 ms, a twentieth of the shipped single support: a touch-down's
    rebound is shorter; the shipped walk has none at all). A foot still in the air after its
    planned touch-down counts too. Value: how long [s], once a stretch.

Each event: ``kind``, ``t`` (its first row past the bound) [s], ``step`` (the index of the
step in progress then: the last whose lift-off is at or before ``t``; None before the
first), ``foot`` (None for the torso's), ``value`` and ``bound`` (SI units, ``unit``),
``severity`` (value / bound, at least 1) and a ``detail`` line.

The rule (stated): a walk with an event of severity :data:`SEVERE` (2: twice its bound) or
more stumbled (``stumbled`` true) and is not done (``stance walk`` exits 1), as a fall or
a walk outside the robot's limits; milder events are listed and do not fail it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

STRIKE_FORCE = 0.5  # of the body weight
LANDING_ERROR = 0.1  # of the leg's hip-to-sole length
TILT = np.deg2rad(10.0)  # [rad]
LIFT_TIME = 0.02  # [s]
FLOOR_TOL = 1e-3  # [m] a sole corner at most this high above the floor (or in it) is on it
SEVERE = 2.0  # an event this many times its bound (or more) fails the walk
OFF_FORCE = 0.01  # of the body weight: a foot pressed by less has left the floor
PAST = 1.0 + 1e-9  # past a bound: above it by more than rounding


def stretches(mask: np.ndarray) -> list[tuple[int, int]]:
    """The runs of consecutive True rows of ``mask`` (N,): [(first, one past last)]."""
    m = np.concatenate([[0], np.asarray(mask, dtype=np.int8), [0]])
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def on_floor(sole_height: np.ndarray) -> np.ndarray:
    """Which sole corners are on the floor: at most :data:`FLOOR_TOL` above it (or in it).
    ``sole_height`` (..., 4) [m]; same shape, bool."""
    return np.asarray(sole_height) <= FLOOR_TOL


def step_at(steps: list[dict], t: float) -> int | None:
    """The index of the step in progress at t [s]: the last lifted off at or before t."""
    lifts = np.array([s["t_lift"] for s in steps], dtype=float)
    i = int(np.searchsorted(lifts, t + 1e-12, side="right")) - 1
    return i if i >= 0 else None


def _event(
    kind: str, t: float, steps: list[dict], foot: str | None, value: float, bound: float,
    unit: str, detail: str,
) -> dict[str, Any]:  # fmt: skip
    return {
        "kind": kind, "t": float(t), "step": step_at(steps, t), "foot": foot,
        "value": float(value), "bound": float(bound), "unit": unit,
        "severity": float(value / bound), "detail": detail,
    }  # fmt: skip


def _strikes(log, steps, feet, t, ok, weight) -> list[dict[str, Any]]:
    out = []
    bound = STRIKE_FORCE * weight
    fz, lowest = log["wrenches"][:, :, 2], log["sole_height"].min(axis=2)
    for st in steps:
        k = feet.index(st["foot"])
        rows = np.flatnonzero(ok & (t > st["t_lift"] + 1e-12) & (t < st["t_land"] - 1e-12))
        rows = rows[log["contact_active"][rows, k] == 0]
        left = np.flatnonzero((fz[rows, k] <= OFF_FORCE * weight) | (lowest[rows, k] > FLOOR_TOL))
        if not left.size:
            continue  # never left the floor in this swing: not a strike
        rows = rows[left[0] :]
        hit = rows[fz[rows, k] > bound * PAST]
        if not hit.size:
            continue
        worst = hit[int(np.argmax(fz[hit, k]))]
        f = float(fz[worst, k])
        out.append(_event(
            "strike", t[hit[0]], steps, st["foot"], f, bound, "N",
            f"the swing {st['foot']} foot strikes the floor at t = {t[hit[0]]:.3f} s, before its "
            f"touch-down at {st['t_land']:.3f} s: up to {f:.1f} N ({f / weight:.2f} of the "
            f"weight; bound {STRIKE_FORCE:g})",
        ))  # fmt: skip
    return out


def landing_error(log, t: np.ndarray, k: int, step: dict[str, Any]) -> tuple[int, float]:
    """(the touch-down's row, the distance [m] in the floor plane from foot ``k``'s sole centre
    there to the step's planned footprint)."""
    j = min(int(np.searchsorted(t, step["t_land"] - 1e-12)), len(t) - 1)
    c = log["sole_corners"][j, k].mean(axis=0)
    return j, float(np.linalg.norm(c[:2] - np.asarray(step["land"][:2], dtype=float)))


def _landings(log, steps, feet, t, t_ok, leg) -> list[dict[str, Any]]:
    out = []
    bound = LANDING_ERROR * leg
    for st in steps:
        if st["t_land"] > t_ok + 1e-12 or st["t_land"] > t[-1] + 1e-12:
            continue
        j, err = landing_error(log, t, feet.index(st["foot"]), st)
        if err > bound * PAST:
            out.append(_event(
                "landing", t[j], steps, st["foot"], err, bound, "m",
                f"the {st['foot']} foot lands {err * 1e3:.1f} mm from its footprint at t = "
                f"{t[j]:.3f} s ({err / leg:.2f} leg lengths; bound {LANDING_ERROR:g})",
            ))  # fmt: skip
    return out


def _tilts(log, steps, t, ok) -> list[dict[str, Any]]:
    out = []
    for axis, kind in ((0, "roll"), (1, "pitch")):
        angle = np.abs(log["torso_rpy"][:, axis])
        for a, b in stretches(ok & (angle > TILT * PAST)):
            worst = float(angle[a:b].max())
            out.append(_event(
                kind, t[a], steps, None, worst, TILT, "rad",
                f"the torso {'rolls' if axis == 0 else 'pitches'} to {np.rad2deg(worst):.1f} deg from t = {t[a]:.3f} s "
                f"(bound {np.rad2deg(TILT):g} deg)",
            ))  # fmt: skip
    return out


def _lifts(log, steps, feet, t, ok, dt) -> list[dict[str, Any]]:
    out = []
    lifted = ~on_floor(log["sole_height"]).any(axis=2) & (log["contact_active"] > 0)
    for k, foot in enumerate(feet):
        for a, b in stretches(ok & lifted[:, k]):
            long = (b - a) * dt
            if long <= LIFT_TIME * PAST:
                continue
            high = float(log["sole_height"][a:b, k].min(axis=1).max())
            out.append(_event(
                "lift", t[a], steps, foot, long, LIFT_TIME, "s",
                f"the {foot} foot, on the floor by the schedule, is off it for {long:.3f} s "
                f"from t = {t[a]:.3f} s (up to {high * 1e3:.1f} mm; bound {LIFT_TIME:g} s)",
            ))  # fmt: skip
    return out


def stumbles(
    log, steps: list[dict], t_ok: float, weight: float, leg: float
) -> list[dict[str, Any]]:
    """The walk's stumble events before ``t_ok`` [s] (its fall, or its end), by time (see
    the module docstring): ``steps`` the plan's (foot, land, t_lift, t_land), ``weight``
    the body weight [N], ``leg`` the leg's hip-to-sole length [m]."""
    t = log["t"]
    feet = list(log.meta["feet"])
    ok = t <= t_ok + 1e-12
    dt = float(log.meta.get("dt", t[1] - t[0] if len(t) > 1 else 0.0))
    events = (
        _strikes(log, steps, feet, t, ok, weight)
        + _landings(log, steps, feet, t, t_ok, leg)
        + _tilts(log, steps, t, ok)
        + _lifts(log, steps, feet, t, ok, dt)
    )
    return sorted(events, key=lambda e: (e["t"], e["kind"]))


def severe(events: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The events that fail the walk: severity :data:`SEVERE` or more."""
    return [e for e in events if e["severity"] >= SEVERE - 1e-12]
