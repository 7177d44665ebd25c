"""The speed benchmark of issue 7: our step against MuJoCo's and Pinocchio's, in one run.

On the paper's scenario and the same Bioloid (the robot file, exported to MJCF for
MuJoCo), medians per step of:

(a) ``ours_step_us``: our full closed-loop step (controller + dynamics + ZMP + logging +
    the joint reference), the compiled loop when it is built, else the Python one (per
    step of a whole run; for Python, the difference of two run lengths, so that the
    setup is not counted); ``ours_id_step_us`` the same under the inverse-dynamics law
    (compiled only), and ``ours_lift_step_us`` the whole lift-foot scenario (inverse
    dynamics, a contact schedule with a lift-off and a touch-down), per step;
(b) ``ours_dynamics_us``: our dynamics alone (eq. 1-4 and the semi-implicit step) from
    the states of a logged run;
(c) ``mujoco_step_us``: ``mujoco.mj_step`` called from Python on the exported scene
    (sole boxes in contact with the floor, joint torques held at the law's initial ones);
(d) ``pinocchio_constraint_us``: ``pinocchio.constraintDynamics`` (two CONTACT_6D
    constraints, Baumgarte) called from Python on the same states;

and ``ratio_vs_mujoco`` = a / c, ``ratio_dynamics_vs_pinocchio`` = b / d,
``ratio_id_vs_mujoco`` and ``ratio_lift_vs_mujoco`` likewise against (c), and
``ratio_qp_law_vs_mujoco``: the QP law a control tick (compiled: cpp/qp.hpp on proxsuite's
C++ solver, all ticks in one call) on 100 states of the paper's run under the QP law
against (c), beside issue 26's goal of 3 x (issue 12's was 10; ``qp_law_goal_ratio``,
``qp_law_goal_met``);
``ratio_python_qp_law_vs_mujoco`` the Python law (stance.control.qp, proxsuite's Python
binding) on the same states, and ``ratio_qp_step_vs_mujoco`` the whole compiled closed-loop
step under the QP law (one QP a tick: the law's, whose solve is the joint reference). All are
measured in interleaved rounds; each ratio is the median of the per-round ratios, so a
machine that gets busier during the run does not favour one side. Extras: both
implementations when both exist, MuJoCo's own C loop (``mj_step(m, d, nstep)``), our
dynamics called once per step from Python, and the cold-start wall time of
``stance simulate`` (a fresh interpreter: import, run, figures).

Numerical agreement is part of every run: the compiled loop against the Python loop
(:func:`stance.sim.simulate`), under the three laws, and the compiled step against
:func:`stance.integrator.step`.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stance import integrator, sim
from stance.engines.compiled import CompiledEngine
from stance.fast import library as fast
from stance.fast._lib import CompiledModel
from stance.model.build import RobotModel
from stance.run.setup import make_controller, make_law, make_setup
from stance.scenario import Scenario, load_scenario

AGREE_TOL = 1e-10  # the bar for the optimised step against the straightforward one
COMPARED = ("q", "v", "tau", "wrenches", "zmp", "zmp_centroidal", "joint_ref", "sigma_min")


@dataclass(frozen=True)
class Plan:
    rounds: int  # interleaved measurement rounds
    duration: float  # [s] simulated per compiled round
    python_duration: float  # [s] simulated per Python round
    agree_duration: float  # [s] of the run compared with the Python loop
    cold_start: bool


FULL = Plan(rounds=9, duration=1.0, python_duration=0.2, agree_duration=1.0, cold_start=True)
SHORT = Plan(rounds=3, duration=0.1, python_duration=0.02, agree_duration=0.05, cold_start=False)


def bench_scenario() -> Scenario:
    """The paper's scenario as the benchmarks have timed it since issue 7: without joint
    limits in the dynamics (the paper's law reaches none in our engine)."""
    return load_scenario().with_overrides(joint_limits=False)


def compiled_model(s: Scenario, robot: RobotModel | None = None) -> CompiledModel:
    """The compiled model of scenario ``s`` on ``robot``."""
    setup = make_setup(s, robot)
    ref = make_controller(setup, "realized", limit_dt=s.control_dt)
    return CompiledEngine(setup, make_law(setup), ref).model()


def _contacts(robot: RobotModel, s: Scenario):
    """(q0, the initial ContactSet, the Baumgarte gains) of a scenario."""
    setup = make_setup(s, robot)
    return setup.q0, setup.initial_contacts(), setup.baumgarte


def _per_step(fn: Callable[[], Any], steps: int) -> float:
    """Wall time of fn() divided by steps [us]."""
    t0 = time.perf_counter()
    fn()
    return (time.perf_counter() - t0) / steps * 1e6


def _median(xs: list[float]) -> float | None:
    return float(np.median(xs)) if xs else None


def machine() -> dict[str, Any]:
    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import mujoco
    import pinocchio as pin

    from stance.fast import build

    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "pinocchio": pin.__version__,
        "mujoco": mujoco.__version__,
        "compiled_flags": " ".join(f for f in build.flags() if not f.startswith("-DBOOST"))
        if fast.available()
        else None,
    }


