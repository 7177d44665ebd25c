"""The joint reference: the kinematic integration of eq. (10), ``joint_ref`` in the log.

Its own joint state (no dynamics), advanced at the controller rate: the controller's joint
accelerations integrated (semi-implicit Euler on the configuration manifold), with the other
foot in contact getting the *realised* acceleration of the reference foot ('realized'
transfer) so that both legs stay consistent, and a swinging foot tracking its own
reference. This is what ``joint_trajectory.csv`` holds and what servos track
(``--actuation servo``). It keeps inside the robot file's joint limits: a joint that
reaches a limit stays on it with its rate zeroed (a servo must never be sent beyond it).

Under the QP law the reference is the QP's own accelerations integrated the same way, so
that servos track a motion that respects the floor, the joint limits and the legs' reach,
not the paper's path: in servo actuation its own plan (:class:`PlannedReference`: the law
solved on the reference's state, its base included, its feet held where the schedule puts
them), run ahead of the run; in torque actuation the law's own solve on the simulated robot
(:class:`SolvedReference`: one QP a tick, issue 26).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from stance.control.operational import OperationalSpaceController
from stance.legs import LegGeometry, leg_extension_placed
from stance.model.build import RobotModel
from stance.servo import goal_offset


@dataclass(frozen=True)
class Tick:
    """What one controller tick of the reference found, per foot (log order) and joint."""

    sigma: np.ndarray  # (k,) sigma_min(J_a) of each leg
    extension: np.ndarray  # (k,) hip-to-ankle distance [m]
    at_limit: np.ndarray  # (n,) bool: the joint sits on a limit after the tick


class JointReference:
    def __init__(
        self,
        robot: RobotModel,
        controller: OperationalSpaceController,
        q0: np.ndarray,
        dt: float,
        feet: tuple[str, ...],
        geoms: dict[str, LegGeometry],
        sigma0: np.ndarray,
    ):
        """``controller``: made with transfer 'realized' and ``limit_dt = dt``; ``dt`` [s]
        the controller period; ``sigma0`` (k,) the legs' sigma_min at t = 0."""
        self.robot, self.kin, self.dt = robot, controller, dt
        self.feet, self.geoms = feet, geoms
        self.q, self.v = np.array(q0, dtype=float), np.zeros(robot.nv)
        self.sigma = np.array(sigma0, dtype=float)  # held between ticks

    @property
    def joints(self) -> np.ndarray:
        """The desired joint angles now [rad].  (n,)"""
        return self.q[7:]

    @property
    def goals(self) -> np.ndarray:
        """The goal positions for servos now [rad]: the desired joint angles.  (n,)"""
        return self.q[7:]

    def advance(self, t: float, active: tuple[str, ...]) -> Tick:
        """One controller period from t [s], with the feet ``active`` on the floor."""
        kc = self.kin.command(t, self.q, self.v, active)
        ext = self._extensions(kc.feet)
        self.v = self.v.copy()
        self.v[6:] += kc.u * self.dt
        self.q = pin.integrate(self.robot.model, self.q, self.v * self.dt)
        return Tick(self.sigma.copy(), ext, self._saturate())

    def _extensions(self, feet: dict) -> np.ndarray:
        """The legs' hip-to-ankle distances (k,) at the reference's q, NaN for a foot the
        command lacks; each commanded foot's sigma_min kept."""
        pin.forwardKinematics(self.robot.model, self.robot.data, self.q)
        ext = np.full(len(self.feet), np.nan)
        for f, fc in feet.items():
            i = self.feet.index(f)
            ext[i] = leg_extension_placed(self.robot, self.geoms[f])
            self.sigma[i] = fc.sigma_min
        return ext

    def _saturate(self) -> np.ndarray:
        """Flag the joints on a limit (the controller's clamp lands them there); clip any
        beyond it and zero its rate (a guard only)."""
        robot = self.robot
        qj = self.q[7:]
        at = (qj <= robot.lower + 1e-9) | (qj >= robot.upper - 1e-9)
        low, high = qj < robot.lower, qj > robot.upper
        if low.any() or high.any():
            self.q[7:] = np.clip(qj, robot.lower, robot.upper)
            self.v[6:][low | high] = 0.0
        return at


