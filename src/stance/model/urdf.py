"""A robot from its URDF (and SRDF): the description of :mod:`stance.model.info`, built by
Pinocchio's own parsers (issue 14).

The robot file (:mod:`stance.model.urdf_file`) names the URDF, the feet and optionally an
SRDF reference posture. :func:`parse_urdf_robot`:

1. fixes or refuses the URDF's joint pitfalls (:func:`stance.model.urdf_fixes.prepare_urdf`);
2. builds the model with ``pin.buildModelFromUrdf`` (or ``buildModelFromXML`` on the fixed
   text) and a free-flyer root (``root_joint``, Pinocchio's name); meshes are not loaded;
3. fixes or refuses inertias MuJoCo would not take (:func:`~stance.model.urdf_fixes.fix_inertias`),
   so both engines simulate the same bodies;
4. gives each foot a sole frame at the centre of its sole rectangle on the sole plane (the
   foot's ``frame`` itself when the rectangle is centred on it, else a frame
   ``<foot>_sole`` added with the axes of ``frame``) and, where the file names none, uses it
   as the contact frame;
5. reads the SRDF reference (:mod:`stance.model.srdf`).

Joints are in Pinocchio's order (depth-first over the URDF tree, children by name), their
limits, effort, velocity and damping the URDF's; armature is the robot file's
``[defaults] armature`` (URDF has none). With no fix applied the model is exactly
Pinocchio's own model of the URDF (frames and mass matrix, tested to 1e-12).
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from stance.errors import DescriptionError
from stance.model.info import Lookups
from stance.model.servo_table import (
    Servo,
    ServoBus,
    ServoSafety,
    parse_servo_safety,
    parse_servos,
)
from stance.model.srdf import reference_configuration
from stance.model.urdf_file import AUTO, FootSpec, RobotFile, check_name, read_robot_file
from stance.model.urdf_fixes import fix_inertias, prepare_urdf


@dataclass(frozen=True)
class UrdfJoint:
    """One joint of the URDF model (:class:`stance.model.info.JointInfo`)."""

    name: str
    parent: str  # parent joint, or the base link
    lower: float
    upper: float
    velocity: float
    effort: float
    damping: float
    armature: float
    link: str  # the URDF link it moves


@dataclass(frozen=True)
class UrdfFoot:
    """A foot on a URDF link (:class:`stance.model.info.FootInfo`)."""

    name: str
    joint: str
    contact_frame: str
    sole_frame: str
    sole_size: tuple[float, float]
    sole_thickness: float
    frame: str  # the URDF frame the sole is given in
    corners: tuple[tuple[float, float, float], ...]  # (4, 3) in the joint frame [m]
    sole_rotation: tuple[float, ...]  # R_joint_sole, row-major (9,)
    sole_center: tuple[float, float, float]  # [m] in the joint frame

    def sole_corners(self) -> np.ndarray:
        """The four corners in the joint frame, counter-clockwise seen from above. (4, 3)"""
        return np.array(self.corners, dtype=float)


@dataclass(frozen=True, eq=False)
class UrdfDescription(Lookups):
    """A URDF robot (:class:`stance.model.info.RobotInfo`), its parsed model kept."""

    name: str
    base: str
    joints: tuple[UrdfJoint, ...]
    feet: tuple[UrdfFoot, ...]
    servo_bus: ServoBus | None
    servos: dict[str, Servo]
    source: str
    friction: float | None
    crouch: float
    reference: str  # an SRDF group_state, or "auto"
    urdf: str  # the URDF's path
    srdf: str | None
    urdf_text: str  # what Pinocchio parsed (the URDF with stance's fixes)
    notes: tuple[str, ...]
    fixed_links: int  # fixed links Pinocchio merged into their moving parents
    file_order: tuple[str, ...]  # the moving joints in the URDF file's order (MJCF bodies)
    model: pin.Model = field(repr=False)  # fixed inertias, sole frames; never mutated
    reference_q: np.ndarray | None = field(default=None, repr=False)  # (nq,) SRDF q
    servo_safety: ServoSafety = field(default_factory=ServoSafety)  # [servo_safety]

    def children(self, parent: str) -> list[UrdfJoint]:
        """The joints on ``parent``'s link, in the URDF file's order."""
        kids = [j for j in self.joints if j.parent == parent]
        return sorted(kids, key=lambda j: self.file_order.index(j.name))

    def pinocchio_model(self) -> pin.Model:
        """A fresh copy of the model, with the joints' damping and armature of this
        description (servo actuation adds to them, :func:`stance.servo.servo_description`)."""
        model = pin.Model(self.model)
        for i, j in enumerate(self.joints):
            model.damping[6 + i] = j.damping
            model.armature[6 + i] = j.armature
        return model

    def with_joints(self, joints: tuple[UrdfJoint, ...]) -> UrdfDescription:
        return replace(self, joints=joints)


def _quiet_parse(fn: Any, *args: Any) -> pin.Model:
    """Call a Pinocchio parser with the C++ side's stderr (urdfdom's messages) silenced;
    a failure becomes ValueError with what it printed."""
    sys.stderr.flush()
    saved = os.dup(2)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 2)
        try:
            return fn(*args)
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def _build(rf: RobotFile, text: str, changed: bool) -> pin.Model:
    try:
        if changed:
            return _quiet_parse(pin.buildModelFromXML, text, pin.JointModelFreeFlyer())
        return _quiet_parse(pin.buildModelFromUrdf, str(rf.urdf), pin.JointModelFreeFlyer())
    except (ValueError, RuntimeError) as exc:
        raise DescriptionError(
            f"{rf.source}: robot.urdf: Pinocchio's URDF parser refused {rf.urdf.name} "
            f"({str(exc).splitlines()[0] if str(exc) else 'no reason given'}); valid: a URDF "
            "that urdfdom reads"
        ) from None


def _one_frame(model: pin.Model, name: str, what: str) -> int:
    """The id of the one frame called ``name``: a URDF may give a link and a joint one name
    (its two namespaces), and Pinocchio then has two frames of it, so a foot named by it
    would be either."""
    ids = [i for i, f in enumerate(model.frames) if f.name == name]
    if len(ids) > 1:
        kinds = " and ".join(sorted({str(model.frames[i].type).split(".")[-1] for i in ids}))
        raise DescriptionError(
            f"{what} {name!r} names {len(ids)} frames of the URDF ({kinds}: a link and a "
            "joint of that name); valid: a name that only one link or joint has"
        )
    return ids[0]


def _add_foot(model: pin.Model, spec: FootSpec, source: str) -> UrdfFoot:
    where = f"{source}: foot {spec.name!r}"
    if not model.existFrame(spec.frame):
        raise DescriptionError(
            f"{where}: frame {spec.frame!r} is not in the URDF; valid: a link or joint name"
        )
    fr = model.frames[_one_frame(model, spec.frame, f"{where}: frame")]
    jid = fr.parentJoint
    if jid <= 1:
        raise DescriptionError(
            f"{where}: frame {spec.frame!r} is on the base; valid: a frame on a leg's last link"
        )
    x0, x1, y0, y1 = spec.sole
    local = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    M = fr.placement  # frame in its joint's frame
    corners = [M.act(np.array([x, y, spec.sole_z])) for x, y in local]
    centre = M.act(np.array([(x0 + x1) / 2, (y0 + y1) / 2, spec.sole_z]))
    if x0 + x1 == 0 and y0 + y1 == 0 and spec.sole_z == 0:
        sole_name = spec.frame  # the frame is at the sole's centre already
    else:
        sole_name = f"{spec.name}_sole"
        check_name(source, f"foot {spec.name!r}: the sole frame", sole_name)
        if model.existFrame(sole_name):
            raise DescriptionError(
                f"{where}: the URDF already has a frame {sole_name!r}, the name stance gives "
                "the sole's centre; valid: another foot name, or that frame at the centre"
            )
        parent_frame = model.getFrameId(model.names[jid], pin.FrameType.JOINT)
        model.addFrame(
            pin.Frame(
                sole_name, jid, parent_frame, pin.SE3(M.rotation, centre), pin.FrameType.OP_FRAME
            ),
            False,
        )
    contact = spec.contact_frame or sole_name
    if not model.existFrame(contact):
        raise DescriptionError(
            f"{where}: contact_frame {contact!r} is not in the URDF; valid: a link or joint name"
        )
    cf = model.frames[_one_frame(model, contact, f"{where}: contact_frame")]
    if cf.parentJoint != jid:
        raise DescriptionError(
            f"{where}: contact_frame {contact!r} is not on the link of {spec.frame!r}; valid: "
            "a frame fixed to the sole's link"
        )
    return UrdfFoot(
        name=spec.name,
        joint=model.names[jid],
        contact_frame=contact,
        sole_frame=sole_name,
        sole_size=(x1 - x0, y1 - y0),
        sole_thickness=spec.sole_thickness,
        frame=spec.frame,
        corners=tuple(tuple(float(v) for v in c) for c in corners),  # type: ignore[misc]
        sole_rotation=tuple(float(v) for v in M.rotation.ravel()),
        sole_center=tuple(float(v) for v in centre),  # type: ignore[arg-type]
    )


def _leg(model: pin.Model, joint: int) -> list[int]:
    """The joints from the base (excluded) down to ``joint``, base side first."""
    chain = []
    while joint > 1:
        chain.append(joint)
        joint = model.parents[joint]
    return chain[::-1]


def _check_legs(model: pin.Model, feet: tuple[UrdfFoot, ...], source: str) -> None:
    """Each foot on a leg of its own: the laws command each leg's joints from its foot's
    task, so a joint on two legs is commanded twice. Two frames on one link, a foot on
    another foot's leg, or a leg hung from another leg's link passed the frame check and
    loaded (issue 23's fuzz tests; the soles were refused later, naming the posture)."""
    for k, b in enumerate(feet):
        leg_b = _leg(model, model.getJointId(b.joint))
        for a in feet[:k]:
            shared = [j for j in _leg(model, model.getJointId(a.joint)) if j in leg_b]
            if shared:
                raise DescriptionError(
                    f"{source}: foot {b.name!r}: its leg (frame {b.frame!r}, joint "
                    f"{b.joint!r}) shares joint {model.names[shared[0]]!r} with the leg of foot "
                    f"{a.name!r} (frame {a.frame!r}); valid: each foot on a leg of its own "
                    "from the base link"
                )


def parse_urdf_robot(data: dict[str, Any], path: Path) -> UrdfDescription:
    """The description of a URDF robot file (see the module docstring)."""
    rf = read_robot_file(data, path)
    prep = prepare_urdf(rf.urdf, rf.effort, rf.velocity, rf.source)
    model = _build(rf, prep.text, prep.changed)
    if model.nq != model.nv + 1:
        raise DescriptionError(f"{rf.source}: robot.urdf: a joint with several coordinates")
    joint_ids = range(2, model.njoints)
    link_of = {i: prep.child_link.get(model.names[i], model.names[i]) for i in joint_ids}
    link_of[1] = prep.root_link
    notes = list(prep.notes) + fix_inertias(model, link_of, rf.source)
    feet = tuple(_add_foot(model, spec, rf.source) for spec in rf.feet)
    _check_legs(model, feet, rf.source)
    name = rf.name or model.name
    check_name(rf.source, "robot name (set [robot] name)", name)
    joints = tuple(
        UrdfJoint(
            name=model.names[i],
            parent=prep.root_link if model.parents[i] == 1 else model.names[model.parents[i]],
            lower=float(model.lowerPositionLimit[model.joints[i].idx_q]),
            upper=float(model.upperPositionLimit[model.joints[i].idx_q]),
            velocity=float(model.velocityLimit[model.joints[i].idx_v]),
            effort=float(model.effortLimit[model.joints[i].idx_v]),
            damping=float(model.damping[model.joints[i].idx_v]),
            armature=float(model.armature[model.joints[i].idx_v]) + rf.armature,
            link=link_of[i],
        )
        for i in joint_ids
    )
    servo_bus, servos = parse_servos(rf.top, [j.name for j in joints], rf.source)
    ref_q = None
    if rf.reference != AUTO:
        assert rf.srdf is not None  # read_robot_file checks it
        ref_q = reference_configuration(model, rf.srdf, rf.reference, rf.source)
    merged = sum(1 for f in model.frames if f.type == pin.FrameType.FIXED_JOINT)
    return UrdfDescription(
        name=name,
        base=prep.root_link,
        joints=joints,
        feet=feet,
        servo_bus=servo_bus,
        servos=servos,
        servo_safety=parse_servo_safety(rf.top, rf.source),
        source=rf.source,
        friction=rf.friction,
        crouch=rf.crouch,
        reference=rf.reference,
        urdf=str(rf.urdf),
        srdf=None if rf.srdf is None else str(rf.srdf),
        urdf_text=prep.text,
        notes=tuple(notes),
        fixed_links=merged,
        file_order=tuple(prep.file_order),
        model=model,
        reference_q=ref_q,
    )
