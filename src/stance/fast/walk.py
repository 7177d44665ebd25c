"""A walk in the compiled loop (issue 26): its world references and its servo goals.

A walk's plan (:class:`stance.walk.references.WalkReferences`) is a function of time alone,
so :func:`reference_tables` samples, at every step where the Python loop's law or joint
reference runs (``t = s dt`` for ``s`` a multiple of the control period's steps, or a step
where the contact schedule switches), each reference the compiled law reads: every foot's
pose relative to the torso with its rate and acceleration (the controller's eq. 11), each
swinging foot's contact frame in the world and the CoM (the QP law's tasks). The library
reads row ``s`` where the Python calls the references: the same numbers, so the compiled
law is the Python's to rounding. The log's ``torso_ref`` (every row) is made here too.

The joint reference under the QP law is the law's own solve at each tick, integrated one
control period (:class:`stance.run.reference.SolvedReference`: one QP a tick). A walk's
reference carries the servos' feedforward (:func:`stance.run.setup.plan_feedforward`):
:func:`servo_goals` makes the log's ``servo_goal`` from what the library logged at each
tick (the law's torques and the robot's rates) with
:func:`stance.run.goal_stream.solved_goals`, as the Python loop makes it after its run.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from stance.servo import goal_offset
from stance.walk import sampled


def law_steps(n_steps: int, every: int, switches: np.ndarray) -> np.ndarray:
    """The steps where the law or the joint reference may run: every ``every``-th, and each
    switch of the contact schedule.  (R,) int, increasing"""
    ticks = np.arange(0, n_steps + 1, every)
    return np.union1d(ticks, np.asarray(switches, dtype=int))


def reference_tables(setup, initial: int, switches: np.ndarray, phase_of: np.ndarray) -> dict:
    """The RunSetup's ``ref_*`` arrays of a setup whose plan has world references (see the
    module docstring): the schedule on the loop's grid as :func:`stance.fast.run.
    schedule_steps` gives it (the phase at t = 0, the switch steps and their phases)."""
    s, refs = setup.scenario, setup.plan.references
    feet, phases = tuple(setup.feet), setup.plan.schedule.phases
    n_steps = int(round(s.duration / s.dt))
    every = int(round(s.control_dt / s.dt))
    steps = law_steps(n_steps, every, switches)
    phase = np.full(len(steps), initial)
    for step, p in zip(switches, phase_of, strict=True):
        phase[steps >= step] = p
    k = len(feet)
    t = steps * s.dt  # the loop's t = s dt (an int times the float)
    rel = np.empty((len(steps), k, 18))
    world = np.full((len(steps), k, 12), np.nan)
    frames: dict = {}
    for i, r in enumerate(sampled.relatives(refs, feet, t, frames)):
        rel[:, i] = r
    for i, f in enumerate(feet):
        air = np.array([f not in ph.contacts for ph in phases])[phase]
        if air.any():  # world_foot at t[air], from the frames the relative poses made
            world[air, i] = sampled.world_of(frames[f])[air]
    com = sampled.com(refs, t)
    row = np.full(n_steps + 1, -1, dtype=int)
    row[steps] = np.arange(len(steps))
    return {"ref_row": row, "ref_rel": rel, "ref_world": world, "ref_com": com}


def torso_ref(setup, rows: int) -> np.ndarray:
    """The log's ``torso_ref`` (rows, 3) of a walk (stance.run.recorder.Recorder.record)."""
    start = setup.q0[:3].copy()
    t = np.arange(rows) * setup.scenario.dt
    return start + (sampled.torso(setup.plan.references, t)[0] - start)


def servo_goals(setup, A: dict[str, np.ndarray], rows: int) -> tuple[np.ndarray, Any] | None:
    """(the log's ``servo_goal`` (rows, n), what the summary says of the goals or None) of a
    QP reference with the servos' feedforward, from the library's log ``A`` (see the module
    docstring); None where it has none (``servo_goal`` is then ``joint_ref``)."""
    from stance.run.goal_stream import solved_goals, tick_rows
    from stance.run.setup import plan_feedforward

    s, robot = setup.scenario, setup.robot
    params, emf = plan_feedforward(setup)
    if s.law != "qp" or params is None:
        return None
    every = int(round(s.control_dt / s.dt))
    rows_of = tick_rows(rows, every)
    joints = A["joint_ref"][rows_of]
    m = len(rows_of)
    tau, v = A["plan_tau"][:m], A["plan_v"][:m]
    offset = goal_offset(tau + (0.0 if emf is None else emf) * v, params)
    goals = np.clip(joints + offset, robot.lower, robot.upper)
    return solved_goals(setup, joints, goals, rows)
