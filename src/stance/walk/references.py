"""A walk's references in the world: each sole's pose, the CoM, the torso (issue 13).

* **Swing feet**: from lift-off to touch-down the sole's centre moves horizontally and in yaw
  along the ramp of eq. (5a), ``s = tau - sin(2 pi tau) / 2 pi`` (zero velocity and
  acceleration at both ends), or with ``[walk] swing_accel`` below 0.5 along a ramp that
  cruises between two half-cosine speed changes (a lower peak speed for the servos,
  :func:`swing_ramp`), and rises by ``64 h tau^3 (1 - tau)^3`` (the clearance ``h``
  at mid-swing; zero height, velocity and acceleration at both ends: it lands flat and at
  rest). Where the straight path would pass the stance sole closer than the clearance, it
  bows outward by the same bump.
* **ZMP reference**: at the stance sole's centre in single support; from one sole's centre
  to the next in double support (the ramp again); before the first step it holds at the
  CoM's projection for the first :data:`START_HOLD` of the start's double support, then
  moves to the first stance sole (a robot at rest cannot follow a reference that moves at
  once: the preview would kick the CoM, 1.4 m/s^2 instead of 0.17); after the last step it
  moves to the middle of the feet in the first :data:`END_SHIFT` of the end's double
  support and stays there, so that the CoM comes to rest over it before the run ends.
* **CoM**: the LIPM's preview control of that ZMP (:mod:`stance.walk.lipm`), at the start
  posture's CoM height; between its samples the jerk is constant (exact).
* **Torso**: upright, its heading the mean of the feet's, its horizontal position the CoM's
  less the start posture's CoM-to-torso offset (turned with the heading), its height fixed.

:meth:`WalkReferences.relative` turns these into the operational-space controller's foot
references relative to the torso (eq. 9-11), with derivatives by central differences of
these smooth (C2) references.
"""

from __future__ import annotations

import bisect
from dataclasses import replace

import numpy as np
import pinocchio as pin

from stance.walk.footsteps import Footstep, gaps, rotation, sole_polygon, sole_polygons
from stance.walk.lipm import com_from_zmp, preview_gains

FD = 1e-4  # [s] the central differences' step for the relative references' rates
START_HOLD = 0.4  # fraction of the start's double support with the ZMP reference held
END_SHIFT = 0.5  # fraction of the end's double support the ZMP reference takes to the middle


def ramp(tau: float) -> float:
    tau = min(max(tau, 0.0), 1.0)
    return tau - np.sin(2 * np.pi * tau) / (2 * np.pi)


def ramps(tau: np.ndarray) -> np.ndarray:
    """:func:`ramp` element-wise (the same operations)."""
    tau = np.minimum(np.maximum(tau, 0.0), 1.0)
    return tau - np.sin(2 * np.pi * tau) / (2 * np.pi)


def swing_ramp(tau: float, accel: float = 0.5) -> float:
    """The swing's horizontal progress in [0, 1]: its speed rises along a half cosine over the
    first ``accel`` of the swing, holds, and falls over the last ``accel`` (zero speed and
    acceleration at both ends). ``accel = 0.5`` is eq. (5a)'s ramp (peak speed 2 x the mean);
    a smaller one moves the foot at a lower peak speed, ``1 / (1 - accel)`` x the mean (0.25:
    1.33), with higher accelerations, ``pi / (2 accel (1 - accel))`` x the mean over the swing."""
    tau = min(max(tau, 0.0), 1.0)
    if accel >= 0.5:
        return ramp(tau)
    peak = 1.0 / (1.0 - accel)

    def rise(x: float) -> float:  # integral of peak (1 - cos(pi x / accel)) / 2
        return 0.5 * peak * (x - accel / np.pi * np.sin(np.pi * x / accel))

    if tau <= accel:
        return rise(tau)
    if tau >= 1.0 - accel:
        return 1.0 - rise(1.0 - tau)
    return rise(accel) + peak * (tau - accel)


