"""A walk with step adjustment in the simulation loop (issue 27 item 2, ``[walk] adapt``).

The open-loop walk on servos runs its plan (:class:`stance.run.reference.PlannedReference`:
the QP law on its own kinematic twin) ahead for the whole walk and plays the file
(:func:`stance.run.goal_stream.servo_goals`). With the step adapter the footsteps change
as the robot moves, so the plan runs with the run:

* :class:`OnlineReference`: the twin advances tick by tick, ``lead`` ticks ahead of the
  loop (the half-width of the feedforward's centred moving average, which needs them); its
  goals are those :func:`stance.run.reference.played_goals` makes of a file (the
  feedforward averaged over the same ticks, then the rate limit, forward in time), so that
  a walk the adapter never changes gets the open-loop walk's goals (rounding apart;
  ``tests/test_walk_adapt.py`` compares them);
* :class:`OnlineGoals`: the player's rows made as they fall due, as
  :func:`stance.hardware.schedule.plan` makes them from a file (linear resampling at the
  player's rate, whole goal ticks, the Moving Speed of the step), held as
  :class:`~stance.run.goal_stream.GoalStream` holds them (the same timing). The player's
  check of the whole file before it plays (its resampling error, its speeds) has no file
  to check here; the goals are rate limited as the file's are;
* :func:`online`: the adapter (:class:`stance.walk.adapt.StepAdapter`, ``lead`` the twin's)
  that the loop calls at every controller tick on the simulated robot's state before the
  law. In torque actuation the QP law already runs on the robot's state
  (:class:`~stance.run.reference.SolvedReference`); the adapter only moves its references.
"""

from __future__ import annotations

import math

import numpy as np

from stance.hardware.schedule import speed_units
from stance.hardware.servo_map import ServoMap
from stance.run.goal_stream import BusTiming, goal_play, goals_info
from stance.run.reference import JointReference, Tick
from stance.walk.adapt import StepAdapter

UNSUPPORTED = (
    "walk.adapt = true: the step adapter reads the simulated robot at every tick, which a "
    "fused loop, computing the goals ahead, cannot; valid: --step python or auto, or "
    "walk.adapt = false"
)


def unsupported(setup) -> str | None:
    """Why the fused loops cannot run ``setup`` (an adaptive walk), None if they may."""
    s = setup.scenario
    return UNSUPPORTED if s.walk_adapt and setup.plan.kind == "walk" else None


