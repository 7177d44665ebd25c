"""The walk's controller on live joint readings (``stance robot walk``, issue 27 item 3).

Each bus cycle :class:`LiveController` gets the joint angles and speeds the servos read
(robot file's joint order) and returns the next joint goals:

1. **Base estimate** (:class:`Estimator`): the *anchor* foot (a foot in contact; kept while
   it stays in contact, else the first one of the contact set) is assumed flat on the
   floor at its contact target: its planned pose at the start (the setup's initial
   contacts, where the plan stands the robot), and for a foot that lands later where the
   estimate put it at its touch-down, on the floor plane and flat
   (:meth:`stance.dynamics.ContactSet.from_state`, as the simulator's loop welds a landing
   foot). The base placement follows from the joints' forward kinematics; the base
   velocity from the anchor's velocity being zero (its 6x6 base Jacobian block solved).
   An IMU hook (``imu``: a callable giving the base's world rotation, or None) replaces
   the estimated base orientation where a robot has one; no robot file names an IMU today,
   so the command passes none.
2. **Step adapter** (optional, ``adapter``): ``adapter.on_cycle(t, q, v) -> int`` on the
   estimated state, before the QP; it updates the walk references it holds in place.
3. **The QP law** (:class:`stance.control.qp.QPLaw`, or the library's
   :class:`stance.fast.law.CompiledLaw` where it is built and compiles this law) on the
   estimated state and the contact set of the walk's schedule at ``t``; its accelerations
   integrated one bus period into the joint reference with the servos' compliance
   feedforward, exactly :class:`stance.run.reference.SolvedReference` (one QP a tick).
4. **Goals within the servos' limits**: clipped into the joints' effective limits (joint
   and servo range) and the servos' own angle limits, each step held to the loaded speed
   (``ServoChannel.velocity_loaded``) x one period; how often either bound acted is counted.

:class:`SupportWatch` is what the live mode does about what the joints cannot see (the
base's tilt about a sole edge, no IMU): a sole that the plan has in the air and that the
estimate puts more than ``SWING_BELOW`` below the floor for ``WATCH_CYCLES`` consecutive
cycles stops the walk (the stance foot is not flat: the robot is tilting toward that
side). It also solves, each cycle, the floor's wrench on each foot in contact from the
servos' Present Load (quasi-static: the legs' joint rows of the equations of motion,
``tau = g - J^T F``) and reports the smallest centre-of-pressure margin seen; that is no
stop: on the physics twin it was within a few mm of MuJoCo's standing, but off by up to
70 mm in single support (the swing leg's inertia, the gearbox's friction), so a stop on it
stopped walks that did not fall. docs/hardware.md
("The live walk") says what that catches and what it does not.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np
import pinocchio as pin

from stance import dynamics as dyn
from stance import servo
from stance.control.operational import Gains
from stance.errors import HardwareError
from stance.hardware.servo_map import ServoMap
from stance.hardware.watch import WATCH_CYCLES
from stance.run.reference import SolvedReference
from stance.run.setup import Setup, make_controller, make_law, plan_feedforward

SWING_BELOW = 0.015  # [m] a swing sole estimated this far below the floor: a tilt (seen on
# the twin: -4 mm in-process, -10.3 mm in one of three walks through a loaded bus)
SUPPORT_LOAD = 0.5  # of the weight: a foot carrying less has no CoP reported (noise)
TORQUE_SHARE = 0.9  # of the watch's load bound: the QP plans the joints' torques below it
BANDWIDTH = 0.5  # the task PDs' natural frequency x the control period, at most
QP_FAILURES = 3  # consecutive failed solves (the law's fallback) stop the walk
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class StepAdapter(Protocol):
    """The step adapter's interface (``stance.walk.adapt.StepAdapter``)."""

    def on_cycle(self, t: float, q: np.ndarray, v: np.ndarray) -> int: ...


class LiveFault(HardwareError):
    """The live walk stopped itself: ``kind`` 'support' (a tipping foot) or 'controller'."""

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


