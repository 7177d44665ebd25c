"""Floating-base kinematics in the paper's quasi-Lagrangian coordinates (section II-B).

RPY angles and J_theta are in :mod:`stance.rotations`.

* ``J_nu = diag(R^T J_theta, R^T)`` maps (rpy_dot, d_dot) to the base's body
  twist (omega, v) in the paper's angular-first order; ``J_xi`` adds the joints.

The pose of a foot relative to the torso is ``x = (rpy, position)`` in the
paper; :class:`FootPose` stores both parts and offers both orders. The analytic
Jacobian ``J_a`` (eq. 10) maps the leg's joint rates to ``x_dot`` in
Pinocchio's linear-first order ``(p_dot, rpy_dot)``; ``paper_order`` converts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from stance.model.build import RobotModel
from stance.rotations import J_theta, J_theta_dot, J_theta_inv, matrix_to_rpy, rpy_to_matrix

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def J_nu(rpy: np.ndarray) -> np.ndarray:
    """``nu_b = J_nu @ (rpy_dot, d_dot)``, nu_b = (omega, v) body twist, angular first.  (6, 6)"""
    Rt = rpy_to_matrix(rpy).T
    out = np.zeros((6, 6))
    out[:3, :3] = Rt @ J_theta(rpy)
    out[3:, 3:] = Rt
    return out


def J_xi(q_paper: np.ndarray) -> np.ndarray:
    """``xi = J_xi @ q_paper_dot`` for the full paper coordinates (base + joints).  (nv, nv)"""
    n = len(q_paper)
    out = np.eye(n)
    out[:6, :6] = J_nu(q_paper[:3])
    return out


def paper_order(x: np.ndarray) -> np.ndarray:
    """Swap a 6-vector (or the rows of a 6 x k matrix) between (linear, angular) and
    (angular, linear): the paper's order for poses and twists. Its own inverse."""
    x = np.asarray(x)
    return np.concatenate([x[3:6], x[0:3]], axis=0)


# ------------------------------------------------------------------ foot kinematics


@dataclass(frozen=True)
class FootPose:
    """Pose of a foot contact frame relative to the torso, in torso coordinates."""

    position: np.ndarray  # [m] (3,)
    rpy: np.ndarray  # [rad] (3,)
    rotation: np.ndarray  # R_torso_foot (3, 3)

    @property
    def vector(self) -> np.ndarray:
        """(position, rpy), linear first, the internal order.  (6,)"""
        return np.concatenate([self.position, self.rpy])

    @property
    def paper(self) -> np.ndarray:
        """(rpy, position), the paper's x_pd order.  (6,)"""
        return np.concatenate([self.rpy, self.position])


def _relative_state(robot: RobotModel, q: np.ndarray, v: np.ndarray | None):
    """q and v with the base at the identity and at rest: the torso becomes the world.

    The pose of a foot relative to the torso depends only on the leg joints, so
    relative kinematics is ordinary fixed-base kinematics in this state.
    """
    q_rel = np.array(q, dtype=float)
    q_rel[:7] = [0, 0, 0, 0, 0, 0, 1]
    v_rel = None
    if v is not None:
        v_rel = np.array(v, dtype=float)
        v_rel[:6] = 0.0
    return q_rel, v_rel


def foot_pose(robot: RobotModel, q: np.ndarray, foot: str) -> FootPose:
    """Pose of ``foot``'s contact frame relative to the torso (T_torso_foot)."""
    q_rel, _ = _relative_state(robot, q, None)
    data = robot.data
    fid = robot.feet[foot].contact_frame
    pin.framesForwardKinematics(robot.model, data, q_rel)
    M = data.oMf[fid]
    return FootPose(M.translation.copy(), matrix_to_rpy(M.rotation), M.rotation.copy())


def foot_jacobian(robot: RobotModel, q: np.ndarray, foot: str) -> tuple[FootPose, np.ndarray]:
    """Analytic Jacobian of the foot pose relative to the torso w.r.t. that leg's joints.

    Returns the pose and ``J_a`` with ``(p_dot, rpy_dot) = J_a @ qdot_leg``;
    p and rpy are expressed in the torso frame.  J_a: (6, n_leg)
    """
    q_rel, _ = _relative_state(robot, q, None)
    model, data = robot.model, robot.data
    ids = robot.feet[foot]
    pin.computeJointJacobians(model, data, q_rel)
    pin.updateFramePlacements(model, data)
    M = data.oMf[ids.contact_frame]
    J = pin.getFrameJacobian(model, data, ids.contact_frame, pin.LOCAL_WORLD_ALIGNED)
    Jg = J[:, ids.leg_v]  # geometric: (v_point, omega) in torso axes
    rpy = matrix_to_rpy(M.rotation)
    Ja = np.vstack([Jg[:3], J_theta_inv(rpy) @ Jg[3:]])
    return FootPose(M.translation.copy(), rpy, M.rotation.copy()), Ja


