"""The setup of a run, as one typed object: everything the loop needs, made once.

:func:`make_setup` reads the scenario and the robot and makes: the simulated robot (the
AX-12A servo model adds its armature and back-EMF in servo actuation), the initial posture
q0 (:func:`initial_posture`, put on the contact manifold, see :func:`project_to_floor`), the
plan (torso and foot references, contact schedule), the Baumgarte and controller gains and
the legs' geometry. A robot file's sole friction, when it states one, replaces the
scenario's ``[mujoco] friction``.
:func:`make_law` and :func:`make_engine` build the law and the engine a setup names.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from stance import dynamics as dyn
from stance import servo
from stance.control.inverse_dynamics import InverseDynamicsLaw
from stance.control.law import Law
from stance.control.operational import Gains, OperationalSpaceController
from stance.control.paper import PaperLaw, home_posture
from stance.control.qp import QPLaw, QPSettings, QPWeights
from stance.errors import ScenarioError
from stance.legs import LegGeometry, leg_geometry
from stance.model.build import RobotModel, load_robot
from stance.model.description import default_robot_path
from stance.model.posture import robot_posture, standing_posture
from stance.plans import lift_foot, weight_shift
from stance.run.plan import Plan
from stance.scenario import Scenario, q0_array
from stance.setup_checks import check_feet, check_initial_posture
from stance.walk import plan as walk_plan
from stance.walk.scale import scaled_walk

PLANS = {"weight-shift": weight_shift.plan, "lift-foot": lift_foot.plan, "walk": walk_plan.plan}
PROJECTION_TOL = 1e-12  # [m | rad] residual of the projection onto the contact manifold
PROJECTION_MAX = 1e-3  # [rad | m] the projection may move no coordinate further than this


@dataclass(frozen=True, eq=False)
class Setup:
    """One run's constants (see the module docstring)."""

    scenario: Scenario
    robot: RobotModel  # the simulated model (servo actuation: with the servos' armature)
    q0: np.ndarray  # (nq,) Pinocchio q at t = 0, on the contact manifold
    feet: tuple[str, ...]  # every foot of the robot: the log's foot order
    plan: Plan
    baumgarte: dyn.BaumgarteGains
    gains: Gains
    geoms: dict[str, LegGeometry]
    joint_damping: np.ndarray  # (n,) the robot file's own D [N m s/rad]
    coulomb_friction: float  # [N m] the servos' gearbox friction (0 in torque actuation)
    torque_limits: np.ndarray  # (n,) [N m] what each joint's actuator gives (see actuator_limits)
    velocity_limits: np.ndarray  # (n,) [rad/s]
    projection: dict[str, Any] = field(default_factory=dict)  # what the projection changed
    posture: str = "initial.q"  # where q0 comes from (summary: initial_posture)

    def summary_items(self) -> dict[str, Any]:
        """What the setup adds to the summary: the initial posture, the robot's fixes."""
        return {"initial_posture": self.posture, "robot_notes": list(self.robot.notes)}

    @property
    def q0_paper(self) -> np.ndarray:
        """q0 in the paper's coordinates (rpy, position, joints)."""
        return self.robot.q_to_paper(self.q0)

    def initial_contacts(self) -> dyn.ContactSet:
        """The feet on the floor at t = 0, welded where they stand (on the floor plane)."""
        s = self.scenario
        feet = self.plan.schedule.active(0.0, s.dt)
        return dyn.ContactSet.from_state(self.robot, self.q0, feet, floor_z=s.floor_z)