class Estimator:
    """The floating base from the joints and the anchor foot (see the module docstring)."""

    def __init__(self, setup: Setup, imu=None):
        self.robot, self.imu = setup.robot, imu
        self.model, self.data = self.robot.model, self.robot.data

    def estimate(
        self, qj: np.ndarray, vj: np.ndarray, anchor: str, target: pin.SE3
    ) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio (q (nq,), v (nv,)) with the anchor's contact frame at ``target``."""
        robot, model, data = self.robot, self.model, self.data
        q = robot.neutral()
        q[7:] = qj
        fid = robot.feet[anchor].contact_frame
        pin.framesForwardKinematics(model, data, q)
        base = target * data.oMf[fid].inverse()  # base placement (the base at identity above)
        if self.imu is not None:
            rot = self.imu()
            if rot is not None:  # the IMU's orientation; the anchor's position kept
                foot_in_base = data.oMf[fid]
                base = pin.SE3(np.asarray(rot), np.zeros(3))
                base.translation = target.translation - rot @ foot_in_base.translation
        q[:7] = pin.SE3ToXYZQUAT(base)
        v = np.zeros(robot.nv)
        v[6:] = vj
        J = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL)
        v[:6] = -np.linalg.solve(J[:, :6], J[:, 6:] @ vj)
        return q, v


class SupportWatch:
    """What the live walk does about the support it cannot see (module docstring)."""

    def __init__(self, setup: Setup):
        self.robot, self.floor_z = setup.robot, setup.scenario.floor_z
        desc = self.robot.description
        self.stall = servo.params_of(desc).stall_torque
        self.half = {f: np.array(desc.foot(f).sole_size) / 2 for f in setup.feet}
        self.weight = self.robot.total_mass * 9.81
        self.feet = setup.feet
        self.count: dict[str, int] = {}
        self.min_margin = np.inf  # [m] the smallest load-estimated CoP margin (reported)
        self.lowest = np.inf  # [m] the lowest estimated swing sole above the floor

    def cop(self, q: np.ndarray, tau: np.ndarray, feet: tuple[str, ...]) -> dict[str, Any]:
        """Per foot in contact: (normal force [N], CoP in its sole frame (2,) [m], margin
        [m]: inside the sole's edge, negative outside), from the joint torques ``tau``
        (n,) [N m] (quasi-static: ``tau = g - J^T F`` on the legs' joints)."""
        robot, model, data = self.robot, self.robot.model, self.robot.data
        g = pin.computeGeneralizedGravity(model, data, q)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        cols = np.concatenate([robot.feet[f].leg_v for f in feet])
        J = np.vstack(
            [pin.getFrameJacobian(model, data, robot.feet[f].contact_frame, LWA) for f in feet]
        )[:, cols]
        F = np.linalg.lstsq(J.T, g[cols] - tau[cols - 6], rcond=None)[0]
        out = {}
        for i, f in enumerate(feet):
            Mc = data.oMf[robot.feet[f].contact_frame]
            Ms = data.oMf[robot.feet[f].sole_frame]
            force, moment = F[6 * i : 6 * i + 3], F[6 * i + 3 : 6 * i + 6]
            moment = moment + np.cross(Mc.translation - Ms.translation, force)
            fs, ns = Ms.rotation.T @ force, Ms.rotation.T @ moment  # in the sole's axes
            fz = float(fs[2])
            c = np.array([-ns[1], ns[0]]) / fz if fz > 1e-9 else np.full(2, np.nan)
            margin = float(np.min(self.half[f] - np.abs(c))) if fz > 1e-9 else np.nan
            out[f] = (fz, c, margin)
        return out

    def check(self, q: np.ndarray, tau: np.ndarray | None, feet: tuple[str, ...]) -> None:
        """The swing soles against the floor (a stop), and the loaded feet's CoP from the
        loads (recorded, not a stop: see the module docstring)."""
        data = self.robot.data
        pin.framesForwardKinematics(self.robot.model, data, q)
        for f in self.feet:
            if f in feet:
                self.count[f] = 0
                continue
            corners = self.robot.description.foot(f).sole_corners()  # (4, 3), foot joint's
            M = data.oMi[self.robot.feet[f].joint]
            z = float(np.min((M.rotation @ np.asarray(corners).T)[2] + M.translation[2]))
            height = z - self.floor_z
            self.lowest = min(self.lowest, height)
            self.count[f] = self.count.get(f, 0) + 1 if height < -SWING_BELOW else 0
            if self.count[f] >= WATCH_CYCLES:
                raise LiveFault(
                    "support",
                    f"support: the {f} sole, in the air by the plan, is estimated "
                    f"{-height * 1e3:.1f} mm below the floor for {WATCH_CYCLES} cycles "
                    f"(tolerance {SWING_BELOW * 1e3:g} mm): the stance foot is not flat on "
                    "the floor, the robot is tilting toward that side (the joints alone "
                    "cannot see the tilt itself)",
                )
        if tau is None:
            return
        for fz, _, margin in self.cop(q, tau, feet).values():
            if fz > SUPPORT_LOAD * self.weight:
                self.min_margin = min(self.min_margin, margin)


