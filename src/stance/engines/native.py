"""Our engine: the constrained dynamics of eq. (1)-(4), feet welded by schedule.

Each step solves eq. (4) at the current state with the active feet as 6-D bilateral
contacts (per-axis Baumgarte, :mod:`stance.dynamics`) and advances with the semi-implicit
scheme of :mod:`stance.integrator` (implicit joint damping, then symplectic Euler). With
``joint_limits`` (the default), a joint that reaches a limit of the robot file stops there
and is held until the dynamics pull it back (:mod:`stance.joint_limits`).

Contact switches (:meth:`NativeEngine.set_contacts`):

* lift-off: the foot's constraint rows are dropped; nothing jumps;
* touch-down: an inelastic impact. The velocity is projected onto the new constraint
  manifold in the metric of the mass matrix, ``v+ = argmin (v+ - v)^T H (v+ - v)`` subject
  to ``Jc v+ = 0`` for every active foot, i.e. ``v+ = v + H^-1 Jc^T Lambda`` with the contact
  impulses ``Lambda = -(Jc H^-1 Jc^T)^-1 Jc v`` [N s] (floor on foot, at the contact point,
  world axes: the same convention as the wrenches). This is Pinocchio's
  ``impulseDynamics`` with a zero restitution coefficient (checked against it in the
  tests). The foot is welded where it lands: the loop gives its target (its x, y and yaw
  at touch-down, on the floor plane, flat), and the Baumgarte terms correct what is left.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from stance import dynamics as dyn
from stance import integrator, joint_limits
from stance.dynamics import base_force
from stance.engines.base import StepFailed, StepOutput
from stance.errors import SimulationError
from stance.model.build import RobotModel


class NativeEngine:
    name = "stance"
    joint_friction_applied = False  # the servos' gearbox friction comes with the torques

    def __init__(
        self,
        robot: RobotModel,
        dt: float,
        gains: dyn.BaumgarteGains,
        max_contact_error: float,
        feet: tuple[str, ...] | None = None,
        scheme: str = "semi-implicit",
        joint_limits: bool = False,
    ):
        """``scheme``: one of :data:`stance.integrator.SCHEMES` (the default is the only one
        that is stable at the paper's 1 ms; the others are for accuracy studies)."""
        if scheme not in integrator.SCHEMES:
            raise ValueError(f"unknown scheme {scheme!r}; valid: {', '.join(integrator.SCHEMES)}")
        if joint_limits and scheme != "semi-implicit":
            raise ValueError("joint limits need the semi-implicit scheme")
        self.robot, self.dt, self.gains, self.scheme = robot, dt, gains, scheme
        self.joint_limits = joint_limits
        self.held: dict[int, int] = {}  # joints on a limit: index -> +1 upper, -1 lower
        self.max_contact_error = max_contact_error
        self.feet = tuple(robot.feet) if feet is None else tuple(feet)  # the log's foot order
        self.contacts: dyn.ContactSet | None = None
        self.q = robot.neutral()
        self.v = np.zeros(robot.nv)
        self.push_force = np.zeros(3)  # [N] world, at the base's centre of mass

    @classmethod
    def from_setup(cls, setup) -> NativeEngine:
        s = setup.scenario
        return cls(
            setup.robot,
            s.dt,
            setup.baumgarte,
            s.max_contact_error,
            setup.feet,
            joint_limits=s.joint_limits,
        )

    def supports(self, setup) -> str | None:
        return None

    def reset(self, q: np.ndarray, v: np.ndarray) -> None:
        self.q, self.v = np.array(q, dtype=float), np.array(v, dtype=float)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.q, self.v

    def settle(self) -> dict[str, Any]:
        return {}  # welded feet on the contact manifold: nothing to settle

    def set_contacts(self, contacts: dyn.ContactSet) -> np.ndarray | None:
        """Weld the feet of ``contacts``; an inelastic impact when a foot joins the set."""
        old = () if self.contacts is None else self.contacts.feet
        self.contacts = contacts
        if self.contacts is None or all(f in old for f in contacts.feet):
            return None
        v_plus, impulse = impact(self.robot, self.q, self.v, contacts)
        self.v = v_plus
        out = np.zeros((len(self.feet), 6))
        for i, f in enumerate(contacts.feet):
            out[self.feet.index(f)] = impulse[i]
        return out

    def push(self, force: np.ndarray) -> None:
        self.push_force = np.array(force, dtype=float)

    def step(self, tau: np.ndarray) -> StepOutput:
        q, v, contacts = self.q, self.v, self.contacts
        assert contacts is not None, "set_contacts before step"
        if self.push_force.any():
            tau = tau + base_force(self.robot, q, self.push_force)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            raise StepFailed("the state became NaN/inf")
        held = np.zeros(self.robot.n_joints, dtype=bool)
        stop_impulse = None
        try:
            if self.joint_limits:
                ls = joint_limits.step(
                    self.robot, q, v, tau, contacts, self.gains, self.dt, self.held
                )
                res, q_next, v_next = ls.result, ls.q_next, ls.v_next
                for j in ls.held:
                    held[j] = j not in ls.arrivals  # on its limit during this step
                self.held = ls.held
                stop_impulse = ls.impulse
            else:
                stepped = integrator.step(
                    self.robot, q, v, tau, contacts, self.gains, self.dt, scheme=self.scheme
                )
                res, q_next, v_next = stepped.dynamics, stepped.q_next, stepped.v_next
        except SimulationError as exc:
            raise StepFailed(str(exc)) from None
        if not np.all(np.isfinite(res.a)):
            raise StepFailed("accelerations NaN/inf (KKT singular?)")
        out = self._output(res, contacts, held)
        if stop_impulse is not None:  # a joint stopped at a limit at the end of this step
            J = np.zeros((len(self.feet), 6))
            for i, f in enumerate(contacts.feet):
                J[self.feet.index(f)] = stop_impulse[i]
            out.info["impulse_after"] = J
        self.q, self.v = q_next, v_next
        return out

    def _output(
        self, res: dyn.DynamicsResult, contacts: dyn.ContactSet, held: np.ndarray
    ) -> StepOutput:
        k = len(self.feet)
        W = np.zeros((k, 6))
        ec = np.full(6 * k, np.nan)
        vc = np.full(6 * k, np.nan)
        for i, f in enumerate(contacts.feet):
            j = self.feet.index(f)
            W[j] = res.wrenches[i]
            ec[6 * j : 6 * j + 6] = res.ec[6 * i : 6 * i + 6]
            vc[6 * j : 6 * j + 6] = res.vc[6 * i : 6 * i + 6]
        halt = None
        err = float(np.abs(res.ec).max())
        if err > self.max_contact_error:
            halt = (
                "divergence",
                f"constraint error {err:.4g} exceeds max_contact_error {self.max_contact_error}",
            )
        return StepOutput(res.a, W, ec, vc, held, halt)

    def close(self) -> None:
        pass

    def summary_items(self) -> dict[str, Any]:
        return {}

    def settings(self) -> dict[str, Any]:
        return settings(self.gains, self.joint_limits)


def settings(gains: dyn.BaumgarteGains, limits: bool = False) -> dict[str, Any]:
    """The physics of our engine (the same whichever implementation steps it)."""
    return {
        "joint_limits": "held at the robot file's limits (inelastic stop)" if limits else "none",
        "contacts": "bilateral 6-D welds by schedule, per-axis Baumgarte (eq. 1-4)",
        "integrator": "semi-implicit (implicit joint damping)",
        "baumgarte_kp": gains.kp.tolist(),
        "baumgarte_kd": gains.kd.tolist(),
        "touch_down": "inelastic impact (velocity projected in the H metric)",
    }


def impact(
    robot: RobotModel, q: np.ndarray, v: np.ndarray, contacts: dyn.ContactSet
) -> tuple[np.ndarray, np.ndarray]:
    """The velocity after an inelastic impact on ``contacts`` and the impulses (k, 6) [N s]
    (see the module docstring)."""
    H = dyn.dynamics_terms(robot, q, v).H
    Jc = dyn.contact_terms(robot, q, v, contacts).Jc
    HiJt = np.linalg.solve(H, Jc.T)  # (nv, m)
    S = Jc @ HiJt
    try:
        lam = np.linalg.solve(S, -Jc @ v)
    except np.linalg.LinAlgError:  # Jc rank-deficient (a leg of fewer than 6 joints, issue
        # 23): the least-squares, minimum-norm impulse, as the dynamics do (dyn.solve_kkt)
        lam = np.linalg.lstsq(S, -Jc @ v, rcond=None)[0]
    return v + HiJt @ lam, lam.reshape(-1, 6)