class PlannedReference(JointReference):
    """The joint reference of a law that plans whole-body accelerations (the QP law):
    ``law`` is evaluated on the reference's own state and its accelerations integrated.

    With ``servo`` (the servos' parameters; ``[control] servo_feedforward``), the goals sent
    to the servos are the planned joint angles plus the error at which each servo's
    compliance law drives the plan's joint torque (:func:`stance.servo.goal_offset`): a
    position servo gives torque only from an error, so a goal on the plan itself would let
    every loaded joint sag by that error (on the AX-12A's default slope, about 4 deg for
    half its stall torque). The law's model is the servo robot's, so the planned torque
    already includes the back-EMF and the joints' viscous friction at the planned rates.
    The goals stay inside the joint limits. ``emf`` (n,) [N m s/rad]: the servos' back-EMF
    where the law's model lacks it (torque actuation: the file is still for servos), added
    to the planned torque at the planned rates."""

    def __init__(
        self,
        robot,
        law,
        q0,
        dt,
        feet,
        geoms,
        sigma0,
        contacts,
        floor_z: float,
        servo=None,
        emf=None,
    ):
        super().__init__(robot, law.controller, q0, dt, feet, geoms, sigma0)
        self.law, self.contacts, self.floor_z = law, contacts, floor_z
        self.servo = servo
        self.emf = np.zeros(robot.n_joints) if emf is None else np.asarray(emf, dtype=float)
        self.offset = np.zeros(robot.n_joints)  # [rad] the feedforward now
        if servo is not None:  # the torque that holds the start posture
            out = law(0.0, self.q, self.v, contacts)
            self.offset = goal_offset(out.tau[6:], servo)

    @property
    def goals(self) -> np.ndarray:
        """The planned joint angles plus the servos' feedforward, inside the limits.  (n,)"""
        if self.servo is None:
            return self.q[7:]
        return np.clip(self.q[7:] + self.offset, self.robot.lower, self.robot.upper)

    def advance(self, t: float, active: tuple[str, ...]) -> Tick:
        from stance import dynamics as dyn

        if tuple(active) != self.contacts.feet:  # its feet follow the schedule too
            kept = dict(zip(self.contacts.feet, self.contacts.targets, strict=True))
            new = [f for f in active if f not in kept]
            placed = dyn.ContactSet.from_state(self.robot, self.q, new, floor_z=self.floor_z)
            kept |= dict(zip(placed.feet, placed.targets, strict=True))
            self.contacts = dyn.ContactSet(tuple(active), tuple(kept[f] for f in active))
        out = self.law(t, self.q, self.v, self.contacts)
        ext = self._extensions(out.command.feet)
        a = self.law.problem.x[: self.robot.nv]
        if self.servo is not None:
            self.offset = goal_offset(out.tau[6:] + self.emf * self.v[6:], self.servo)
        self.v = self.v + a * self.dt
        self.q = pin.integrate(self.robot.model, self.q, self.v * self.dt)
        return Tick(self.sigma.copy(), ext, self._saturate())


