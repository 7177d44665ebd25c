"""MuJoCo as an engine: real, unilateral foot contacts (issue 6).

``stance simulate --engine mujoco`` runs the same scenario, controller and actuation
through the same closed loop (:mod:`stance.run.loop`), but the physics is MuJoCo's on the
exported MJCF
(:func:`stance.model.export.to_mjcf`): the feet are not welded to the floor, their sole
boxes touch the floor plane in unilateral, frictional, soft contacts, so a foot can
lift, tip or slide. The settings come from the scenario's ``[mujoco]`` table (docs:
``docs/physics.md``): sliding friction, contact dimension, friction cone, impratio,
solref / solimp of the soles and the floor, integrator, and MuJoCo steps per ``dt``.
They are MJCF attributes of the scene (:func:`stance.model.export.scene_xml`, the file
``stance model export --scene`` writes), so the engine compiles exactly that file and
patches nothing after, except a sweep's model perturbations (:func:`perturb_model`).

One engine step, of ``dt`` (the log's step; MuJoCo's timestep is ``dt / substeps``):

1. the state is MuJoCo's; :meth:`MujocoEngine.state` gives Pinocchio ``q, v``
   (:func:`~stance.model.export.q_from_mj_qpos`, :func:`~stance.model.export.v_from_mj_qvel`:
   MuJoCo's free-joint qvel is the world linear velocity and the body angular velocity);
2. the loop's torques go to ``qfrc_applied`` (no actuator clamping: the same law as our
   engine; ``tau_max_nm`` in the summary says what it asked);
3. the substeps; the first one's forward pass is at ``(q, v)``: its ``qacc`` is the
   acceleration of the log's row. The floor wrench of each foot is the mean over the
   step's substeps (``[mujoco] wrench = "mean"``, the floor's impulse over the step per
   second: what the step's change of momentum needed, as in our engine, whose wrench is
   constant over a step), or the first substep's at ``(q, v)`` (``"first"``, the wrench at
   the row's instant). Soft contacts vary within a step, so the two differ by millimetres
   of ZMP; only the mean agrees with the momentum of the logged states
   (:func:`stance.zmp.zmp_from_momentum`, 3e-5 m against 4e-3 m on the ID law's run).

The contact schedule is not imposed here: MuJoCo finds the contacts itself, and the
schedule only drives the controller (and says against which placement the contact
errors of the log are measured).

Before t = 0 the contacts settle (``[mujoco] settle = true``, :meth:`MujocoEngine.settle`):
the robot, at rest in its initial posture, is put at the base height, roll and pitch where
MuJoCo's soft floor carries it with no acceleration (its soles sink by the contacts'
equilibrium penetration, a few micrometres), so the run starts from rest on settled
contacts instead of a transient. It is a static solve, not a simulated wait: holding the
torques of t = 0 for a while would move the posture (the paper's law does not hold the
robot up, servos sag by their compliance), and the contacts are all that needs settling.

Floor wrench of a foot: for every contact between its sole box and the floor,
``mj_contactForce`` gives (normal, tangent 1, tangent 2, torques) in the contact frame,
whose rows (``contact.frame``) are the normal and the tangents in world axes, the
normal pointing from geom 1 to geom 2; the force on geom 2 is ``frame^T f``, on geom 1
its opposite. Each force is moved from the contact position to the foot's contact
point, so the log holds the same (f, n) as our simulator and the ZMP code runs unchanged.

A run stops (``completed`` false) when MuJoCo reports an unstable acceleration, or
when a part other than a sole touches the floor (the robot fell).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin

from stance import dynamics as dyn
from stance.engines.base import StepFailed, StepOutput
from stance.model.build import RobotModel
from stance.model.export import (
    a_from_mj_qacc,
    mj_permutation,
    q_from_mj_qpos,
    scene_xml,
    v_from_mj_qvel,
)
from stance.model.info import RobotInfo
from stance.scenario import Scenario

FLOOR = "floor"
SETTLE_TOL = 1e-9  # [N | N m] force on the base the contacts leave unbalanced at rest
SETTLE_TOL_WEIGHT = 1e-10  # [-] ... or this fraction of the weight, if more (a heavy robot)
SETTLE_ITERATIONS = 30


@dataclass(frozen=True)
class MujocoScene:
    """The compiled model and the geoms that matter: the floor and each foot's sole box."""

    model: mujoco.MjModel
    floor: int  # geom id
    soles: dict[int, str]  # sole geom id -> foot name
    foot_of: dict[tuple[str, ...], np.ndarray] = field(
        default_factory=dict, compare=False, repr=False
    )  # see _foot_of


