"""The Engine protocol: what the closed loop asks of a physics engine.

An engine holds the state (Pinocchio ``q`` (nq,), ``v`` (nv,)); each step it solves the
dynamics at that state under the generalized forces ``tau`` held over the step, reports what
it found there (:class:`StepOutput`: accelerations, the floor's wrench on every foot,
constraint errors, joints held at a limit) and advances by ``dt``. The loop tells it which
feet are on the floor (:meth:`Engine.set_contacts`); an engine that finds contacts itself
(MuJoCo) takes that as information only. :meth:`Engine.supports` says, with a reason,
whether it can run a setup, so the loop never branches on engine names.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from stance.dynamics import ContactSet


@dataclass(eq=False)
class StepOutput:
    """What an engine found at the start of a step (the log's row), for every foot."""

    a: np.ndarray  # (nv,) acceleration
    wrenches: np.ndarray  # (k, 6) floor on foot (f [N], n [N m]) at the contact point, world
    ec: np.ndarray  # (6k,) contact position/orientation error [m | rad], NaN for a free foot
    vc: np.ndarray  # (6k,) contact velocity [m/s | rad/s], NaN for a free foot
    limit_active: np.ndarray  # (n,) bool: the engine holds this joint at a limit
    halt: tuple[str, str] | None = None  # (event kind, message): record the row, then stop
    info: dict[str, Any] = field(default_factory=dict)  # engine-specific; "impulse_after":
    # (k, 6) [N s] an impulse of the floor at the end of the step (a joint stopped at a limit)


class StepFailed(Exception):
    """The step could not be taken (NaN state, singular dynamics): nothing to record."""


class Engine(Protocol):
    name: str
    dt: float  # [s] the log's step
    joint_friction_applied: bool  # the engine applies the servos' gearbox friction itself

    def supports(self, setup: Any) -> str | None:
        """None when this engine can run the setup, else the reason in one line."""
        ...

    def reset(self, q: np.ndarray, v: np.ndarray) -> None: ...

    def settle(self) -> dict[str, Any]:
        """Let the contacts settle before t = 0 where the engine's contacts are soft (the
        posture held); returns what moved (empty when the engine does nothing)."""
        ...

    def state(self) -> tuple[np.ndarray, np.ndarray]: ...

    def set_contacts(self, contacts: ContactSet) -> np.ndarray | None:
        """The feet now on the floor and where; returns the impulse (k, 6) [N s] of an
        inelastic touch-down where the engine applies one (None: it does not)."""
        ...

    def step(self, tau: np.ndarray) -> StepOutput:
        """Solve at the current state under tau (nv,), then advance by dt; raises
        StepFailed when the step cannot be taken."""
        ...

    def push(self, force: np.ndarray) -> None:
        """Apply ``force`` (3,) [N], world axes, at the base body's centre of mass from the
        next step on, until the next call (zeros: none): a push on the torso."""
        ...

    def settings(self) -> dict[str, Any]:
        """The engine's settings, for the summary."""
        ...

    def summary_items(self) -> dict[str, Any]:
        """What the engine adds to a run's summary (e.g. MuJoCo's settings)."""
        ...

    def close(self) -> None:
        """Release what the engine holds (called once, at the end of a run)."""
        ...


@runtime_checkable
class FusedEngine(Protocol):
    """An engine that runs the whole closed loop itself (our engine's compiled loop,
    MuJoCo's in the library), filling the same log the step-by-step loop would."""

    def run_fused(
        self, setup: Any, law: Any, recorder: Any
    ) -> tuple[int, tuple[float, str, str] | None]:
        """Fill ``recorder``'s arrays; returns (rows logged, (t, kind, message) of the
        ending, or None when the run completed)."""
        ...