class SolvedReference(JointReference):
    """The joint reference of the QP law in torque actuation: the law's own solve at each
    controller tick, on the simulated robot's state, integrated one control period.

    At a tick the law has solved on the robot's (q, v) (:meth:`solved` hands that solve
    over): the reference's next state is ``v + a dt`` and ``pin.integrate(q, (v + a dt)
    dt)`` with ``a = law.problem.x[:nv]``, as :meth:`PlannedReference.advance` integrates its
    own, the joints kept inside their limits; the servos' feedforward (``servo``, ``emf``
    as in :class:`PlannedReference`) is ``goal_offset(tau + emf v)`` of the same solve.

    Why: a plan that runs the QP again on its own integrated state is a second QP a tick,
    and under torques in our engine it equals the simulated robot to 1e-11 rad until the
    first touch-down (1.7 mrad after, the impacts): one QP a tick does (issue 26). What
    it means for ``joint_trajectory.csv``: in torque actuation the file is the motion the
    simulated robot made, one control period ahead of it (in MuJoCo that includes its
    contacts' slip), not a plan of its own; it cannot be run ahead, so its goals are
    smoothed and rate limited after the run (:func:`stance.run.goal_stream.solved_goals`).

    At t = 0 the reference stands at q0 with the feedforward of the law's first solve (at
    the state the run starts from); a tick uses the last solve before it, which is the
    tick's own (the law runs at every controller tick and at each switch of the schedule;
    a switch between ticks advances nothing)."""

    def __init__(self, robot, law, q0, dt, feet, geoms, sigma0, servo=None, emf=None) -> None:
        super().__init__(robot, law.controller, q0, dt, feet, geoms, sigma0)
        self.law, self.servo = law, servo
        self.emf = np.zeros(robot.n_joints) if emf is None else np.asarray(emf, dtype=float)
        self.offset = np.zeros(robot.n_joints)  # [rad] the feedforward now
        self.ticks = 0
        self._solve: tuple | None = None

    @property
    def goals(self) -> np.ndarray:
        """The joint angles plus the servos' feedforward, inside the limits.  (n,)"""
        if self.servo is None:
            return self.q[7:]
        return np.clip(self.q[7:] + self.offset, self.robot.lower, self.robot.upper)

    def solved(self, q: np.ndarray, v: np.ndarray, out) -> None:
        """The law's solve on the robot's (q, v) (nq,), (nv,), its output ``out`` (LawOutput);
        before the first tick its feedforward is the reference's (t = 0)."""
        a = np.array(self.law.problem.x[: self.robot.nv])
        self._solve = (np.array(q, dtype=float), np.array(v, dtype=float), out, a)
        if self.ticks == 0 and self.servo is not None:
            self.offset = goal_offset(out.tau[6:] + self.emf * v[6:], self.servo)

    def advance(self, t: float, active: tuple[str, ...]) -> Tick:
        assert self._solve is not None, "SolvedReference.advance before the law's solve"
        q, v, out, a = self._solve
        self.q = q
        ext = self._extensions(out.command.feet)
        if self.servo is not None:
            self.offset = goal_offset(out.tau[6:] + self.emf * v[6:], self.servo)
        self.v = v + a * self.dt
        self.q = pin.integrate(self.robot.model, q, self.v * self.dt)
        self.ticks += 1
        return Tick(self.sigma.copy(), ext, self._saturate())