def build_scene(
    desc: RobotInfo,
    s: Scenario,
    q0_paper: np.ndarray,
    frictionloss: float = 0.0,
    perturbations: dict[tuple[str, str], float] | None = None,
) -> MujocoScene:
    """The exported MJCF scene (robot at ``q0_paper`` (6 + n,) on the floor) with the
    scenario's contact and solver settings; ``frictionloss`` [N m] on every joint;
    ``perturbations`` (:mod:`stance.perturb`'s scales) applied to the bodies and joints.

    The model is :func:`scene_xml` compiled, nothing patched after, except the
    perturbations: a sweep's scales, applied to the compiled model (:func:`perturb_model`)
    and not part of any exported file."""
    m = mujoco.MjModel.from_xml_string(scene_xml(desc, s, q0_paper, frictionloss))
    perturb_model(m, perturbations or {})
    soles = {m.geom(f.sole_frame + "_box").id: f.name for f in desc.feet}
    return MujocoScene(m, m.geom(FLOOR).id, soles)


def perturb_model(m: mujoco.MjModel, perturbations: dict[tuple[str, str], float]) -> None:
    """stance.perturb.perturbed on MuJoCo's model, in place: per (joint, quantity), the mass
    and the principal inertias about the centre of mass of the body the joint moves (its
    centre of mass and axes kept), or a 1-DoF joint's damping or armature, times the scale.
    The exported MJCF has one body per joint, so this is the same body as Pinocchio's."""
    for (joint, quantity), scale in perturbations.items():
        jid = m.joint(joint).id
        if quantity == "mass_scale":
            b = int(m.jnt_bodyid[jid])
            m.body_mass[b] *= scale
            m.body_inertia[b] *= scale
        elif quantity == "damping_scale":
            m.dof_damping[m.jnt_dofadr[jid]] *= scale
        elif quantity == "armature_scale":
            m.dof_armature[m.jnt_dofadr[jid]] *= scale
        else:
            raise ValueError(f"unknown perturbation {quantity!r}")


def settings(s: Scenario, scene: MujocoScene) -> dict[str, Any]:
    """The contact and solver settings of a run, for its summary."""
    m = scene.model
    return {
        "timestep_s": float(m.opt.timestep),
        "substeps": s.mj_substeps,
        "integrator": s.mj_integrator,
        "solver": mujoco.mjtSolver(m.opt.solver).name,
        "iterations": int(m.opt.iterations),
        "tolerance": float(m.opt.tolerance),
        "friction": s.mj_friction,
        "condim": s.mj_condim,
        "cone": s.mj_cone,
        "impratio": s.mj_impratio,
        "solref": list(s.mj_solref),
        "solimp": list(s.mj_solimp),
        "limit_solref": list(s.mj_limit_solref),
        "joint_limits": "enforced (robot file limits)",
        "settle": s.mj_settle,
        "wrench": s.mj_wrench,
    }


