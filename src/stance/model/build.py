"""The RobotModel: a Pinocchio model with named frames and feet, from either source.

A robot file is a GRyMA table (:class:`RobotDescription`, the model generated here by
:func:`build_pinocchio_model`) or points to a URDF (:class:`stance.model.urdf.UrdfDescription`,
the model built by Pinocchio's own URDF parser); :func:`load_robot` reads either. What the
rest of stance reads of the description is :class:`stance.model.info.RobotInfo`.

The root is a free flyer carrying the base link. For a GRyMA table, joints are added in
the description's order, so Pinocchio's joint coordinates follow the paper's order
1..18; for a URDF, Pinocchio's order. Conversions between the paper's coordinates and
Pinocchio's live here (n joints):

* paper q (6 + n): base roll, pitch, yaw [rad], base position [m], the joints;
* Pinocchio q (7 + n): base position, base quaternion (x, y, z, w), the joints;
* paper xi (6 + n): body twist of the base in its own frame, angular first
  (omega, v), then joint rates;
* Pinocchio v (6 + n): the same twist linear first (v, omega), then joint rates.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from stance.errors import DescriptionError
from stance.model.description import RobotDescription, load_description, parse_description
from stance.model.info import RobotInfo
from stance.rotations import matrix_to_rpy, rpy_to_matrix
from stance.tomlfile import read_toml

_JOINT_TYPES = {
    1: pin.JointModelRX,
    2: pin.JointModelRY,
    3: pin.JointModelRZ,
    4: pin.JointModelPX,
    5: pin.JointModelPY,
    6: pin.JointModelPZ,
}
ROOT_JOINT = "root"


@dataclass(frozen=True)
class FootIds:
    """Pinocchio ids and leg coordinates of one foot."""

    name: str
    contact_frame: int
    sole_frame: int
    joint: int  # pinocchio joint id the foot is fixed to
    leg_joints: tuple[str, ...]  # names, base side first
    leg_v: np.ndarray = field(repr=False)  # indices of the leg joints in v  (nleg,)
    leg_q: np.ndarray = field(repr=False)  # indices of the leg joints in pinocchio q  (nleg,)


class RobotModel:
    """Pinocchio model + data of a floating-base robot, with named frames and feet.

    Wraps (does not extend) ``pin.Model``. ``model.nq = 7 + n``, ``model.nv = 6 + n``.
    ``description``: a :class:`RobotDescription` (GRyMA) or a URDF robot's description
    (any :class:`~stance.model.info.RobotInfo` that can make its Pinocchio model).
    """

    def __init__(self, description: RobotInfo):
        self.description = description
        if isinstance(description, RobotDescription):
            self.model = build_pinocchio_model(description)
        else:  # a URDF robot: Pinocchio's parser, then the description's joint dynamics
            self.model = description.pinocchio_model()  # type: ignore[attr-defined]
        if self.model.nq != 7 + len(description.joints) or self.model.nv != self.model.nq - 1:
            raise ValueError(f"robot {description.name!r}: one coordinate per joint expected")
        self.data = self.model.createData()
        # (joint, quantity) -> scale applied to this model (stance.perturb), {} when nominal
        self.perturbations: dict[tuple[str, str], float] = {}
        self.joint_names: list[str] = description.joint_names
        self.n_joints = len(self.joint_names)
        self.nq = self.model.nq
        self.nv = self.model.nv
        self.feet: dict[str, FootIds] = {}
        for foot in description.feet:
            chain = description.chain(foot.joint)
            self.feet[foot.name] = FootIds(
                name=foot.name,
                contact_frame=self.model.getFrameId(foot.contact_frame),
                sole_frame=self.model.getFrameId(foot.sole_frame),
                joint=self.model.getJointId(foot.joint),
                leg_joints=tuple(chain),
                leg_v=np.array([self.v_index(n) for n in chain]),
                leg_q=np.array([self.q_index(n) for n in chain]),
            )
        self.lower = np.array([j.lower for j in description.joints])
        self.upper = np.array([j.upper for j in description.joints])
        self.damping = np.array([j.damping for j in description.joints])  # [N m s/rad]
        self.armature = np.array([j.armature for j in description.joints])  # [kg m^2]
        self.effort = np.array([j.effort for j in description.joints])  # [N m] |tau| bound
        self.velocity = np.array([j.velocity for j in description.joints])  # [rad/s] |qdot|
        self.notes: tuple[str, ...] = tuple(description.notes)  # what loading fixed

    @classmethod
    def load(cls, path: str | Path | None = None) -> RobotModel:
        """Load a robot file of either kind (``None``: the embedded Bioloid)."""
        return cls(load_robot(path))

    @property
    def name(self) -> str:
        return self.description.name

    # ------------------------------------------------------------------ indices
    def q_index(self, joint: str) -> int:
        return int(self.model.joints[self.model.getJointId(joint)].idx_q)

    def v_index(self, joint: str) -> int:
        return int(self.model.joints[self.model.getJointId(joint)].idx_v)

    def frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise KeyError(f"no frame {name!r} in robot {self.description.name!r}")
        return int(self.model.getFrameId(name))

    @property
    def total_mass(self) -> float:
        return float(pin.computeTotalMass(self.model))

    # ------------------------------------------------------------- conversions
    def q_from_paper(self, q_paper: np.ndarray) -> np.ndarray:
        """Paper q (rpy, position, joints) (24,) -> Pinocchio q (25,)."""
        q_paper = np.asarray(q_paper, dtype=float)
        quat = pin.Quaternion(rpy_to_matrix(q_paper[:3]))
        q = np.empty(self.nq)
        q[:3] = q_paper[3:6]
        q[3:7] = quat.coeffs()  # (x, y, z, w)
        q[7:] = q_paper[6:]
        return q

    def q_to_paper(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio q (25,) -> paper q (rpy, position, joints) (24,)."""
        R = pin.Quaternion(np.asarray(q[3:7])).normalized().toRotationMatrix()
        return np.concatenate([matrix_to_rpy(R), q[:3], q[7:]])

    @staticmethod
    def v_from_xi(xi: np.ndarray) -> np.ndarray:
        """Paper xi = (omega, v, qdot) -> Pinocchio v = (v, omega, qdot); both body-frame."""
        xi = np.asarray(xi, dtype=float)
        return np.concatenate([xi[3:6], xi[0:3], xi[6:]])

    @staticmethod
    def xi_from_v(v: np.ndarray) -> np.ndarray:
        """Pinocchio v = (v, omega, qdot) -> paper xi = (omega, v, qdot)."""
        v = np.asarray(v, dtype=float)
        return np.concatenate([v[3:6], v[0:3], v[6:]])

    def neutral(self) -> np.ndarray:
        return pin.neutral(self.model)

    def joint_q(self, q: np.ndarray) -> np.ndarray:
        """The joint coordinates of a Pinocchio q, paper order (n,)."""
        return np.asarray(q[7:])


