"""What the library's loops on the servos need before t = 0 and leave for after (issue 26):
our engine's (:class:`stance.engines.compiled.CompiledEngine`) and MuJoCo's
(:class:`stance.fast.mujoco_loop.FusedMujocoEngine`).

In servo actuation nothing the servos receive reads the robot: the joint reference is the
plan's own (its QP run ahead, :class:`stance.run.reference.ReplayedReference`) and the goals
are that file played at the player's rate (:class:`stance.run.goal_stream.GoalStream`).
So :func:`prepare` makes, with the step-by-step loop's own functions and in its order, the
controller's command at t = 0 (its sigma_min starts the reference), the reference, its goal
stream, the contacts' settling, and every goal and Moving Speed the servos hold at every row
(:func:`stance.run.goal_stream.held_goals`); the library runs the servos on them
(``SfServos``, ``cpp/servo_bank.hpp``). :meth:`ServoRun.fill` then writes into the log what
the step-by-step loop records from the reference: its joints, goals and sigma_min at every
row, its ticks, and the servos' saturation.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from stance.fast import _abi
from stance.run.actuation import Actuation
from stance.run.goal_stream import held_goals, servo_goals
from stance.run.reference import ReplayedReference
from stance.run.setup import make_reference


class ServoRun:
    """The servos of one run: their goals at every row and what the reference records."""

    def __init__(self, setup, act: Actuation, ref: ReplayedReference, info, friction: float):
        s = setup.scenario
        self.act, self.ref, self.info = act, ref, info
        self.every = int(round(s.control_dt / s.dt))
        N = int(round(s.duration / s.dt)) + 1
        self.tick = -(-np.arange(N) // self.every)  # the reference's ticks before row k
        t = np.arange(N) * s.dt
        self.goal, self.speed = held_goals(
            info[0], t, ref.goals_at[self.tick], act.params.moving_speed
        )
        self.saturated = np.zeros((N, setup.robot.n_joints))
        p = act.params
        self._keep = [_abi._d(x) for x in (act.inertia, act.kemf, act.bank.setpoint)]
        self._keep += [_abi._d(self.goal), _abi._d(self.speed)]
        inertia, emf, setpoint, goal, speed = (_abi._pd(a) for a in self._keep)
        self.struct = _abi._Servos(
            resolution=p.resolution,
            margin=float(p.margin),
            slope=float(p.slope),
            punch=p.punch,
            torque_limit=p.torque_limit,
            stall_torque=p.stall_torque,
            backlash=p.backlash,
            no_load_speed=p.no_load_speed,
            friction=friction,
            inertia=inertia,
            emf=emf,
            setpoint0=setpoint,
            goal=goal,
            speed=speed,
            saturated=_abi._pd(self.saturated),
        )

    @property
    def summary(self) -> dict[str, Any]:
        """What the summary says of the goals (``servo_goals``), as the step-by-step loop."""
        return {} if self.info[1] is None else {"servo_goals": self.info[1]}

    def fill(self, recorder, rows: int, step: int) -> None:
        """The log's rows the reference and the servos make (Recorder.record_servo and
        record_tick: a tick after each row where the run went on, before ``step``)."""
        A, ref, tick = recorder.A, self.ref, self.tick[:rows]
        A["servo_saturated"][:rows] = self.saturated[:rows]
        A["joint_ref"][:rows] = ref.joints_at[tick]
        A["ref_sigma_min"][:rows] = ref.sigma_at[tick]
        A["servo_goal"][:rows] = ref.goals_at[tick]  # (the ticks' rows are NaN until here)
        recorder.goals_recorded = True
        for i, tk in enumerate(ref.ticks):
            if i * self.every >= step:
                break
            recorder.record_tick(i * self.every, tk)


def prepare(setup, law, state, settle: Callable[[], Any], coulomb: bool) -> ServoRun:
    """The servos of a run on ``setup`` whose law is ``law`` (the library's,
    :class:`stance.fast.law.CompiledLaw`: its controller's command at t = 0, its QP's plan),
    from ``state`` (q, v) at t = 0, the contacts settled by ``settle()`` after the reference
    is made (as the step-by-step loop does); ``coulomb``: the loop applies the gearbox
    friction (where the engine does not)."""
    s, robot = setup.scenario, setup.robot
    n_steps = int(round(s.duration / s.dt))
    every = int(round(s.control_dt / s.dt))
    contacts = setup.initial_contacts()
    act = Actuation(robot, law, setup.q0, s.dt, setup.joint_damping, True, coulomb)
    q, v = state
    out = act.control(0.0, q, v, contacts)
    sigma0 = np.array([out.command.feet[f].sigma_min for f in setup.feet])
    ref = make_reference(setup, sigma0, contacts, law)
    stream, ref, info = servo_goals(setup, ref, n_steps, every)
    if not isinstance(ref, ReplayedReference):  # it never reads the robot: run it ahead,
        # tick by tick as the step-by-step loop advances it (the same goals to the bit)
        ref = ReplayedReference(ref, setup.plan.schedule, n_steps, every, s.dt, bulk=False)
    settle()
    friction = act.params.friction if coulomb else 0.0
    return ServoRun(setup, act, ref, (stream, info), friction)
