"""What is sent, row by row: checks of a motion, resampling, the ramp, the stop.

* :func:`check_trajectory` rejects a file with an angle outside a joint's
  effective limits or a step faster than the joint may move under load
  (``ServoChannel.velocity_loaded``) at the chosen ``speed_scale``, naming
  the line and the joint. Nothing is clamped.
* :func:`plan` resamples the file at the play rate by linear interpolation
  in time, never beyond its last row (no extrapolation). Box limits are
  convex and a piecewise-linear path is no faster than its steepest segment,
  so the rows stay within the file's limits and speeds; :func:`check_schedule`
  checks the resampled rows again anyway, and :func:`check_servo_limits` every
  goal tick against the servos' own angle limits read before torque on.
* Moving Speed of a row: the step's speed x ``SPEED_HEADROOM`` (servos lag
  their goal), at most the joint's limit, at least ``MOVING_SPEED_FLOOR`` (a
  joint that does not move in a row still returns to its goal at a sane
  speed if pushed off it).
* :func:`plan_ramp`: a smoothstep from the present pose (clipped into the
  limits) to the first row, peak speed ``ramp_speed``.
* :func:`decelerate`: the rows that bring a motion to rest along its own
  path, the path's speed falling linearly to 0 over a given time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stance.errors import HardwareError, OptionError, TrajectoryFileError
from stance.hardware.budget import max_rate
from stance.hardware.servo_map import ServoMap
from stance.hardware.trajectory_file import JointTrajectory

SPEED_HEADROOM = 1.5  # Moving Speed = step speed x this (servos lag their goal)
MOVING_SPEED_FLOOR = 0.2  # [rad/s] the lowest Moving Speed a streamed row gets (11.5 deg/s)
MAX_RESAMPLE_ERROR = 0.05  # [rad] the played path may be this far from the file's (at its rows)


@dataclass(frozen=True)
class Schedule:
    """Goals to send, one row per control period."""

    t: np.ndarray  # (K,) [s] from the first row
    q: np.ndarray  # (K, m) [rad] servo joints in the servo map's order
    ticks: np.ndarray  # (K, m) goal positions
    speed: np.ndarray  # (K, m) Moving Speed units
    rate: float  # [Hz]


def _where(traj: JointTrajectory, k: int) -> str:
    return f"{traj.source}: line {traj.lines[k]} (t = {traj.t[k]:g} s)"


def check_trajectory(
    traj: JointTrajectory, smap: ServoMap, speed_scale: float = 1.0, loaded: bool = True
) -> None:
    """Reject angles outside the effective limits and steps faster than a joint may move:
    under load (``velocity_loaded``, what ``play`` uses) or, with ``loaded=False``, at all
    (``velocity``: the joint's limit or the servo's no-load speed)."""
    if not (math.isfinite(speed_scale) and speed_scale > 0):
        raise TrajectoryFileError(f"--speed-scale {speed_scale}: must be a number > 0")
    q = traj.q[:, smap.columns]  # (N, m)
    for j, c in enumerate(smap.channels):
        bad = np.flatnonzero((q[:, j] < c.lower) | (q[:, j] > c.upper))
        if bad.size:
            k = int(bad[0])
            raise TrajectoryFileError(
                f"{_where(traj, k)}: {c.joint} = {q[k, j]:.4f} rad is outside its limits "
                f"[{c.lower:.4f}, {c.upper:.4f}] rad (lower: {c.lower_by}, upper: {c.upper_by})"
            )
    if len(traj.t) < 2:
        return
    v = np.abs(np.diff(q, axis=0)) / (np.diff(traj.t)[:, None] / speed_scale)  # (N-1, m)
    limit = smap.velocity_loaded if loaded else smap.velocity
    excess = v > limit[None, :]
    if excess.any():
        k, j = (int(i) for i in np.argwhere(excess)[0])
        c = smap.channels[j]
        why = (
            f"the joint's velocity, or {smap.loaded_speed_fraction:.0%} of the servo's no-load "
            "speed at the supply voltage: servo_safety.loaded_speed_fraction"
            if loaded
            else "the joint's velocity or the servo's no-load speed at the supply voltage"
        )
        scale = speed_scale * float(np.min(limit[None, :] / np.maximum(v, 1e-300)))
        raise TrajectoryFileError(
            f"{_where(traj, k + 1)}: {c.joint} moves {abs(q[k + 1, j] - q[k, j]):.4f} rad in "
            f"{traj.t[k + 1] - traj.t[k]:g} s = {v[k, j]:.2f} rad/s at --speed-scale "
            f"{speed_scale:g}, above its limit {limit[j]:.2f} rad/s ({why}); the whole file "
            f"fits at --speed-scale {math.floor(scale * 1000) / 1000:g}"
        )


def check_schedule(sched: Schedule, smap: ServoMap, what: str) -> None:
    """The rows to send, again: goal ticks within the limits, steps within the loaded speed."""
    q = smap.to_rad(sched.ticks)
    tol = 1e-9
    for j, c in enumerate(smap.channels):
        bad = np.flatnonzero((q[:, j] < c.lower - tol) | (q[:, j] > c.upper + tol))
        if bad.size:
            k = int(bad[0])
            raise TrajectoryFileError(
                f"{what} row {k}: {c.joint} goal {q[k, j]:.4f} rad is outside its limits "
                f"[{c.lower:.4f}, {c.upper:.4f}] rad"
            )
    if len(sched.t) < 2:
        return
    v = np.abs(np.diff(sched.q, axis=0)) * sched.rate
    excess = v > smap.velocity_loaded[None, :] * (1 + 1e-9)
    if excess.any():
        k, j = (int(i) for i in np.argwhere(excess)[0])
        c = smap.channels[j]
        raise TrajectoryFileError(
            f"{what} row {k + 1}: {c.joint} would move {v[k, j]:.2f} rad/s, above its limit "
            f"{c.velocity_loaded:.2f} rad/s"
        )


def check_servo_limits(
    sched: Schedule, cw: np.ndarray, ccw: np.ndarray, smap: ServoMap, what: str
) -> None:
    """Every goal tick within the servo's own CW..CCW Angle Limits (read before torque on)."""
    bad = (sched.ticks < cw[None, :]) | (sched.ticks > ccw[None, :])
    if bad.any():
        k, j = (int(i) for i in np.argwhere(bad)[0])
        c = smap.channels[j]
        raise TrajectoryFileError(
            f"{what} row {k}: goal tick {sched.ticks[k, j]} of {smap.label(c.id)} is outside "
            f"the servo's own angle limits CW {cw[j]} .. CCW {ccw[j]} (addresses 6, 8): the "
            "servo would refuse it silently; widen them or change the motion"
        )


