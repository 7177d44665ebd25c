"""One QP a tick (issue 26): under the QP law in torque actuation the joint reference is the
law's own solve on the simulated robot, integrated one control period
(:class:`stance.run.reference.SolvedReference`); in servo actuation it stays the QP's own
plan, run ahead of the run for the goal stream (:class:`PlannedReference`, replayed).

By hand: a tick's reference is ``pin.integrate(q, (v + a dt) dt)`` of the robot's logged
state and the law's ``problem.x``, its feedforward ``goal_offset(tau + K_emf v)`` of the
logged torques; the QP is solved once at each tick where the law runs (counted on
``QPLaw._solve``), and in servo actuation once a tick of the plan, all before the run."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from stance.control.qp import QPLaw
from stance.fast.run import schedule_steps
from stance.fast.walk import law_steps
from stance.run.goal_stream import servo_goals
from stance.run.loop import choose_engine, closed_loop
from stance.run.reference import PlannedReference, ReplayedReference, SolvedReference
from stance.run.setup import make_law, make_reference, make_setup, plan_feedforward
from stance.scenario import load_scenario
from stance.servo import goal_offset
from stance.sim import simulate


def short_walk(**over):
    """The shipped walk's first 0.15 s (in double support), unless ``over`` says otherwise."""
    return load_scenario("walk").with_overrides(**({"duration": 0.15} | over))


def counted(monkeypatch) -> list[int]:
    """Count QPLaw._solve calls (every QP any law or plan solves)."""
    calls = [0]
    real = QPLaw._solve

    def solve(self, p):
        calls[0] += 1
        return real(self, p)

    monkeypatch.setattr(QPLaw, "_solve", solve)
    return calls


def test_a_tick_of_the_reference_is_the_laws_solve_integrated_by_hand(robot):
    """goal_rate 0: the goals as the reference holds them (no smoothing) to check them."""
    s = short_walk(goal_rate=0)
    setup = make_setup(s, robot)
    law = make_law(setup)
    engine = choose_engine(setup, law, "python")
    every = int(round(s.control_dt / s.dt))
    x: dict[int, np.ndarray] = {}

    def keep(k: int) -> None:  # after row k is logged, before the reference's tick at k
        if k % every == 0:
            x[k] = np.array(law.problem.x)

    run = closed_loop(setup, engine, law, on_step=keep)
    log, nv, dt = run.log, robot.nv, s.control_dt
    params, emf = plan_feedforward(setup)
    assert params is not None and emf is not None  # a walk's file carries the feedforward
    np.testing.assert_array_equal(log["joint_ref"][0], setup.q0[7:])  # t = 0
    for k in (0, every * 40, every * 100):
        q, v = log["q"][k], log["v"][k]
        v_next = v + x[k][:nv] * dt
        q_next = pin.integrate(robot.model, q, v_next * dt)
        np.testing.assert_array_equal(log["joint_ref"][k + every], q_next[7:])
        offset = goal_offset(log["tau"][k][6:] + emf * v[6:], params)
        goals = np.clip(q_next[7:] + offset, robot.lower, robot.upper)
        np.testing.assert_array_equal(log["servo_goal"][k + 1], goals)
    # t = 0: the reference at q0 with the feedforward of the law's first solve
    offset = goal_offset(log["tau"][0][6:], params)
    goals0 = np.clip(setup.q0[7:] + offset, robot.lower, robot.upper)
    np.testing.assert_array_equal(log["servo_goal"][0], goals0)
    assert np.abs(log["servo_goal"][0] - setup.q0[7:]).max() > 1e-3  # it has one


def test_torque_actuation_solves_one_qp_a_tick(robot, monkeypatch):
    """A walk through its first lift-off with the controller at 500 Hz and the schedule's
    switches between its ticks: one solve at every tick and at every switch, nothing else
    (the plan solved them again before issue 26: twice as many)."""
    s = load_scenario("walk").with_overrides(duration=1.3, control_dt=0.002, walk_start_time=1.201)
    setup = make_setup(s, robot)
    law = make_law(setup)
    calls = counted(monkeypatch)
    run = closed_loop(setup, choose_engine(setup, law, "python"), law)
    assert run.summary["completed"], run.summary["failure"]
    n_steps, every = int(round(s.duration / s.dt)), int(round(s.control_dt / s.dt))
    _, switches, _ = schedule_steps(setup)
    assert len(switches) and np.any(switches % every)  # a switch between ticks
    assert calls[0] == len(law_steps(n_steps, every, switches))


def test_torque_actuation_makes_a_solved_reference(robot):
    setup = make_setup(short_walk(), robot)
    law = make_law(setup)
    contacts = setup.initial_contacts()
    sigma0 = np.ones(len(setup.feet))
    ref = make_reference(setup, sigma0, contacts, law)
    assert isinstance(ref, SolvedReference) and ref.law is law
    assert servo_goals(setup, ref, 150, 1)[:2] == (None, ref)  # not run ahead
    with pytest.raises(ValueError, match="needs its law"):
        make_reference(setup, sigma0, contacts)


def test_servo_actuation_plans_ahead_and_solves_only_the_plan(robot, monkeypatch):
    """In servo actuation the reference is the QP's own plan, run for the whole run before
    it starts (the goal stream needs the file): its QP is the tick's one QP (and its first
    tick's feedforward at rest), the law on the robot only runs its controller."""
    s = short_walk(engine="stance", actuation="servo", control_dt=0.005, duration=0.05)
    setup = make_setup(s, robot)
    law = make_law(setup)
    ref = make_reference(setup, np.ones(len(setup.feet)), setup.initial_contacts(), law)
    assert isinstance(ref, PlannedReference) and ref.law is not law
    calls = counted(monkeypatch)
    n_steps, every = int(round(s.duration / s.dt)), int(round(s.control_dt / s.dt))
    stream, replayed, info = servo_goals(setup, ref, n_steps, every)
    ticks = -(-n_steps // every)
    assert isinstance(replayed, ReplayedReference) and len(replayed.ticks) == ticks
    assert calls[0] == ticks and stream is not None and info["played"]
    calls[0] = 0
    run = simulate(s, robot, step="python")
    assert run.summary["completed"], run.summary["failure"]
    assert calls[0] == ticks + 1  # the plan's ticks and its feedforward at rest