def state(desc: RobotInfo, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio (q (nq,), v (nv,)) of MuJoCo's state."""
    q = q_from_mj_qpos(desc, d.qpos)
    return q, v_from_mj_qvel(desc, q, d.qvel)


def to_mj_forces(desc: RobotInfo, tau: np.ndarray) -> np.ndarray:
    """Joint torques of a Pinocchio-ordered tau (nv,) in MuJoCo's dof order, base part 0.
    (A joint's generalized force maps as its velocity; the base gets none.)"""
    out = np.zeros_like(tau)
    out[6:] = np.asarray(tau)[6:][mj_permutation(desc)]
    return out


def floor_wrenches(
    scene: MujocoScene, d: mujoco.MjData, feet: list[str], points: np.ndarray
) -> tuple[np.ndarray, int, int]:
    """Floor-on-foot wrenches (k, 6) (f [N], n [N m]) at the feet's contact points
    ``points`` (k, 3), world axes; also the number of sole-floor contacts and the
    number of floor contacts of other geoms (links: the robot fell)."""
    W = np.zeros((len(feet), 6))
    geom = d.contact.geom[: d.ncon]
    on_floor = np.flatnonzero((geom[:, 0] == scene.floor) | (geom[:, 1] == scene.floor))
    other = np.where(geom[on_floor, 0] == scene.floor, geom[on_floor, 1], geom[on_floor, 0])
    foot = _foot_of(scene, feet)[other]
    is_sole = foot >= 0
    ids, other, foot = on_floor[is_sole], other[is_sole], foot[is_sole]
    if ids.size == 0:
        return W, 0, int(on_floor.size)
    f6 = np.zeros((ids.size, 6))
    for j, i in enumerate(ids):
        mujoco.mj_contactForce(scene.model, d, int(i), f6[j])
    frames = d.contact.frame[ids].reshape(-1, 3, 3)  # rows: normal, tangents (world)
    sign = np.where(other == geom[ids, 1], 1.0, -1.0)[:, None]  # force on geom 2: +frame^T f
    f = sign * np.einsum("cji,cj->ci", frames, f6[:, :3])
    torque = sign * np.einsum("cji,cj->ci", frames, f6[:, 3:])
    r = d.contact.pos[ids] - points[foot]
    fn = np.empty((ids.size, 6))  # (f, n), n = torque + r x f
    fn[:, :3] = f
    fn[:, 3] = r[:, 1] * f[:, 2] - r[:, 2] * f[:, 1]
    fn[:, 4] = r[:, 2] * f[:, 0] - r[:, 0] * f[:, 2]
    fn[:, 5] = r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0]
    fn[:, 3:] = torque + fn[:, 3:]
    for j, i in enumerate(foot.tolist()):  # np.add.at's order
        W[i] += fn[j]
    return W, int(ids.size), int(on_floor.size - ids.size)


def _foot_of(scene: MujocoScene, feet: list[str]) -> np.ndarray:
    """geom id -> index in ``feet`` (-1: not a sole), kept per scene and feet."""
    key = tuple(feet)
    hit = scene.foot_of.get(key)
    if hit is None:
        hit = np.full(scene.model.ngeom, -1)
        for g, name in scene.soles.items():
            hit[g] = feet.index(name)
        scene.foot_of[key] = hit
    return hit


class _Warnings:
    """Collect MuJoCo's warnings during a run instead of printing them and writing
    MUJOCO_LOG.TXT into the working folder."""

    def __enter__(self) -> _Warnings:
        self.messages: list[str] = []
        self.previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(self.messages.append)
        return self

    def __exit__(self, *exc: object) -> None:
        mujoco.set_mju_user_warning(self.previous)


def _limits_active(scene: MujocoScene, d: mujoco.MjData, joint_of: dict[int, int], n: int):
    """(n,) bool, description order: the joints whose limit constraint is active."""
    out = np.zeros(n, dtype=bool)
    limits = d.efc_type[: d.nefc] == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT
    for jid in d.efc_id[: d.nefc][limits]:
        out[joint_of[int(jid)]] = True
    return out


