"""MuJoCo with the whole loop in the library (issue 26 item 2).

The loop (the contact schedule's switches, what drives the joints, a push, MuJoCo's substeps
and floor wrenches, the log's row) runs in the library on the Python binding's own
``MjModel`` / ``MjData`` by address (``cpp/mujoco_loop.hpp``), a few hundred rows a call.
What drives the joints:

* servo actuation: nothing the servos receive depends on the robot. The joint reference is
  the plan's own (run ahead, :class:`stance.run.reference.ReplayedReference`) and the goals
  are that file played at the player's rate (:class:`stance.run.goal_stream.GoalStream`),
  so every goal and Moving Speed the servos hold at every row is made before t = 0
  (:func:`stance.run.goal_stream.held_goals`); the library runs the servos' set-points and
  compliance law, and the controller's command at each tick for the log;
* torque actuation: the library's law at each tick (:class:`stance.fast.law.CompiledLaw`'s,
  eq. 12, inverse dynamics or the QP with a walk's world references) and its joint
  reference (under the QP the law's own solve integrated, else the kinematic one), as our
  engine's fused loop runs them.

The step-by-step loop of :mod:`stance.run.loop` stays the reference (``--step python``, or a
per-step callback), and ``tests/test_fast_mujoco_loop.py`` holds the two together. What is
prepared here is what the step-by-step loop prepares, with the same functions (the
controller's command at t = 0, whose sigma_min starts the reference, the reference and its
goals, the contacts' settling); what is filled in after the run is what the loop records
from a reference made ahead (its joints, goals, sigma_min and ticks), the servos' goals of
a QP plan under torques (:func:`stance.fast.walk.servo_goals`) and a walk's torso path.
"""

from __future__ import annotations

import ctypes as C
from typing import Any

import numpy as np

from stance.engines.base import StepFailed
from stance.engines.compiled import RENAMED, CompiledEngine
from stance.engines.mujoco import MujocoEngine, _check, _foot_of
from stance.errors import SimulationError
from stance.fast import _abi, servo_plan
from stance.fast import library as fast
from stance.fast import walk as fwalk
from stance.fast.law import CompiledLaw, law_unsupported
from stance.fast.run import push_steps
from stance.model.export import mj_permutation
from stance.run.actuation import Actuation
from stance.run.progress import Progress
from stance.run.setup import make_controller

CHUNK = 500  # rows a call: the progress bar's grain (a call is a few tens of ms)
# the log arrays the library's MuJoCo loop writes into (by the Recorder's names: RENAMED;
# the plan's under torques only); the rest are filled here after the run, or by
# Recorder.finish
LOG_ROWS = _abi.LOG_KEYS


def unsupported(setup) -> str | None:
    """Why the fused MuJoCo loop does not run ``setup`` (one line), None when it does."""
    s = setup.scenario
    if s.engine != "mujoco":
        return f"the fused MuJoCo loop runs the mujoco engine, not {s.engine!r}"
    return law_unsupported(setup)


