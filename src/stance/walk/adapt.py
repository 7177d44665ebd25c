"""Step adjustment from the divergent component of motion (issue 27 item 1).

Under the LIPM at the CoM height ``z_c`` (``omega = sqrt(g / z_c)``) the DCM (the capture
point) ``xi = c + c_dot / omega`` obeys ``xi_dot = omega (xi - p)`` with ``p`` the ZMP
(Englsberger et al., "Three-dimensional bipedal walking control based on divergent
component of motion", IEEE T-RO 2015, eq. 6-8); with the ZMP held at the stance sole's
centre ``p`` from ``t`` to the step's touch-down ``T`` its closed form is

    xi(T) = p + (xi(t) - p) exp(omega (T - t))                                  (1)

(Khadiv et al., "Walking control based on step timing adaptation", IEEE T-RO 2020, eq. 4).
Khadiv's footstep law keeps the DCM offset at touch-down, ``b = xi(T) - u`` (u the next
footstep), at its nominal value ``b_nom``: ``u = xi(T) - b_nom`` (their eq. 9 with the
timing held). Written against the nominal plan (the open-loop walk, saved when the
adapter is made), with ``e = (xi - p) - (xi_nom - p_nom)`` the measured DCM's offset from
the measured stance sole less the plan's (in the stance sole's heading frame, so that a
robot that slipped or drifted as a whole is not "pushed"), (1) gives the landing

    u = p_ref + (u_nom - p_nom) + exp(omega (T - t)) e                           (2)

(p_ref the stance sole where the references now put it): zero error, the nominal step.
What the ankle can still do is not stepped for: the ZMP may move ``ankle`` [m] from the
sole's centre for the rest of the step, which cancels ``(exp(omega (T - t)) - 1) ankle``
of the predicted offset, so each axis of the correction is soft-thresholded by it
(:func:`correction`). On servos the ZMP is not commanded (the plan's twin does not see
the push): ``ankle`` = 15 mm, half the sole's half-width, is the least of those tried (5,
10, 15 mm) that leaves the unpushed shipped walk as it is (at 10 mm the adapter moved its
landings by up to 41 mm on the measured wobble, up to 11 mm of DCM error, and the walk
stumbled; at 15 mm it moves none and the walk is the open-loop one).

Limits (:class:`Limits`, the walk planner's own): in the stance sole's heading frame the
landing stays within ``max_stride`` forward and backward (``stance.walk.plan.limits``: what
the legs reach with the torso between the feet) and within ``max_stride`` of the place
beside the stance foot at the standing spacing; laterally on its own side with its sole
``clearance`` from the stance sole (narrow hips: no crossing, ``side * y >= (w_a + w_b) / 2
+ clearance``); and the swing foot, from where its reference is now, needs at most the
planner's average swing speed (``max_speed``) to reach it in the time left. A change of
the landing is a convex combination of the current target and the wanted one (both
inside the convex limits), shrunk until the speed bound holds.

The swing is re-targeted without a jump: the references add ``ramp((tau - tau0) / (1 -
tau0)) (u - u_old)`` to the swing from the phase ``tau0`` of the change (zero offset, rate
and acceleration at ``tau0``, the whole change at touch-down; :meth:`WalkReferences.
retarget`). The footsteps after it move with it, and the ZMP reference and the LIPM's CoM
are planned again from the present (:meth:`WalkReferences.replan`) so that the plan's CoM
goes over the new footholds. The adapter changes a step only between the first
``SETTLE`` and the last ``FREEZE`` of its single support: right after a touch-down the
measured DCM is not the LIPM's (on the shipped walk pushed forward it went from -21.7 to
+16.3 mm of error within 0.1 s, where (1) has it grow monotonically), and a late change
would need the swing foot faster than the servos. Step timing is not adapted (Khadiv's
``T``): the schedule stays the plan's.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from stance.walk.footsteps import rotation
from stance.walk.lipm import GRAVITY

FREEZE = 0.2  # the last fraction of a single support in which its landing is kept
SETTLE = 0.25  # the first fraction of a single support in which its landing is kept
HORIZON = math.inf  # [s] the longest the LIPM's prediction is trusted for
REPLAN = True  # the CoM planned again over moved footholds
MIN_MOVE = 1e-3  # [m] a landing moves only by at least this much
ANKLE = 0.015  # [m] how far the ZMP is taken to move off the sole's centre (docstring)


def dcm(c: np.ndarray, cd: np.ndarray, omega: float) -> np.ndarray:
    """The divergent component of motion ``c + cd / omega`` (Englsberger 2015, eq. 6)."""
    return np.asarray(c, dtype=float) + np.asarray(cd, dtype=float) / omega


def predicted_dcm(xi: np.ndarray, p: np.ndarray, omega: float, dt: float) -> np.ndarray:
    """The DCM ``dt`` [s] on with the ZMP held at ``p``: eq. (1) of the module docstring."""
    xi, p = np.asarray(xi, dtype=float), np.asarray(p, dtype=float)
    return p + (xi - p) * math.exp(omega * dt)


def correction(error: np.ndarray, omega: float, remaining: float, ankle: float) -> np.ndarray:
    """The landing's correction (2,) [m] for a DCM error ``error`` (2,) [m] with ``remaining``
    [s] to touch-down: ``exp(omega remaining) error`` less, per axis, what the ZMP moving
    ``ankle`` [m] off the sole's centre cancels meanwhile, ``(exp(omega remaining) - 1)
    ankle`` (0 where it cancels it all)."""
    gain = math.exp(omega * max(remaining, 0.0))
    grown = gain * np.asarray(error, dtype=float)
    return np.sign(grown) * np.maximum(np.abs(grown) - (gain - 1.0) * ankle, 0.0)


@dataclass(frozen=True)
class Limits:
    """Where a landing may go (see the module docstring)."""

    max_stride: float  # [m] forward/backward of the stance sole, and from beside it
    max_speed: float  # [m/s] the swing foot's average speed over what is left
    width: float  # [m] the standing spacing of the soles' centres
    clearance: float  # [m] between the soles, laterally
    sole_widths: tuple[float, float]  # [m] the swing's and the stance's sole widths

    @property
    def min_width(self) -> float:
        """[m] the closest the soles' centres may be laterally: no crossing."""
        return 0.5 * (self.sole_widths[0] + self.sole_widths[1]) + self.clearance


