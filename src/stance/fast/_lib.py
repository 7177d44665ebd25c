"""ctypes binding of ``stance_fast.cpp``: :class:`CompiledModel`, a robot and a run's
constants living in the compiled library, and its calls: the whole loop (:meth:`run`) and
each stage alone, for the parity tests (step, impact, controller, law, the QP law's tick,
one log row, the support polygon, the plan's references and load shares).

The C++ side holds a Pinocchio model rebuilt from the Python model (joint types, parents,
placements, inertias, armature, gravity and the contact frames, copied bit for bit) and
every constant of a run (contacts, gains, controller, law, plan, schedule). All arrays
cross as C-contiguous float64 / int32 numpy arrays; nothing is allocated per step.
"""

from __future__ import annotations

import ctypes as C
from collections.abc import Callable
from typing import Any

import numpy as np

from stance.fast._abi import (
    _JOINT_CODES,
    LAWS,
    LOG_KEYS,
    OK,
    PLAN_KEYS,
    QP_NOT_CONFIGURED,
    TRANSFERS,
    UnsupportedError,
    _Config,
    _d,
    _Dynamics,
    _Foot,
    _i,
    _Log,
    _ModelSpec,
    _pd,
    _pi,
    _QPConfig,
    _QPTick,
    _Result,
    _se3_rows,
    kinematics_error,
)
from stance.fast.setup import QPSetup, RunSetup
from stance.runlog import array_shapes

__all__ = ["CompiledModel", "RunSetup", "log_shapes"]
_FOOT_KEYS = ("x", "x_ref", "error", "u_x", "u_q")
# sf_qp_profile's values (cpp/profile.hpp): [us], "iterations" a count
QP_PROFILE_NAMES = (
    "tick",
    "command",
    "dynamics_terms",
    "build_and_bounds",
    "update_and_solve",
    "iterations",
    "update",
    "active_rows",
)


def log_shapes(N: int, nq: int, nv: int, k: int) -> dict[str, tuple[int, ...]]:
    """The shapes of the arrays of sf_run's log (:data:`LOG_KEYS`)."""
    n = nv - 6
    shapes = array_shapes(N, nq, nv, n, k) | {"tick_sigma": (N, k), "tick_ext": (N, k)}
    shapes |= {"plan_tau": (N, n), "plan_v": (N, n)}
    return {key: shapes["ref_at_limit" if key == "tick_limit" else key] for key in LOG_KEYS}


def model_spec(robot, feet: tuple[str, ...], arr: Callable[..., Any]) -> _ModelSpec:
    """The SfModelSpec of ``robot`` with the contact frames of ``feet``; ``arr(x, integer)``
    makes each array's pointer and keeps the array alive while the library reads it.
    Raises UnsupportedError for a joint the library does not build."""
    model = robot.model
    joints = range(1, model.njoints)
    codes = []
    for i in joints:
        name = model.joints[i].shortname()
        if name not in _JOINT_CODES:
            raise UnsupportedError(
                f"compiled step: joint {model.names[i]!r} is a {name}; valid: "
                f"{', '.join(_JOINT_CODES)}"
            )
        codes.append(_JOINT_CODES[name])
    inertia = [
        np.concatenate(
            [
                [model.inertias[i].mass],
                model.inertias[i].lever,
                model.inertias[i].inertia.ravel(),
            ]
        )
        for i in joints
    ]
    frames = [model.frames[robot.feet[f].contact_frame] for f in feet]
    return _ModelSpec(
        njoints=model.njoints - 1,
        type=arr(codes, True),
        parent=arr([model.parents[i] for i in joints], True),
        placement=arr([_se3_rows(model.jointPlacements[i]) for i in joints]),
        inertia=arr(inertia),
        armature=arr(model.armature),
        gravity=arr(model.gravity.linear),
        nframes=len(frames),
        frame_joint=arr([fr.parentJoint for fr in frames], True),
        frame_placement=arr([_se3_rows(fr.placement) for fr in frames]),
    )