def foot_jacobian_drift(
    robot: RobotModel, q: np.ndarray, v: np.ndarray, foot: str
) -> tuple[FootPose, np.ndarray, np.ndarray, np.ndarray]:
    """Pose, velocity, J_a and drift ``Jdot_a @ qdot_leg`` of a foot relative to the torso.

    The drift is the pose acceleration at zero joint acceleration (eq. 10):
    linear part the classical acceleration of the contact point, angular part
    ``J_theta^-1 (omega_dot - Jdot_theta rpy_dot)``. Order (linear, rpy).
    Returns (pose, x_dot (6,), J_a (6, n_leg), drift (6,)).
    """
    m = feet_motion(robot, q, v, (foot,))[foot]
    return m.pose, m.xdot, m.Ja, m.drift


@dataclass(frozen=True)
class FootMotion:
    """What :func:`foot_jacobian_drift` gives for one foot, and ``J_theta^-1`` at its rpy."""

    pose: FootPose
    xdot: np.ndarray  # (p_dot, rpy_dot) (6,)
    Ja: np.ndarray  # (6, n_leg)
    drift: np.ndarray  # Jdot_a qdot_leg (6,)
    Einv: np.ndarray  # J_theta(pose.rpy)^-1 (3, 3)


def feet_motion(robot: RobotModel, q: np.ndarray, v: np.ndarray, feet) -> dict[str, FootMotion]:
    """:func:`foot_jacobian_drift` of several feet from one pass of the kinematics (the
    relative state's placements, velocities, accelerations at a = 0 and Jacobians)."""
    q_rel, v_rel = _relative_state(robot, q, v)
    model, data = robot.model, robot.data
    pin.forwardKinematics(model, data, q_rel, v_rel, np.zeros(model.nv))
    pin.computeJointJacobians(model, data)
    pin.updateFramePlacements(model, data)
    out = {}
    for foot in feet:
        ids = robot.feet[foot]
        fid = ids.contact_frame
        M = data.oMf[fid]
        J = pin.getFrameJacobian(model, data, fid, LWA)[:, ids.leg_v]
        twist = pin.getFrameVelocity(model, data, fid, LWA)
        acc = pin.getFrameClassicalAcceleration(model, data, fid, LWA)
        R = M.rotation
        rpy = matrix_to_rpy(R)
        Einv = J_theta_inv(rpy)
        rpy_dot = Einv @ twist.angular
        Ja = np.empty((6, J.shape[1]))  # C order, as np.vstack gave it (products sum by layout)
        Ja[:3] = J[:3]
        Ja[3:] = Einv @ J[3:]
        drift = np.empty(6)
        drift[:3] = acc.linear
        drift[3:] = Einv @ (acc.angular - J_theta_dot(rpy, rpy_dot) @ rpy_dot)
        xdot = np.empty(6)
        xdot[:3] = twist.linear
        xdot[3:] = rpy_dot
        pose = FootPose(M.translation.copy(), rpy, R.copy())
        out[foot] = FootMotion(pose, xdot, Ja, drift, Einv)
    return out


def contact_placements(robot: RobotModel, q: np.ndarray) -> dict[str, pin.SE3]:
    """World placement of every foot's contact frame at Pinocchio q (T_world_foot)."""
    pin.framesForwardKinematics(robot.model, robot.data, q)
    return {name: robot.data.oMf[ids.contact_frame].copy() for name, ids in robot.feet.items()}


def solve_leg_ik(
    robot: RobotModel,
    q: np.ndarray,
    foot: str,
    x_target: np.ndarray,
    iters: int = 60,
    tol: float = 1e-10,
    damping: float = 1e-4,
) -> tuple[np.ndarray, float]:
    """Inverse kinematics of one leg for a foot pose relative to the torso (position, rpy):
    Newton steps with a lightly damped pseudo-inverse of J_a, from q (warm start).
    Returns (q with that leg's joints solved, position residual [m])."""
    idx = robot.feet[foot].leg_q
    q = np.array(q, dtype=float)
    for _ in range(iters):
        pose, J = foot_jacobian(robot, q, foot)
        err = x_target - pose.vector
        if np.linalg.norm(err) < tol:
            break
        dq = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), err)
        q[idx] += np.clip(dq, -0.2, 0.2)
    pose, _ = foot_jacobian(robot, q, foot)
    return q, float(np.linalg.norm(x_target[:3] - pose.position))