def within_reach(rel: np.ndarray, side: float, lim: Limits) -> np.ndarray:
    """``rel`` (2,) [m], a landing in the stance sole's heading frame, brought inside the
    reach and clearance limits (``side`` +1: the landing foot is on the left)."""
    x = float(np.clip(rel[0], -lim.max_stride, lim.max_stride))
    y = side * max(side * float(rel[1]), lim.min_width)
    beside = np.array([0.0, side * lim.width])
    d = np.array([x, y]) - beside
    n = float(np.linalg.norm(d))
    if n > lim.max_stride:  # the disk about the side-by-side place
        d *= lim.max_stride / n
        x, y = float(beside[0] + d[0]), float(beside[1] + d[1])
        y = side * max(side * y, lim.min_width)
    return np.array([x, y])


def within_speed(
    current: np.ndarray, wanted: np.ndarray, swing: np.ndarray, remaining: float, lim: Limits
) -> np.ndarray:
    """The landing (2,) on the segment from ``current`` to ``wanted`` nearest ``wanted`` that
    the swing foot, now at ``swing`` (2,), reaches in ``remaining`` [s] at ``max_speed``
    (``current`` where even that one is out of reach: the planned swing is not slowed)."""
    radius = lim.max_speed * max(remaining, 0.0)
    if np.linalg.norm(wanted - swing) <= radius:
        return np.asarray(wanted, dtype=float)
    if np.linalg.norm(current - swing) > radius:
        return np.asarray(current, dtype=float)
    lo, hi = 0.0, 1.0  # |current + a (wanted - current) - swing| <= radius on [0, a*]
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        inside = np.linalg.norm(current + mid * (wanted - current) - swing) <= radius
        lo, hi = (mid, hi) if inside else (lo, mid)
    return current + lo * (wanted - current)