class MujocoEngine:
    """MuJoCo on the exported MJCF scene (see the module docstring)."""

    name = "mujoco"
    joint_friction_applied = True  # the servos' gearbox friction is MuJoCo's frictionloss

    def __init__(self, robot: RobotModel, s: Scenario, q0_paper: np.ndarray, frictionloss=0.0):
        self.robot, self.s, self.desc = robot, s, robot.description
        self.dt = s.dt
        self.scene = build_scene(
            self.desc, s, q0_paper, frictionloss=frictionloss, perturbations=robot.perturbations
        )
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)
        mujoco.mj_resetDataKeyframe(self.model, self.data, self.model.key("initial").id)
        names = self.desc.joint_names
        self.joint_of = {
            self.model.joint(n).id: i for i, n in enumerate(names)
        }  # MuJoCo joint id -> description index
        self.feet = tuple(robot.feet)
        self.contacts: dyn.ContactSet | None = None
        self.max_sole_contacts = 0
        self.base_body = int(self.model.jnt_bodyid[0])  # the free joint's body: the base
        self._warnings = _Warnings()
        self._warnings.__enter__()
        self._c: Any = None  # the compiled substeps (use_compiled_step), None: Python's

    def use_compiled_step(self) -> bool:
        """Take each step's substeps and floor wrenches in one C call
        (:class:`stance.fast.mujoco_step.MujocoStep`) where the library is built; True if so.
        The same operations in the same order as the Python step, which stays the
        reference (``--step python``)."""
        from stance.fast import mujoco_step

        if mujoco_step.unavailable_reason() is not None:
            return False
        foot_of = _foot_of(self.scene, list(self.feet))
        self._c = mujoco_step.MujocoStep(self.model, self.data, self.scene.floor, foot_of,
                                         len(self.feet), self.s.mj_substeps,
                                         self.s.mj_wrench == "mean")  # fmt: skip
        return True

    @classmethod
    def from_setup(cls, setup) -> MujocoEngine:
        return cls(setup.robot, setup.scenario, setup.q0_paper, setup.coulomb_friction)

    def supports(self, setup) -> str | None:
        return None

    def close(self) -> None:
        self._warnings.__exit__()

    def reset(self, q: np.ndarray, v: np.ndarray) -> None:
        """Only the scene's initial keyframe (built from the setup's q0) at rest is a valid
        start here; anything else is refused rather than silently ignored."""
        q_now, v_now = self.state()
        if np.abs(q_now - q).max() > 1e-9 or np.abs(v).max() > 0:
            raise ValueError("MujocoEngine starts from the scene's keyframe, at rest")

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return state(self.desc, self.data)

    def push(self, force: np.ndarray) -> None:
        """MuJoCo applies ``xfrc_applied`` at the body's centre of mass, world axes."""
        self.data.xfrc_applied[self.base_body, :3] = force

    def settle(self) -> dict[str, Any]:
        """Put the robot at rest on MuJoCo's soft floor: with every joint at its initial
        angle, the base height, roll and pitch at which the contacts alone carry it at rest
        (``mj_inverse`` at zero velocity and acceleration needs no force on the base's z,
        roll and pitch: Newton on those three, finite-difference Jacobian). Returns how far
        the base moved and what carries it."""
        if not self.s.mj_settle:
            return {}
        m, d = self.model, self.data
        d.qvel[:] = 0.0
        d.qfrc_applied[:] = 0.0
        base0 = d.qpos[:7].copy()
        x = np.array([-1e-6, 0.0, 0.0])  # start slightly pressed into the floor

        def residual(x: np.ndarray) -> np.ndarray:
            d.qpos[:7] = base0
            d.qpos[2] += x[0]
            dq = np.zeros(4)
            mujoco.mju_axisAngle2Quat(dq, np.array([1.0, 0.0, 0.0]), x[1])
            dq2 = np.zeros(4)
            mujoco.mju_axisAngle2Quat(dq2, np.array([0.0, 1.0, 0.0]), x[2])
            q = np.zeros(4)
            mujoco.mju_mulQuat(q, dq2, dq)
            out = np.zeros(4)
            mujoco.mju_mulQuat(out, q, base0[3:7])
            d.qpos[3:7] = out
            d.qvel[:] = 0.0
            d.qacc[:] = 0.0
            mujoco.mj_inverse(m, d)
            return d.qfrc_inverse[[2, 3, 4]].copy()

        tol = max(SETTLE_TOL, SETTLE_TOL_WEIGHT * self.robot.total_mass * 9.81)
        r = residual(x)
        for _ in range(SETTLE_ITERATIONS):
            if np.abs(r).max() < tol:
                break
            J = np.empty((3, 3))
            for i in range(3):
                e = np.zeros(3)
                e[i] = 1e-8
                J[:, i] = (residual(x + e) - r) / 1e-8
            x = x - np.linalg.solve(J, r)
            r = residual(x)
        if not np.abs(r).max() < tol:
            raise StepFailed(
                f"the robot does not come to rest on the floor (unbalanced base force "
                f"{r.tolist()} N, N m)"
            )
        pin_q = q_from_mj_qpos(self.desc, d.qpos)
        W, n_sole, _ = floor_wrenches(self.scene, d, list(self.feet), self._points(pin_q))
        d.qacc[:] = 0.0
        mujoco.mj_forward(m, d)
        return {
            "method": "static equilibrium of the rigid posture on the soft floor",
            "base_height_change_m": float(x[0]),
            "base_roll_pitch_change_rad": [float(x[1]), float(x[2])],
            "residual_force": float(np.abs(r).max()),
            "sole_contacts": n_sole,
            "vertical_force_n": float(W[:, 2].sum()),
        }

    def _points(self, q: np.ndarray) -> np.ndarray:
        robot = self.robot
        pin.framesForwardKinematics(robot.model, robot.data, q)
        return np.array(
            [robot.data.oMf[robot.feet[f].contact_frame].translation for f in self.feet]
        )

    def set_contacts(self, contacts: dyn.ContactSet) -> np.ndarray | None:
        self.contacts = contacts  # information only: MuJoCo finds its own contacts
        return None

    def step(self, tau: np.ndarray) -> StepOutput:
        m, d = self.model, self.data
        q, v = self.state()
        d.qfrc_applied[:] = to_mj_forces(self.desc, tau)
        if self._c is not None:
            return self._step_compiled(q, v)
        mujoco.mj_step(m, d)
        failure = _check(d, self._warnings.messages)
        if failure is not None:
            raise StepFailed(failure)
        W, n_sole, n_other = floor_wrenches(self.scene, d, list(self.feet), self._points(q))
        a = a_from_mj_qacc(self.desc, q, v, d.qacc)
        limits = _limits_active(self.scene, d, self.joint_of, self.robot.n_joints)
        if self.s.mj_wrench == "mean":  # the floor's impulse over the step, per second
            pts = self._points(q)
            for _ in range(self.s.mj_substeps - 1):
                mujoco.mj_step(m, d)
                W = W + floor_wrenches(self.scene, d, list(self.feet), pts)[0]
            W = W / self.s.mj_substeps
        else:
            for _ in range(self.s.mj_substeps - 1):
                mujoco.mj_step(m, d)
        return self._output(q, v, a, W, n_sole, n_other, limits)

    def _step_compiled(self, q: np.ndarray, v: np.ndarray) -> StepOutput:
        """:meth:`step`'s MuJoCo side in one C call (see :meth:`use_compiled_step`)."""
        c = self._c
        if c(self._points(q)) != 0:
            raise StepFailed(_check(self.data, self._warnings.messages) or "MuJoCo: failed")
        limits = np.zeros(self.robot.n_joints, dtype=bool)
        for jid in np.flatnonzero(c.limited):
            limits[self.joint_of[int(jid)]] = True
        a = a_from_mj_qacc(self.desc, q, v, c.qacc)
        n_sole, n_other = (int(x) for x in c.counts)
        return self._output(q, v, a, c.W.copy(), n_sole, n_other, limits)

    def _output(self, q, v, a, W, n_sole: int, n_other: int, limits) -> StepOutput:
        """The step's StepOutput: the contact errors against the schedule's placements, a
        fall where a part other than a sole touched the floor."""
        robot = self.robot
        self.max_sole_contacts = max(self.max_sole_contacts, n_sole)
        k = len(self.feet)
        ec, vc = np.full(6 * k, np.nan), np.full(6 * k, np.nan)
        if self.contacts is not None:
            ct = dyn.contact_terms(robot, q, v, self.contacts)
            for i, f in enumerate(self.contacts.feet):
                j = self.feet.index(f)
                ec[6 * j : 6 * j + 6] = ct.ec[6 * i : 6 * i + 6]
                vc[6 * j : 6 * j + 6] = ct.vc[6 * i : 6 * i + 6]
        halt = None
        if n_other:
            halt = ("fall", "a part other than a sole touches the floor (fell)")
        return StepOutput(a, W, ec, vc, limits, halt, {"sole_contacts": n_sole})

    def settings(self) -> dict[str, Any]:
        return settings(self.s, self.scene)

    def summary_items(self) -> dict[str, Any]:
        return {
            "mujoco": self.settings(),
            "sole_contacts_max": self.max_sole_contacts,
            "mujoco_substeps": "compiled" if self._c is not None else "python",
        }


def _check(d: mujoco.MjData, warnings: list[str]) -> str | None:
    """A failure message if MuJoCo's last step went wrong, else None."""
    bad = d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
    if bad or not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
        what = warnings[-1] if warnings else "the state became NaN/inf"
        return f"MuJoCo: {what}"
    return None
