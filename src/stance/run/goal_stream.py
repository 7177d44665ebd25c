"""What the servos receive: the goals as ``stance robot play`` sends them (issue 25).

In servo actuation the simulation does not hand the servos a fresh goal every step. The
joint reference (the file ``joint_trajectory.csv`` holds, at the controller rate) is
played the way the player plays a file, with the player's own code:

* the rate: ``[control] goal_rate`` (``--goal-rate HZ``), or, by default, the rate the
  player chooses for the robot file's bus (:func:`stance.hardware.budget.sustainable_rate`:
  every servo read back every cycle, at the robot file's baud rate, ``return_delay_us``
  and ``latency_ms``; the shipped Bioloid at the factory return delay: 38 Hz);
* the rows: :func:`stance.hardware.schedule.plan` (linear resampling on the play clock,
  refused where the played path leaves the file's by more than ``MAX_RESAMPLE_ERROR``),
  whole goal ticks and the Moving Speed the player writes with each row (the step's speed
  x ``SPEED_HEADROOM``, at least ``MOVING_SPEED_FLOOR``);
* the timing: row ``k`` leaves at ``k / rate`` and takes effect when its SYNC_WRITE has
  reached the servos: ``delay`` = the host's time to send it (``HOST_PER_READ``), the
  adapter's latency and the packet's wire time at the baud rate (1.2 ms for 18 AX-12A at
  1 Mbps with no latency). Between rows a servo holds its goal (zero-order hold) and its
  set-point moves towards it at the row's Moving Speed (:func:`stance.servo.advance_setpoint`).

``goal_rate = 0`` (``--goal-rate 0``) keeps the old idealisation (a new goal every
simulation step, no delay, no whole ticks of the goal), for comparison only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stance import servo
from stance.errors import HardwareError, OptionError, ScenarioError, TrajectoryFileError
from stance.hardware import budget as bb
from stance.hardware import protocol as p
from stance.hardware.schedule import Schedule, plan
from stance.hardware.servo_map import ServoMap
from stance.hardware.trajectory_file import JointTrajectory
from stance.run.reference import PlannedReference, ReplayedReference, played_goals

LOADED_SHARE = 0.995  # the goals' rate bound: this x robot play's loaded speed (the file
# is written with 8 decimals and resampled linearly; a rate at the limit itself would be
# refused by a rounding)


def player_rate(smap: ServoMap, return_delay: float, latency: float) -> float:
    """The rate [Hz] ``robot play`` chooses on this bus (every servo read each cycle)."""
    cost = bb.read_time(smap, p.WATCH_LENGTH, return_delay, latency)
    return max(bb.MIN_RATE, bb.sustainable_rate(smap, cost))


def goal_delay(smap: ServoMap, latency: float) -> float:
    """From a row's deadline to its goals at the servos [s]: host, adapter, wire."""
    return bb.HOST_PER_READ + latency + bb.write_time(smap)


@dataclass(frozen=True)
class BusTiming:
    """How the robot file's bus carries goals."""

    rate: float  # [Hz]
    delay: float  # [s]
    source: str  # how the rate was chosen, for the summary

    def to_dict(self) -> dict[str, object]:
        return {"rate_hz": self.rate, "delay_s": self.delay, "source": self.source}


def bus_timing(desc, asked: float | None) -> BusTiming:
    """The rate (``asked``, or the player's default for the robot file's bus) and delay."""
    smap = ServoMap.from_description(desc)
    bus = desc.servo_bus
    delay_s, latency = bus.return_delay_us * 1e-6, bus.latency_ms * 1e-3
    top = math.floor(bb.max_rate(smap))
    if asked is not None:
        if not (math.isfinite(asked) and bb.MIN_RATE <= asked <= top):
            raise OptionError(
                f"--goal-rate {asked:g}: valid: 0 (a goal every step) or [{bb.MIN_RATE:g}, "
                f"{top}] Hz, what the bus carries at {smap.baudrate} bit/s"
            )
        return BusTiming(float(asked), goal_delay(smap, latency), "goal_rate")
    rate = player_rate(smap, delay_s, latency)
    why = (
        f"robot play's default on this bus: every servo read each cycle at {smap.baudrate} "
        f"bit/s, return delay {bus.return_delay_us:g} us, adapter latency {bus.latency_ms:g} ms"
    )
    return BusTiming(rate, goal_delay(smap, latency), why)


