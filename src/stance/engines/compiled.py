"""The compiled engine (:mod:`stance.fast`): our engine (the constrained dynamics, feet
welded by the contact schedule, touch-down impacts) in C++, and the whole closed loop fused
in one call where it applies (:func:`stance.fast.run.unsupported`: our engine with its
joint limits, torque or servo actuation, the paper's law, inverse dynamics or the QP law,
any plan of eq. (5) profiles, any contact schedule).

It fills the same log as the step-by-step loop (every array of :mod:`stance.runlog`). Step
by step (:meth:`CompiledEngine.step`,
:meth:`CompiledEngine.set_contacts`) it is :class:`~stance.engines.native.NativeEngine`'s
step and impact, for the per-stage parity tests.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from stance.dynamics import base_force
from stance.engines import native
from stance.engines.base import StepFailed, StepOutput
from stance.fast import _abi, _lib, servo_plan, walk
from stance.fast import library as fast
from stance.fast.run import failure, make_qp_setup, make_run_setup, unsupported

# array -> (value it has in every setup the compiled loop supports, why)
RENAMED = {"tick_sigma": "ref_tick_sigma", "tick_ext": "ref_tick_extension"}
RENAMED |= {"tick_limit": "ref_at_limit"}


class CompiledEngine:
    name = "stance"
    implements = "stance"  # the engine of the scenario it replaces
    joint_friction_applied = False

    def __init__(self, setup, law, reference):
        """``setup``: a :class:`stance.run.setup.Setup`; ``law``: its law (PaperLaw,
        InverseDynamicsLaw or QPLaw); ``reference``: the joint reference's controller
        (transfer 'realized', with its limit step; under the QP law the reference is the
        law's own solve integrated, made in the library: SolvedReference)."""
        self.setup, self.law, self.reference = setup, law, reference
        self.dt = setup.scenario.dt
        self._model: _lib.CompiledModel | None = None
        self.q, self.v = setup.q0.copy(), np.zeros(setup.robot.nv)
        self.contacts: Any = None
        self._summary: dict[str, Any] = {}
        self.actuation: Any = None  # on the servos: their Actuation (the meta's servo torque)
        self.push_force = np.zeros(3)  # step by step: the push now (NativeEngine.push)

    @staticmethod
    def supports(setup) -> str | None:
        return unsupported(setup)

    @staticmethod
    def unavailable_reason() -> str | None:
        return fast.unavailable_reason()

    def model(self) -> _lib.CompiledModel:
        if self._model is None:
            lib = fast._library()
            if lib is None:
                raise _abi.UnsupportedError(f"compiled step: {fast.unavailable_reason()}")
            run_setup = make_run_setup(self.setup, self.law, self.reference)
            qp = make_qp_setup(self.setup, self.law) if self.law.name == "qp" else None
            self._model = _lib.CompiledModel(lib, self.setup.robot, run_setup, qp)
        return self._model

    def run_fused(self, setup, law, recorder) -> tuple[int, tuple[float, str, str] | None]:
        """The whole loop in one call into ``recorder``'s arrays: (rows, ending) with ending
        (t [s], event kind, message) when the run stopped early. On the servos the library's
        law (:class:`stance.fast.law.CompiledLaw`) gives the command at t = 0 and plans the
        goals, made ahead (:mod:`stance.fast.servo_plan`), as in the step-by-step loop."""
        s = setup.scenario
        cm = self.model()
        sp = None
        if s.actuation == "servo":
            from stance.fast.law import CompiledLaw

            claw = CompiledLaw(setup, law, self.reference)
            sp = servo_plan.prepare(setup, claw, self.state(), lambda: None, coulomb=True)
            self.actuation = sp.act
            A, res = cm.run(setup.q0, servos=sp.struct)
        else:
            A, res = cm.run(setup.q0)
        if res.status in (_abi.RPY_SINGULAR, _abi.JTHETA_SINGULAR):
            raise _abi.kinematics_error(res.status, res.value)
        rows = res.rows
        for key, val in A.items():
            if key not in _abi.PLAN_KEYS:  # the servo goals' (stance.fast.walk)
                recorder.A[RENAMED.get(key, key)][:rows] = val[:rows]
        if setup.plan.references is not None:  # a walk (stance.fast.walk)
            recorder.A["torso_ref"][:rows] = walk.torso_ref(setup, rows)
        if sp is not None:  # the servos' goals, the reference made ahead
            sp.fill(recorder, rows, res.step)
            self._summary = sp.summary
        goals = walk.servo_goals(setup, A, rows) if rows and sp is None else None
        if goals is not None:
            recorder.A["servo_goal"][:rows] = goals[0]
            recorder.goals_recorded = True
            self._summary = {} if goals[1] is None else {"servo_goals": goals[1]}
        self._phases(setup, recorder, cm, A, res)
        t = res.step * s.dt
        stop = failure(res.status, t, res.value, s.max_contact_error)
        return rows, None if stop is None else (t, stop[0], stop[1])

    @staticmethod
    def _phases(setup, recorder, cm: _lib.CompiledModel, A, res, q0=None) -> None:
        """The phases the run entered, as the step-by-step loop records them
        (Recorder.start_phase at each switch, from the state there; at t = 0 from ``q0``,
        the setup's if None)."""
        s, phases = setup.scenario, setup.plan.schedule.phases
        q0 = setup.q0 if q0 is None else q0
        recorder.start_phase(0.0, setup.initial_contacts().feet, q0)
        for step, p in zip(cm.setup.switch_step, cm.setup.switch_phase, strict=True):
            if step > res.step:
                break
            t = int(step) * s.dt
            feet = tuple(f for f in setup.feet if f in phases[p].contacts)
            if step < res.rows:
                recorder.start_phase(t, feet, A["q"][step])
            else:  # the run failed in the step after this switch: no row, the library's polygon
                poly = cm.polygon().tolist()
                recorder.phases.append(
                    {"t_start": t, "contacts": list(feet), "support_polygon": poly}
                )

    # -- the Engine protocol, step by step (parity tests, tools) -------------------
    def reset(self, q: np.ndarray, v: np.ndarray) -> None:
        self.q, self.v = np.array(q, dtype=float), np.array(v, dtype=float)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.q, self.v

    def push(self, force: np.ndarray) -> None:
        """NativeEngine.push: the force [N] on the base's centre of mass from the next step."""
        self.push_force = np.array(force, dtype=float)

    def settle(self) -> dict[str, Any]:
        return {}  # welded feet on the contact manifold: nothing to settle

    def set_contacts(self, contacts) -> np.ndarray | None:
        """NativeEngine.set_contacts: weld the feet of ``contacts``; an inelastic impact when
        a foot joins the set (the impulses (k, 6) in the log's foot order)."""
        feet = tuple(self.setup.feet)
        cm = self.model()
        old = () if self.contacts is None else self.contacts.feet
        welds = np.array([_abi._se3_rows(T) for T in self._targets(contacts)])
        cm.set_contacts(tuple(contacts.feet), welds)
        self.contacts = contacts
        if all(f in old for f in contacts.feet):
            return None
        v_plus, lam = cm.impact(self.q, self.v)
        self.v = v_plus
        out = np.zeros((len(feet), 6))
        for j, f in enumerate(cm.active):
            out[feet.index(f)] = lam[j]
        return out

    def _targets(self, contacts) -> list:
        """Every foot's weld: the contact set's, the others' from t = 0 (unused)."""
        rows = self.model().setup.target
        by_foot = dict(zip(contacts.feet, contacts.targets, strict=True))
        out = []
        for i, f in enumerate(self.setup.feet):
            R, p = rows[i, :9].reshape(3, 3), rows[i, 9:]
            out.append(by_foot.get(f, pin.SE3(R, p)))
        return out

    def step(self, tau: np.ndarray) -> StepOutput:
        if not (np.all(np.isfinite(self.q)) and np.all(np.isfinite(self.v))):
            raise StepFailed("the state became NaN/inf")
        cm = self.model()
        if self.push_force.any():  # as NativeEngine.step: applied, not logged
            tau = tau + base_force(self.setup.robot, self.q, self.push_force)
        st, out = cm.step(self.q, self.v, tau)
        if st != _abi.OK:
            raise StepFailed(f"compiled step: status {st}")
        feet, k = tuple(self.setup.feet), len(self.setup.feet)
        W, ec, vc = np.zeros((k, 6)), np.full(6 * k, np.nan), np.full(6 * k, np.nan)
        for j, f in enumerate(cm.active):
            i = feet.index(f)
            W[i] = out["wrenches"][j]
            ec[6 * i : 6 * i + 6] = out["ec"][6 * j : 6 * j + 6]
            vc[6 * i : 6 * i + 6] = out["vc"][6 * j : 6 * j + 6]
        halt = None
        err = float(np.abs(out["ec"]).max())
        limit = self.setup.scenario.max_contact_error
        if err > limit:
            halt = ("divergence", f"constraint error {err:.4g} exceeds max_contact_error {limit}")
        res = StepOutput(out["a"], W, ec, vc, out["limit_active"] > 0.5, halt)
        if out["stopped"]:  # a joint stopped at a limit at the end of the step
            J = np.zeros((k, 6))
            for j, f in enumerate(cm.active):
                J[feet.index(f)] = out["impulse_after"][6 * j : 6 * j + 6]
            res.info["impulse_after"] = J
        self.q, self.v = out["q_next"], out["v_next"]
        return res

    def settings(self) -> dict[str, Any]:
        return native.settings(self.setup.baumgarte, self.setup.scenario.joint_limits)

    def summary_items(self) -> dict[str, Any]:
        return dict(self._summary)

    def close(self) -> None:
        self._model = None