def bump(tau: float) -> float:
    tau = min(max(tau, 0.0), 1.0)
    return 64.0 * tau**3 * (1.0 - tau) ** 3


def swing_ramps(tau: np.ndarray, accel: float) -> np.ndarray:
    """:func:`swing_ramp`, element-wise."""
    tau = np.minimum(np.maximum(tau, 0.0), 1.0)
    if accel >= 0.5:
        return ramps(tau)
    peak = 1.0 / (1.0 - accel)

    def rise(x):
        return 0.5 * peak * (x - accel / np.pi * np.sin(np.pi * x / accel))

    out = rise(accel) + peak * (tau - accel)
    out = np.where(tau >= 1.0 - accel, 1.0 - rise(1.0 - tau), out)
    return np.where(tau <= accel, rise(tau), out)


def bumps(tau: np.ndarray) -> np.ndarray:
    """:func:`bump`, element-wise."""
    tau = np.minimum(np.maximum(tau, 0.0), 1.0)
    return 64.0 * tau**3 * (1.0 - tau) ** 3


def _steps_by_foot(steps: list[Footstep]) -> dict[str, tuple[list[int], list, list]]:
    """Per foot, its steps' indices, lift-off and touch-down times, where they follow one
    another (each lands before the next lifts): a step and a last landing are then found by
    bisection instead of a pass over the walk (the same answers). A foot whose steps do not
    is left out (the pass)."""
    out: dict[str, tuple[list[int], list, list]] = {}
    for foot in {s.foot for s in steps}:
        ids = [i for i, s in enumerate(steps) if s.foot == foot]
        lifts = [steps[i].t_lift for i in ids]
        lands = [steps[i].t_land for i in ids]
        ordered = all(a <= b for a, b in zip(lifts, lands, strict=True)) and all(
            b < a for b, a in zip(lands, lifts[1:], strict=False)
        )
        if ordered:
            out[foot] = (ids, lifts, lands)
    return out