@dataclass
class CycleRecord:
    """What the controller did in one cycle (for the summary)."""

    t: float
    compute: float  # [s] the controller's wall time
    status: float  # the QP's (0 solved, 1 fallback)


def live_gains(g: Gains, dt: float) -> Gains:
    """The task gains at a control period ``dt`` [s]: each PD's natural frequency
    ``sqrt(kp)`` held to ``BANDWIDTH / dt``, critically damped where it is lowered (kd =
    2 sqrt(kp)). The walk's 900 / 60 are for its 1 kHz law; on the bus's 20 to 40 Hz cycle
    they make the QP on the measured state diverge in a few cycles (its solve fails, on the
    physics twin at 20 Hz within 0.4 s), 100 / 20 at 20 Hz walks."""
    top = BANDWIDTH / dt

    def pd(kp: float, kd: float) -> tuple[float, float]:
        w = math.sqrt(kp)
        return (kp, kd) if w <= top else (top**2, 2.0 * top)

    kp, kd = pd(g.kp, g.kd)
    akp, akd = pd(g.arm_kp, g.arm_kd)
    return replace(g, kp=kp, kd=kd, arm_kp=akp, arm_kd=akd)


class LiveController:
    """The walk's QP on the estimated state, integrated into goals (module docstring)."""

    def __init__(
        self, setup: Setup, rate: float, adapter: StepAdapter | None = None,
        step: str = "auto", imu=None, support: bool = True,
    ):  # fmt: skip
        """``setup``: the walk's, in servo actuation; ``rate`` [Hz] the rate the bus
        sustains: the controller's period (the QP's, and the reference's step) is
        ``1 / rate`` rounded up to a whole number of the scenario's steps ``dt`` (the
        library's law samples the walk's references on that grid), so :attr:`rate` is at
        most ``rate``; ``step``: 'python' (the Python law), 'auto' (the library's where it
        is built and compiles the law)."""
        self.every = max(1, math.ceil(1.0 / (rate * setup.scenario.dt) - 1e-9))
        self.dt = self.every * setup.scenario.dt
        self.rate = 1.0 / self.dt
        s = replace(setup.scenario, control_dt=self.dt)
        self.gains = live_gains(setup.gains, self.dt)
        safety = setup.robot.description.servo_safety
        torque = setup.torque_limits * TORQUE_SHARE * safety.max_load_fraction
        self.setup = setup = replace(setup, scenario=s, gains=self.gains, torque_limits=torque)
        self.robot, self.adapter = setup.robot, adapter
        law = make_law(setup)
        self.law_step = "python"
        if step != "python":
            from stance.fast.law import CompiledLaw, unavailable_reason

            why = unavailable_reason(setup)
            if why is None:
                ctrl = make_controller(setup, "realized", limit_dt=s.control_dt)
                law, self.law_step = CompiledLaw(setup, law, ctrl), "compiled"
            else:
                self.law_step = f"python ({why})"
        self.law = law
        params, emf = plan_feedforward(setup)
        sigma0 = np.ones(len(setup.feet))
        self.ref = SolvedReference(self.robot, law, setup.q0, self.dt, setup.feet, setup.geoms,
                                   sigma0, params, emf)  # fmt: skip
        self.estimator = Estimator(setup, imu)
        self.support = SupportWatch(setup) if support else None
        self.contacts = setup.initial_contacts()
        self.anchor = self._anchor(None)
        self.failures = 0
        self.adapted: list[int] = []  # what the adapter returned, each cycle
        self.records: list[CycleRecord] = []
        self.q, self.v = setup.q0.copy(), np.zeros(self.robot.nv)
        self.duration = s.duration

    def _anchor(self, current: str | None) -> str:
        feet = self.contacts.feet
        if current in feet:
            return current
        ref = self.setup.scenario.reference_foot
        return ref if ref in feet else feet[0]

    def _target(self, foot: str) -> pin.SE3:
        return dict(zip(self.contacts.feet, self.contacts.targets, strict=True))[foot]

    def start_goals(self) -> np.ndarray:
        """The goals (n,) [rad] at t = 0: the planned start posture with the feedforward of
        the law's solve there (standing still)."""
        out = self.law(0.0, self.q, self.v, self.contacts)
        self.ref.solved(self.q, self.v, out)
        return np.array(self.ref.goals)

    def time(self, k: int) -> float:
        """[s] the walk's time at cycle ``k``: on the scenario's step grid."""
        return k * self.every * self.setup.scenario.dt

    def step(self, t: float, qj: np.ndarray, vj: np.ndarray, tau: np.ndarray | None = None
             ) -> np.ndarray:  # fmt: skip
        """The goals (n,) [rad] for t + one period from the joints read at ``t`` [s] (a
        cycle's :meth:`time`): angles ``qj`` and speeds ``vj`` (n,), and their torques
        ``tau`` (n,) [N m] for the support check (None: not checked)."""
        start = time.perf_counter()
        s = self.setup.scenario
        active = tuple(self.setup.plan.schedule.active(min(t, self.duration), s.dt))
        q, v = self.estimator.estimate(qj, vj, self.anchor, self._target(self.anchor))
        if active != self.contacts.feet:
            kept = dict(zip(self.contacts.feet, self.contacts.targets, strict=True))
            landing = [f for f in active if f not in kept]
            placed = dyn.ContactSet.from_state(self.robot, q, landing, floor_z=s.floor_z)
            kept |= dict(zip(placed.feet, placed.targets, strict=True))
            ordered = tuple(f for f in self.setup.feet if f in active)
            self.contacts = dyn.ContactSet(ordered, tuple(kept[f] for f in ordered))
            anchor = self._anchor(self.anchor)
            if anchor != self.anchor:
                self.anchor = anchor
                q, v = self.estimator.estimate(qj, vj, anchor, self._target(anchor))
        self.q, self.v = q, v
        if self.support is not None:
            self.support.check(q, tau, self.contacts.feet)
        if self.adapter is not None:
            self.adapted.append(int(self.adapter.on_cycle(t, q, v)))
        out = self.law(t, q, v, self.contacts)
        status = float(out.diagnostics.get("qp_status", 0.0))
        self.failures = self.failures + 1 if status != 0.0 else 0
        if self.failures >= QP_FAILURES:
            raise LiveFault("controller", f"controller: the QP failed {QP_FAILURES} cycles in a "
                            f"row (t = {t:.3f} s; its fallback, the equalities alone, is no "
                            "walk): stopped")  # fmt: skip
        self.ref.solved(q, v, out)
        self.ref.advance(t, self.contacts.feet)
        goals = np.array(self.ref.goals)
        if not np.isfinite(goals).all():
            raise LiveFault("controller", f"controller: goals not finite at t = {t:.3f} s")
        self.records.append(CycleRecord(t, time.perf_counter() - start, status))
        return goals


class GoalGuard:
    """Goals into the servos' limits and loaded speeds (servo map order), counted."""

    def __init__(self, smap: ServoMap, cw: np.ndarray, ccw: np.ndarray, rate: float):
        self.smap = smap
        lo_tick = smap.to_rad(cw)
        hi_tick = smap.to_rad(ccw)  # a negative sign swaps the ends
        self.lower = np.maximum(smap.lower, np.minimum(lo_tick, hi_tick))
        self.upper = np.minimum(smap.upper, np.maximum(lo_tick, hi_tick))
        self.step = smap.velocity_loaded / rate
        self.clipped = 0  # goals moved into a position limit
        self.held = 0  # goals held to the loaded speed

    def __call__(self, goal: np.ndarray, previous: np.ndarray) -> np.ndarray:
        inside = np.clip(goal, self.lower, self.upper)
        self.clipped += int(np.count_nonzero(inside != goal))
        held = previous + np.clip(inside - previous, -self.step, self.step)
        self.held += int(np.count_nonzero(held != inside))
        return np.clip(held, self.lower, self.upper)
