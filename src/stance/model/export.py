"""URDF and MJCF exports of a :class:`RobotDescription` (issue 2, item 6).

Both files are generated from the same frozen description as the Pinocchio
model, with the same names: joints keep the robot file's names, links are
``torso`` (the base) and ``<joint>_link``, contact and sole frames keep their
names (fixed links in the URDF, sites in the MJCF).

GRyMA makes both easy: every joint placement is a pure translation ``d`` in the
parent frame, every axis is a unit vector of the base, and inertias are given
about the COM in base-aligned axes, so no rotation appears anywhere.

Coordinate conventions (the one place they are converted):

* Pinocchio q = (p, quat (x, y, z, w), joints in description order);
* MuJoCo qpos = (p, quat (w, x, y, z), joints in MuJoCo's depth-first body
  order, :func:`mjcf_joint_order`);
* Pinocchio v = (v_base in the base frame, omega in the base frame, qdot);
* MuJoCo qvel = (v_base in the world frame, omega in the base frame, qdot),
  so ``qvel[:3] = R_world_base @ v[:3]``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from xml.sax.saxutils import quoteattr

import numpy as np
import pinocchio as pin

from stance.errors import ScenarioError, StanceError
from stance.model import mjcf_pin, xmlout
from stance.model.description import Foot, Inertial, Joint, RobotDescription
from stance.model.info import RobotInfo
from stance.scenario import Scenario

MJ_TIMESTEP = 0.001  # [s] default MuJoCo step
GENERATED = xmlout.GENERATED
MIN_SOLE_THICKNESS = xmlout.MIN_SOLE_THICKNESS
# The paper's initial posture (NOTES.md, "Paper scenario"): base roll, pitch,
# yaw [rad], base position [m], joints 1..18 [rad]. Default of `--scene`.
PAPER_Q0 = np.array(
    [0, 0, 0, 0.0550, 0, -0.0151]
    + [0, 0.1498, -0.3776, 1.2141, -0.8364, -0.1498]
    + [0, 0.0411, -0.8148, 0.7013, 0.1136, -0.0411]
    + [0.0] * 6
)


_f, _v, _e, _text = xmlout.f, xmlout.v, xmlout.e, xmlout.text
urdf_as_parsed = xmlout.urdf_as_parsed


def _comment(desc: RobotInfo) -> str:
    return xmlout.comment(desc.source)


def link_name(desc: RobotDescription, joint: str) -> str:
    """The link a joint moves: ``<joint>_link``; the base keeps its own name."""
    return desc.base if joint == desc.base else f"{joint}_link"


def _children(desc: RobotInfo, parent: str) -> list[Joint]:
    """The joints on ``parent``'s link, in description order (a URDF robot: the URDF file's,
    so MuJoCo's bodies follow the file as MuJoCo's own URDF import does)."""
    kids = [j for j in desc.joints if j.parent == parent]
    rank = getattr(desc, "file_order", None)
    if rank:
        kids.sort(key=lambda j: rank.index(j.name))
    return kids


def _fixed_frames(desc: RobotDescription, joint: str) -> list[tuple[str, tuple[float, ...]]]:
    """(name, offset [m]) of every named, contact and sole frame on ``joint``'s link."""
    out = [(f.name, tuple(f.offset)) for f in desc.frames if f.joint == joint]
    for foot in desc.feet:
        if foot.joint == joint:
            out.append((foot.contact_frame, tuple(foot.contact_point)))
            out.append((foot.sole_frame, tuple(foot.sole_center)))
    return out


# ---------------------------------------------------------------------------- URDF


def _urdf_inertial(ine: Inertial, indent: str) -> str:
    ixx, iyy, izz, ixy, ixz, iyz = ine.inertia
    return (
        f"{indent}<inertial>\n"
        f'{indent}  <origin xyz="{_v(ine.com)}" rpy="0 0 0"/>\n'
        f'{indent}  <mass value="{_f(ine.mass)}"/>\n'
        f'{indent}  <inertia ixx="{_f(ixx)}" ixy="{_f(ixy)}" ixz="{_f(ixz)}" '
        f'iyy="{_f(iyy)}" iyz="{_f(iyz)}" izz="{_f(izz)}"/>\n'
        f"{indent}</inertial>\n"
    )