class CompiledModel:
    """A RobotModel and a RunSetup living in the compiled library (one handle); under the QP
    law (``setup.law``), its QPSetup too."""

    def __init__(self, lib: C.CDLL, robot, setup: RunSetup, qp: QPSetup | None = None):
        self._lib = lib
        self.robot = robot
        self.setup = setup
        self.qp = qp
        if (setup.law == LAWS["qp"]) != (qp is not None):
            raise UnsupportedError("compiled step: a QP setup goes with the QP law, and only")
        self.nq, self.nv, self.k = robot.nq, robot.nv, len(setup.feet)
        for f in setup.feet:
            if len(robot.feet[f].leg_v) != 6:
                raise UnsupportedError(
                    f"compiled step: foot {f!r} has {len(robot.feet[f].leg_v)} leg joints; "
                    "valid: 6 (use the Python path)"
                )
        self._keep: list[np.ndarray] = []  # arrays the C++ side reads at construction
        spec = self._model_spec(robot, setup.feet)
        cfg = self._config(robot, setup)
        handle = lib.sf_new(C.byref(spec), C.byref(cfg))
        self._keep.clear()
        if not handle:
            raise UnsupportedError("compiled step: the library could not build this model")
        self._h: C.c_void_p | None = C.c_void_p(handle)
        if qp is not None:
            qcfg = self._qp_config(qp)
            st = lib.sf_qp_configure(self._h, C.byref(qcfg))
            self._keep.clear()
            if st != OK:
                raise UnsupportedError("compiled step: the library refused the QP law's settings")
        self.active = tuple(setup.feet[i] for i in np.flatnonzero(setup.initial_active))

    def __del__(self) -> None:
        h = getattr(self, "_h", None)
        if h is not None:
            self._lib.sf_free(h)
            self._h = None

    # ------------------------------------------------------------------ construction
    def _arr(self, x: Any, integer: bool = False) -> Any:
        a = _i(x) if integer else _d(x)
        self._keep.append(a)
        return _pi(a) if integer else _pd(a)

    def _model_spec(self, robot, feet: tuple[str, ...]) -> _ModelSpec:
        return model_spec(robot, feet, self._arr)

    def _config(self, robot, s: RunSetup) -> _Config:
        damping = np.concatenate([np.zeros(6), robot.damping])
        leg_v = [robot.feet[f].leg_v for f in s.feet]
        ints, dbls = s.int_arrays(), s.float_arrays()
        return _Config(
            nfeet=len(s.feet),
            contact_frame=self._arr(np.arange(len(s.feet)), True),
            damping=self._arr(damping),
            leg_v=self._arr(leg_v, True),
            **{key: self._arr(val, True) for key, val in ints.items()},
            **{key: self._arr(val) for key, val in dbls.items()},
            **s.numbers(),
        )

    def _qp_config(self, qp: QPSetup) -> _QPConfig:
        ints = ("reach_hip", "reach_ankle")
        args = {
            key: (self._arr(val, key in ints) if isinstance(val, np.ndarray) else val)
            for key, val in qp.fields().items()
        }
        return _QPConfig(**args)

    # ------------------------------------------------------------------------- calls
    def run(
        self,
        q0: np.ndarray,
        arrays: dict[str, np.ndarray] | None = None,
        stages: np.ndarray | None = None,
        servos: Any = None,
    ) -> tuple[dict[str, np.ndarray], _Result]:
        """The whole closed loop from q0 (v0 = 0): the log arrays (N rows) and the result.

        ``arrays``: the dict of a previous run to write into again (no allocation);
        ``stages`` (5,): add the ns spent in the law, the step, the log, the joint
        reference and the loop (timed run); ``servos``: servo actuation, their goals
        (an ``SfServos``, :mod:`stance.fast.servo_plan`; no stage times then). Afterwards
        the stage calls see the contacts the run ended with."""
        N = self.setup.n_steps + 1
        if arrays is None:
            arrays = {
                key: np.zeros(sh) for key, sh in log_shapes(N, self.nq, self.nv, self.k).items()
            }
        log = _Log(**{key: _pd(a) for key, a in arrays.items()})
        res = _Result()
        q0c = _d(q0)
        if servos is not None:
            if self._lib.sf_run_servos(self._h, _pd(q0c), C.byref(servos), C.byref(log),
                                       C.byref(res)) == -1:  # fmt: skip
                raise UnsupportedError("compiled step: the servos have no goals")
            return arrays, res
        st = None if stages is None else _pd(stages)
        self._lib.sf_run(self._h, _pd(q0c), C.byref(log), C.byref(res), st)
        return arrays, res

    def polygon(self) -> np.ndarray:
        """The support polygon of the current contacts (m, 2), CCW."""
        out = np.empty((4 * self.k, 2))
        n = self._lib.sf_polygon(self._h, _pd(out), len(out))
        return out[: min(n, len(out))].copy()

    def set_contacts(
        self,
        active: tuple[str, ...],
        targets: np.ndarray | None = None,
        q: np.ndarray | None = None,
    ) -> None:
        """The feet on the floor for the stage calls: ``active`` (names), ``targets``
        (k, 12) every foot's weld (None: kept), ``q`` the posture of the support polygon."""
        flags = _i([f in active for f in self.setup.feet])
        t = None if targets is None else _pd(_d(targets))
        qc = None if q is None else _d(q)
        if self._lib.sf_set_contacts(self._h, _pi(flags), t, None if qc is None else _pd(qc)):
            raise ValueError(f"no foot on the floor in {active}")
        self.active = tuple(f for f in self.setup.feet if f in active)

    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> tuple[int, dict[str, Any]]:
        """One semi-implicit step (stance.integrator.step) on the current contacts: status
        and the outputs (the active feet only, contact order)."""
        m = 6 * len(self.active)
        out: dict[str, Any] = {"q_next": np.empty(self.nq), "v_next": np.empty(self.nv)}
        out |= {"a": np.empty(self.nv), "wrenches": np.empty((m // 6, 6))}
        out |= {key: np.empty(m) for key in ("contact_acc", "uc", "ec", "vc", "impulse_after")}
        out["limit_active"] = np.empty(self.nv - 6)
        keys = ("a", "wrenches", "contact_acc", "uc", "ec", "vc", "limit_active", "impulse_after")
        dyn = _Dynamics(**{key: _pd(out[key]) for key in keys})
        qc, vc, tc = _d(q), _d(v), _d(tau)
        st = self._lib.sf_step(
            self._h, _pd(qc), _pd(vc), _pd(tc), _pd(out["q_next"]), _pd(out["v_next"]), C.byref(dyn)
        )
        out["kkt_rcond"] = dyn.kkt_rcond
        out["rank_deficient"] = bool(dyn.rank_deficient)
        out["stopped"] = bool(dyn.stopped)
        return st, out

    def impact(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """stance.engines.native.impact on the current contacts: (v+ (nv,), impulses (k_a, 6))."""
        qc, vc = _d(q), _d(v)
        v_plus, lam = np.empty(self.nv), np.empty((len(self.active), 6))
        st = self._lib.sf_impact(self._h, _pd(qc), _pd(vc), _pd(v_plus), _pd(lam))
        if st != OK:
            raise ValueError(f"compiled impact: status {st}")
        return v_plus, lam

    def replay(
        self, q: np.ndarray, v: np.ndarray, tau: np.ndarray
    ) -> tuple[int, np.ndarray, np.ndarray]:
        """One step from each state (q (n, nq), v (n, nv), tau (n, nv)) in one call: the
        dynamics alone. Returns (status, q_next (n, nq), v_next (n, nv))."""
        q, v, tau = _d(q), _d(v), _d(tau)
        qn, vn = np.empty_like(q), np.empty_like(v)
        st = self._lib.sf_dynamics_replay(
            self._h, len(q), _pd(q), _pd(v), _pd(tau), _pd(qn), _pd(vn)
        )
        return st, qn, vn

    def stepper(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray):
        """A lean per-call step for timing from Python: the pointers are made once and
        ``call()`` steps from (q, v, tau) (kept alive by the closure) into its own buffers,
        returning the status; the state does not advance."""
        q, v, tau = _d(q), _d(v), _d(tau)
        qn, vn = np.empty(self.nq), np.empty(self.nv)
        args = (self._h, _pd(q), _pd(v), _pd(tau), _pd(qn), _pd(vn), None)
        fn = self._lib.sf_step
        keep = (q, v, tau, qn, vn)

        def call() -> int:
            return fn(*args) if keep else -1

        return call

    def _feet(self, feet) -> dict[str, dict[str, Any]]:
        out = {}
        for i, name in enumerate(self.setup.feet):
            f = feet[i]
            out[name] = {key: np.array(getattr(f, key)) for key in _FOOT_KEYS}
            out[name]["sigma_min"] = f.sigma_min
            out[name]["damping"] = f.damping
        return out

    def command(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        transfer: str = "commanded",
        active: tuple[str, ...] | None = None,
    ) -> tuple[np.ndarray, dict[str, dict[str, Any]]]:
        """OperationalSpaceController.command with ``active`` on the floor (None: all):
        (u (n,), per foot)."""
        u = np.empty(self.nv - 6)
        feet = (_Foot * self.k)()
        res = _Result()
        qc, vc = _d(q), _d(v)
        flags = None if active is None else _pi(_i([f in active for f in self.setup.feet]))
        st = self._lib.sf_command(
            self._h, t, _pd(qc), _pd(vc), TRANSFERS[transfer], flags, _pd(u), feet, C.byref(res)
        )
        if st != OK:
            raise kinematics_error(st, res.value)
        return u, self._feet(feet)

    def law(
        self, t: float, q: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, dict[str, dict[str, Any]], np.ndarray]:
        """The run's law on the current contacts: (tau (nv,), u (n,), per foot, the planned
        wrenches (k_a, 6), NaN for the paper's law)."""
        tau, u = np.empty(self.nv), np.empty(self.nv - 6)
        W = np.full((len(self.active), 6), np.nan)
        feet = (_Foot * self.k)()
        res = _Result()
        qc, vc = _d(q), _d(v)
        st = self._lib.sf_law(
            self._h, t, _pd(qc), _pd(vc), _pd(tau), _pd(u), feet, _pd(W), C.byref(res)
        )
        if st != OK:
            raise kinematics_error(st, res.value)
        return tau, u, self._feet(feet), W

    def qp_law(self, t: float, q: np.ndarray, v: np.ndarray) -> dict[str, Any]:
        """One tick of the QP law on the current contacts (QPLaw.__call__; the solver kept
        from the last call): tau (nv,), u (n,), feet, a (nv,), wrenches (k_a, 6), status (0
        solved, 1 fell back), active, the QP's size (n_x, n_eq, n_in), proxsuite's
        iterations and status (its QPSolverOutput), resolves (the ticks since the run's start
        solved again at proxsuite's defaults: QPLaw.resolves)."""
        tau, u, a = np.empty(self.nv), np.empty(self.nv - 6), np.empty(self.nv)
        W = np.empty((len(self.active), 6))
        feet = (_Foot * self.k)()
        out, res = _QPTick(a=_pd(a), wrenches=_pd(W)), _Result()
        qc, vc = _d(q), _d(v)
        st = self._lib.sf_qp_law(
            self._h, t, _pd(qc), _pd(vc), _pd(tau), _pd(u), feet, C.byref(out), C.byref(res)
        )
        if st == QP_NOT_CONFIGURED:
            raise UnsupportedError("compiled step: this model's law is not the QP law")
        if st != OK:
            raise kinematics_error(st, res.value)
        keys: tuple[str, ...] = ("status", "active", "n_x", "n_eq", "n_in", "iterations")
        keys += ("solver_status", "resolves")
        return {"tau": tau, "u": u, "feet": self._feet(feet), "a": a, "wrenches": W} | {
            key: int(getattr(out, key)) for key in keys
        }

    def plan_ahead(
        self, t: np.ndarray, active: np.ndarray, q0: np.ndarray, v0: np.ndarray
    ) -> dict[str, np.ndarray]:
        """PlannedReference.advance at m ticks in one call (cpp/plan_ahead.hpp): times t
        (m,), active (m, k) flags of the plan's feet, from (q0, v0): Q (m + 1, nq) and V
        (m + 1, nv) the plan's states, per tick TAU (m, nv), SIGMA (m, k), EXT (m, k), AT
        (m, n) bool. Afterwards the stage calls see the contacts of the last tick."""
        m, k = len(t), self.k
        out = {
            "Q": np.empty((m + 1, self.nq)),
            "V": np.empty((m + 1, self.nv)),
            "TAU": np.empty((m, self.nv)),
            "SIGMA": np.empty((m, k)),
            "EXT": np.empty((m, k)),
            "AT": np.empty((m, self.nv - 6)),
        }
        res = _Result()
        tc, ac, qc, vc = _d(t), _i(active), _d(q0), _d(v0)
        st = self._lib.sf_plan_ahead(
            self._h, m, _pd(tc), _pi(ac), _pd(qc), _pd(vc),
            *(_pd(out[key]) for key in ("Q", "V", "TAU", "SIGMA", "EXT", "AT")), C.byref(res),
        )  # fmt: skip
        if st == QP_NOT_CONFIGURED:
            raise UnsupportedError("compiled step: this model's law is not the QP law")
        if st != OK:
            raise kinematics_error(st, res.value)
        last = active[-1] if m else None
        if last is not None:
            self.active = tuple(f for f, on in zip(self.setup.feet, last, strict=True) if on)
        out["AT"] = out["AT"] > 0.5
        return out

    def qp_replay(self, t: np.ndarray, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The QP law at the states (t (n,), q (n, nq), v (n, nv)) in order, in one call, on
        the current contacts (a timing loop without a Python call per tick): tau (n, nv)."""
        t, q, v = _d(t), _d(q), _d(v)
        tau = np.empty((len(t), self.nv))
        res = _Result()
        st = self._lib.sf_qp_replay(self._h, len(t), _pd(t), _pd(q), _pd(v), _pd(tau), C.byref(res))
        if st == QP_NOT_CONFIGURED:
            raise UnsupportedError("compiled step: this model's law is not the QP law")
        if st != OK:
            raise kinematics_error(st, res.value)
        return tau

    def qp_profile(self, t: float, q: np.ndarray, v: np.ndarray, reps: int = 200) -> dict:
        """The QP law's pieces at (t, q, v) on the current contacts, each the best of 20
        batches of ``reps`` (sf_qp_profile): times [us] and the last solve's iterations."""
        out = np.zeros(len(QP_PROFILE_NAMES))
        st = self._lib.sf_qp_profile(self._h, t, _pd(_d(q)), _pd(_d(v)), reps, _pd(out))
        if st == QP_NOT_CONFIGURED:
            raise UnsupportedError("compiled step: this model's law is not the QP law")
        if st != OK:
            raise kinematics_error(st, 0.0)
        times = {k: x / 1000 for k, x in zip(QP_PROFILE_NAMES, out, strict=True)}
        return times | {"iterations": int(out[5])}

    def row(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray,
        joint_ref: np.ndarray,
        ref_sigma: np.ndarray,
    ) -> dict[str, np.ndarray]:
        """One log row (Recorder.record) on the current contacts: every array of sf_run's
        log with one row."""
        arrays = {key: np.zeros(sh) for key, sh in log_shapes(1, self.nq, self.nv, self.k).items()}
        log = _Log(**{key: _pd(a) for key, a in arrays.items()})
        res = _Result()
        args = [_d(x) for x in (q, v, tau, joint_ref, ref_sigma)]
        st = self._lib.sf_row(self._h, t, *[_pd(a) for a in args], C.byref(log), C.byref(res))
        if st != OK:
            raise kinematics_error(st, res.value)
        return {key: a[0] for key, a in arrays.items() if key not in PLAN_KEYS}

    def reference(self, t: float, owner: str | None = None) -> tuple[np.ndarray, ...]:
        """The plan at t: the torso's displacement (owner None) or a foot's own motion;
        (s, sd, sdd), (6,) each (TorsoTrajectory.evaluate)."""
        i = 0 if owner is None else 1 + self.setup.feet.index(owner)
        out = [np.empty(6) for _ in range(3)]
        self._lib.sf_reference(self._h, t, i, *[_pd(x) for x in out])
        return tuple(out)

    def load_share(self, foot: str, t: float) -> float:
        """The law's load share of ``foot`` at t (Plan.load_share)."""
        return float(self._lib.sf_load_share(self._h, self.setup.feet.index(foot), t))
