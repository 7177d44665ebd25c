"""The compiled loop's setup: a :class:`stance.run.setup.Setup` and its law, as the plain
arrays of :class:`~stance.fast.setup.RunSetup` (handed to the library once), and what the
compiled loop covers (:func:`unsupported`).

Compiled: our engine (feet welded by the contact schedule, touch-down impacts, joints held
at the robot file's limits as :mod:`stance.joint_limits` holds them), torque actuation or
the servos on goals made ahead (:mod:`stance.fast.servo_plan`), the
paper's law (eq. 12), the inverse-dynamics law (with the plan's load shares and the damping
feedforward) and the QP law (its settings as :class:`~stance.fast.setup.QPSetup`,
:func:`make_qp_setup`; its joint reference its own solve integrated, one QP a tick), any plan made of eq. (5)
profiles (time-shifted, per axis) for the torso and for each foot, any contact schedule,
legs of six joints; under the QP law, a walk's world references (``Plan.references``: the
controller's foot references, the QP's CoM and world swing-foot tasks), sampled where the
law runs (:mod:`stance.fast.walk`), and its plan's servo feedforward.
A push on the torso (``[push]``) is applied as the Python engine applies it. Not compiled
here: world references under another law, MuJoCo (its own loop: :mod:`stance.fast.
mujoco_loop`), a law whose controller respects joint limits, a load share other than the
plan's.
"""

from __future__ import annotations

import numpy as np

from stance import dynamics as dyn
from stance.fast import _abi
from stance.fast._abi import KINDS, LAWS, OBJECTIVES, UnsupportedError, _se3_rows
from stance.fast.setup import QPSetup, RunSetup
from stance.fast.walk import reference_tables
from stance.zmp import sole_corners_world

SUPPORTED = {"engine": ("stance",), "actuation": ("torque", "servo")}


def unsupported(setup) -> str | None:
    """Why the compiled loop cannot run this setup (one line), None when it can."""
    s = setup.scenario
    if s.law not in LAWS:
        return f"law {s.law!r} is not compiled; valid: {', '.join(LAWS)} (use the Python path)"
    for name, valid in SUPPORTED.items():
        value = getattr(s, name)
        if value not in valid:
            return (
                f"{name} {value!r} is not compiled; valid: {', '.join(valid)} (use the Python path)"
            )
    return _plan_unsupported(setup)


def law_unsupported(setup) -> str | None:
    """Why the compiled law alone (:class:`stance.fast.law.CompiledLaw`, in another engine's
    step-by-step loop) cannot run this setup's law (one line), None when it can."""
    s = setup.scenario
    if s.law not in LAWS:
        return f"law {s.law!r} is not compiled; valid: {', '.join(LAWS)} (use the Python path)"
    return _plan_unsupported(setup)


def _plan_unsupported(setup) -> str | None:
    s = setup.scenario
    if setup.plan.references is not None and s.law != "qp":
        return f"a plan with world references (a walk's) under law {s.law!r} is not compiled"
    trajectories = [setup.plan.torso, *setup.plan.feet.values()]
    for p in (p for tr in trajectories for p in tr.profiles):
        if p.kind not in KINDS:
            return f"profile kind {p.kind!r} is not compiled; valid: {', '.join(KINDS)}"
    for f in setup.feet:
        if len(setup.robot.feet[f].leg_v) != 6:
            return f"foot {f!r} has {len(setup.robot.feet[f].leg_v)} leg joints; valid: 6"
    return None


def schedule_steps(setup) -> tuple[int, np.ndarray, np.ndarray]:
    """The contact schedule on the loop's grid: the phase at t = 0, and the steps where the
    phase changes with the phase from there (ContactSchedule.index_at at t = k dt, as the
    loop asks it)."""
    s, phases = setup.scenario, setup.plan.schedule.phases
    t = np.arange(int(round(s.duration / s.dt)) + 1) * s.dt
    idx = np.zeros(len(t), dtype=int)
    for j, p in enumerate(phases):
        idx[t >= p.t_start - 1e-9 * s.dt] = j
    steps = np.flatnonzero(idx != np.concatenate([[0], idx[:-1]]))
    return int(idx[0]), steps, idx[steps]