def _urdf_joint(desc: RobotDescription, j: Joint) -> str:
    kind = "revolute" if j.revolute else "prismatic"
    note = f"  <!-- armature {_f(j.armature)} kg m^2: not part of URDF -->\n" if j.armature else ""
    return (
        f'  <link name="{_e(link_name(desc, j.name))}">\n'
        + _urdf_inertial(j.inertial, "    ")
        + "  </link>\n"
        + f'  <joint name="{_e(j.name)}" type="{kind}">\n'
        f'    <parent link="{_e(link_name(desc, j.parent))}"/>\n'
        f'    <child link="{_e(link_name(desc, j.name))}"/>\n'
        f'    <origin xyz="{_v(j.d)}" rpy="0 0 0"/>\n'
        f'    <axis xyz="{_v(j.axis)}"/>\n'
        f'    <limit lower="{_f(j.lower)}" upper="{_f(j.upper)}" '
        f'effort="{_f(j.effort)}" velocity="{_f(j.velocity)}"/>\n'
        f'    <dynamics damping="{_f(j.damping)}" friction="0"/>\n'
        f"  </joint>\n" + note
    )


def _urdf_fixed(parent_link: str, name: str, offset: Sequence[float]) -> str:
    return (
        f'  <link name="{_e(name)}"/>\n'
        f'  <joint name="{_e(name)}_joint" type="fixed">\n'
        f'    <parent link="{_e(parent_link)}"/>\n'
        f'    <child link="{_e(name)}"/>\n'
        f'    <origin xyz="{_v(offset)}" rpy="0 0 0"/>\n'
        f"  </joint>\n"
    )


def to_urdf(desc: RobotDescription) -> str:
    """The URDF of a description: joints (axis, limits, damping), inertials, fixed frames.

    The base link is the URDF root; load it with a free-flyer root joint, e.g.
    ``pin.buildModelFromXML(text, pin.JointModelFreeFlyer())``.
    """
    parts = [
        '<?xml version="1.0"?>\n',
        _comment(desc),
        f"<robot name={quoteattr(desc.name)}>\n",
        f'  <link name="{_e(desc.base)}">\n',
        _urdf_inertial(desc.base_inertial, "    "),
        "  </link>\n",
    ]
    parts += [_urdf_joint(desc, j) for j in desc.joints]
    for owner in [desc.base, *desc.joint_names]:
        for name, offset in _fixed_frames(desc, owner):
            parts.append(_urdf_fixed(link_name(desc, owner), name, offset))
    parts.append("</robot>\n")
    return "".join(parts)


# ---------------------------------------------------------------------------- MJCF


def mjcf_joint_order(desc: RobotInfo) -> list[str]:
    """Joint names in MuJoCo's qpos/qvel order: depth-first over the body tree,
    children in description order (a URDF's: its file's), the order :func:`to_mjcf`
    writes them."""
    out: list[str] = []

    def visit(parent: str) -> None:
        for j in _children(desc, parent):
            out.append(j.name)
            visit(j.name)

    visit(desc.base)
    return out


_PERMUTATIONS: dict[tuple, np.ndarray] = {}  # the joint tree -> its permutation


def mj_permutation(desc: RobotInfo) -> np.ndarray:
    """``perm[k]`` = description index of MuJoCo's k-th joint.  (n,) (Cached per joint
    tree: the conversions run at every step of a MuJoCo run.)"""
    key = (desc.base, tuple((j.name, j.parent) for j in desc.joints))
    perm = _PERMUTATIONS.get(key)
    if perm is None:
        index = {n: i for i, n in enumerate(desc.joint_names)}
        perm = np.array([index[n] for n in mjcf_joint_order(desc)], dtype=int)
        perm.setflags(write=False)
        _PERMUTATIONS[key] = perm
    return perm