def project_to_floor(
    robot: RobotModel, q: np.ndarray, feet: tuple[str, ...], floor_z: float
) -> tuple[np.ndarray, dict[str, Any]]:
    """The nearest posture (in the least-squares sense over all coordinates, Gauss-Newton)
    whose contact frames of ``feet`` lie on ``z = floor_z`` with zero roll and pitch: the
    constraint of eq. (2) holds exactly at t = 0. Returns (q, what changed)."""
    q = np.array(q, dtype=float)
    q_start = q.copy()
    zero = np.zeros(robot.nv)
    rows = np.concatenate([[6 * i + 2, 6 * i + 3, 6 * i + 4] for i in range(len(feet))])
    for _ in range(20):
        targets = dyn.ContactSet.from_state(robot, q, feet, floor_z=floor_z)
        ct = dyn.contact_terms(robot, q, zero, targets)
        r = ct.ec[rows]
        if np.abs(r).max() <= PROJECTION_TOL:
            break
        dv = -np.linalg.pinv(ct.Jc[rows]) @ r
        q = pin.integrate(robot.model, q, dv)
    dq = pin.difference(robot.model, q_start, q)
    info = {
        "max_joint_change_rad": float(np.abs(dq[6:]).max()) if robot.n_joints else 0.0,
        "base_change": [float(x) for x in dq[:6]],
        "residual": float(np.abs(r).max()),
    }
    worst = float(np.abs(dq).max())
    if worst > PROJECTION_MAX:
        raise ScenarioError(
            f"initial.q: putting the soles of {', '.join(feet)} flat on floor_z = {floor_z} m "
            f"moves the posture by {worst:.2e} (> {PROJECTION_MAX}); valid: a posture whose "
            "soles are on the floor (or set initial.project = false)"
        )
    return q, info


def _same_file(a: str, b: str) -> bool:
    try:
        return Path(a).resolve() == Path(b).resolve()
    except (OSError, ValueError):
        return a == b


def scenario_q_for(s: Scenario, robot: RobotModel) -> tuple[float, ...] | None:
    """``initial.q`` for ``robot``: as written on the scenario's own robot, mapped by joint
    name on a robot with the same joints, None on another robot."""
    own = s.initial_robot or str(default_robot_path())
    if _same_file(own, robot.description.source):
        return s.q0
    names = load_robot(own).joint_names
    if sorted(names) != sorted(robot.joint_names) or len(s.q0) != 6 + len(names):
        return None
    index = {n: 6 + i for i, n in enumerate(names)}
    return tuple(s.q0[:6]) + tuple(s.q0[index[n]] for n in robot.joint_names)


def initial_posture(s: Scenario, robot: RobotModel) -> tuple[Scenario, np.ndarray, str]:
    """The scenario (its posture as used), Pinocchio q0 (nq,) and what q0 is: ``initial.q``
    (see :func:`scenario_q_for`), the standing posture, or the robot file's posture
    (:func:`stance.model.posture.robot_posture`) when the scenario asks for it or gives no
    q for this robot. Checked by :func:`stance.setup_checks.check_initial_posture`."""
    if s.posture == "standing":
        q0 = standing_posture(robot, s.floor_z, s.crouch)
        check_initial_posture(robot, s, q0)
        return s, q0, f"standing (crouch {s.crouch:g})"
    q_paper = scenario_q_for(s, robot) if s.posture == "q" else None
    if q_paper is None:
        s = replace(s, posture="robot", q0=())
        check_feet(robot, s)
        q0, what = robot_posture(robot, s.floor_z)
        check_initial_posture(robot, s, q0)
        return s, q0, f"the robot's: {what}"
    s = replace(s, q0=q_paper)
    check_initial_posture(robot, s)  # two feet, reference_foot, q0 on the floor
    return s, robot.q_from_paper(q0_array(s)), "initial.q"


def make_setup(s: Scenario, robot: RobotModel | None = None) -> Setup:
    """The setup of scenario ``s`` on ``robot`` (default: the scenario's robot file)."""
    robot = robot or RobotModel.load(s.robot)
    damping = robot.damping.copy()
    tau_max, v_max, _ = servo.actuator_limits(robot)
    coulomb = 0.0
    bus = getattr(robot.description, "servo_bus", None)
    if s.servo_compliance_slope and bus is not None:  # this motion's servo setting
        slope = replace(bus, compliance_slope=s.servo_compliance_slope)
        desc: Any = robot.description  # a frozen dataclass of either source
        robot = RobotModel(replace(desc, servo_bus=slope))
    if s.actuation == "servo":
        coulomb = servo.params_of(robot.description).friction
        robot = servo.servo_robot(robot)
    if robot.description.friction is not None:
        s = replace(s, mj_friction=robot.description.friction)
    s, scaling = scaled_walk(s, robot)  # a walk written for another leg (stance.walk.scale)
    s, q0, posture = initial_posture(s, robot)
    if s.toward:
        s = weight_shift.toward(robot, q0, s)
    feet = tuple(robot.feet)
    plan = PLANS[s.motion](robot, q0, s)
    if scaling:
        plan.notes["gait_scaling"] = scaling
    projection: dict[str, Any] = {"applied": False}
    if s.project_initial:
        q0, info = project_to_floor(robot, q0, plan.schedule.active(0.0, s.dt), s.floor_z)
        projection = {"applied": True, **info}
    mask = np.array(s.position_mask, dtype=float)
    bg = dyn.BaumgarteGains(kp=s.contact_kp * mask, kd=s.contact_kd * np.ones(6))
    gains = Gains(s.kp, s.kd, s.arm_kp, s.arm_kd, s.dls_threshold, s.dls_max_damping)
    geoms = {f: leg_geometry(robot, f) for f in feet}
    return Setup(
        s,
        robot,
        q0,
        feet,
        plan,
        bg,
        gains,
        geoms,
        damping,
        coulomb,
        tau_max,
        v_max,
        projection,
        posture,
    )