# ------------------------------------------------------------------------- the contenders


def mujoco_scene(robot: RobotModel, s: Scenario, tau0: np.ndarray):
    """The exported MJCF scene at the scenario's posture (``initial.q``, or the robot's own
    where the scenario has none for it), joint torques held at tau0."""
    import mujoco

    from stance.model.export import to_mjcf

    setup = make_setup(s, robot)
    q0 = np.array(s.q0) if setup.posture == "initial.q" else setup.q0_paper
    m = mujoco.MjModel.from_xml_string(
        to_mjcf(robot.description, scene=True, floor_z=s.floor_z, q0_paper=q0)
    )
    m.opt.timestep = s.dt
    d = mujoco.MjData(m)

    def reset() -> None:
        mujoco.mj_resetDataKeyframe(m, d, 0)
        d.ctrl[:] = tau0[6:]
        mujoco.mj_forward(m, d)

    reset()
    return m, d, reset


def pinocchio_contact(robot: RobotModel, s: Scenario):
    """Pinocchio's constraintDynamics on the scenario's two welded feet: f(q, v, tau) -> a.

    Pinocchio has one Baumgarte pair for all six axes: the paper's (100, 20) on all
    (no per-axis mask), its viscous friction moved into tau as in the tests.
    """
    import pinocchio as pin

    q0, contacts, _ = _contacts(robot, s)
    model = robot.model
    data = model.createData()
    cms = []
    for name, T in zip(contacts.feet, contacts.targets, strict=True):
        fr = model.frames[robot.feet[name].contact_frame]
        cm = pin.RigidConstraintModel(
            pin.ContactType.CONTACT_6D,
            model,
            fr.parentJoint,
            fr.placement,
            0,
            T,
            pin.LOCAL_WORLD_ALIGNED,
        )
        cm.m_baumgarte_parameters.Kp = s.contact_kp
        cm.m_baumgarte_parameters.Kd = s.contact_kd
        cms.append(cm)
    cms_v = pin.StdVec_RigidConstraintModel(cms)
    cds = pin.StdVec_RigidConstraintData([cm.createData() for cm in cms])
    pin.initConstraintDynamics(model, data, cms_v, cds)
    settings = pin.ProximalSettings(1e-14, 0.0, 1)
    D = np.concatenate([np.zeros(6), robot.damping])

    def solve(q, v, tau):
        return pin.constraintDynamics(model, data, q, v, tau - D * v, cms_v, cds, settings)

    return solve


# ------------------------------------------------------------------------- agreement


def agreement(robot: RobotModel, s: Scenario, duration: float) -> dict[str, Any]:
    """Max |compiled - Python| over the logged arrays of a run and over single steps."""
    sc = s.with_overrides(duration=duration)
    ref = sim.simulate(sc, robot, step="python")
    out = sim.simulate(sc, robot, step="compiled")
    diffs = {}
    for key in COMPARED:
        a, b = ref.log[key], out.log[key]
        diffs[key] = float(np.max(np.abs(a - b))) if a.shape == b.shape else float("inf")
    cm = compiled_model(sc, robot)
    _, contacts, bg = _contacts(robot, sc)
    L = ref.log
    idx = np.linspace(0, len(L) - 1, min(len(L), 20)).astype(int)
    st, qn, vn = cm.replay(L["q"][idx], L["v"][idx], L["tau"][idx])
    step_diff = 0.0 if st == 0 else float("inf")
    for j, i in enumerate(idx):
        r = integrator.step(robot, L["q"][i], L["v"][i], L["tau"][i], contacts, bg, sc.dt)
        step_diff = max(step_diff, float(np.abs(r.q_next - qn[j]).max()))
        step_diff = max(step_diff, float(np.abs(r.v_next - vn[j]).max()))
    events_equal = ref.summary["events"] == out.summary["events"]
    worst = max([*diffs.values(), step_diff])
    return {
        "agree": bool(worst <= AGREE_TOL and events_equal),
        "max_abs_diff": worst,
        "max_abs_diff_by_array": diffs,
        "step_max_abs_diff": step_diff,
        "events_equal": events_equal,
        "duration_s": duration,
        "tolerance": AGREE_TOL,
    }


