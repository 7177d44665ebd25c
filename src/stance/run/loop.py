"""The closed loop: one for every engine and law.

Per step ``dt`` of the log (``k = 0 .. N``, ``t = k dt``):

1. at a phase boundary of the contact schedule, the active contacts change: a foot that
   lifts off is released, a foot that touches down is welded where it is (on the floor
   plane, flat) and the engine applies its impact model; the support polygon becomes the
   new phase's;
2. at a controller tick (every ``control_dt``, and at every phase boundary), the law on
   ``(t, q, v)`` and the active contacts; its torques are held until the next tick
   (zero-order hold), or the servos track the joint reference (``--actuation servo``);
3. the engine steps; the recorder logs the row (state, engine output, command, reference);
4. at a controller tick, the joint reference advances (the kinematic integration of eq. 10;
   under the QP law in torque actuation the law's own solve of step 2 integrated,
   :class:`stance.run.reference.SolvedReference`: one QP a tick).

A step the engine cannot take ends the run before its row ("divergence"); a row the
engine flags (constraint error beyond ``max_contact_error``, a fall) ends it after its row.
Before t = 0 the engine may settle its contacts (``Engine.settle``). An engine that fuses
the whole loop (:data:`FUSED`: our engine's compiled loop, MuJoCo's in the library) fills
the same log instead; the events and the summary are then made from the log, the same way
for every engine.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stance import dynamics as dyn
from stance.control.law import Law
from stance.engines.base import Engine, FusedEngine, StepFailed
from stance.engines.compiled import CompiledEngine
from stance.engines.mujoco import MujocoEngine
from stance.engines.native import NativeEngine
from stance.errors import SimulationError
from stance.fast.mujoco_loop import FusedMujocoEngine
from stance.model.build import RobotModel
from stance.run.actuation import Actuation
from stance.run.events import Event, derive_events
from stance.run.goal_stream import servo_goals, solved_goals, tick_rows
from stance.run.progress import Progress
from stance.run.recorder import Recorder
from stance.run.reference import SolvedReference
from stance.run.setup import Setup, make_controller, make_law, make_reference, make_setup
from stance.run.summary import Summary, summarize
from stance.runlog import RunLog
from stance.scenario import Scenario

STEPS = ("auto", "compiled", "python")
ENGINES: dict[str, Any] = {"stance": NativeEngine, "mujoco": MujocoEngine}
# the engine that runs the whole loop in the library, per scenario engine, where it applies
FUSED: dict[str, Any] = {"stance": CompiledEngine, "mujoco": FusedMujocoEngine}


@dataclass
class Run:
    log: RunLog
    summary: dict[str, Any]  # summary.json: ``stats.to_dict()``
    events: list[Event] = field(default_factory=list)
    stats: Summary | None = None


def in_ci() -> bool:
    """CI=true: a compiled step that should run but cannot is an error, never a fallback."""
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


def choose_engine(setup: Setup, law: Law, step: str, fused_ok: bool = True) -> Engine:
    """The engine for ``setup``: its scenario's, the one that fuses its whole loop
    (:data:`FUSED`) where ``step`` asks for it (or, for ``auto``, where it applies and is
    built; in CI an ``auto`` that applies but cannot run is an error). MuJoCo in the
    step-by-step loop takes its substeps in one C call where the library is built, unless
    ``step`` is 'python' (the summary's ``mujoco_substeps``)."""
    if step not in STEPS:
        raise ValueError(f"step {step!r}; valid: {', '.join(STEPS)}")
    s = setup.scenario
    if step == "python":
        return ENGINES[s.engine].from_setup(setup)
    fused = FUSED[s.engine]
    from stance.walk.adapt_run import unsupported

    reason = unsupported(setup) or fused.supports(setup)
    if reason is None and not fused_ok:
        reason = "a per-step callback (on_step) needs the step-by-step loop"
    if reason is None:
        built = fused.unavailable_reason()
        if built is None:
            if fused is CompiledEngine:
                ref = make_controller(setup, "realized", limit_dt=s.control_dt)
                return CompiledEngine(setup, law, ref)
            return fused(setup, law)
        if step == "compiled" or in_ci():
            raise SimulationError(f"compiled step: {built}")
    elif step == "compiled":
        from stance.fast._abi import UnsupportedError

        raise UnsupportedError(f"compiled step: {reason}")
    engine = ENGINES[s.engine].from_setup(setup)
    if isinstance(engine, MujocoEngine):  # its substeps in one C call, where built
        engine.use_compiled_step()
    return engine


def choose_law(setup: Setup, law: Law, engine: Engine, step: str, fused: bool = True) -> Law:
    """The law the step-by-step loop calls: the library's (:class:`stance.fast.law.
    CompiledLaw`, one C call a tick) where it is built and compiles this law, unless
    ``step`` is 'python' or the compiled engine runs the whole loop (``fused``); else
    ``law``. Under servos only its controller runs on the robot, and its QP plans the
    joints ahead (:func:`stance.run.setup.make_reference`). The summary's ``law_step``
    says which."""
    s = setup.scenario
    adaptive = s.walk_adapt and setup.plan.kind == "walk"
    if step == "python" or (fused and isinstance(engine, FusedEngine)) or adaptive:
        return law  # an adaptive walk's references change as it goes: the Python law's
    from stance.fast.law import CompiledLaw, unavailable_reason

    if unavailable_reason(setup) is not None:
        return law
    return CompiledLaw(setup, law, make_controller(setup, "realized", limit_dt=s.control_dt))


def simulate(
    s: Scenario,
    robot: RobotModel | None = None,
    progress: bool = False,
    on_step: Callable[[int], None] | None = None,
    step: str = "auto",
) -> Run:
    """Run one scenario; never raises on divergence or a fall (the summary says so).

    ``step``: 'python' (the step-by-step loop), 'compiled' (:mod:`stance.fast`, the same
    results to 1e-10, where it applies), or 'auto' (compiled when built and applicable,
    else python). ``summary["step"]`` says which ran.
    """
    wall0 = time.perf_counter()
    setup = make_setup(s, robot)
    law = make_law(setup)
    engine = choose_engine(setup, law, step, fused_ok=on_step is None)
    law = choose_law(setup, law, engine, step, fused=on_step is None)
    try:
        return closed_loop(setup, engine, law, progress, on_step, wall0)
    finally:
        engine.close()


def closed_loop(
    setup: Setup,
    engine: Engine,
    law: Law,
    progress: bool = False,
    on_step: Callable[[int], None] | None = None,
    wall0: float | None = None,
) -> Run:
    """Run ``setup`` on ``engine`` under ``law`` (see the module docstring)."""
    wall0 = time.perf_counter() if wall0 is None else wall0
    s, robot, feet = setup.scenario, setup.robot, setup.feet
    n_steps = int(round(s.duration / s.dt))
    every = int(round(s.control_dt / s.dt))
    rec = Recorder(setup, n_steps + 1)
    if isinstance(engine, FusedEngine) and on_step is None:
        if hasattr(engine, "show_progress"):
            engine.show_progress = progress
        rows, stop = engine.run_fused(setup, law, rec)
        end = None if stop is None else Event(*stop)
        act = getattr(engine, "actuation", None)
        items = {"law_step": "compiled"}
        return finish(setup, rec, rows, end, wall0, "compiled", engine, items, act)
    contacts = setup.initial_contacts()
    engine.reset(setup.q0, np.zeros(robot.nv))
    engine.set_contacts(contacts)
    servos = s.actuation == "servo"
    act = Actuation(
        robot, law, setup.q0, s.dt, setup.joint_damping, servos, not engine.joint_friction_applied
    )
    q, v = engine.state()
    out = act.control(0.0, q, v, contacts)
    sigma0 = np.array([out.command.feet[f].sigma_min for f in feet])
    ref = make_reference(setup, sigma0, contacts, law)
    adapter, goals_of = None, None
    if s.walk_adapt and setup.plan.kind == "walk":  # the plan runs with the run
        from stance.walk.adapt_run import online

        stream, ref, adapter, goals_of = online(setup, ref, n_steps, every)
        stream_info = None
    else:
        stream, ref, stream_info = servo_goals(setup, ref, n_steps, every)
    solved = ref if isinstance(ref, SolvedReference) else None  # the law's solve (torques)
    try:
        settle = engine.settle()
    except StepFailed as exc:
        raise SimulationError(f"before t = 0: {exc}") from None
    if settle:
        q, v = engine.state()
        out = act.control(0.0, q, v, contacts)
    if solved is not None:
        solved.solved(q, v, out)
    rec.start_phase(0.0, contacts.feet, q)
    schedule, phase = setup.plan.schedule, 0
    push = np.asarray(s.push_impulse, dtype=float) / s.push_duration  # [N] while it lasts
    pushing = False
    bar = Progress(n_steps, progress)
    ending: Event | None = None
    k_last = -1
    for k in range(n_steps + 1):
        t = k * s.dt
        q, v = engine.state()
        switched = schedule.index_at(t, s.dt) != phase
        if switched:
            phase = schedule.index_at(t, s.dt)
            contacts = _switch(setup, engine, rec, contacts, schedule.phases[phase].contacts, k)
            q, v = engine.state()
            rec.start_phase(t, contacts.feet, q)
        if adapter is not None and k % every == 0:
            adapter.on_cycle(t, q, v)  # the footsteps from the robot's state, then the law
        if (k % every == 0 and k > 0) or switched:
            out = act.control(t, q, v, contacts)
        goal, speed = stream.at(t, ref.goals) if stream is not None else (ref.goals, None)
        tau, tau_log, saturated = act.torques(q, v, goal, speed)
        if push.any() and pushing != (s.push_time <= t < s.push_time + s.push_duration - 1e-12):
            pushing = not pushing
            engine.push(push if pushing else np.zeros(3))
        try:
            res = engine.step(tau)
        except StepFailed as exc:
            ending = Event(t, "divergence", f"t = {t:.4f} s: {exc}")
            break
        rec.record(k, t, q, v, tau_log, res, out.command, ref.joints, ref.sigma, contacts.feet)
        rec.record_servo(k, saturated, ref.goals)
        rec.record_law(k, out.diagnostics)
        if "impulse_after" in res.info and k < n_steps:
            rec.record_impulse(k + 1, res.info["impulse_after"])
        k_last = k
        bar.update(k, t)
        if on_step is not None:
            on_step(k)
        if res.halt is not None:
            ending = Event(t, res.halt[0], f"t = {t:.4f} s: {res.halt[1]}")
            break
        if k == n_steps:
            break
        if k % every == 0:
            if solved is not None:
                solved.solved(q, v, out)  # this tick's (the law ran at this k)
            rec.record_tick(k, ref.advance(t, contacts.feet))
    extra: dict[str, Any] = {"settle": settle} if settle else {}
    extra["law_step"] = "compiled" if getattr(law, "compiled", False) else "python"
    if solved is not None and solved.servo is not None and k_last >= 0:
        stream_info = _solved_goals(setup, rec, k_last + 1, every)
    if goals_of is not None:
        stream_info = goals_of()
    if stream_info is not None:
        extra["servo_goals"] = stream_info
    if adapter is not None:
        extra["adapt"] = adapter.summary()
    return finish(setup, rec, k_last + 1, ending, wall0, "python", engine, extra, act)


def _solved_goals(setup: Setup, rec: Recorder, rows: int, every: int):
    """The log's ``servo_goal`` of a :class:`SolvedReference` with the servos' feedforward,
    made after the run from the goals it held at its ticks
    (:func:`stance.run.goal_stream.solved_goals`); returns what the summary says of them."""
    at = tick_rows(rows, every)
    A = rec.A
    goals, info = solved_goals(setup, A["joint_ref"][at], A["servo_goal"][at], rows)
    A["servo_goal"][:rows] = goals
    return info


def _switch(
    setup: Setup,
    engine: Engine,
    rec: Recorder,
    contacts: dyn.ContactSet,
    new: tuple[str, ...],
    k: int,
) -> dyn.ContactSet:
    """The contact set of a new phase: kept feet keep their targets, a foot that touches
    down is welded where it is (on the floor plane, flat)."""
    robot, s = setup.robot, setup.scenario
    q, _ = engine.state()
    landing = [f for f in new if f not in contacts.feet]
    placed = dyn.ContactSet.from_state(robot, q, landing, floor_z=s.floor_z)
    targets = {f: T for f, T in zip(contacts.feet, contacts.targets, strict=True)}
    targets |= {f: T for f, T in zip(placed.feet, placed.targets, strict=True)}
    ordered = tuple(f for f in setup.feet if f in new)
    contacts = dyn.ContactSet(ordered, tuple(targets[f] for f in ordered))
    impulse = engine.set_contacts(contacts)
    if impulse is not None:
        rec.record_impulse(k, impulse)
    for f in landing:
        rec.touch_down(f, q)
    return contacts


def finish(
    setup: Setup,
    rec: Recorder,
    rows: int,
    ending: Event | None,
    wall0: float,
    step: str,
    engine: Engine,
    extra: dict[str, Any] | None = None,
    act: Actuation | None = None,
) -> Run:
    """The Run of a finished loop: its log, events and summary (the same for every engine)."""
    s = setup.scenario
    rec.finish(rows)
    meta: dict[str, Any] = {"engine_settings": engine.settings(), "plan": setup.plan.notes}
    if act is not None and act.servo:
        meta["servo_max_torque"] = float(act.params.max_torque)
    bus = getattr(setup.robot.description, "servo_bus", None)
    if bus is not None:  # the settings the goals assume (joint_trajectory.csv says them)
        meta["servo_bus"] = {
            "compliance_margin": bus.compliance_margin,
            "compliance_slope": bus.compliance_slope,
            "punch": bus.punch,
        }
    log = rec.log(rows, meta)
    failure = ending.detail if ending is not None else None
    events = derive_events(log, ending)
    extra = dict(extra or {}) | setup.summary_items() | engine.summary_items()
    if setup.plan.notes:
        extra["plan"] = setup.plan.notes
    if any(s.push_impulse):
        extra["push"] = {
            "time_s": s.push_time,
            "duration_s": s.push_duration,
            "impulse_n_s": list(s.push_impulse),
            "where": "the base body's centre of mass, world axes",
        }
    if setup.plan.kind == "walk":
        from stance.walk.metrics import walk_metrics

        extra |= walk_metrics(log, setup.robot, setup.plan.notes, failure, s.duration)
    stats = summarize(
        log,
        s,
        events,
        ending is None,
        failure,
        time.perf_counter() - wall0,
        step,
        setup.projection,
        extra,
    )
    return Run(log, stats.to_dict(), events, stats)
