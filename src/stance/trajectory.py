"""Desired torso trajectories of eq. (5a)-(5c), with analytic derivatives.

Two profiles, both of duration ``t_f`` with ``f = 1 / t_f``:

* ramp, eq. (5a)-(5b): ``x(t) = x0 + p (t - sin(2 pi f t) / (2 pi f))``, ``p = d / t_f``;
  it moves by ``d`` with zero velocity and zero acceleration at both ends;
* swing ("vaiven"), eq. (5c): ``z(t) = z0 + d/2 (1 - cos(2 pi f t))``; it rises by ``d``
  at ``t_f / 2`` and comes back, with zero velocity at both ends. Its acceleration at
  the ends is ``d/2 (2 pi f)^2``, NOT zero, although the paper says both profiles
  have "aceleraciones nulas en la frontera": the reference steps in acceleration at
  t = 0 and t = t_f.

After ``t_f`` each profile holds its final value. Any of the six axes (x, y, z,
roll, pitch, yaw) can use either profile.

A :class:`TorsoTrajectory` (any six-axis displacement: the torso's, or a swing foot's) is a
sum of profiles, each on one axis and starting at its own time ``t0``: the paper's is six
profiles from t = 0; a sequence of moves (shift the weight, lift a foot, hold, put it down)
is the same ramp of eq. (5a) on successive intervals, each starting where the last ended.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

AXES = ("x", "y", "z", "roll", "pitch", "yaw")


@dataclass(frozen=True)
class Profile:
    """One axis of eq. (5): ``kind`` 'ramp' (5a, 5b) or 'swing' (5c), amplitude ``d``."""

    kind: str
    d: float  # [m] or [rad]
    t_f: float  # [s] duration
    t0: float = 0.0  # [s] start: the profile acts on [t0, t0 + t_f]
    axis: int = 0  # 0..5, AXES order (used by TorsoTrajectory)

    def __post_init__(self) -> None:
        if self.kind not in ("ramp", "swing"):
            raise ValueError(f"profile kind {self.kind!r}; valid: 'ramp', 'swing'")
        if not self.t_f > 0:
            raise ValueError(f"t_f = {self.t_f}; valid: t_f > 0")
        if self.axis not in range(6):
            raise ValueError(f"profile axis {self.axis}; valid: 0..5 ({', '.join(AXES)})")

    def evaluate(self, t: float | np.ndarray) -> tuple[Any, Any, Any]:
        """Displacement, velocity and acceleration from the start value at time ``t``
        (floats for a float ``t``, arrays of its shape otherwise)."""
        if isinstance(t, float | int):
            return self._at(float(t))
        t = np.asarray(t, dtype=float) - self.t0
        w = 2.0 * np.pi / self.t_f
        active = (t >= 0.0) & (t <= self.t_f)
        tc = np.clip(t, 0.0, self.t_f)
        if self.kind == "ramp":
            p = self.d / self.t_f
            s = p * (tc - np.sin(w * tc) / w)
            sd = np.where(active, p * (1.0 - np.cos(w * tc)), 0.0)
            sdd = np.where(active, p * w * np.sin(w * tc), 0.0)
        else:
            s = self.d / 2.0 * (1.0 - np.cos(w * tc))
            sd = np.where(active, self.d / 2.0 * w * np.sin(w * tc), 0.0)
            sdd = np.where(active, self.d / 2.0 * w**2 * np.cos(w * tc), 0.0)
        return s, sd, sdd

    def _at(self, t: float) -> tuple[float, float, float]:
        """:meth:`evaluate` at one time: the same operations on floats (a control tick)."""
        t -= self.t0
        w = 2.0 * np.pi / self.t_f
        active = 0.0 <= t <= self.t_f
        tc = min(max(t, 0.0), self.t_f)
        if self.kind == "ramp":
            p = self.d / self.t_f
            s = p * (tc - float(np.sin(w * tc)) / w)
            sd = p * (1.0 - float(np.cos(w * tc))) if active else 0.0
            sdd = p * w * float(np.sin(w * tc)) if active else 0.0
        else:
            s = self.d / 2.0 * (1.0 - float(np.cos(w * tc)))
            sd = self.d / 2.0 * w * float(np.sin(w * tc)) if active else 0.0
            sdd = self.d / 2.0 * w**2 * float(np.cos(w * tc)) if active else 0.0
        return s, sd, sdd


@dataclass(frozen=True)
class TorsoTrajectory:
    """Desired displacement from a start pose: (x, y, z, roll, pitch, yaw), eq. (5).

    ``evaluate`` gives displacement, velocity and acceleration, each (6,), in the
    world frame (linear first): the sum of the profiles on each axis. The paper's torso
    keeps its orientation: the angular profiles default to zero.
    """

    profiles: tuple[Profile, ...]  # any number, each on its axis

    @classmethod
    def paper(
        cls,
        dx: float,
        dy: float,
        dz: float,
        t_f: float,
        droll: float = 0.0,
        dpitch: float = 0.0,
        dyaw: float = 0.0,
    ) -> TorsoTrajectory:
        """Ramps on x, y (eq. 5a, 5b), a swing on z (eq. 5c), ramps on the angles."""
        return cls(
            (
                Profile("ramp", dx, t_f, axis=0),
                Profile("ramp", dy, t_f, axis=1),
                Profile("swing", dz, t_f, axis=2),
                Profile("ramp", droll, t_f, axis=3),
                Profile("ramp", dpitch, t_f, axis=4),
                Profile("ramp", dyaw, t_f, axis=5),
            )
        )

    @classmethod
    def still(cls) -> TorsoTrajectory:
        """No motion: zero displacement at all times."""
        return cls(())

    @classmethod
    def moves(cls, moves: list[tuple[float, float, np.ndarray]]) -> TorsoTrajectory:
        """Successive eq. (5a) ramps: each (t0 [s], duration [s], displacement (6,)) moves by
        that displacement (from where the previous moves left it) with zero velocity and
        acceleration at both ends. Zero components add no profile."""
        profiles = []
        for t0, duration, d in moves:
            for axis, di in enumerate(np.asarray(d, dtype=float)):
                if di != 0.0:
                    profiles.append(Profile("ramp", float(di), duration, t0, axis))
        return cls(tuple(profiles))

    @property
    def t_f(self) -> float:
        """When the last profile ends [s] (0 without profiles)."""
        return max((p.t0 + p.t_f for p in self.profiles), default=0.0)

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        out = [[0.0] * 6 for _ in range(3)]
        for p in self.profiles:
            for row, x in zip(out, p.evaluate(t), strict=True):
                row[p.axis] += float(x)
        return np.array(out[0]), np.array(out[1]), np.array(out[2])

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised evaluate: three (len(times), 6) arrays."""
        times = np.asarray(times, dtype=float)
        out = np.zeros((3, len(times), 6))
        for p in self.profiles:
            s, sd, sdd = p.evaluate(times)
            out[0, :, p.axis] += s
            out[1, :, p.axis] += sd
            out[2, :, p.axis] += sdd
        return out[0], out[1], out[2]