# --------------------------------------------------------------------------- the rounds


def compiled_reason(robot: RobotModel, s: Scenario) -> str | None:
    """Why the compiled step cannot time this robot on this scenario (one line), or None."""
    reason = fast.unavailable_reason()
    if reason is None:
        reason = CompiledEngine.supports(make_setup(s, robot))
    return reason


def _rounds(robot: RobotModel, s: Scenario, plan: Plan) -> dict[str, list[float]]:
    import mujoco

    compiled = compiled_reason(robot, s) is None
    sc = s.with_overrides(duration=plan.duration)
    s_id = sc.with_overrides(law="inverse-dynamics")
    s_lift = load_scenario("lift-foot").with_overrides(joint_limits=False)
    sp = s.with_overrides(duration=plan.python_duration)
    sp0 = s.with_overrides(duration=plan.python_duration / 5)  # its setup, subtracted
    cm = compiled_model(sc, robot) if compiled else None
    log = sim.simulate(sc, robot, step="compiled" if compiled else "python").log
    Q, V, T = log["q"], log["v"], log["tau"]
    n = len(Q)
    m, d, reset = mujoco_scene(robot, s, T[0])
    constraint = pinocchio_contact(robot, s)
    q0, contacts, bg = _contacts(robot, s)
    n_py = min(n, int(round(plan.python_duration / s.dt)) + 1)
    call = cm.stepper(Q[n // 2], V[n // 2], T[n // 2]) if cm is not None else None
    R: dict[str, list[float]] = {k: [] for k in _KEYS}

    def mj_loop() -> None:
        for _ in range(n):
            mujoco.mj_step(m, d)

    def pin_loop() -> None:
        for i in range(n):
            constraint(Q[i], V[i], T[i])

    def py_dyn() -> None:
        for i in range(n_py):
            integrator.step(robot, Q[i], V[i], T[i], contacts, bg, s.dt)

    s_qp = sc.with_overrides(law="qp")  # the QP law at states of its own run
    qp_log = sim.simulate(s_qp, robot, step="compiled" if compiled else "python").log
    qp_rows = np.linspace(0, len(qp_log) - 1, min(len(qp_log), 100)).astype(int)
    Tq, Qq, Vq = qp_log["t"][qp_rows], qp_log["q"][qp_rows], qp_log["v"][qp_rows]
    qp_law = make_law(make_setup(s_qp, robot))  # Python (proxsuite's binding)

    def qp_loop() -> None:
        for t, q, v in zip(Tq, Qq, Vq, strict=True):
            qp_law(float(t), q, v, contacts)

    compiled_fns: dict[str, tuple[Callable[[], Any], int]] = {}
    if cm is not None and call is not None:
        c, step = cm, call
        c_id, q0_id = compiled_model(s_id, robot), make_setup(s_id, robot).q0
        c_lift, q0_lift = compiled_model(s_lift, robot), make_setup(s_lift, robot).q0
        n_lift = c_lift.setup.n_steps + 1
        c_qp, c_qp_loop = compiled_model(s_qp, robot), compiled_model(s_qp, robot)
        q0_qp = make_setup(s_qp, robot).q0
        compiled_fns = {
            "compiled_qp_law": (lambda: c_qp.qp_replay(Tq, Qq, Vq), len(qp_rows)),
            "compiled_qp_step": (lambda: c_qp_loop.run(q0_qp), n),
            "compiled_step": (lambda: c.run(q0), n),
            "compiled_id_step": (lambda: c_id.run(q0_id), n),
            "compiled_lift_step": (lambda: c_lift.run(q0_lift), n_lift),
            "compiled_dynamics": (lambda: c.replay(Q, V, T), n),
            "compiled_call": (lambda: [step() for _ in range(n)], n),
        }
    for _ in range(plan.rounds):
        for key, (fn, steps) in compiled_fns.items():
            R[key].append(_per_step(fn, steps))
        t_long = _per_step(lambda: sim.simulate(sp, robot, step="python"), 1)
        t_short = _per_step(lambda: sim.simulate(sp0, robot, step="python"), 1)
        n0 = int(round(sp0.duration / s.dt)) + 1
        R["python_step"].append((t_long - t_short) / (n_py - n0))
        R["python_dynamics"].append(_per_step(py_dyn, n_py))
        reset()
        R["mujoco_step"].append(_per_step(mj_loop, n))
        reset()
        R["mujoco_nstep"].append(_per_step(lambda: mujoco.mj_step(m, d, nstep=n), n))
        R["pinocchio_constraint"].append(_per_step(pin_loop, n))
        R["python_qp_law"].append(_per_step(qp_loop, len(qp_rows)))
    R["mujoco_contacts"] = [float(d.ncon)]
    return R


_KEYS = (
    "compiled_step",
    "compiled_id_step",
    "compiled_lift_step",
    "compiled_dynamics",
    "compiled_call",
    "compiled_qp_law",
    "compiled_qp_step",
    "python_step",
    "python_dynamics",
    "mujoco_step",
    "mujoco_nstep",
    "pinocchio_constraint",
    "python_qp_law",
)


QP_GOAL = 3.0  # issue 26's goal for the QP law a tick, x mj_step (issue 12's was 10)


def _ratio(R: dict[str, list[float]], a: str, b: str) -> float | None:
    if not R[a] or not R[b]:
        return None
    return float(np.median(np.array(R[a]) / np.array(R[b])))


def _at_most(ratio: float | None, goal: float) -> bool | None:
    return None if ratio is None else bool(ratio <= goal)


def cold_start() -> dict[str, float | None]:
    """Wall time [s] of ``stance simulate`` in a fresh interpreter, with and without
    figures, on the Python loop and (when built) the compiled one, of the bench's scenario
    (:func:`bench_scenario`, written to a file); None for a run that failed."""
    from stance import scenarios

    text = (Path(scenarios.__file__).parent / "paper.toml").read_text()
    if "joint_limits = true" not in text:
        raise RuntimeError("paper.toml: no 'joint_limits = true' to switch off for the bench")
    out: dict[str, float | None] = {}
    runs = {"python": ["-m", "stance.cli", "simulate"]}
    if fast.available():
        runs["compiled"] = ["-m", "stance.fast", "simulate"]
    with tempfile.TemporaryDirectory() as tmp:
        scenario = Path(tmp) / "bench.toml"
        scenario.write_text(text.replace("joint_limits = true", "joint_limits = false"))
        for name, cmd in runs.items():
            for figs in (True, False):
                args = [sys.executable, *cmd, str(scenario), "--quiet"]
                args += ["--out", os.path.join(tmp, f"{name}-{figs}")]
                if not figs:
                    args.append("--no-figures")
                t0 = time.perf_counter()
                done = subprocess.run(args, check=False, capture_output=True)
                wall = round(time.perf_counter() - t0, 3)
                out[f"{name}{'' if figs else '_no_figures'}_s"] = (
                    wall if done.returncode == 0 else None
                )
    return out


def run(
    short: bool = False, robot: RobotModel | None = None, robot_file: str | None = None
) -> dict[str, Any]:
    """The whole benchmark: the JSON of ``stance bench`` (``robot_file``: another robot than
    the Bioloid, on the paper's scenario from the robot's own posture)."""
    plan = SHORT if short else FULL
    robot = robot or RobotModel.load(robot_file)
    s = bench_scenario()
    if robot_file is not None:
        s = s.with_overrides(robot=str(robot_file))
    R = _rounds(robot, s, plan)
    compiled = bool(R["compiled_step"])
    step_key = "compiled_step" if compiled else "python_step"
    dyn_key = "compiled_dynamics" if compiled else "python_dynamics"
    res: dict[str, Any] = {
        "ours_step_us": _median(R[step_key]),
        "ours_dynamics_us": _median(R[dyn_key]),
        "mujoco_step_us": _median(R["mujoco_step"]),
        "pinocchio_constraint_us": _median(R["pinocchio_constraint"]),
        "ratio_vs_mujoco": _ratio(R, step_key, "mujoco_step"),
        "ratio_dynamics_vs_pinocchio": _ratio(R, dyn_key, "pinocchio_constraint"),
        "ours_id_step_us": _median(R["compiled_id_step"]),
        "ratio_id_vs_mujoco": _ratio(R, "compiled_id_step", "mujoco_step"),
        "ours_lift_step_us": _median(R["compiled_lift_step"]),
        "qp_law_us": _median(R["compiled_qp_law"]),
        "ratio_qp_law_vs_mujoco": _ratio(R, "compiled_qp_law", "mujoco_step"),
        "qp_law_goal_ratio": QP_GOAL,
        "qp_law_goal_met": _at_most(_ratio(R, "compiled_qp_law", "mujoco_step"), QP_GOAL),
        "python_qp_law_us": _median(R["python_qp_law"]),
        "ratio_python_qp_law_vs_mujoco": _ratio(R, "python_qp_law", "mujoco_step"),
        "ours_qp_step_us": _median(R["compiled_qp_step"]),
        "ratio_qp_step_vs_mujoco": _ratio(R, "compiled_qp_step", "mujoco_step"),
        "ratio_lift_vs_mujoco": _ratio(R, "compiled_lift_step", "mujoco_step"),
        "engine": "compiled" if compiled else "python",
        "compiled_unavailable": compiled_reason(robot, s),
        "robot": robot.name,
        "dof": robot.nv,
        "python_step_us": _median(R["python_step"]),
        "python_dynamics_us": _median(R["python_dynamics"]),
        "compiled_dynamics_per_python_call_us": _median(R["compiled_call"]),
        "mujoco_nstep_us": _median(R["mujoco_nstep"]),
        "ratio_vs_mujoco_nstep": _ratio(R, step_key, "mujoco_nstep"),
        "ratio_python_vs_mujoco": _ratio(R, "python_step", "mujoco_step"),
        "ratio_dynamics_call_vs_pinocchio": _ratio(R, "compiled_call", "pinocchio_constraint"),
        "mujoco_contacts": int(R["mujoco_contacts"][0]),
        "rounds_us": {key: list(R[key]) for key in _KEYS},
        "rounds": plan.rounds,
        "short": short,
        "machine": machine(),
    }
    if compiled:
        res["agreement"] = agreement(robot, s, plan.agree_duration)
        s_id = s.with_overrides(law="inverse-dynamics")
        res["agreement_id"] = agreement(robot, s_id, plan.agree_duration)
        res["agreement_qp"] = agreement(robot, s.with_overrides(law="qp"), plan.agree_duration)
    if plan.cold_start and robot_file is None:
        res["cold_start"] = cold_start()
    return res


def profile(robot: RobotModel | None = None, row: int = 500) -> dict[str, float]:
    """The compiled step's pieces [us] at a state of the paper's run (sf_profile)."""
    import ctypes

    from stance.fast import _lib

    robot = robot or RobotModel.load()
    s = bench_scenario()
    cm = compiled_model(s, robot)
    A, _ = cm.run(make_setup(s, robot).q0)
    row = min(row, len(A["q"]) - 1)
    q, v, tau = (np.ascontiguousarray(A[k][row]) for k in ("q", "v", "tau"))
    out = np.zeros(len(PROFILE_NAMES))
    cm._lib.sf_profile(
        cm._h, _lib._pd(q), _lib._pd(v), _lib._pd(tau), ctypes.c_int(200), _lib._pd(out)
    )
    return {name: round(x / 1000, 3) for name, x in zip(PROFILE_NAMES, out, strict=True)}


PROFILE_NAMES = (
    "controller_command",
    "relative_kinematics",
    "damped_solve",
    "dynamics_solve",
    "dynamics_passes",
    "contact_terms",
    "factorise_H",
    "schur_solve",
    "integrate",
    "motion_wrench_com",
    "log_row",
    "bias_forces",
    "U_inverse",
    "schur_product",
    "schur_llt",
    "singularity_check",
)

__all__ = ["FULL", "SHORT", "Plan", "agreement", "cold_start", "profile", "run"]