def speed_units(q: np.ndarray, smap: ServoMap, rate: float) -> np.ndarray:
    """Moving Speed of each row: step speed x headroom, within [floor, joint limit].  (K, m)"""
    dq = np.abs(np.diff(q, axis=0, prepend=q[:1]))  # (K, m) [rad] per period
    v = np.clip(SPEED_HEADROOM * dq * rate, MOVING_SPEED_FLOOR, smap.velocity[None, :])
    return smap.speed_units(v)


def _resample(
    traj: JointTrajectory, smap: ServoMap, rate: float, speed_scale: float
) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] and angles [rad] of the rows at ``rate`` (linear, no extrapolation)."""
    duration = (traj.t[-1] - traj.t[0]) / speed_scale  # [s] wall time
    n = int(math.ceil(duration * rate - 1e-9)) + 1
    t = np.arange(n) / rate
    tf = traj.t[0] + np.minimum(t * speed_scale, traj.t[-1] - traj.t[0])
    q_file = traj.q[:, smap.columns]
    q = np.column_stack([np.interp(tf, traj.t, q_file[:, j]) for j in range(q_file.shape[1])])
    return t, q


def resample_error(
    traj: JointTrajectory, smap: ServoMap, rate: float, speed_scale: float
) -> tuple[float, int, int]:
    """The largest distance [rad] between the file's path and the path played at ``rate``
    (both linear between their rows; before rounding to ticks), its servo column and file row.

    The played path passes through the file's path at every played row, so the largest
    distance between the two piecewise-linear paths lies at one of the file's rows.
    """
    t, q = _resample(traj, smap, rate, speed_scale)
    tw = (traj.t - traj.t[0]) / speed_scale
    q_file = traj.q[:, smap.columns]
    played = np.column_stack([np.interp(tw, t, q[:, j]) for j in range(q.shape[1])])
    dev = np.abs(played - q_file)
    if dev.size == 0:
        return 0.0, 0, 0
    k, j = np.unravel_index(int(np.argmax(dev)), dev.shape)
    return float(dev[k, j]), int(j), int(k)


def fitting_rate(
    traj: JointTrajectory, smap: ServoMap, rate: float, speed_scale: float, top: float
) -> float | None:
    """A whole rate above ``rate``, at most ``top``, whose resampling error fits (the lowest of
    10 % steps and the file's own rate), or None."""
    candidates = {math.floor(traj.rate / speed_scale)} if traj.rate > 0 else set()
    r = math.floor(rate) + 1
    while r <= top:
        candidates.add(r)
        r = max(r + 1, math.ceil(r * 1.1))
    for r in sorted(c for c in candidates if rate < c <= top):
        if resample_error(traj, smap, r, speed_scale)[0] <= MAX_RESAMPLE_ERROR:
            return float(r)
    return None


def check_resampling(
    traj: JointTrajectory, smap: ServoMap, rate: float, speed_scale: float, asked: bool | None
) -> None:
    """Refuse in one line a rate at which the played path leaves the file's by more than
    ``MAX_RESAMPLE_ERROR``, naming a rate that fits (``asked``: the rate is ``--rate``, a bad
    input, exit 2; else the rate the bus sustains, a slow bus, or not said: exit 1)."""
    err, j, k = resample_error(traj, smap, rate, speed_scale)
    if err <= MAX_RESAMPLE_ERROR:
        return
    fit = fitting_rate(traj, smap, rate, speed_scale, math.floor(max_rate(smap)))
    where = (
        f"{traj.source}: played at {rate:g} Hz the path is {err:.3f} rad from the file at "
        f"{smap.label(smap.channels[j].id)}, {_where(traj, k).split(': ', 1)[1]}, above the "
        f"{MAX_RESAMPLE_ERROR:g} rad allowed (schedule.MAX_RESAMPLE_ERROR)"
    )
    if fit is None:
        hint = "no rate the bus carries fits: play it slower (--speed-scale)"
    elif asked:
        hint = f"it fits at --rate {fit:g}"
    else:
        hint = (
            f"it fits at --rate {fit:g} (above the rate the bus sustains the servos are read "
            "in turn; or lower the servos' return delay for a faster default: stance robot "
            "return-delay --us 0)"
        )
    error = OptionError if asked else HardwareError
    raise error(f"{where}; {hint}; nothing was moved")


def plan(
    traj: JointTrajectory,
    smap: ServoMap,
    rate: float,
    speed_scale: float,
    asked: bool | None = None,
) -> Schedule:
    """Resample the file at ``rate`` on the wall clock (linear interpolation, no extrapolation).

    Refused (:func:`check_resampling`) where the played path leaves the file's by more than
    ``MAX_RESAMPLE_ERROR``; ``asked``: the rate is ``--rate`` (exit 2), False: the bus's
    (exit 1), None: not said (exit 1, a message that fits both).
    """
    check_resampling(traj, smap, rate, speed_scale, asked)
    t, q = _resample(traj, smap, rate, speed_scale)
    return Schedule(t, q, smap.goal_ticks(q), speed_units(q, smap, rate), rate)


def plan_ramp(
    q_from: np.ndarray, q_to: np.ndarray, smap: ServoMap, rate: float, ramp_speed: float
) -> Schedule:
    """Smoothstep from ``q_from`` (clipped into the limits) to ``q_to``, peak speed ``ramp_speed``.

    The smoothstep ``3 s^2 - 2 s^3`` peaks at 1.5 x the mean speed. The last row
    is ``q_to`` itself; a ramp shorter than one period is that row alone. The
    servos' Moving Speed is ``ramp_speed`` throughout.
    """
    start = np.clip(q_from, smap.lower, smap.upper)
    distance = float(np.max(np.abs(q_to - start), initial=0.0))
    duration = 1.5 * distance / ramp_speed
    n = max(1, int(math.ceil(duration * rate - 1e-9)))
    s = np.arange(1, n + 1) / n
    blend = 3 * s**2 - 2 * s**3
    q = start + blend[:, None] * (q_to - start)
    speed = np.tile(smap.speed_units(np.full(len(smap.channels), ramp_speed)), (n, 1))
    return Schedule(np.arange(n) / rate, q, smap.goal_ticks(q), speed, rate)


def ramp_rows(distance: float, ramp_speed: float, rate: float) -> float:
    """Rows of a ramp over ``distance`` [rad] (for the budget, before planning it)."""
    return max(1.0, math.ceil(1.5 * distance / ramp_speed * rate - 1e-9))


def decelerate(sched: Schedule, k: int, smap: ServoMap, duration: float) -> Schedule:
    """Rows after row ``k`` (the last one sent) that come to rest along the path.

    The path time advances by ``s_i = 1 - i / n`` rows in the i-th period
    (n = duration x rate): its speed falls linearly from the schedule's to 0,
    so no joint moves faster than it was going to, every goal lies between two
    checked rows (within the limits), and the motion stops ``n / 2`` rows
    further along. Empty when ``duration`` is 0 or the path has ended.
    """
    last = len(sched.t) - 1
    n = int(math.ceil(duration * sched.rate - 1e-9))
    if n <= 0 or k >= last:
        return Schedule(sched.t[:0], sched.q[:0], sched.ticks[:0], sched.speed[:0], sched.rate)
    tau = np.minimum(k + np.cumsum(1.0 - np.arange(1, n + 1) / n), last)
    tau = tau[: int(np.searchsorted(tau, last)) + 1]  # nothing after the end of the path
    rows = np.arange(len(sched.t))
    q = np.column_stack([np.interp(tau, rows, sched.q[:, j]) for j in range(sched.q.shape[1])])
    q_prev = np.vstack([sched.q[k : k + 1], q])
    speed = speed_units(q_prev, smap, sched.rate)[1:]
    return Schedule(np.arange(len(tau)) / sched.rate, q, smap.goal_ticks(q), speed, sched.rate)