def make_controller(setup: Setup, transfer: str, limit_dt: float | None = None):
    s = setup.scenario
    return OperationalSpaceController(
        setup.robot,
        setup.q0,
        setup.plan.torso,
        setup.gains,
        s.reference_foot,
        transfer,
        rpy_target=None if setup.posture == "initial.q" else "start",
        limit_dt=limit_dt,
        feet=setup.plan.feet,
        references=setup.plan.references,
    )


def damping_step(s: Scenario) -> float:
    """The step [s] over which the scenario's engine integrates joint friction implicitly
    (see :mod:`stance.control.inverse_dynamics`), 0 when the law should not compensate it."""
    if not s.damping_feedforward:
        return 0.0
    return s.dt / s.mj_substeps if s.engine == "mujoco" else s.dt


def make_law(setup: Setup) -> Law:
    """The scenario's law, with the paper's 'commanded' transfer between the feet."""
    s, robot = setup.scenario, setup.robot
    ctrl = make_controller(setup, "commanded")
    if s.law == "paper":
        return PaperLaw(robot, ctrl, home_posture(robot, setup.q0, s.home))
    share = setup.plan.load_share if setup.plan.load else None
    if s.law == "inverse-dynamics":
        return InverseDynamicsLaw(
            robot, ctrl, setup.baumgarte, load_share=share, damping_step=damping_step(s)
        )
    if s.law == "qp":
        weights = QPWeights(
            torso_horizontal=s.qp_torso_horizontal,
            torso_height=s.qp_torso_height,
            torso_orientation=s.qp_torso_orientation,
            swing_foot=s.qp_swing_foot,
            com=s.qp_com,
            arms=s.qp_arms,
            posture=s.qp_posture,
            internal_forces=s.qp_internal_forces,
        )
        torque_limits, emf = qp_torque_line(setup)
        settings = QPSettings(
            period=s.control_dt,
            friction=s.mj_friction,
            weight=robot.total_mass * 9.81,
            torque_limits=torque_limits,
            velocity_limits=qp_speed_limits(setup),
            damping_step=damping_step(s),
            emf=emf,
            objective=s.qp_objective,
            weights=weights,
            min_normal_force=s.qp_min_normal_force,
            cop_margin=s.qp_cop_margin,
            limit_deceleration=s.qp_limit_deceleration,
            reach_margin=s.qp_reach_margin,
            reach_deceleration=s.qp_reach_deceleration,
        )
        return QPLaw(
            robot,
            ctrl,
            setup.baumgarte,
            settings,
            setup.q0,
            setup.geoms,
            share,
            setup.plan.references,
        )
    raise ScenarioError(f"{s.source}: control.law: got {s.law!r}; no such law")


def servo_torque_line(setup: Setup) -> tuple[np.ndarray, np.ndarray] | None:
    """(``L tau_s`` (n,) [N m], ``K_emf`` (n,) [N m s/rad]) of the servos' torque-speed line
    (:mod:`stance.servo`: the drive gives at most ``L tau_s`` less the back-EMF torque
    ``K_emf qdot``, so ``|tau + K_emf qdot| <= L tau_s``) where the simulated model lacks the
    back-EMF: a robot with a ``[servo_bus]`` in torque actuation, ``K_emf`` of
    :func:`stance.servo.emf_damping` on the robot file's own joint damping. None otherwise:
    without a ``[servo_bus]``, and in servo actuation, whose model's joint damping already
    holds ``K_emf`` (:func:`stance.servo.servo_robot`): its torques already subtract it."""
    desc = setup.robot.description
    if getattr(desc, "servo_bus", None) is None or setup.scenario.actuation == "servo":
        return None
    params = servo.params_of(desc)
    emf = servo.emf_damping(params, setup.joint_damping)
    return np.full(setup.robot.n_joints, params.max_torque), emf