def _law_arrays(setup, law, k: int) -> dict:
    """The law's part of the RunSetup (PaperLaw or InverseDynamicsLaw)."""
    n = setup.robot.n_joints
    out = {
        "law": LAWS[law.name],
        "hhat": np.asarray(getattr(law, "Hhat", np.zeros(n))),
        "base_weight": float(getattr(law, "base_weight", 1.0)),
        "damping_step": float(getattr(law, "damping_step", 0.0)),
        "use_load": 0,
        "load_start": np.zeros(k + 1, dtype=int),
        "load_t": np.zeros(0),
        "load_share": np.zeros(0),
    }
    share = getattr(law, "load_share", None)
    if share is None:
        return out
    if share != setup.plan.load_share:
        raise UnsupportedError("compiled step: a load share other than the plan's")
    points = [setup.plan.load.get(f, ()) for f in setup.feet]
    out["use_load"] = 1
    out["load_start"] = np.cumsum([0, *[len(p) for p in points]])
    out["load_t"] = np.array([t for p in points for t, _ in p], dtype=float)
    out["load_share"] = np.array([a for p in points for _, a in p], dtype=float)
    return out


def _profiles(ctrl, feet: tuple[str, ...]) -> dict:
    """The torso's and each foot's eq. (5) profiles (the controller's trajectories)."""
    owned = [(0, p) for p in ctrl.trajectory.profiles]
    for i, f in enumerate(feet):
        own = ctrl.foot_trajectories.get(f)
        owned += [(1 + i, p) for p in (own.profiles if own is not None else ())]
    return {
        "profile_owner": np.array([o for o, _ in owned], dtype=int),
        "profile_kind": np.array([KINDS[p.kind] for _, p in owned], dtype=int),
        "profile_axis": np.array([p.axis for _, p in owned], dtype=int),
        "profile_d": np.array([p.d for _, p in owned], dtype=float),
        "profile_tf": np.array([p.t_f for _, p in owned], dtype=float),
        "profile_t0": np.array([p.t0 for _, p in owned], dtype=float),
        "foot_moves": np.array([f in ctrl.foot_trajectories for f in feet], dtype=int),
    }


def make_run_setup(setup, law, reference, law_only: bool = False) -> RunSetup:
    """The RunSetup of a setup, its law (PaperLaw or InverseDynamicsLaw) and its joint
    reference's controller (transfer 'realized', with its limit step); ``law_only``: for
    the law alone in another engine's loop (:func:`law_unsupported`)."""
    reason = law_unsupported(setup) if law_only else unsupported(setup)
    if reason is not None:
        raise UnsupportedError(f"compiled step: {reason}")
    s, robot, q0 = setup.scenario, setup.robot, setup.q0
    ctrl = law.controller
    feet = tuple(setup.feet)
    if getattr(ctrl, "limit_dt", None) is not None:
        raise UnsupportedError("compiled step: the law's controller has joint limits")
    refs = setup.plan.references
    if getattr(ctrl, "references", None) is not refs or (refs is not None and law.name != "qp"):
        raise UnsupportedError("compiled step: the law's controller follows other references")
    if (
        reference.trajectory != ctrl.trajectory
        or reference.foot_trajectories != ctrl.foot_trajectories
        or getattr(reference, "references", None) is not refs
    ):
        raise UnsupportedError("compiled step: the joint reference follows another plan")
    geoms = [setup.geoms[f] for f in feet]
    initial, steps, phase_of = schedule_steps(setup)
    phases = setup.plan.schedule.phases
    limit_dt = reference.limit_dt
    corners0 = sole_corners_world(robot, q0)
    placed = dyn.ContactSet.from_state(robot, q0, feet, floor_z=s.floor_z)
    bg, gains = setup.baumgarte, setup.gains
    walk: dict = {}
    if refs is not None:
        walk = reference_tables(setup, initial, steps, phase_of)
    return RunSetup(
        feet=feet,
        target=np.array([_se3_rows(T) for T in placed.targets]),
        bg_kp=np.asarray(bg.kp),
        bg_kd=np.asarray(bg.kd),
        dt=s.dt,
        control_dt=s.control_dt,
        n_steps=int(round(s.duration / s.dt)),
        every=int(round(s.control_dt / s.dt)),
        ctrl_order=np.array([feet.index(f) for f in ctrl.feet]),
        x0=np.array([ctrl.x0[f] for f in feet]),
        kp=gains.kp,
        kd=gains.kd,
        arm_kp=gains.arm_kp,
        arm_kd=gains.arm_kd,
        dls_threshold=gains.dls_threshold,
        dls_max_damping=gains.dls_max_damping,
        other_joints=np.asarray(ctrl.other_joints),
        **_law_arrays(setup, law, len(feet)),
        **_profiles(ctrl, feet),
        phase_active=np.array([[f in p.contacts for f in feet] for p in phases], dtype=int),
        initial_phase=initial,
        switch_step=steps,
        switch_phase=phase_of,
        floor_z=s.floor_z,
        hip_joint=np.array([g.hip_id for g in geoms]),
        ankle_joint=np.array([g.ankle_id for g in geoms]),
        torso_start=q0[:3].copy(),
        max_contact_error=s.max_contact_error,
        sole_joint=np.array([robot.feet[f].joint for f in feet]),
        sole_corners=np.array([robot.description.foot(f).sole_corners() for f in feet]),
        corners0=np.array([corners0[f][:, :2] for f in feet]),
        lower=robot.lower,
        upper=robot.upper,
        limit_dt=0.0 if limit_dt is None else float(limit_dt),
        other_q0=np.asarray(ctrl.other_q0, dtype=float),
        joint_limits=int(s.joint_limits),
        **walk,
        **push_steps(s),
    )