class StepAdapter:
    """The DCM step adapter of a walk (see the module docstring). ``refs``: the walk's
    :class:`~stance.walk.references.WalkReferences`, updated in place; ``lead`` [s]: how far
    ahead of the measured robot the references' user is (a plan run ahead of the servos:
    a change is blended in from there)."""

    def __init__(self, robot, refs, limits: Limits, lead: float = 0.0, ankle: float = ANKLE):
        self.robot, self.refs, self.limits = robot, refs, limits
        self.model = robot.model
        self.data = robot.model.createData()  # its own: the loop's laws use robot.data
        self.omega = math.sqrt(GRAVITY / (refs.c0[2] - refs.floor_z))
        self.lead, self.ankle = lead, ankle
        self.nominal = copy.copy(refs)  # the open-loop plan, kept as it was made
        self.nominal.steps = list(refs.steps)
        self.nominal._memo, self.nominal._turns = {}, {}
        self.nominal.shifts, self.nominal._planned = {}, {}
        self.nominal.detour = dict(refs.detour)
        self.moves = 0  # landings moved so far
        self.log: list[dict] = []  # one entry per move: t, step, from, to

    @classmethod
    def from_setup(cls, setup, lead: float = 0.0) -> StepAdapter:
        """The adapter of a walk's setup, its limits the planner's."""
        from stance.walk.plan import limits, top_speed

        s, robot, refs = setup.scenario, setup.robot, setup.plan.references
        speed = float(np.min(top_speed(robot, s.qp_speed_margin)))
        max_stride, max_speed = limits(robot, setup.q0, speed)
        start = refs.start
        feet = list(start)
        width = float(np.linalg.norm(np.array(start[feet[0]][:2]) - start[feet[1]][:2]))
        widths = tuple(float(refs.sole_size[f][1]) for f in feet)
        lim = Limits(max_stride, max_speed, width, refs.clearance, (widths[0], widths[1]))
        return cls(robot, refs, lim, lead)

    def current(self, t: float) -> int | None:
        """The step whose single support holds ``t``, while its landing may still move."""
        for i, st in enumerate(self.refs.steps):
            span = st.t_land - st.t_lift
            if st.t_lift + SETTLE * span <= t < st.t_land - FREEZE * span:
                return i
        return None

    def measure(self, q: np.ndarray, v: np.ndarray, stance: str):
        """(the DCM (2,), the stance sole's centre (2,) and yaw) of the state (q, v)."""
        c = pin.centerOfMass(self.model, self.data, q, v)
        xi = dcm(c[:2], self.data.vcom[0][:2], self.omega)
        pin.updateFramePlacements(self.model, self.data)
        M = self.data.oMf[self.robot.feet[stance].sole_frame]
        yaw = float(np.arctan2(M.rotation[1, 0], M.rotation[0, 0]))
        return xi, np.array(M.translation[:2]), yaw

    def on_cycle(self, t: float, q: np.ndarray, v: np.ndarray) -> int:
        """One control cycle at ``t`` [s] on the measured state (q, v) (Pinocchio's floating
        base): the footsteps moved (0 or more), the references updated in place."""
        i = self.current(t)
        if i is None:
            return 0
        xi, p, yaw = self.measure(q, v, self.refs.steps[i].stance)
        return self.correct(t, i, xi, p, yaw)

    def error(self, t: float, i: int, xi: np.ndarray, p: np.ndarray, yaw: float) -> np.ndarray:
        """The DCM error ``e`` (2,) [m] of step ``i`` at ``t`` in the stance sole's heading
        frame: the measured DCM ``xi`` from the stance sole at ``p`` (yaw ``yaw``) less the
        nominal plan's."""
        nom = self.nominal
        st = nom.steps[i]
        c, cd, _ = nom.com(t)
        p_n = np.array(nom._rest(st.stance, t))
        rel_n = rotation(-p_n[2]) @ (dcm(c[:2], cd[:2], self.omega) - p_n[:2])
        return rotation(-yaw) @ (np.asarray(xi) - np.asarray(p)) - rel_n

    def correct(self, t: float, i: int, xi: np.ndarray, p: np.ndarray, yaw: float) -> int:
        """Step ``i``'s landing from the measured DCM ``xi`` and stance sole (``p``, ``yaw``)
        at ``t``: eq. (2) within the limits; moves it (and the steps after it) where it
        changes by ``MIN_MOVE`` or more. Returns the footsteps moved."""
        refs, lim = self.refs, self.limits
        st, nom = refs.steps[i], self.nominal.steps[i]
        remaining = st.t_land - t
        stance = np.array(refs._rest(st.stance, t))  # where the references stand it now
        nom_stance = np.array(self.nominal._rest(st.stance, t))
        side = (
            1.0
            if (rotation(-nom_stance[2]) @ (np.array(nom.land[:2]) - nom_stance[:2]))[1] > 0
            else -1.0
        )
        rel = rotation(-nom_stance[2]) @ (np.array(nom.land[:2]) - nom_stance[:2])
        err = self.error(t, i, xi, p, yaw)
        rel = within_reach(
            rel + correction(err, self.omega, min(remaining, HORIZON), self.ankle), side, lim
        )
        wanted = stance[:2] + rotation(stance[2]) @ rel
        t_from = min(t + self.lead, st.t_land)
        swing = refs.sole(st.foot, t_from)[0][:2]
        here = np.array(st.land[:2])
        new = within_speed(here, wanted, swing, st.t_land - t_from, lim)
        if np.linalg.norm(new - here) < MIN_MOVE:
            return 0
        moved = refs.retarget(i, (float(new[0]), float(new[1]), st.land[2]), t_from)
        if REPLAN:
            refs.replan(t_from)
        self.moves += 1
        self.log.append({"t": t, "step": i, "from": here.tolist(), "to": new.tolist()})
        return moved

    def summary(self) -> dict:
        """What the summary says of the adaptation: the moves and the landings' largest
        change from the plan [m]."""
        worst = 0.0
        for a, b in zip(self.nominal.steps, self.refs.steps, strict=True):
            worst = max(worst, float(np.hypot(b.land[0] - a.land[0], b.land[1] - a.land[1])))
        return {"moves": self.moves, "landing_change_max_m": worst, "freeze": FREEZE,
                "ankle_m": self.ankle, "lead_s": self.lead}  # fmt: skip