class FusedMujocoEngine(MujocoEngine):
    """:class:`MujocoEngine` whose whole loop runs in the library (see the module
    docstring); step by step it is the MuJoCo engine it extends."""

    implements = "mujoco"

    def __init__(self, setup, law) -> None:
        super().__init__(setup.robot, setup.scenario, setup.q0_paper, setup.coulomb_friction)
        s = setup.scenario
        self.law = CompiledLaw(
            setup, law, make_controller(setup, "realized", limit_dt=s.control_dt)
        )
        self.actuation: Actuation | None = None
        self.show_progress = False  # the loop's progress flag
        self._fused: dict[str, Any] = {}

    @staticmethod
    def supports(setup) -> str | None:
        return unsupported(setup)

    @staticmethod
    def unavailable_reason() -> str | None:
        return fast.unavailable_reason()

    def run_fused(self, setup, law, recorder) -> tuple[int, tuple[float, str, str] | None]:
        """The whole loop into ``recorder``'s arrays: (rows, ending) with ending (t [s],
        event kind, message) when the run stopped early. ``law`` is the setup's Python law;
        the library's stands in for it (as the step-by-step loop's compiled law does)."""
        s, robot = setup.scenario, setup.robot
        contacts = setup.initial_contacts()
        self.reset(setup.q0, np.zeros(robot.nv))
        self.set_contacts(contacts)
        if s.actuation == "servo":
            rows, res, q_start = self._servo_run(setup, recorder, contacts)
        else:
            rows, res, q_start = self._torque_run(setup, recorder)
        if setup.plan.references is not None:  # a walk: its torso path (stance.fast.walk)
            recorder.A["torso_ref"][:rows] = fwalk.torso_ref(setup, rows)
        CompiledEngine._phases(setup, recorder, self.law.model, recorder.A, res, q_start)
        return rows, self._ending(res.status, res.step * s.dt)

    def _settle(self) -> np.ndarray:
        """Settle the contacts (the summary's ``settle``); returns the state's q after."""
        try:
            settle = self.settle()
        except StepFailed as exc:
            raise SimulationError(f"before t = 0: {exc}") from None
        self._fused = {"settle": settle} if settle else {}
        return self.state()[0]

    def _servo_run(self, setup, recorder, contacts):
        """Servo actuation: the reference and the goals made ahead (stance.fast.servo_plan),
        the loop, the rows the reference fills in (as the step-by-step loop records them)."""
        q_start = []
        sp = servo_plan.prepare(setup, self.law, self.state(),
                                lambda: q_start.append(self._settle()), coulomb=False)  # fmt: skip
        self.actuation = sp.act
        rows, res = self._loop(setup, recorder, 0, {"servos": C.pointer(sp.struct)})
        sp.fill(recorder, rows, res.step)
        self._fused |= sp.summary
        return rows, res, q_start[0]

    def _torque_run(self, setup, recorder):
        """Torque actuation: the law and its joint reference in the library; a QP plan's
        servo goals after (stance.fast.walk.servo_goals, as our engine's fused loop)."""
        s, n = setup.scenario, setup.robot.n_joints
        N = int(round(s.duration / s.dt)) + 1
        q_before, _ = self.state()
        q_start = self._settle()
        plan = {key: np.full((N, n), np.nan) for key in _abi.PLAN_KEYS}
        settled = "settle" in self._fused  # the law ran before the contacts settled too
        arrays = {"q_ref0": setup.q0} | ({"q_before": q_before} if settled else {})
        rows, res = self._loop(setup, recorder, 1, arrays, plan)
        goals = fwalk.servo_goals(setup, recorder.A | plan, rows) if rows else None
        if goals is not None:
            recorder.A["servo_goal"][:rows] = goals[0]
            recorder.goals_recorded = True
            if goals[1] is not None:
                self._fused["servo_goals"] = goals[1]
        return rows, res, q_start

    def _loop(self, setup, recorder, torque: int, fields: dict, plan=None):
        """The library's loop over every row (``fields``: SfMujocoLoop's arrays by name, or
        its servos): (rows logged, its SfResult: the status, the step it stopped at or the
        last step taken)."""
        s = setup.scenario
        lib = fast._library()
        assert lib is not None
        N = int(round(s.duration / s.dt)) + 1
        keep: list[np.ndarray] = []

        def arr(x, integer: bool = False):
            a = _abi._i(x) if integer else _abi._d(x)
            keep.append(a)
            return _abi._pi(a) if integer else _abi._pd(a)

        m = self.model
        joint_of = np.full(m.njnt, -1)
        for jid, i in self.joint_of.items():
            joint_of[jid] = i
        push = push_steps(s)
        pushing = np.zeros(N, dtype=int)
        pushing[push.get("push_start", 0) : push.get("push_end", 0)] = 1
        cfg = _abi._MujocoLoop(
            torque=torque,
            substeps=s.mj_substeps,
            mean=int(s.mj_wrench == "mean"),
            floor=self.scene.floor,
            base_body=self.base_body,
            foot_of=arr(_foot_of(self.scene, list(self.feet)), True),
            perm=arr(mj_permutation(self.desc), True),
            joint_of=arr(joint_of, True),
            pushing=arr(pushing, True),
            push=arr(push.get("push_force", np.zeros(3))),
            **{key: val if key == "servos" else arr(val) for key, val in fields.items()},
        )
        A = recorder.A | (plan or {})
        log = _abi._Log(**{key: _abi._pd(A[RENAMED.get(key, key)]) for key in LOG_ROWS if
                           key not in _abi.PLAN_KEYS or plan is not None})  # fmt: skip
        h = self.law.model._h
        run = lib.sf_mujoco_loop_new(h, m._address, self.data._address, C.byref(cfg), C.byref(log))
        if not run:
            raise _abi.UnsupportedError("fused MuJoCo loop: MuJoCo's model is not the robot's")
        res = _abi._Result()
        bar = Progress(N - 1, self.show_progress)
        try:
            for end in range(CHUNK, N + CHUNK, CHUNK):
                lib.sf_mujoco_loop_run(run, end, C.byref(res))
                bar.update(res.rows - 1, (res.rows - 1) * s.dt)
                if res.status != _abi.OK:
                    break
            self.max_sole_contacts = int(lib.sf_mujoco_loop_sole_contacts(run))
        finally:
            lib.sf_mujoco_loop_free(run)
        if res.status in (_abi.RPY_SINGULAR, _abi.JTHETA_SINGULAR):
            raise _abi.kinematics_error(res.status, res.value)
        return res.rows, res

    def _ending(self, status: int, t: float) -> tuple[float, str, str] | None:
        """How the run stopped, as the step-by-step loop words it; None if it completed."""
        if status == _abi.MUJOCO_FAILED:
            why = _check(self.data, self._warnings.messages) or "MuJoCo: failed"
            return t, "divergence", f"t = {t:.4f} s: {why}"
        if status == _abi.FELL:
            return t, "fall", f"t = {t:.4f} s: a part other than a sole touches the floor (fell)"
        return None

    def summary_items(self) -> dict[str, Any]:
        return super().summary_items() | {"mujoco_substeps": "compiled"} | self._fused
