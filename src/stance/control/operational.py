"""The operational-space kinematic controller of eq. (9)-(11), shared by every law.

For the reference foot (the paper: the right one), eq. (11)
``u_x = xdd_d - Kd (x_dot - xd_d) - Kp (x - x_d)`` on its pose relative to the torso,
then eq. (10) ``u_q = J_a^# (u_x - Jdot_a qdot)`` with damped least squares.
The other foot's desired acceleration is transferred from the reference foot with
the spatial translation between the two contact points (both feet fixed in the
world move rigidly together relative to the torso), then eq. (10) again. The arms (every
joint outside the legs) get a joint-space PD to their initial angles (0 in the paper).

Pose vectors are (position, rpy), linear first; the paper writes (rpy, position).

Damped least squares (stated rule): with ``sigma_min`` the smallest singular value of
``J_a`` and threshold ``eps``, ``lambda^2 = (1 - (sigma_min/eps)^2) lambda_max^2`` when
``sigma_min < eps``, else 0; ``J^# = V diag(s / (s^2 + lambda^2)) U^T``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stance import small_linalg
from stance.kinematics import FootMotion, feet_motion, foot_pose
from stance.model.build import RobotModel
from stance.rotations import J_theta, J_theta_dot, J_theta_inv
from stance.trajectory import TorsoTrajectory


def dls_pinv(
    J: np.ndarray, threshold: float, max_damping: float
) -> tuple[np.ndarray, float, float]:
    """Damped pseudo-inverse (see module docstring). Returns (J^#, sigma_min, lambda^2)."""
    U, s, Vt = small_linalg.svd(J, full_matrices=False)
    smin = float(s[-1])
    lam2 = 0.0
    if threshold > 0 and smin < threshold:
        lam2 = (1.0 - (smin / threshold) ** 2) * max_damping**2
    if lam2 == 0.0 and smin > 1e-12 * s[0]:
        inv = 1.0 / s  # (s is sorted: every value kept)
    elif lam2 == 0.0:
        inv = np.where(s > 1e-12 * s[0], 1.0 / np.where(s > 0, s, 1.0), 0.0)
    else:
        inv = s / (s**2 + lam2)
    return (Vt.T * inv) @ U.T, smin, lam2


@dataclass(frozen=True)
class Gains:
    kp: float = 900.0  # eq. (11) [1/s^2]
    kd: float = 60.0  # [1/s]
    arm_kp: float = 900.0
    arm_kd: float = 60.0
    dls_threshold: float = 0.008  # [m/rad] see the module docstring and paper.toml
    dls_max_damping: float = 0.05


@dataclass(frozen=True)
class FootCommand:
    """What eq. (10)-(11) computed for one foot."""

    x: np.ndarray  # pose (position, rpy) relative to the torso (6,)
    x_ref: np.ndarray  # desired pose (6,)
    error: np.ndarray  # x - x_d (6,)
    u_x: np.ndarray  # desired pose acceleration (6,)
    u_q: np.ndarray  # leg joint accelerations (n_leg,)
    sigma_min: float
    damping: float  # lambda^2
    Ja: np.ndarray | None = None  # the analytic Jacobian of eq. (10) (6, n_leg)
    drift: np.ndarray | None = None  # Jdot_a qdot (6,)


@dataclass(frozen=True)
class KinematicCommand:
    u: np.ndarray  # desired joint accelerations, all joints (n,)
    feet: dict[str, FootCommand]


def transfer_acceleration(
    u_x: np.ndarray,
    pose_from,
    pose_to,
    xdot_from: np.ndarray,
    xdot_to_rpy: np.ndarray | None = None,
    E_to_inv: np.ndarray | None = None,
) -> np.ndarray:
    """Move a pose acceleration (p_ddot, rpy_ddot) from one contact point to another
    rigidly attached one: Featherstone's spatial translation, in classical form.

    With omega and omega_dot the angular velocity/acceleration of the (rigid) pair
    relative to the torso and r = p_to - p_from: ``a_to = a_from + omega_dot x r +
    omega x (omega x r)``, and the same omega, omega_dot mapped to the target's RPY rates.
    ``E_to_inv``: ``J_theta(pose_to.rpy)^-1`` where the caller has it already.
    """
    E_from = J_theta(pose_from.rpy)
    rpy_dot_from = xdot_from[3:]
    omega = E_from @ rpy_dot_from
    omega_dot = E_from @ u_x[3:] + J_theta_dot(pose_from.rpy, rpy_dot_from) @ rpy_dot_from
    r = pose_to.position - pose_from.position
    a_to = u_x[:3] + _cross(omega_dot, r) + _cross(omega, _cross(omega, r))
    E_to_inv = J_theta_inv(pose_to.rpy) if E_to_inv is None else E_to_inv
    rpy_dot_to = E_to_inv @ omega if xdot_to_rpy is None else xdot_to_rpy
    rpy_ddot_to = E_to_inv @ (omega_dot - J_theta_dot(pose_to.rpy, rpy_dot_to) @ rpy_dot_to)
    out = np.empty(6)
    out[:3], out[3:] = a_to, rpy_ddot_to
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of two 3-vectors, the same operations without its overhead."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


class OperationalSpaceController:
    """Eq. (9)-(11): joint accelerations that move the torso along a TorsoTrajectory.

    The foot references are ``x_d(t) = x0 - Delta(t) + Delta_f(t)`` with ``x0`` the initial
    foot pose relative to the torso (orientation: ``rpy_target``, the paper's 0, or each
    foot's own at q0 with ``rpy_target = "start"``: the torso keeps its start tilt), ``Delta``
    the torso displacement of eq. (5) and ``Delta_f`` the foot's own displacement in the
    world (``feet``; zero for a foot that stays): moving the torso by +d moves the feet by -d
    relative to it (exact for translations of an upright torso).

    ``command(t, q, v, active)``: the feet in ``active`` are on the floor. The reference foot
    (``reference_foot`` if active, else the first active foot) gets eq. (11); the other
    active feet get its acceleration by ``transfer``; a foot not in contact (swinging)
    tracks its own reference with eq. (11). ``active = None``: every foot is on the floor.

    ``transfer``: 'commanded' (the paper: the other foot gets the reference foot's u_x),
    'realized' (it gets ``J_a u_q + drift`` of the reference foot, i.e. what that leg can
    actually do, which keeps a kinematic integration of both legs consistent), or
    'direct' (each foot tracks its own reference with eq. 11).
    """

    def __init__(
        self,
        robot: RobotModel,
        q0: np.ndarray,
        trajectory: TorsoTrajectory,
        gains: Gains,
        reference_foot: str = "right",
        transfer: str = "commanded",
        rpy_target: np.ndarray | str | None = None,
        limit_dt: float | None = None,
        feet: dict[str, TorsoTrajectory] | None = None,
        references=None,
    ):
        if transfer not in ("commanded", "realized", "direct"):
            raise ValueError(f"transfer {transfer!r}; valid: commanded, realized, direct")
        self.robot = robot
        self.limit_dt = limit_dt  # [s] with a step, joint limits are respected (see _solve)
        self.trajectory = trajectory
        self.gains = gains
        self.reference_foot = reference_foot
        self.transfer = transfer
        self.foot_trajectories = dict(feet or {})
        self.references = references  # world references (a walk's) replace the formula
        self._torso_memo: tuple = (None, None, None)  # (trajectory, t, its evaluate(t))
        self.feet = [reference_foot] + [f for f in robot.feet if f != reference_foot]
        start = isinstance(rpy_target, str) and rpy_target == "start"
        rpy_t = np.zeros(3) if rpy_target is None or start else np.asarray(rpy_target, float)
        self.x0 = {}
        for f in self.feet:
            pose = foot_pose(robot, q0, f)
            self.x0[f] = np.concatenate([pose.position, pose.rpy if start else rpy_t])
        leg_joints = {j for ids in robot.feet.values() for j in ids.leg_joints}
        self.other_joints = np.array(
            [i for i, n in enumerate(robot.joint_names) if n not in leg_joints], dtype=int
        )
        self.other_q0 = np.asarray(q0)[7 + self.other_joints].copy()  # the arms' PD target

    def foot_reference(self, foot: str, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired pose, velocity, acceleration of ``foot`` relative to the torso. (6,) each"""
        if self.references is not None:
            return self.references.relative(foot, t)
        s, sd, sdd = self._torso_displacement(t)
        own = self.foot_trajectories.get(foot)
        if own is None:
            return self.x0[foot] - s, -sd, -sdd
        f, fd, fdd = own.evaluate(t)
        return self.x0[foot] + f - s, fd - sd, fdd - sdd

    def _torso_displacement(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``trajectory.evaluate(t)``, kept for the last t (every foot asks at each tick)."""
        traj, t_memo, value = self._torso_memo
        if traj is not self.trajectory or t_memo != t:
            value = self.trajectory.evaluate(t)
            self._torso_memo = (self.trajectory, t, value)
        return value

    def _leg(self, q, v, foot, motion: FootMotion, u_x_given=None, t=0.0) -> FootCommand:
        g = self.gains
        pose, xdot, Ja, drift = motion.pose, motion.xdot, motion.Ja, motion.drift
        x = pose.vector
        x_d, xd_d, xdd_d = self.foot_reference(foot, t)
        e = x - x_d
        if u_x_given is None:
            u_x = xdd_d - g.kd * (xdot - xd_d) - g.kp * e
        else:
            u_x = u_x_given
        Jinv, smin, lam2 = dls_pinv(Ja, g.dls_threshold, g.dls_max_damping)
        u_q = Jinv @ (u_x - drift)
        if self.limit_dt is not None:
            u_q = self._respect_limits(q, v, foot, Ja, u_x - drift, u_q)
        return FootCommand(x, x_d, e, u_x, u_q, smin, lam2, Ja, drift)

    def _respect_limits(self, q, v, foot, Ja, rhs, u_q):
        """Joint accelerations that keep the leg inside its limits over one step ``limit_dt``.

        A joint that a semi-implicit Euler step (v += dt u, q += dt v) would carry past a
        limit gets the acceleration that lands it on the limit, and is removed from the
        task; the other joints solve the rest by damped least squares (the classic
        clamping of saturated joints in inverse kinematics). Repeats until none overshoots.
        """
        g, dt = self.gains, float(self.limit_dt)  # type: ignore[arg-type]
        ids = self.robot.feet[foot]
        qi, vi = q[ids.leg_q], v[ids.leg_v]
        lo, hi = self.robot.lower[ids.leg_v - 6], self.robot.upper[ids.leg_v - 6]
        u = u_q.copy()
        free = np.ones(len(u), dtype=bool)
        for _ in range(len(u)):
            q_next = qi + dt * (vi + dt * u)
            over = free & ((q_next > hi) | (q_next < lo))
            if not over.any():
                break
            target = np.clip(q_next, lo, hi)
            u[over] = ((target[over] - qi[over]) / dt - vi[over]) / dt
            free &= ~over
            if free.any():
                Jinv, _, _ = dls_pinv(Ja[:, free], g.dls_threshold, g.dls_max_damping)
                u[free] = Jinv @ (rhs - Ja[:, ~free] @ u[~free])
        return u

    def command(
        self, t: float, q: np.ndarray, v: np.ndarray, active: tuple[str, ...] | None = None
    ) -> KinematicCommand:
        """Desired joint accelerations (n,) at Pinocchio state (q, v), eq. (10)-(11), with the
        feet in ``active`` on the floor (None: all)."""
        robot = self.robot
        qd = v[6:]
        u = np.zeros(robot.n_joints)
        on = self.feet if active is None else [f for f in self.feet if f in active]
        ref = self.reference_foot if self.reference_foot in on else on[0]
        motion = feet_motion(robot, q, v, self.feet)  # one pass of the kinematics
        m_r = motion[ref]
        cmd_r = self._leg(q, v, ref, m_r, t=t)
        feet = {ref: cmd_r}
        u[robot.feet[ref].leg_v - 6] = cmd_r.u_q
        for f in self.feet:
            if f == ref:
                continue
            if self.transfer == "direct" or f not in on:
                cmd = self._leg(q, v, f, motion[f], t=t)
            else:
                u_src = (
                    cmd_r.u_x if self.transfer == "commanded" else m_r.Ja @ cmd_r.u_q + m_r.drift
                )
                m_f = motion[f]
                u_x_f = transfer_acceleration(u_src, m_r.pose, m_f.pose, m_r.xdot, None, m_f.Einv)
                cmd = self._leg(q, v, f, m_f, u_x_given=u_x_f, t=t)
            feet[f] = cmd
            u[robot.feet[f].leg_v - 6] = cmd.u_q
        j = self.other_joints
        u[j] = -self.gains.arm_kp * (q[7 + j] - self.other_q0) - self.gains.arm_kd * qd[j]
        return KinematicCommand(u, feet)