class ReplayedReference:
    """A joint reference computed ahead for the whole run, then replayed tick by tick with
    the same interface (``joints``, ``goals``, ``sigma``, ``advance``).

    The reference has its own state (it never reads the simulated robot) and its feet follow
    the contact schedule, so it can be run ahead: servos that receive goals the way
    ``robot play`` sends them (:mod:`stance.run.goal_stream`) need the whole file first.

    Such goals are then held to ``speed`` per tick (a rate limiter, forward in time): the QP
    plans the joints below it (``[qp] speed_margin``), but the feedforward adds its own
    rate, and a file the player would refuse for 0.3 % too fast a knee is no file for servos.

    Where the reference is the QP's plan with the servos' feedforward, the feedforward is
    smoothed by a centred moving average over ``smooth`` [s] (two periods of the rate the
    goals will be played at): the file is resampled at that rate, and the plan's torques
    alternate tick to tick where the ZMP is held on a sole's edge (up to 0.1 rad of
    feedforward at 500 Hz), which would alias into the played goals. A centred average has
    no lag; its first zero is at half the play rate."""

    def __init__(
        self,
        ref: JointReference,
        schedule,
        n_steps: int,
        every: int,
        dt: float,
        smooth: float = 0.0,
        speed: np.ndarray | None = None,
        bulk: bool = True,
    ):
        """``ref`` at t = 0; ``schedule`` the contact schedule; ticks every ``every`` steps of
        ``dt`` [s] before step ``n_steps``; ``smooth`` [s] (0: none); ``speed`` (n,) [rad/s]:
        the goals' rate bound (robot play's loaded speed), None: none; ``bulk``: a plan on
        the library's law runs all its ticks in one call (:meth:`_ahead`), else tick by
        tick (the reference)."""
        m = -(-n_steps // every)  # the ticks the loop advances (rows 0, every, ... < n_steps)
        n, k = len(ref.joints), len(ref.sigma)
        self.joints_at = np.empty((m + 1, n))
        self.goals_at = np.empty((m + 1, n))
        self.sigma_at = np.empty((m + 1, k))
        self.ticks: list[Tick] = []
        times = [i * every * dt for i in range(m)]
        feet = [tuple(schedule.phases[schedule.index_at(t, dt)].contacts) for t in times]
        if bulk and isinstance(ref, PlannedReference) and hasattr(ref.law, "plan_ahead"):
            self._ahead(ref, times, feet)
        else:
            for i in range(m + 1):
                self.joints_at[i], self.goals_at[i] = ref.joints, ref.goals
                self.sigma_at[i] = ref.sigma
                if i < m:
                    self.ticks.append(ref.advance(times[i], feet[i]))
        self.i = 0
        self.control_dt = every * dt
        if isinstance(ref, PlannedReference) and ref.servo is not None:  # the feedforward's
            self.goals_at = played_goals(
                ref.robot, self.joints_at, self.goals_at, self.control_dt, smooth, speed
            )

    def _ahead(self, ref: PlannedReference, times: list[float], feet: list) -> None:
        """Every tick of ``ref`` in one library call (:meth:`stance.fast.law.CompiledLaw.
        plan_ahead`), and what :meth:`PlannedReference.advance` makes of each: the joints,
        the goals (the feedforward of the tick before), the legs' sigma_min and the ticks;
        ``ref`` is left after the last tick."""
        out = ref.law.plan_ahead(np.array(times), feet, ref.q, ref.v)
        Q, V, TAU = out["Q"], out["V"], out["TAU"]
        self.joints_at[:] = Q[:, 7:]
        self.sigma_at[0] = ref.sigma
        self.sigma_at[1:] = out["SIGMA"]
        if ref.servo is None:
            self.goals_at[:] = Q[:, 7:]
        else:
            offset = np.vstack(
                [ref.offset, goal_offset(TAU[:, 6:] + ref.emf * V[:-1, 6:], ref.servo)]
            )
            self.goals_at[:] = np.clip(Q[:, 7:] + offset, ref.robot.lower, ref.robot.upper)
            ref.offset = offset[-1].copy()
        for i in range(len(times)):
            self.ticks.append(Tick(out["SIGMA"][i].copy(), out["EXT"][i].copy(), out["AT"][i]))
        ref.q, ref.v = Q[-1].copy(), V[-1].copy()
        ref.sigma = self.sigma_at[-1].copy()

    def file(self, duration: float) -> tuple[np.ndarray, np.ndarray]:
        """(t (K,) [s], goals (K, n) [rad]) at the controller ticks up to ``duration``: the
        rows of ``joint_trajectory.csv``."""
        t = np.arange(len(self.goals_at)) * self.control_dt
        keep = t <= duration + 1e-9
        return t[keep], self.goals_at[keep]

    @property
    def joints(self) -> np.ndarray:
        return self.joints_at[self.i]

    @property
    def goals(self) -> np.ndarray:
        return self.goals_at[self.i]

    @property
    def sigma(self) -> np.ndarray:
        return self.sigma_at[self.i]

    def advance(self, t: float, active: tuple[str, ...]) -> Tick:
        tick = self.ticks[self.i]
        self.i += 1
        return tick


def played_goals(
    robot, joints: np.ndarray, goals: np.ndarray, dt: float, smooth: float, speed
) -> np.ndarray:
    """The goals (K, n) of a plan with the servos' feedforward at ticks ``dt`` [s] apart, as
    they are played: the feedforward smoothed over ``smooth`` [s] (:func:`smoothed_goals`),
    then held to ``speed`` (n,) [rad/s] (:func:`rate_limited`; None: not)."""
    width = int(round(smooth / dt))
    if width > 1:
        goals = smoothed_goals(robot, joints, goals, width)
    if speed is not None:  # the library's loop where it is built (the same floats)
        from stance.fast.batch import rate_limited as compiled

        held = compiled(goals, speed, dt)
        goals = rate_limited(goals, speed, dt) if held is None else held
    return goals


def smoothed_goals(robot, joints: np.ndarray, goals: np.ndarray, width: int) -> np.ndarray:
    """``joints + MA(goals - joints)`` inside the joint limits: the feedforward averaged over
    ``width`` ticks, centred (the ends held).  (K, n)"""
    offset = goals - joints
    pad = np.pad(offset, ((width // 2, width - 1 - width // 2), (0, 0)), mode="edge")
    c = np.cumsum(np.vstack([np.zeros((1, offset.shape[1])), pad]), axis=0)
    avg = (c[width:] - c[:-width]) / width
    return np.clip(joints + avg, robot.lower, robot.upper)


def rate_limited(goals: np.ndarray, speed: np.ndarray, dt: float) -> np.ndarray:
    """Goals (K, n) whose step from each row to the next is at most ``speed dt`` (n,) [rad]:
    each row moved towards its own value from the (limited) row before it."""
    out = np.array(goals, dtype=float)
    step = np.asarray(speed, dtype=float) * dt
    for k in range(1, len(out)):
        out[k] = out[k - 1] + np.clip(out[k] - out[k - 1], -step, step)
    return out
