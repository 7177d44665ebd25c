"""What ``stance robot play --dry-run`` checks of a trajectory file before any port is opened,
as one call (``play`` runs the same checks, in this order, before its health check):

* every row within the servos' limits and their loaded speed at the speed scale
  (:func:`stance.hardware.schedule.check_trajectory`);
* the play's rows within the budget at the rate the player will choose: without a port,
  every servo read back each cycle at the factory return delay over a USB adapter at
  :data:`stance.hardware.budget.ASSUMED_LATENCY` (:func:`estimated_rate`);
* the file resampled at that rate (:func:`stance.hardware.schedule.plan`: refused where the
  played path leaves the file's).

``stance tune`` asks it of every trial's walk: playable at speed 1 is what it returns
without raising.
"""

from __future__ import annotations

from stance.errors import TrajectoryFileError
from stance.hardware import budget as bb
from stance.hardware import protocol as p
from stance.hardware.schedule import Schedule, check_trajectory, plan
from stance.hardware.servo_map import ServoMap
from stance.hardware.trajectory_file import JointTrajectory


def estimated_rate(smap: ServoMap, latency: float = bb.ASSUMED_LATENCY) -> float:
    """The rate [Hz] the player will choose on a bus with this adapter ``latency`` [s], at
    the factory return delay (before the port is opened to measure it)."""
    cost = bb.read_time(smap, p.WATCH_LENGTH, bb.FACTORY_RETURN_DELAY, latency)
    return max(bb.MIN_RATE, bb.sustainable_rate(smap, cost))


def check_budget(traj: JointTrajectory, speed_scale: float, rate: float, given: bool) -> None:
    """The play's rows (duration x rate) within :data:`stance.hardware.budget.MAX_PLAY_ROWS`;
    ``given``: the rate is ``--rate`` (the refusal names it)."""
    flag = "--speed-scale" if speed_scale != 1.0 else "--rate" if given else ""
    if flag:
        bb.check_play_rows(traj.duration, speed_scale, rate, flag)
    elif bb.play_rows(traj.duration, 1.0, rate) > bb.MAX_PLAY_ROWS:
        raise TrajectoryFileError(
            f"{traj.source}: the motion lasts {traj.duration:.3g} s = "
            f"{bb.play_rows(traj.duration, 1.0, rate):.3g} rows at {rate:g} Hz, above the cap "
            f"of {bb.MAX_PLAY_ROWS} rows a play may have (split it, or give a lower --rate)"
        )


def dry_run(
    traj: JointTrajectory, smap: ServoMap, speed_scale: float = 1.0, rate: float | None = None
) -> Schedule:
    """The play's schedule of ``traj`` (at ``rate``, else :func:`estimated_rate`), or the
    refusal ``play`` would give (TrajectoryFileError, HardwareError)."""
    check_trajectory(traj, smap, speed_scale)
    r = estimated_rate(smap) if rate is None else rate
    check_budget(traj, speed_scale, r, rate is not None)
    return plan(traj, smap, r, speed_scale)