class WalkReferences:
    def __init__(
        self,
        robot,
        q0: np.ndarray,
        steps: list[Footstep],
        start: dict[str, tuple[float, float, float]],
        t_end: float,
        height: float,
        floor_z: float,
        T: float,
        sole_size: dict[str, tuple[float, float]],
        clearance: float,
        preview: float = 1.6,
        horizon: float = 0.0,
        swing_accel: float = 0.5,
    ):
        """``horizon`` [s]: the run's duration, when it goes on after the walk's ``t_end``;
        ``swing_accel``: see :func:`swing_ramp`."""
        self.robot, self.steps, self.start, self.t_end = robot, steps, start, t_end
        self._memo: dict[tuple, tuple] = {}  # (what, foot, t) -> value: a tick asks many times
        self._by_foot = _steps_by_foot(steps)
        self._turns: dict[float, tuple[np.ndarray, np.ndarray]] = {}  # see _turn
        self.height, self.floor_z, self.T = height, floor_z, T
        self.swing_accel = swing_accel
        self.sole_size, self.clearance = sole_size, clearance
        model, data = robot.model, robot.data
        pin.framesForwardKinematics(model, data, q0)
        c0 = pin.centerOfMass(model, data, q0).copy()
        self.torso0 = q0[:3].copy()
        self.c0 = c0
        heading0 = self._heading(0.0)
        self.offset = rotation(-heading0) @ (c0[:2] - q0[:2])  # CoM - torso, heading frame
        self.tip = {}  # the contact frame from the sole's centre, in the foot's frame
        for f, ids in robot.feet.items():
            Ms, Mc = data.oMf[ids.sole_frame], data.oMf[ids.contact_frame]
            self.tip[f] = Ms.rotation.T @ (Mc.translation - Ms.translation)
        self.detour = {i: self._detour(s) for i, s in enumerate(steps)}
        # the CoM planned to the run's end (or the walk's, the later) and two samples past
        # it, so that every reference a run asks for, central differences included (t +
        # FD), lies inside the plan: a CoM clamped beyond its last sample made the law's
        # acceleration spike there. The preview control is causal and holds the ZMP
        # reference after the walk, so the samples before are unchanged.
        n = int(np.ceil(max(t_end, horizon) / T)) + 3
        self.times = np.arange(n) * T
        zmp = zmp_references(self, self.times)
        gains = self._gains = preview_gains(T, c0[2] - floor_z, preview)
        self.shifts: dict[int, list[tuple[float, np.ndarray]]] = {}  # see retarget
        self._planned: dict[int, Footstep] = {}  # a re-targeted step as it lifted off
        self.com_x, self.zmp_x = com_from_zmp(gains, zmp[:, 0], np.array([c0[0], 0, 0]))
        self.com_y, self.zmp_y = com_from_zmp(gains, zmp[:, 1], np.array([c0[1], 0, 0]))
        self.zmp_ref = zmp

    # ------------------------------------------------------------------ soles
    def _step_of(self, foot: str, t: float) -> tuple[int, Footstep] | None:
        """The step moving ``foot`` at t, if any."""
        index = self._by_foot.get(foot)
        if index is not None:  # the one step whose lift-off is the last before t
            ids, lifts, lands = index
            j = bisect.bisect_right(lifts, t) - 1
            return (ids[j], self.steps[ids[j]]) if j >= 0 and t <= lands[j] else None
        for i, s in enumerate(self.steps):
            if s.foot == foot and s.t_lift <= t <= s.t_land:
                return i, s
        return None

    def _rest(self, foot: str, t: float) -> tuple[float, float, float]:
        """Where ``foot`` stands at t when not swinging: its last landing."""
        index = self._by_foot.get(foot)
        if index is not None:
            ids, _, lands = index
            j = bisect.bisect_right(lands, t)
            return self.steps[ids[j - 1]].land if j else self.start[foot]
        pose = self.start[foot]
        for s in self.steps:
            if s.foot == foot and s.t_land <= t:
                pose = s.land
        return pose

    def _detour(self, s: Footstep) -> float:
        """How far [m] the swing bows outward to clear the stance sole (0 if it need not)."""
        stance = sole_polygon(self._rest(s.stance, s.t_lift), self.sole_size[s.stance])
        tau = np.linspace(0.0, 1.0, 21)
        for d in np.arange(0.0, 0.1, 1e-3):  # the swing's 21 soles at once
            swing = sole_polygons(*self.swing_xys(s, tau, d), self.sole_size[s.foot])
            if (gaps(swing, stance) >= self.clearance).all():
                return float(d)
        return 0.1

    def swing_xys(
        self, s: Footstep, tau: np.ndarray, d: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_swing_xy` at each tau (the same operations element-wise): x, y, yaw (m,)."""
        a, b = np.array(s.start), np.array(s.land)
        r = swing_ramps(tau, self.swing_accel)
        x = a[0] + r * (b[0] - a[0])
        y = a[1] + r * (b[1] - a[1])
        here = np.array(self._rest(s.stance, s.t_lift)[:2])
        side = np.sign(rotation(-b[2]) @ (b[:2] - here))[1]
        heading = a[2] + r * (b[2] - a[2])
        out = side * d * bumps(tau)  # times rotation(heading) @ (0, 1) = (-sin, cos): exact
        return x + out * -np.sin(heading), y + out * np.cos(heading), heading

    def _swing_xy(self, s: Footstep, tau: float, d: float) -> tuple[float, float, float]:
        a, b = np.array(s.start), np.array(s.land)
        r = swing_ramp(tau, self.swing_accel)
        xy = a[:2] + r * (b[:2] - a[:2])
        side = np.sign(rotation(-b[2]) @ (b[:2] - np.array(self._rest(s.stance, s.t_lift)[:2])))[1]
        xy = xy + side * d * bump(tau) * (rotation(a[2] + r * (b[2] - a[2])) @ np.array([0.0, 1.0]))
        return float(xy[0]), float(xy[1]), float(a[2] + r * (b[2] - a[2]))

    def _swing(self, s: Footstep, tau: float, d: float) -> tuple[float, float, float, float]:
        x, y, yaw = self._swing_xy(s, tau, d)
        return x, y, self.height * bump(tau), yaw

    def sole(self, foot: str, t: float) -> tuple[np.ndarray, float]:
        """The sole's centre (3,) [m] and its yaw [rad] at t (world)."""
        p, yaw = self._memoized(("sole", foot, t), lambda: self._sole(foot, t))
        return p.copy(), yaw

    def _sole(self, foot: str, t: float) -> tuple[np.ndarray, float]:
        hit = self._step_of(foot, t)
        if hit is None:
            x, y, yaw = self._rest(foot, t)
            return np.array([x, y, self.floor_z]), yaw
        i, s = hit
        tau = (t - s.t_lift) / (s.t_land - s.t_lift)
        x, y, z, yaw = self._swing(self._planned.get(i, s), tau, self.detour[i])
        for tau0, d in self.shifts.get(i, ()):  # re-targeted: blended in from tau0
            r = ramp((tau - tau0) / (1.0 - tau0)) if tau > tau0 else 0.0
            x, y = x + r * d[0], y + r * d[1]
        return np.array([x, y, self.floor_z + z]), yaw

    # ------------------------------------------------------------------ step adjustment
    def retarget(self, i: int, land: tuple[float, float, float], t: float) -> int:
        """Move step ``i``'s landing to ``land`` from ``t`` [s] on (stance.walk.adapt): its
        swing adds ``ramp((tau - tau0) / (1 - tau0)) (land - old)`` from its phase ``tau0`` at
        ``t`` (no jump: zero offset, rate and acceleration there), and every later footstep
        moves by the same (a start where it is a moved landing). Returns the footsteps moved.
        The ZMP and CoM are not planned again here: :meth:`replan`."""
        s = self.steps[i]
        d = np.array(land[:2]) - np.array(s.land[:2])
        tau0 = min(max((t - s.t_lift) / (s.t_land - s.t_lift), 0.0), 1.0 - 1e-6)
        self._planned.setdefault(i, s)
        self.shifts.setdefault(i, []).append((tau0, d))
        self.steps[i] = replace(s, land=(float(land[0]), float(land[1]), float(land[2])))
        last = {s.foot: i}  # the latest moved step of each foot
        for j in range(i + 1, len(self.steps)):
            sj = self.steps[j]
            start = sj.start
            if sj.foot in last:
                start = (start[0] + d[0], start[1] + d[1], start[2])
            land_j = (sj.land[0] + d[0], sj.land[1] + d[1], sj.land[2])
            self.steps[j] = replace(sj, start=start, land=land_j)
            last[sj.foot] = j
        self._memo.clear()
        for j in range(i + 1, len(self.steps)):
            self.detour[j] = self._detour(self.steps[j])
        return len(self.steps) - i

    def replan(self, t: float) -> None:
        """The ZMP reference and the LIPM's CoM planned again from the sample after ``t``
        [s] on, for the footsteps as they are now: the preview control from the CoM's
        planned state there (position, velocity, acceleration), so that the CoM up to that
        sample, ``t`` included, is as it was."""
        k = int(min(max(t, 0.0) // self.T + 1, len(self.times) - 2))
        zmp = zmp_references(self, self.times[k:])
        cx, zx = com_from_zmp(self._gains, zmp[:, 0], self.com_x[k])
        cy, zy = com_from_zmp(self._gains, zmp[:, 1], self.com_y[k])
        self.com_x, self.zmp_x = (
            np.vstack([self.com_x[:k], cx]),
            np.concatenate([self.zmp_x[:k], zx]),
        )
        self.com_y, self.zmp_y = (
            np.vstack([self.com_y[:k], cy]),
            np.concatenate([self.zmp_y[:k], zy]),
        )
        self.zmp_ref = np.vstack([self.zmp_ref[:k], zmp])
        self._memo.clear()

    def _memoized(self, key: tuple, make):
        hit = self._memo.get(key)
        if hit is None:
            if len(self._memo) > 256:
                self._memo.clear()
            hit = self._memo[key] = make()
        return hit

    def contact_frame(self, foot: str, t: float) -> tuple[np.ndarray, float]:
        """The foot's contact frame (3,) and yaw at t (world), the sole flat."""
        p, yaw = self._memoized(("frame", foot, t), lambda: self._contact_frame(foot, t))
        return p.copy(), yaw

    def _contact_frame(self, foot: str, t: float) -> tuple[np.ndarray, float]:
        p, yaw = self._memoized(("sole", foot, t), lambda: self._sole(foot, t))
        return p + self._turn(yaw)[1] @ self.tip[foot], yaw

    def _turn(self, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """``rotation(yaw)`` (2, 2) and the same about z (3, 3), kept per yaw (a foot on the
        floor keeps its yaw for a whole phase)."""
        hit = self._turns.get(yaw)
        if hit is None:
            if len(self._turns) > 64:
                self._turns.clear()
            R = np.eye(3)
            R[:2, :2] = rotation(yaw)
            hit = self._turns[yaw] = (rotation(yaw), R)
        return hit

    # ------------------------------------------------------------------ ZMP, CoM, torso
    def zmp_reference(self, t: float) -> np.ndarray:
        steps = self.steps
        first, last = steps[0], steps[-1]
        centre = {f: np.array(self.start[f][:2]) for f in self.start}
        if t <= first.t_lift:
            hold = START_HOLD * first.t_lift
            x = (t - hold) / (first.t_lift - hold)
            return self.c0[:2] + ramp(x) * (centre[first.stance] - self.c0[:2])
        for i, s in enumerate(steps):
            here = np.array(self._rest(s.stance, s.t_lift)[:2])
            if t <= s.t_land:
                return here
            nxt = steps[i + 1] if i + 1 < len(steps) else None
            if nxt is not None and t <= nxt.t_lift:
                there = np.array(s.land[:2])
                return here + ramp((t - s.t_land) / (nxt.t_lift - s.t_land)) * (there - here)
        here = np.array(self._rest(last.stance, last.t_land)[:2])
        mid = 0.5 * (here + np.array(last.land[:2]))
        span = max(END_SHIFT * (self.t_end - last.t_land), 1e-9)
        return here + ramp((t - last.t_land) / span) * (mid - here)

    def com(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The CoM's position, velocity, acceleration (3,) each at t (world)."""
        c, cd, cdd = self._memoized(("com", "", t), lambda: self._com(t))
        return c.copy(), cd.copy(), cdd.copy()

    def _com(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        k = int(min(max(t, 0.0) // self.T, len(self.times) - 2))
        tau = min(max(t - self.times[k], 0.0), self.T)
        out = []
        for X in (self.com_x, self.com_y):
            c, v, a = X[k]
            j = (X[k + 1, 2] - a) / self.T
            out.append(
                (
                    c + v * tau + a * tau**2 / 2 + j * tau**3 / 6,
                    v + a * tau + j * tau**2 / 2,
                    a + j * tau,
                )
            )
        (cx, vx, ax), (cy, vy, ay) = out
        return np.array([cx, cy, self.c0[2]]), np.array([vx, vy, 0.0]), np.array([ax, ay, 0.0])

    def _heading(self, t: float) -> float:
        return 0.5 * sum(
            self._memoized(("sole", f, t), lambda f=f: self._sole(f, t))[1] for f in self.start
        )

    def torso(self, t: float) -> tuple[np.ndarray, float]:
        """The torso's position (3,) and heading at t (world)."""
        p, yaw = self._memoized(("torso", "", t), lambda: self._torso(t))
        return p.copy(), yaw

    def _torso(self, t: float) -> tuple[np.ndarray, float]:
        c = self._memoized(("com", "", t), lambda: self._com(t))[0]
        yaw = self._heading(t)
        xy = c[:2] - self._turn(yaw)[0] @ self.offset
        return np.array([xy[0], xy[1], self.torso0[2]]), yaw

    # ------------------------------------------------------------------ for the controller
    def _relative_pose(self, foot: str, t: float) -> np.ndarray:
        p_t, yaw_t = self._memoized(("torso", "", t), lambda: self._torso(t))
        p_f, yaw_f = self._memoized(("frame", foot, t), lambda: self._contact_frame(foot, t))
        out = np.zeros(6)  # (position, rpy) relative to the torso, its axes
        out[:2] = self._turn(yaw_t)[0].T @ (p_f[:2] - p_t[:2])
        out[2] = p_f[2] - p_t[2]
        out[5] = yaw_f - yaw_t
        return out

    def relative(self, foot: str, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The foot's desired pose relative to the torso (position, rpy), its rate and its
        acceleration at t."""
        out = self._memoized(("relative", foot, t), lambda: self._relative(foot, t))
        return out[0].copy(), out[1].copy(), out[2].copy()

    def _relative(self, foot: str, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a, b, c = (self._relative_pose(foot, t + d) for d in (-FD, 0.0, FD))
        return b, (c - a) / (2 * FD), (c - 2 * b + a) / FD**2

    def world_foot(self, foot: str, t: float):
        """The foot's contact frame in the world at t: position, velocity, acceleration (3,)
        each and yaw, yaw rate, yaw acceleration (central differences)."""
        p, pd, pdd, *yaw = self._memoized(("world", foot, t), lambda: self._world_foot(foot, t))
        return (p.copy(), pd.copy(), pdd.copy(), *yaw)

    def _world_foot(self, foot: str, t: float):
        (a, ya), (b, yb), (c, yc) = (self.contact_frame(foot, t + d) for d in (-FD, 0.0, FD))
        return (
            b,
            (c - a) / (2 * FD),
            (c - 2 * b + a) / FD**2,
            yb,
            (yc - ya) / (2 * FD),
            (yc - 2 * yb + ya) / FD**2,
        )


def zmp_references(refs, t: np.ndarray) -> np.ndarray:
    """``refs.zmp_reference(t)`` at each t (its branches in its order, the same operations
    element-wise): the plan's ZMP reference at every LIPM sample.  (N, 2)"""
    steps = refs.steps
    first, last = steps[0], steps[-1]
    out = np.empty((len(t), 2))
    c0 = refs.c0[:2]
    hold = START_HOLD * first.t_lift
    todo = np.ones(len(t), dtype=bool)
    m = t <= first.t_lift
    centre = np.array(refs.start[first.stance][:2])
    out[m] = c0 + ramps((t[m] - hold) / (first.t_lift - hold))[:, None] * (centre - c0)
    todo &= ~m
    for i, s in enumerate(steps):
        here = np.array(refs._rest(s.stance, s.t_lift)[:2])
        m = todo & (t <= s.t_land)
        out[m] = here
        todo &= ~m
        nxt = steps[i + 1] if i + 1 < len(steps) else None
        if nxt is not None:
            m = todo & (t <= nxt.t_lift)
            there = np.array(s.land[:2])
            r = ramps((t[m] - s.t_land) / (nxt.t_lift - s.t_land))
            out[m] = here + r[:, None] * (there - here)
            todo &= ~m
    here = np.array(refs._rest(last.stance, last.t_land)[:2])
    mid = 0.5 * (here + np.array(last.land[:2]))
    span = max(END_SHIFT * (refs.t_end - last.t_land), 1e-9)
    out[todo] = here + ramps((t[todo] - last.t_land) / span)[:, None] * (mid - here)
    return out
