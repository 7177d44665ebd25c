"""The compiled law in another engine's step-by-step loop (issue 26 item 2): the library's
eq. (12), inverse-dynamics or QP law (the same operations as :mod:`stance.control`'s, as the
fused loop runs them) called once a controller tick through one C call, for the MuJoCo
engine, whose loop stays in Python around ``mj_step``.

:class:`CompiledLaw` is a :class:`stance.control.law.Law`: the loop hands it (t, q, v) and
the active contacts; it welds the library's feet to the contacts' targets when they change
(``sf_set_contacts``), calls ``sf_qp_law`` (the QP law, its solver kept between ticks as the
Python's is) or ``sf_law`` (the others) and returns the LawOutput the Python law would:
the torques, the controller's command per foot, the planned wrenches and the QP's status.
Its ``problem.x`` holds the solve's accelerations, which the joint reference of one QP a
tick integrates (:class:`stance.run.reference.SolvedReference`). The Python law stays the
reference (``--step python``); ``tests/test_fast_law.py`` compares them tick by tick and
run by run.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

from stance.control.law import LawOutput
from stance.control.operational import FootCommand, KinematicCommand
from stance.fast import _abi, _lib
from stance.fast import library as fast
from stance.fast.run import law_unsupported, make_qp_setup, make_run_setup


def unavailable_reason(setup) -> str | None:
    """Why the compiled law cannot stand in for ``setup``'s law (one line), None if it can."""
    return fast.unavailable_reason() or law_unsupported(setup)


class CompiledLaw:
    """``law`` (the setup's Python law, whose settings it copies) in the library."""

    compiled = True  # the loop's summary: law_step

    def __init__(self, setup, law, reference) -> None:
        """``reference``: the joint reference's controller (transfer 'realized', with its
        limit step), as for :class:`stance.engines.compiled.CompiledEngine`."""
        lib = fast._library()
        if lib is None:
            raise _abi.UnsupportedError(f"compiled law: {fast.unavailable_reason()}")
        self.name, self.controller = law.name, law.controller
        self.settings = getattr(law, "settings", None)
        self.feet = tuple(setup.feet)
        self._setup, self._reference, self._law, self._lib = setup, reference, law, lib
        self._cm: _lib.CompiledModel | None = None  # made at the first call (see model)
        self._targets = np.zeros((0, 12))  # (k, 12) every foot's weld, t = 0's (model)
        self._welded: Any = None  # the ContactSet welded (held: its identity is the key)
        self.problem = SimpleNamespace(x=np.zeros(setup.robot.nv))

    @property
    def model(self) -> _lib.CompiledModel:
        """The library's model of the law, made when first used (a law that only gives its
        controller and its plan's twin, as a compiled loop's on the servos, costs none)."""
        if self._cm is None:
            setup, law = self._setup, self._law
            run_setup = make_run_setup(setup, law, self._reference, law_only=True)
            qp = make_qp_setup(setup, law) if law.name == "qp" else None
            self._cm = _lib.CompiledModel(self._lib, setup.robot, run_setup, qp)
            self._targets = run_setup.target.copy()
        return self._cm

    def twin(self, law) -> CompiledLaw:
        """Another Python law of the same setup (a plan's: its own solver and state) in the
        library, as this one is."""
        return CompiledLaw(self._setup, law, self._reference)

    def plan_ahead(self, t: np.ndarray, feet: list[tuple[str, ...]], q0, v0) -> dict:
        """The QP plan of :class:`stance.run.reference.PlannedReference` (this law its plan's)
        at the ticks t (m,) with ``feet`` on the floor at each, from its (q0, v0), in one
        call (:meth:`stance.fast._lib.CompiledModel.plan_ahead`): a foot joining the
        contacts welded where the plan has it, as PlannedReference.advance does."""
        active = np.array([[f in on for f in self.feet] for on in feet], dtype=int)
        out = self.model.plan_ahead(np.asarray(t, dtype=float), active.reshape(-1, len(self.feet)),
                                  q0, v0)  # fmt: skip
        self._welded = None  # the library's contacts are the last tick's now
        return out

    def _weld(self, contacts) -> None:
        """The library's feet on the floor where ``contacts`` puts them (when it changed)."""
        if contacts is self._welded:
            return
        cm = self.model
        by_foot = dict(zip(contacts.feet, contacts.targets, strict=True))
        for i, f in enumerate(self.feet):
            if f in by_foot:
                self._targets[i] = _abi._se3_rows(by_foot[f])
        cm.set_contacts(tuple(contacts.feet), self._targets)
        self._welded = contacts

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, contacts) -> LawOutput:
        self._weld(contacts)
        if self.name == "qp":
            got = self.model.qp_law(t, q, v)
            tau, u, feet, W = got["tau"], got["u"], got["feet"], got["wrenches"]
            self.problem.x = got["a"]
            diag = {"qp_status": float(got["status"]), "qp_active": float(got["active"])}
        else:
            tau, u, feet, W = self.model.law(t, q, v)
            W = None if np.isnan(W).all() else W
            diag = {}
        command = KinematicCommand(u, {f: FootCommand(**feet[f]) for f in self.feet if f in feet})
        return LawOutput(tau, command, W, diag)