def qp_torque_line(setup: Setup) -> tuple[np.ndarray, np.ndarray | None]:
    """The QP's torque bounds (n,) [N m] and back-EMF ``K_emf`` (n,) [N m s/rad] or None:
    :func:`servo_torque_line` where there is one (the QP then bounds ``|tau + K_emf v'| <=
    L tau_s``, :class:`stance.control.qp.QPSettings` ``emf``), else the actuators' limits
    (:func:`stance.servo.actuator_limits`) alone: in servo actuation the model's torques
    already subtract the back-EMF, and it is not counted twice."""
    line = servo_torque_line(setup)
    return (setup.torque_limits, None) if line is None else line


def qp_speed_limits(setup: Setup) -> np.ndarray:
    """The QP's joint speed bounds (n,) [rad/s]: for a robot on servos, what ``robot play``
    allows under load less ``[qp] speed_margin`` (the rest is the feedforward's, which the
    goals add to the plan); else the actuators' limits (:func:`stance.servo.actuator_limits`)."""
    desc = setup.robot.description
    if getattr(desc, "servo_bus", None) is None:
        return setup.velocity_limits
    return servo.loaded_speed(desc) * (1.0 - setup.scenario.qp_speed_margin)


def make_reference(setup: Setup, sigma0: np.ndarray, contacts: dyn.ContactSet, law=None):
    """The joint reference of the setup's law: the paper's eq. (10) integrated (transfer
    'realized', joint limits held), or, for a law that plans whole-body accelerations
    (the QP law), its accelerations integrated: in torque actuation the solve of ``law``
    (the law the loop runs on the robot) at each tick
    (:class:`stance.run.reference.SolvedReference`: one QP a tick), in servo actuation its
    own plan, run ahead of the run (:class:`stance.run.reference.PlannedReference`; a QP of
    its own, in the library where the loop's law is, :class:`stance.fast.law.CompiledLaw`);
    for servos, with the compliance feedforward unless ``[control]
    servo_feedforward = false``."""
    from stance.run.reference import JointReference, PlannedReference, SolvedReference

    s = setup.scenario
    args = (setup.robot, None, setup.q0, s.control_dt, setup.feet, setup.geoms, sigma0)
    if s.law == "qp":
        params, emf = plan_feedforward(setup)
        if s.actuation != "servo":
            if law is None:
                raise ValueError("make_reference: torque actuation under the QP law needs its law")
            return SolvedReference(*args[:1], law, *args[2:], params, emf)
        plan = make_law(setup)
        twin = getattr(law, "twin", None)  # the loop's law is the library's: so is the plan's
        if twin is not None:
            plan = twin(plan)
        return PlannedReference(*args[:1], plan, *args[2:], contacts, s.floor_z, params, emf)
    kin = make_controller(setup, "realized", limit_dt=s.control_dt)
    return JointReference(args[0], kin, *args[2:])


def plan_feedforward(setup: Setup) -> tuple[Any, np.ndarray | None]:
    """(the servos' parameters, the back-EMF the law's model lacks (n,) or None) of the QP
    plan's feedforward (:class:`stance.run.reference.PlannedReference`,
    :class:`~stance.run.reference.SolvedReference`), (None, None) where
    the plan has none: servo actuation, or in torque actuation a walk (its file is for
    servos; the other QP scenarios' plan is written without it), on a robot file with a
    servo bus, unless ``[control] servo_feedforward = false``."""
    s, desc = setup.scenario, setup.robot.description
    servos = s.actuation == "servo" or setup.plan.kind == "walk"
    ff = servos and s.servo_feedforward and getattr(desc, "servo_bus", None) is not None
    if not ff:
        return None, None
    params = servo.params_of(desc)
    emf = None
    if s.actuation != "servo":  # the model has no back-EMF
        emf = servo.emf_damping(params, setup.joint_damping)
    return params, emf
