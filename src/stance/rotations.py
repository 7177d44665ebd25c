"""Rotations: roll-pitch-yaw angles, the paper's J_theta, and quaternion orders.

A leaf module (numpy only): every other module that needs a rotation imports it from here.

* RPY: ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (the convention of the paper's J_theta and of
  ``pinocchio.rpy``), rpy = (roll, pitch, yaw) [rad].
* ``J_theta(rpy)`` maps RPY rates to the angular velocity in the parent frame:
  ``omega_in_parent = J_theta @ rpy_dot`` (section II-B).

Quaternions: Pinocchio's q stores (x, y, z, w), MuJoCo's free joint (w, x, y, z); they
convert in one place, :mod:`stance.model.export` (``q_to_mj_qpos``, ``q_from_mj_qpos``).
"""

from __future__ import annotations

import numpy as np

from stance import small_linalg
from stance.errors import KinematicsError

PITCH_SINGULAR_TOL = 1e-6  # [rad] distance of |pitch| from pi/2 where RPY is undefined


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    """``R = Rz(yaw) Ry(pitch) Rx(roll)``; rpy = (roll, pitch, yaw) [rad]."""
    return rot_z(rpy[2]) @ rot_y(rpy[1]) @ rot_x(rpy[0])


def matrix_to_rpy(R: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rpy_to_matrix`, pitch in [-pi/2, pi/2]; fails at the pitch singularity."""
    s_th = -R[2, 0]
    if abs(abs(s_th) - 1.0) < PITCH_SINGULAR_TOL**2 / 2 or abs(s_th) > 1.0:
        raise KinematicsError(
            f"RPY undefined at pitch = {np.degrees(np.arcsin(np.clip(s_th, -1, 1))):+.4f} deg "
            "(roll and yaw align at pitch = +-90 deg); valid: |pitch| < 90 deg"
        )
    pitch = np.arcsin(s_th)
    roll = np.arctan2(R[2, 1], R[2, 2])
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


def J_theta(rpy: np.ndarray) -> np.ndarray:
    """The paper's J_theta: omega (in the parent frame) = J_theta @ rpy_dot.  (3, 3)"""
    _, th, psi = rpy
    ct, st, cp, sp = np.cos(th), np.sin(th), np.cos(psi), np.sin(psi)
    return np.array([[ct * cp, -sp, 0.0], [ct * sp, cp, 0.0], [-st, 0.0, 1.0]])


def J_theta_dot(rpy: np.ndarray, rpy_dot: np.ndarray) -> np.ndarray:
    """Time derivative of :func:`J_theta` along ``rpy_dot``.  (3, 3)"""
    _, th, psi = rpy
    _, thd, psid = rpy_dot
    ct, st, cp, sp = np.cos(th), np.sin(th), np.cos(psi), np.sin(psi)
    return np.array(
        [
            [-st * cp * thd - ct * sp * psid, -cp * psid, 0.0],
            [-st * sp * thd + ct * cp * psid, -sp * psid, 0.0],
            [-ct * thd, 0.0, 0.0],
        ]
    )


def J_theta_inv(rpy: np.ndarray) -> np.ndarray:
    """Inverse of J_theta; fails at the pitch singularity (cos(pitch) = 0)."""
    ct = np.cos(rpy[1])
    if abs(ct) < PITCH_SINGULAR_TOL:
        raise KinematicsError(
            f"J_theta is singular at pitch = {np.degrees(rpy[1]):+.4f} deg; valid: |pitch| < 90 deg"
        )
    return small_linalg.inv(J_theta(rpy))