class OnlineReference:
    """The twin's plan tick by tick, ``lead`` ticks ahead (see the module docstring); the
    interface of :class:`~stance.run.reference.ReplayedReference` (``joints``, ``goals``,
    ``sigma``, ``advance``)."""

    def __init__(self, ref: JointReference, schedule, n_steps: int, every: int, dt: float,
                 smooth: float = 0.0, speed: np.ndarray | None = None):  # fmt: skip
        self.ref, self.schedule, self.dt = ref, schedule, dt
        self.m = -(-n_steps // every)  # the last tick index the loop reaches
        self.control_dt = every * dt
        self.servo = getattr(ref, "servo", None) is not None  # a QP plan's feedforward
        width = int(round(smooth / self.control_dt)) if self.servo else 1
        self.width = max(width, 1)
        self.back, self.lead = self.width // 2, self.width - 1 - self.width // 2
        self.speed = None if speed is None or not self.servo else np.asarray(speed, dtype=float)
        self.J: list[np.ndarray] = []  # per tick: the twin's joints, feedforward, sigma
        self.F: list[np.ndarray] = []
        self.S: list[np.ndarray] = []
        self.T: list[Tick] = []
        self.G: list[np.ndarray] = []  # per tick: the goals as played
        self._record()
        for _ in range(min(self.lead, self.m)):
            self._plan_next()
        self._goal()
        self.i = 0

    def _record(self) -> None:
        r = self.ref
        self.J.append(np.array(r.joints, dtype=float))
        self.F.append(np.array(r.goals, dtype=float) - self.J[-1])
        self.S.append(np.array(r.sigma, dtype=float))

    def _plan_next(self) -> None:
        t = (len(self.J) - 1) * self.control_dt
        feet = tuple(self.schedule.phases[self.schedule.index_at(t, self.dt)].contacts)
        self.T.append(self.ref.advance(t, feet))
        self._record()

    def _goal(self) -> None:
        """The played goal of the next tick (``len(G)``): its feedforward averaged over the
        centred window (the ends held), inside the limits, then rate limited."""
        i, robot = len(self.G), self.ref.robot
        if not self.servo:
            self.G.append(self.J[i].copy())
            return
        top = min(len(self.F) - 1, self.m)
        rows = [self.F[min(max(i - self.back + r, 0), top)] for r in range(self.width)]
        g = np.clip(self.J[i] + np.mean(rows, axis=0), robot.lower, robot.upper)
        if self.speed is not None and self.G:
            step = self.speed * self.control_dt
            g = self.G[-1] + np.clip(g - self.G[-1], -step, step)
        self.G.append(g)

    @property
    def joints(self) -> np.ndarray:
        return self.J[self.i]

    @property
    def goals(self) -> np.ndarray:
        return self.G[self.i]

    @property
    def sigma(self) -> np.ndarray:
        return self.S[self.i]

    def goal_at(self, t: float) -> np.ndarray:
        """The played goals at ``t`` [s], linear between ticks (a file's rows), the last
        made where ``t`` is past it."""
        f = min(max(t / self.control_dt, 0.0), len(self.G) - 1.0)
        k = min(int(math.floor(f)), len(self.G) - 1)
        if k + 1 >= len(self.G):
            return self.G[k]
        w = f - k
        return self.G[k] + w * (self.G[k + 1] - self.G[k]) if w > 0 else self.G[k]

    def advance(self, t: float, active: tuple[str, ...]) -> Tick:
        while len(self.J) - 1 < min(self.i + 1 + self.lead, self.m):
            self._plan_next()
        tick = self.T[self.i]
        self.i += 1
        while len(self.G) <= min(self.i, self.m):
            self._goal()
        return tick


class OnlineGoals:
    """The player's rows of an :class:`OnlineReference` as they fall due (see the module
    docstring); the interface of :class:`~stance.run.goal_stream.GoalStream`."""

    def __init__(self, desc, ref: OnlineReference, timing: BusTiming, duration: float):
        self.smap = ServoMap.from_description(desc)
        self.timing, self.ref = timing, ref
        self.cols = self.smap.columns
        end = min(duration, ref.m * ref.control_dt)
        self.rows_sent = int(math.ceil(end * timing.rate - 1e-9)) + 1
        self.end = end
        self.q: list[np.ndarray] = []  # per row made: angles [rad] (before ticks)
        self.goal_rad: list[np.ndarray] = []
        self.speed_rad: list[np.ndarray] = []

    def _make(self, k: int) -> None:
        while len(self.q) <= k:
            j = len(self.q)
            q = self.ref.goal_at(min(j / self.timing.rate, self.end))[self.cols]
            before = self.q[-1] if self.q else q
            self.q.append(q)
            self.goal_rad.append(self.smap.to_rad(self.smap.goal_ticks(q[None, :]))[0])
            units = speed_units(np.vstack([before, q]), self.smap, self.timing.rate)[1]
            self.speed_rad.append(units * self.smap.speed_unit)

    def row_at(self, t: float) -> int:
        k = math.floor((t - self.timing.delay) * self.timing.rate + 1e-9)
        return min(k, self.rows_sent - 1)

    def at(self, t: float, file_goal: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        k = self.row_at(t)
        if k < 0:
            return np.asarray(file_goal, dtype=float), None
        self._make(k)
        goal = np.array(file_goal, dtype=float)
        speed = np.full(len(goal), math.inf)
        goal[self.cols] = self.goal_rad[k]
        speed[self.cols] = self.speed_rad[k]
        return goal, speed


def online(setup, ref, n_steps: int, every: int):
    """(the goal stream or None, the reference the loop uses, the step adapter, a function
    giving what the summary says of the goals (or None)) of an adaptive walk."""
    s = setup.scenario
    desc = setup.robot.description
    if s.actuation != "servo":  # torque actuation: the law runs on the robot's state
        return None, ref, StepAdapter.from_setup(setup), None
    timing, smooth, limit = goal_play(setup)
    played = s.goal_rate != 0 and bool(getattr(desc, "servos", None))
    online_ref = OnlineReference(
        ref, setup.plan.schedule, n_steps, every, s.dt, smooth=smooth if played else 0.0,
        speed=limit if played else None,
    )  # fmt: skip
    adapter = StepAdapter.from_setup(setup, lead=online_ref.lead * online_ref.control_dt)
    if not played:
        return None, online_ref, adapter, lambda: {"rate_hz": 0, "source": "goal_rate = 0"}
    stream = OnlineGoals(desc, online_ref, timing, s.duration)

    def info() -> dict:
        goals = np.array(online_ref.G)
        out = goals_info(desc, timing, smooth, goals, online_ref.control_dt)
        return out | {"played": True, "rows": stream.rows_sent, "online": True}

    return stream, online_ref, adapter, info
