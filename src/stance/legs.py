"""Leg geometry for reach and singularity checks, read off the kinematic tree.

A leg is the chain from the base to a foot's joint. Its pitch joints are the revolute
joints whose axis, at the zero posture, is the base's lateral (y) axis within
:data:`PITCH_TOL` (the base frame's x forward, y left, z up, as in REP 103 and GRyMA);
its "hip" and "ankle" are the first and the last of them, and its reach is the sum of the
distances, at the zero posture, between consecutive pitch joints' origins from hip to
ankle (thigh + shank when the knee is the one in between; on the Bioloid
2 x sqrt(0.015^2 + 0.0755^2) = 0.1540 m). A leg whose hip-to-ankle distance reaches that
sum is straight: its analytic Jacobian loses rank there. Each distance is that of the
placements composed along the tree between the two joints, so a GRyMA table gives the
norms of its own ``d`` exactly.

:func:`leg_length` is the hip-to-sole length of the straight leg, the length a gait's
parameters scale with (Froude scaling: speed in leg lengths per second).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from stance.model.build import RobotModel

PITCH_TOL = 1e-3  # [rad] a pitch axis is within this of the base's y axis at q = 0


@dataclass(frozen=True)
class LegGeometry:
    foot: str
    hip: str  # first pitch joint of the chain
    ankle: str  # last pitch joint
    reach: float  # [m] sum of the distances between consecutive pitch joints, hip to ankle
    hip_id: int  # pinocchio joint ids
    ankle_id: int


def pitch_joints(robot: RobotModel, foot: str) -> list[str]:
    """The leg's joints whose axis is the base's y axis at the zero posture, base first."""
    model, data = robot.model, robot.model.createData()
    pin.forwardKinematics(model, data, robot.neutral())
    out = []
    for name in robot.feet[foot].leg_joints:
        jid = model.getJointId(name)
        S = np.asarray(data.joints[jid].S).reshape(6, -1)[:, 0]
        if np.linalg.norm(S[:3]) > 0 or np.linalg.norm(S[3:]) == 0:
            continue  # prismatic
        axis = data.oMi[jid].rotation @ (S[3:] / np.linalg.norm(S[3:]))
        if abs(axis[1]) >= np.cos(PITCH_TOL):
            out.append(name)
    return out


def _distance(model: pin.Model, a: int, b: int) -> float:
    """|p_b - p_a| at the zero posture, composing the placements from joint b up to a."""
    M = pin.SE3.Identity()
    j = b
    while j != a:
        M = model.jointPlacements[j] * M
        j = model.parents[j]
        if j == 0:
            raise ValueError(f"joint {model.names[b]!r} is not below {model.names[a]!r}")
    return float(np.linalg.norm(M.translation))


def leg_geometry(robot: RobotModel, foot: str) -> LegGeometry:
    """Hip, ankle and reach of the leg ending at ``foot`` (see module docstring)."""
    pitch = pitch_joints(robot, foot)
    if len(pitch) < 2:
        raise ValueError(
            f"leg of foot {foot!r} has {len(pitch)} pitch joint(s) (axis along the base's y "
            "at q = 0); valid: at least a hip and an ankle, for the reach check"
        )
    ids = [robot.model.getJointId(n) for n in pitch]
    reach = float(sum(_distance(robot.model, a, b) for a, b in zip(ids, ids[1:], strict=False)))
    return LegGeometry(foot, pitch[0], pitch[-1], reach, ids[0], ids[-1])


def leg_extension(robot: RobotModel, q: np.ndarray, geometry: LegGeometry) -> float:
    """Distance from the hip to the ankle joint origin at Pinocchio q [m]."""
    pin.forwardKinematics(robot.model, robot.data, q)
    return leg_extension_placed(robot, geometry)


def leg_extension_placed(robot: RobotModel, geometry: LegGeometry) -> float:
    """:func:`leg_extension` at the joint placements ``robot.data`` holds now (after a
    forward kinematics)."""
    r = robot.data.oMi[geometry.ankle_id].translation - robot.data.oMi[geometry.hip_id].translation
    return math.sqrt(float(r @ r))  # np.linalg.norm's operations


def leg_length(robot: RobotModel, foot: str | None = None) -> float:
    """Hip-to-sole length of the straight leg [m]: its reach plus the distance from the
    ankle to the sole plane (the sole frame's height below the ankle, at the zero posture);
    the mean over the feet when ``foot`` is None. On the Bioloid 0.1540 + 0.0330 m."""
    if foot is None:
        return float(np.mean([leg_length(robot, f) for f in robot.feet]))
    geom = leg_geometry(robot, foot)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.neutral())
    ankle = data.oMi[geom.ankle_id].translation
    sole = data.oMf[robot.feet[foot].sole_frame].translation
    return geom.reach + float(abs(ankle[2] - sole[2]))