def push_steps(s) -> dict:
    """The push of ``[push]`` as the loop applies it: ``push_force`` [N] during the steps
    ``push_start`` .. ``push_end - 1``, those k where ``push_time <= k dt < push_time +
    push_duration`` (stance.run.loop's test); {} for none."""
    N = int(round(s.duration / s.dt)) + 1
    if not any(s.push_impulse):
        return {}
    t = np.arange(N) * s.dt
    on = np.flatnonzero((s.push_time <= t) & (t < s.push_time + s.push_duration - 1e-12))
    if on.size == 0:
        return {}
    force = np.asarray(s.push_impulse, dtype=float) / s.push_duration
    return {"push_force": force, "push_start": int(on[0]), "push_end": int(on[-1]) + 1}


def make_qp_setup(setup, law) -> QPSetup:
    """The QPSetup of a setup's QP law (:class:`stance.control.qp.QPLaw`)."""
    if getattr(law, "references", None) is not setup.plan.references:
        raise UnsupportedError("compiled step: the QP law follows another plan's references")
    st, w, robot = law.settings, law.settings.weights, setup.robot
    if st.objective not in OBJECTIVES:
        raise UnsupportedError(f"compiled step: QP objective {st.objective!r}")
    feet = tuple(setup.feet)
    sole = []
    for f in feet:
        frame = robot.model.frames[robot.feet[f].sole_frame]
        if frame.parentJoint != robot.feet[f].joint:
            raise UnsupportedError(f"compiled step: foot {f!r}: its sole is on another joint")
        sole.append(_se3_rows(frame.placement))
    geoms = list(law.geoms.values())
    return QPSetup(
        objective=OBJECTIVES[st.objective],
        w_torso_horizontal=w.torso_horizontal,
        w_torso_height=w.torso_height,
        w_torso_orientation=w.torso_orientation,
        w_swing_foot=w.swing_foot,
        w_com=w.com,
        w_arms=w.arms,
        w_posture=w.posture,
        w_internal_forces=w.internal_forces,
        period=st.period,
        friction=st.friction,
        weight=st.weight,
        torque_limits=np.asarray(st.torque_limits, dtype=float),
        velocity_limits=np.asarray(st.velocity_limits, dtype=float),
        damping_step=st.damping_step,
        emf=np.zeros(robot.n_joints) if st.emf is None else np.asarray(st.emf, dtype=float),
        min_normal_force=st.min_normal_force,
        cop_margin=st.cop_margin,
        limit_deceleration=st.limit_deceleration,
        reach_margin=st.reach_margin,
        reach_deceleration=st.reach_deceleration,
        posture_kp=st.posture_kp,
        posture_kd=st.posture_kd,
        eps=st.eps,
        max_iter=st.max_iter,
        rho=st.rho,
        mu_eq=st.mu_eq,
        q_posture=np.asarray(law.q_posture, dtype=float),
        sole_size=np.array([robot.description.foot(f).sole_size for f in feet], dtype=float),
        sole_placement=np.array(sole),
        reach_hip=np.array([g.hip_id for g in geoms], dtype=int),
        reach_ankle=np.array([g.ankle_id for g in geoms], dtype=int),
        reach=np.array([g.reach for g in geoms], dtype=float),
    )


def failure(
    status: int, t: float, value: float, max_contact_error: float
) -> tuple[str, str] | None:
    """(event kind, message) of how the compiled run stopped at t [s], None if it completed."""
    if status == _abi.NONFINITE_STATE:
        return "divergence", f"t = {t:.4f} s: the state became NaN/inf"
    if status == _abi.H_NOT_PD:
        return "divergence", (
            f"t = {t:.4f} s: dynamics: the mass matrix H is not positive definite (NaN state "
            "or invalid inertias)"
        )
    if status == _abi.NONFINITE_ACC:
        return "divergence", f"t = {t:.4f} s: accelerations NaN/inf (KKT singular?)"
    if status == _abi.CONTACT_ERROR:
        return "divergence", (
            f"t = {t:.4f} s: constraint error {value:.4g} exceeds max_contact_error "
            f"{max_contact_error}"
        )
    return None