def mj_qpos_from_q(desc: RobotInfo, q: np.ndarray) -> np.ndarray:
    """Pinocchio q (7 + n,) -> MuJoCo qpos (7 + n,): quaternion (x,y,z,w) -> (w,x,y,z)."""
    q = np.asarray(q, dtype=float)
    x, y, z, w = q[3:7]
    return np.concatenate([q[:3], [w, x, y, z], q[7:][mj_permutation(desc)]])


def mj_qvel_from_v(desc: RobotInfo, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Pinocchio v (6 + n,) -> MuJoCo qvel (6 + n,) at Pinocchio q.

    Pinocchio's base linear velocity is in the base frame, MuJoCo's in the
    world frame: ``qvel[:3] = R_world_base v[:3]``; the angular velocity is in
    the base frame in both.
    """
    q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
    R = pin.Quaternion(q[3:7]).normalized().toRotationMatrix()
    return np.concatenate([R @ v[:3], v[3:6], v[6:][mj_permutation(desc)]])


def q_from_mj_qpos(desc: RobotInfo, qpos: np.ndarray) -> np.ndarray:
    """MuJoCo qpos (7 + n,) -> Pinocchio q (7 + n,): the inverse of :func:`mj_qpos_from_q`
    (quaternion (w,x,y,z) -> (x,y,z,w), normalised; joints back to description order)."""
    qpos = np.asarray(qpos, dtype=float)
    w, x, y, z = qpos[3:7] / np.linalg.norm(qpos[3:7])
    joints = np.empty(qpos.size - 7)
    joints[mj_permutation(desc)] = qpos[7:]
    return np.concatenate([qpos[:3], [x, y, z, w], joints])


def v_from_mj_qvel(desc: RobotInfo, q: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """MuJoCo qvel (6 + n,) -> Pinocchio v (6 + n,) at Pinocchio q: the inverse of
    :func:`mj_qvel_from_v`, ``v[:3] = R_world_base^T qvel[:3]``."""
    q, qvel = np.asarray(q, dtype=float), np.asarray(qvel, dtype=float)
    R = pin.Quaternion(q[3:7]).normalized().toRotationMatrix()
    joints = np.empty(qvel.size - 6)
    joints[mj_permutation(desc)] = qvel[6:]
    return np.concatenate([R.T @ qvel[:3], qvel[3:6], joints])


def a_from_mj_qacc(desc: RobotInfo, q: np.ndarray, v: np.ndarray, qacc: np.ndarray) -> np.ndarray:
    """MuJoCo qacc (6 + n,) -> Pinocchio a (6 + n,) at Pinocchio (q, v).

    ``qvel[:3] = R v[:3]`` gives ``qacc[:3] = R (a[:3] + omega x v[:3])``, so
    ``a[:3] = R^T qacc[:3] - omega x v[:3]``; the angular and joint parts map as qvel.
    """
    q, v, qacc = (np.asarray(x, dtype=float) for x in (q, v, qacc))
    R = pin.Quaternion(q[3:7]).normalized().toRotationMatrix()
    joints = np.empty(qacc.size - 6)
    joints[mj_permutation(desc)] = qacc[6:]
    lin = R.T @ qacc[:3] - np.cross(v[3:6], v[:3])
    return np.concatenate([lin, qacc[3:6], joints])


def mj_quat_from_rpy(rpy: Sequence[float] | np.ndarray) -> np.ndarray:
    """MuJoCo quaternion (w, x, y, z) of ``R = Rz(yaw) Ry(pitch) Rx(roll)``.  (4,)"""
    from stance.rotations import rpy_to_matrix

    x, y, z, w = pin.Quaternion(rpy_to_matrix(np.asarray(rpy, dtype=float))).coeffs()
    return np.array([w, x, y, z])


def _mj_inertial(ine: Inertial, indent: str) -> str:
    return (
        f'{indent}<inertial pos="{_v(ine.com)}" mass="{_f(ine.mass)}" '
        f'fullinertia="{_v(ine.inertia)}"/>\n'
    )


def _mj_sole(foot: Foot, indent: str) -> str:
    """A collision box whose bottom face is centred on the sole centre."""
    t = max(foot.sole_thickness, MIN_SOLE_THICKNESS)
    cx, cy, cz = foot.sole_center
    size = (foot.sole_size[0] / 2, foot.sole_size[1] / 2, t / 2)
    return (
        f'{indent}<geom name="{_e(foot.sole_frame)}_box" class="sole" type="box" '
        f'pos="{_v((cx, cy, cz + t / 2))}" size="{_v(size)}"/>\n'
    )


def _mj_body_content(desc: RobotDescription, owner: str, ine: Inertial, indent: str) -> str:
    """Inertial, visual links to the children, sites, soles and child bodies of one body."""
    out = _mj_inertial(ine, indent)
    for c in _children(desc, owner):
        if np.linalg.norm(c.d) > 1e-9:
            out += f'{indent}<geom class="link" type="capsule" fromto="0 0 0 {_v(c.d)}"/>\n'
    for name, offset in _fixed_frames(desc, owner):
        out += f'{indent}<site name="{_e(name)}" pos="{_v(offset)}"/>\n'
    for foot in desc.feet:
        if foot.joint == owner:
            out += _mj_sole(foot, indent)
    for c in _children(desc, owner):
        out += _mj_body(desc, c, indent)
    return out


def _mj_body(desc: RobotDescription, j: Joint, indent: str) -> str:
    kind = "hinge" if j.revolute else "slide"
    inner = indent + "  "
    return (
        f'{indent}<body name="{_e(link_name(desc, j.name))}" pos="{_v(j.d)}">\n'
        f'{inner}<joint name="{_e(j.name)}" type="{kind}" axis="{_v(j.axis)}" '
        f'range="{_f(j.lower)} {_f(j.upper)}" damping="{_f(j.damping)}" '
        f'armature="{_f(j.armature)}"/>\n'
        + _mj_body_content(desc, j.name, j.inertial, inner)
        + f"{indent}</body>\n"
    )


def standing_q0(desc: RobotDescription, floor_z: float) -> np.ndarray:
    """Paper coordinates with all joints at 0 and the lowest sole on ``z = floor_z``.  (6 + n,)"""
    q0 = np.zeros(6 + len(desc.joints))
    soles = [
        sum(desc.joint(n).d[2] for n in desc.chain(f.joint)) + f.sole_center[2] for f in desc.feet
    ]
    q0[5] = floor_z - min(soles, default=0.0)
    return q0


def _mj_scene_parts(desc: RobotInfo, floor_z: float, q0: np.ndarray) -> tuple[str, str, str]:
    """(world elements, torso pos/quat attributes, keyframe) of the scene variant."""
    world = (
        '    <light name="sun" pos="0 0 1.5" dir="0 0 -1" directional="true"/>\n'
        f'    <geom name="floor" class="floor" type="plane" pos="0 0 {_f(floor_z)}" '
        'size="2 2 0.05"/>\n'
    )
    quat = mj_quat_from_rpy(q0[:3])
    pose = f' pos="{_v(q0[3:6])}" quat="{_v(quat)}"'
    joints = q0[6:][mj_permutation(desc)]
    qpos = np.concatenate([q0[3:6], quat, joints])
    key = f'  <keyframe>\n    <key name="initial" qpos="{_v(qpos)}"/>\n  </keyframe>\n'
    return world, pose, key


def to_mjcf(
    desc: RobotInfo,
    *,
    scene: bool = False,
    floor_z: float = -0.253,
    q0_paper: np.ndarray | None = None,
    timestep: float = MJ_TIMESTEP,
    physics: xmlout.MjPhysics | None = None,
) -> str:
    """The MJCF of a description: bodies, exact inertias, joint damping and armature;
    ``physics``: a scene's solver, contact, joint settings (:func:`scene_xml`), else defaults.

    The base is a free body (free joint ``root``). The sole boxes collide with
    the floor and each other; the thin capsules along the links (class
    ``link``) collide with the floor only, never with the robot. With
    ``scene``: a floor plane at ``floor_z`` [m] and the robot at ``q0_paper``
    (paper coordinates (6 + n,); default: joints at 0, standing on the floor),
    both as the free body's placement and as the keyframe ``initial``.
    """
    if isinstance(desc, RobotDescription):
        content = _mj_body_content(desc, desc.base, desc.base_inertial, "      ")
    else:  # a URDF robot: from its Pinocchio model
        content = mjcf_pin.body_content(desc, "      ")  # type: ignore[arg-type]
    world, pose, key = "", "", ""
    if scene:
        if q0_paper is not None:
            q0 = np.asarray(q0_paper, float)
        elif isinstance(desc, RobotDescription):
            q0 = standing_q0(desc, floor_z)
        else:
            q0 = mjcf_pin.standing_q0(desc, floor_z)  # type: ignore[arg-type]
        if q0.shape != (6 + len(desc.joints),) or not np.all(np.isfinite(q0)):
            raise ScenarioError(
                f"initial posture: got shape {q0.shape}; valid: {6 + len(desc.joints)} "
                "finite paper coordinates (rpy, position, joints)"
            )
        world, pose, key = _mj_scene_parts(desc, floor_z, q0)
    motors = "".join(
        f'    <motor name="{_e(j.name)}" joint="{_e(j.name)}" '
        f'ctrlrange="{_f(-j.effort)} {_f(j.effort)}"/>\n'
        for j in desc.joints
    )
    return xmlout.mjcf_document(
        desc.source, desc.name, timestep, world, desc.base, pose, content, motors, key, physics
    )


def scene_xml(
    desc: RobotInfo, s: Scenario, q0_paper: np.ndarray | None, frictionloss: float = 0.0
) -> str:
    """The MJCF the MuJoCo engine compiles (:func:`stance.engines.mujoco.build_scene`) and
    ``--scene`` writes: the robot at ``q0_paper`` on the floor, every setting of the run an
    MJCF attribute (:func:`~stance.model.xmlout.scene_physics`): MuJoCo's viewer runs it."""
    physics = xmlout.scene_physics(s, frictionloss)
    return to_mjcf(desc, scene=True, floor_z=s.floor_z, q0_paper=q0_paper, physics=physics)


# ----------------------------------------------------------------------------- CLI


def _parse_q0(text: str, desc: RobotInfo, floor_z: float) -> np.ndarray | None:
    """``paper`` (the paper's initial posture), ``robot`` (the robot file's posture,
    :func:`stance.model.posture.robot_posture`), ``zero`` or 6 + n comma-separated numbers."""
    n = 6 + len(desc.joints)
    if text == "zero":
        return None
    if text == "robot":
        from stance.model.build import RobotModel
        from stance.model.posture import robot_posture

        robot = RobotModel(desc)
        return robot.q_to_paper(robot_posture(robot, floor_z)[0])
    if text == "paper":
        if n != PAPER_Q0.size:
            raise ScenarioError(
                f"--q0 paper: the paper's posture has {PAPER_Q0.size} coordinates, robot "
                f"{desc.name!r} has {n}; valid: robot, zero or {n} comma-separated numbers"
            )
        return PAPER_Q0.copy()
    try:
        q0 = np.array([float(x) for x in text.split(",")])
    except ValueError:
        q0 = np.array([])
    if q0.size != n or not np.all(np.isfinite(q0)):
        raise ScenarioError(
            f"--q0 {text!r}: valid: paper, robot, zero or {n} comma-separated numbers "
            "(rpy [rad], position [m], joints)"
        )
    return q0


def _scene(args: argparse.Namespace) -> tuple[str, str]:
    """(MJCF, what) of the MuJoCo engine's scene of ``--scenario``: its setup (posture,
    servo joints, the robot file's friction) and XML; ``--q0``, ``--floor-z``: moved."""
    from dataclasses import replace

    from stance.run import setup as run_setup
    from stance.scenario import load_scenario

    s = load_scenario(args.scenario)
    setup = run_setup.make_setup(
        s.with_overrides(engine="mujoco", actuation=args.actuation, robot=args.robot)
    )
    s, desc = setup.scenario, setup.robot.description
    if args.floor_z is not None:
        s = replace(s, floor_z=args.floor_z)
    q0 = setup.q0_paper if args.q0 is None else _parse_q0(args.q0, desc, s.floor_z)
    what = f"scene of scenario {s.name!r}, {s.actuation} actuation, robot {desc.name!r}"
    return scene_xml(desc, s, q0, setup.coulomb_friction), what


def _export(args: argparse.Namespace) -> int:
    from stance.output_files import check_output_file, starts_with, write_text

    recognise = starts_with(GENERATED)
    if args.output is not None:  # refuse a folder, a device or someone's file before any work
        check_output_file(args.output, "-o", overwrite=args.overwrite, recognise=recognise)
    from stance.model.build import load_robot

    given = {"--q0": args.q0, "--scenario": args.scenario, "--actuation": args.actuation}
    scene_only = [f for f, x in {**given, "--floor-z": args.floor_z}.items() if x is not None]
    if args.format == "urdf" and (args.scene or scene_only):
        flags = ", ".join(["--scene"] * args.scene + scene_only)
        raise StanceError(f"{flags}: valid only with --format mjcf --scene")
    if scene_only and not args.scene:
        raise StanceError(f"{', '.join(scene_only)}: valid only with --scene")
    if args.scene:
        text, what = _scene(args)
    else:
        desc = load_robot(args.robot)
        what = f"robot {desc.name!r}"
        if args.format == "urdf":
            text = to_urdf(desc) if isinstance(desc, RobotDescription) else urdf_as_parsed(desc)
        else:
            text = to_mjcf(desc)
    if args.output is None:
        sys.stdout.write(text)
    else:
        write_text(args.output, text, "-o", overwrite=args.overwrite, recognise=recognise)
        print(f"wrote {args.output} ({args.format}, {what})", file=sys.stderr)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``export`` to the ``stance model`` sub-commands."""
    from stance.argtypes import finite_float
    from stance.scenario_keys import ACTUATIONS

    p = subparsers.add_parser("export", help="write the robot as URDF or MJCF")
    p.add_argument("--format", required=True, choices=["urdf", "mjcf"])
    p.add_argument("--scene", action="store_true", help="MJCF: the MuJoCo engine's scene")
    p.add_argument(
        "--q0",
        default=None,
        help="scene posture (default: the scenario's start, as the engine's): paper, robot "
        "(the robot file's: its SRDF reference or standing), zero, or 6+n comma-separated "
        "paper coordinates",
    )
    scene = "scene: the physics of `--engine mujoco` on this scenario (file or name; default: "
    p.add_argument("--scenario", metavar="NAME_OR_PATH", help=scene + "the paper's)")
    servo = "servo: the joints get the servos' armature, back-EMF damping and friction"
    p.add_argument("--actuation", choices=ACTUATIONS, help=f"scene: {servo} (scenario's)")
    p.add_argument("--floor-z", type=finite_float, help="scene floor height [m] (scenario's)")
    p.add_argument(
        "-o",
        "--output",
        default=None,
        metavar="FILE",
        help="output file (default: stdout); an existing file is replaced only when stance "
        "exported it, or with --overwrite",
    )
    p.add_argument(
        "--overwrite", action="store_true", help="replace an existing file stance did not write"
    )
    p.add_argument(
        "robot",
        nargs="?",
        default=None,
        help="robot file (TOML: a GRyMA table or a URDF's); default: the embedded Bioloid "
        "(--scene: the scenario's)",
    )
    p.set_defaults(func=_export)