def load_robot(path: str | Path | None = None) -> RobotInfo:
    """The description in a robot file: a URDF robot's when its ``[robot]`` table has
    ``urdf`` (:mod:`stance.model.urdf`), else a GRyMA table's (``None``: the Bioloid)."""
    if path is None:
        return load_description(None)
    p = Path(path)
    data = read_toml(p, DescriptionError, "robot file", "a path to a .toml robot description")
    table = data.get("robot")
    if isinstance(table, dict) and "urdf" in table:
        from stance.model.urdf import parse_urdf_robot

        return parse_urdf_robot(data, p)
    return parse_description(data, source=str(p))


def build_pinocchio_model(desc: RobotDescription) -> pin.Model:
    """The Pinocchio model of a description: free-flyer root, one joint per GRyMA row.

    Every joint placement is a pure translation ``d`` (GRyMA frames keep the base
    orientation), inertias are about the COM in those axes. Contact and sole
    frames are operational frames on their joint. Damping and armature are
    stored in ``model.damping`` / ``model.armature`` for export, but note that
    Pinocchio's algorithms ignore ``damping``.
    """
    model = pin.Model()
    model.name = desc.name
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), ROOT_JOINT)
    root_frame = model.addJointFrame(root, 0)
    bi = desc.base_inertial
    model.appendBodyToJoint(
        root, pin.Inertia(bi.mass, np.array(bi.com), bi.inertia_matrix()), pin.SE3.Identity()
    )
    model.addBodyFrame(desc.base, root, pin.SE3.Identity(), root_frame)
    ids = {desc.base: root}
    joint_frames = {desc.base: root_frame}
    for j in desc.joints:
        parent = ids[j.parent]
        placement = pin.SE3(np.eye(3), np.array(j.d))
        jm = _JOINT_TYPES[j.theta]()
        jid = model.addJoint(
            parent,
            jm,
            placement,
            j.name,
            np.array([j.effort]),
            np.array([j.velocity]),
            np.array([j.lower]),
            np.array([j.upper]),
        )
        ids[j.name] = jid
        joint_frames[j.name] = model.addJointFrame(jid, joint_frames[j.parent])
        ine = j.inertial
        model.appendBodyToJoint(
            jid, pin.Inertia(ine.mass, np.array(ine.com), ine.inertia_matrix()), pin.SE3.Identity()
        )
        model.addBodyFrame(j.name + "_link", jid, pin.SE3.Identity(), joint_frames[j.name])
        iv = model.joints[jid].idx_v
        model.damping[iv] = j.damping
        model.armature[iv] = j.armature
    for f in desc.frames:
        _add_op_frame(model, f.name, ids[f.joint], f.offset)
    for foot in desc.feet:
        _add_op_frame(model, foot.contact_frame, ids[foot.joint], foot.contact_point)
        _add_op_frame(model, foot.sole_frame, ids[foot.joint], foot.sole_center)
    return model


def _add_op_frame(model: pin.Model, name: str, joint_id: int, offset) -> None:
    parent_frame = model.getFrameId(model.names[joint_id], pin.FrameType.JOINT)
    model.addFrame(
        pin.Frame(
            name,
            joint_id,
            parent_frame,
            pin.SE3(np.eye(3), np.array(offset, dtype=float)),
            pin.FrameType.OP_FRAME,
        )
    )