class GoalStream:
    """The goals the servos hold at each simulation step, from the whole joint reference."""

    def __init__(self, desc, t: np.ndarray, goals: np.ndarray, timing: BusTiming):
        """``t`` (K,) [s] the reference's ticks, ``goals`` (K, n) [rad] its goals (the file)."""
        self.smap = ServoMap.from_description(desc)
        self.timing = timing
        traj = JointTrajectory(
            "joint_trajectory.csv", tuple(desc.joint_names), t, goals, np.arange(len(t)) + 2
        )
        try:
            self.sched: Schedule = plan(traj, self.smap, timing.rate, 1.0, asked=True)
        except (OptionError, HardwareError, TrajectoryFileError) as exc:
            raise ScenarioError(f"servo goals at {timing.rate:g} Hz: {exc}") from None
        cols = self.smap.columns
        self.cols = cols
        self.goal_rad = self.smap.to_rad(self.sched.ticks)  # (R, m) what the ticks mean
        self.speed_rad = self.sched.speed * self.smap.speed_unit  # (R, m) [rad/s]
        self.row = -1  # the row the servos hold (-1: none yet, they hold the start)
        self.rows_sent = len(self.sched.t)

    def row_at(self, t: float) -> int:
        """The last row whose goals have reached the servos at ``t`` [s] (-1 before the first)."""
        k = math.floor((t - self.timing.delay) * self.timing.rate + 1e-9)
        return min(k, self.rows_sent - 1)

    def at(self, t: float, file_goal: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(goal (n,) [rad], Moving Speed (n,) [rad/s] or None: no speed control) at ``t``.
        ``file_goal`` (n,): the file's goal now, which the servos hold before the first row
        arrives (the player has ramped them there) and a joint with no servo gets."""
        k = self.row_at(t)
        if k < 0:
            return np.asarray(file_goal, dtype=float), None
        goal = np.array(file_goal, dtype=float)
        speed = np.full(len(goal), math.inf)
        goal[self.cols] = self.goal_rad[k]
        speed[self.cols] = self.speed_rad[k]
        return goal, speed


def held_goals(
    stream: GoalStream | None, t: np.ndarray, file_goals: np.ndarray, moving_speed: float
) -> tuple[np.ndarray, np.ndarray]:
    """What the servos hold at each time ``t`` (N,) [s], for file goals (N, n) [rad] at those
    times: (goals (N, n) [rad], Moving Speeds (N, n) [rad/s]), :meth:`GoalStream.at` at every
    row at once, with ``moving_speed`` (the robot file's, inf: none) where it gives no speed
    (before the first row; :func:`stance.servo.advance_setpoint` uses it there). Without a
    stream (a new goal every step) the file's goals at the robot file's Moving Speed."""
    goals = np.array(file_goals, dtype=float)
    speed = np.full(goals.shape, float(moving_speed))
    if stream is None:
        return goals, speed
    k = np.floor((np.asarray(t) - stream.timing.delay) * stream.timing.rate + 1e-9)
    k = np.minimum(k.astype(int), stream.rows_sent - 1)
    on = np.flatnonzero(k >= 0)
    speed[on] = math.inf
    cols = np.asarray(stream.cols)
    goals[np.ix_(on, cols)] = stream.goal_rad[k[on]]
    speed[np.ix_(on, cols)] = stream.speed_rad[k[on]]
    return goals, speed


def goal_play(setup) -> tuple[BusTiming, float, np.ndarray]:
    """How a plan with the servos' feedforward is played: (the bus timing, the feedforward's
    smoothing [s], the goals' rate bound (n,) [rad/s]); see :func:`servo_goals`."""
    s, desc = setup.scenario, setup.robot.description
    asked = None if s.goal_rate == "player" else float(s.goal_rate)
    timing = bus_timing(desc, asked)
    smooth = max(2.0 / timing.rate, s.servo_feedforward_smoothing)
    limit = LOADED_SHARE * servo.loaded_speed(desc)  # what robot play checks, with a rounding
    return timing, smooth, limit


def goals_info(desc, timing: BusTiming, smooth: float, goals: np.ndarray, dt: float) -> dict:
    """What the summary says of the goals (K, n) at ticks ``dt`` [s] apart (before the
    ``played`` flag)."""
    rates = np.abs(np.diff(goals, axis=0)) / dt
    return timing.to_dict() | {
        "feedforward_smoothing_s": smooth,
        "goal_speed_loaded_ratio_max": float(np.max(rates / servo.loaded_speed(desc), initial=0)),
    }


def servo_goals(setup, ref, n_steps: int, every: int):
    """(the servos' goal stream or None, the reference to use, what the summary says or
    None) for a run of ``n_steps`` steps with a controller tick every ``every``.

    A QP plan with the servos' feedforward (servo actuation: :class:`PlannedReference`) is
    run ahead (:class:`ReplayedReference`) with the feedforward smoothed over two periods of the play rate, at least ``[control]
    servo_feedforward_smoothing`` (50 ms: at 75 Hz, two periods, 27 ms, leave the knee's
    drive at 94 % of stall for 40 ms at touch-downs, which robot play's load watch stops); in servo actuation its
    goals are then played at that rate (:class:`GoalStream`), unless ``goal_rate = 0`` or
    the robot file maps no joint to a servo (then a new goal every step, said so). In torque
    actuation the QP's reference is its solve on the robot (:class:`SolvedReference`): it
    cannot be run ahead, and :func:`solved_goals` makes its goals after the run."""
    s = setup.scenario
    desc = setup.robot.description
    servos = s.actuation == "servo"
    if s.goal_rate == 0 or not getattr(desc, "servos", None):
        why = (
            "goal_rate = 0: a new goal every step"
            if s.goal_rate == 0
            else "the robot file maps no joint to a servo ([servos]): a new goal every step"
        )
        return None, ref, ({"rate_hz": 0, "source": why} if servos else None)
    if not servos and not (isinstance(ref, PlannedReference) and ref.servo is not None):
        return None, ref, None
    timing, smooth, limit = goal_play(setup)
    replayed = ReplayedReference(
        ref, setup.plan.schedule, n_steps, every, s.dt, smooth=smooth, speed=limit
    )
    info = goals_info(desc, timing, smooth, replayed.goals_at, replayed.control_dt)
    if not servos:
        return None, replayed, info | {"played": False}
    t, goals = replayed.file(s.duration)
    stream = GoalStream(desc, t, goals, timing)
    return stream, replayed, info | {"played": True, "rows": stream.rows_sent}


def tick_rows(rows: int, every: int) -> np.ndarray:
    """The log's rows (K,) that hold the joint reference after 0, 1, ... ticks, in a run of
    ``rows`` rows with a tick every ``every`` steps: row ``i every`` (the tick at that row
    advances after it is logged), the last row for the last tick the run reached."""
    have = -(-(rows - 1) // every)
    return np.minimum(np.arange(have + 1) * every, rows - 1)


def solved_goals(setup, joints: np.ndarray, goals: np.ndarray, rows: int):
    """(the log's ``servo_goal`` (rows, n), what the summary says of the goals or None) of a
    reference made as the run goes (:class:`stance.run.reference.SolvedReference`; the
    compiled loop's, :func:`stance.fast.walk.servo_goals`), from its joints (K, n) and goals
    (K, n) [rad] (the feedforward included) after 0, 1, ... ticks (:func:`tick_rows`): as
    :func:`servo_goals` would hold them run ahead, the feedforward smoothed and the rate
    limited where the robot file maps joints to servos and ``goal_rate != 0`` (not played:
    torque actuation), else as they are."""
    s, robot, desc = setup.scenario, setup.robot, setup.robot.description
    every = int(round(s.control_dt / s.dt))
    info = None
    if s.goal_rate != 0 and getattr(desc, "servos", None):
        timing, smooth, limit = goal_play(setup)
        dt = every * s.dt
        goals = played_goals(robot, joints, goals, dt, smooth, limit)
        info = goals_info(desc, timing, smooth, goals, dt) | {"played": False}
    tick = -(-np.arange(rows) // every)  # the goals the loop holds at row k
    return goals[tick], info
