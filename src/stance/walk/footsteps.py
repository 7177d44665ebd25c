"""Footsteps: where each foot lands and when, for straight, sideways, turning and combined
walks (issue 13).

Feet are sole rectangles; a pose is ``(x, y, yaw)`` of a sole's centre on the floor. The
walk starts and ends in double support with the feet side by side at their standing
spacing ``w`` (the distance between the soles' centres at the start posture). Step ``i``
moves the swing foot to

    land = centre + R(heading_i) (stride_i, side (w / 2 + out_i)),
    centre = stance + R(yaw_stance) (0, side w / 2)

(the feet's centre as the stance foot places it: a turn turns about it, so a turn in place
stays in place; without a turn this is ``stance + R (stride_i, side (w + out_i))``) with
``heading_i = heading_{i-1} + turn_i``, ``side`` +1 for the left foot and -1 for the right,
and ``out_i = |lateral|`` for the foot that steps in the direction of the lateral motion
(0 for the other, which closes the gap). The first step is scaled by ``first_step`` (a
reduced first step), the last one closes the feet side by side (stride 0, no turn).

Clipping (stated): a step's forward length is clipped to what the legs reach with the torso
between the feet at its walking height (``max_stride``) and to what the servos' speed lets
the swing foot travel in its single support (``max_speed``). Collisions: the landing sole
must clear the stance sole by ``clearance`` in the floor plane; if it does not (narrow hips,
turning), the swing foot lands farther out, millimetre by millimetre, until it does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stance.errors import ScenarioError

Pose = tuple[float, float, float]  # (x, y, yaw) of a sole's centre [m, m, rad]
CLEARANCE_STEP = 1e-3  # [m] a colliding landing moves out by this until it clears
MAX_OUT = 0.2  # [m] ... at most this far


@dataclass(frozen=True)
class Footstep:
    foot: str  # the foot that moves
    start: Pose  # its pose before the step (x, y, yaw) [m, m, rad]
    land: Pose  # its pose after
    t_lift: float  # [s]
    t_land: float  # [s]
    stance: str  # the foot that carries the robot meanwhile


@dataclass(frozen=True)
class Gait:
    """The parameters of a walk ([walk] of a scenario)."""

    steps: int  # footsteps, the closing one included
    stride: tuple[float, ...]  # [m] forward, per step (one value: every step)
    lateral: float  # [m] sideways per step (+ left)
    turn: float  # [rad] heading change per step (+ left)
    step_time: float  # [s] one step: its single support and the double support after it
    dsp_ratio: float  # fraction of step_time in double support
    first_step: float = 0.5  # the first step's stride, as a fraction
    start_time: float = 1.2  # [s] double support before the first step (the CoM shifts)
    end_time: float = 1.0  # [s] double support after the last (the CoM comes to rest)
    clearance: float = 0.005  # [m] between the soles, in the floor plane

    def stride_of(self, i: int) -> float:
        s = self.stride[i] if len(self.stride) > 1 else self.stride[0]
        if i == 0:
            return s * self.first_step
        if i == self.steps - 1:
            return 0.0
        return s

    @property
    def single(self) -> float:
        return (1.0 - self.dsp_ratio) * self.step_time

    @property
    def double(self) -> float:
        return self.dsp_ratio * self.step_time

    @property
    def duration(self) -> float:
        """[s] the whole walk: the start's double support, every step, the end's."""
        return self.start_time + (self.steps - 1) * self.step_time + self.single + self.end_time


def rotation(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


def sole_polygon(pose: Pose, size: tuple[float, float]) -> np.ndarray:
    """The corners (4, 2) of a sole of ``size`` (length, width) [m] at ``pose``, CCW."""
    hx, hy = 0.5 * size[0], 0.5 * size[1]
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    return local @ rotation(pose[2]).T + np.array(pose[:2])


def gap(a: np.ndarray, b: np.ndarray) -> float:
    """The separation of two convex polygons (m, 2): the largest, over their edges' normals,
    of the distance between their projections (> 0 apart, <= 0 overlapping)."""
    best = -np.inf
    for P in (a, b):
        for i in range(len(P)):
            e = P[(i + 1) % len(P)] - P[i]
            n = np.array([e[1], -e[0]]) / np.linalg.norm(e)
            pa, pb = a @ n, b @ n
            best = max(best, pb.min() - pa.max(), pa.min() - pb.max())
    return float(best)


def sole_polygons(x: np.ndarray, y: np.ndarray, yaw: np.ndarray, size) -> np.ndarray:
    """:func:`sole_polygon` at each pose (x, y, yaw) (m,) of arrays.  (m, 4, 2)"""
    hx, hy = 0.5 * size[0], 0.5 * size[1]
    lx, ly = np.array([-hx, hx, hx, -hx]), np.array([-hy, -hy, hy, hy])
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    return np.stack([lx * c - ly * s + x[:, None], lx * s + ly * c + y[:, None]], axis=-1)


def gaps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`gap` of each polygon of ``a`` (m, k, 2) and the one polygon ``b`` (j, 2).  (m,)"""
    best = np.full(len(a), -np.inf)
    edges = [a[:, (i + 1) % a.shape[1]] - a[:, i] for i in range(a.shape[1])]
    edges += [np.broadcast_to(b[(i + 1) % len(b)] - b[i], (len(a), 2)) for i in range(len(b))]
    for e in edges:
        n = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.hypot(e[:, 0], e[:, 1])[:, None]
        pa = a[:, :, 0] * n[:, None, 0] + a[:, :, 1] * n[:, None, 1]  # (m, k)
        pb = b[None, :, 0] * n[:, None, 0] + b[None, :, 1] * n[:, None, 1]  # (m, j)
        best = np.maximum(best, np.maximum(pb.min(axis=1) - pa.max(axis=1),
                                           pa.min(axis=1) - pb.max(axis=1)))  # fmt: skip
    return best


def plan_footsteps(
    gait: Gait,
    start: dict[str, Pose],
    sole_size: dict[str, tuple[float, float]],
    max_stride: float,
    max_speed: float,
    first_foot: str | None = None,
) -> list[Footstep]:
    """The footsteps of a walk from the feet's start poses (see the module docstring).
    ``max_stride`` [m] the longest step the legs reach, ``max_speed`` [m/s] the fastest
    average swing-foot speed the servos allow."""
    feet = list(start)
    if len(feet) != 2:
        raise ScenarioError(f"walk: a biped has two feet; this robot has {len(feet)}")
    left = max(feet, key=lambda f: (rotation(-start[f][2]) @ np.array(start[f][:2]))[1])
    right = next(f for f in feet if f != left)
    side = {left: 1.0, right: -1.0}
    w = float(np.linalg.norm(np.array(start[left][:2]) - np.array(start[right][:2])))
    if first_foot is None:  # step first with the foot on the side the robot goes to
        lead = gait.lateral if gait.lateral else gait.turn
        first_foot = right if lead < 0 else left
    pose: dict[str, Pose] = {
        f: (float(start[f][0]), float(start[f][1]), float(start[f][2])) for f in feet
    }
    heading = 0.5 * (pose[left][2] + pose[right][2])
    limit = min(max_stride, 0.5 * max_speed * gait.single)  # the swing foot moves 2 strides
    t = gait.start_time
    out, moving = [], first_foot
    for i in range(gait.steps):
        stance = right if moving == left else left
        stride = float(np.clip(gait.stride_of(i), -limit, limit))
        closing = i == gait.steps - 1
        turn = 0.0 if closing else gait.turn
        heading += turn
        toward = np.sign(gait.lateral) == side[moving] and not closing
        offset = abs(gait.lateral) if toward else 0.0
        # the feet's centre as the stance foot sees it: turning turns about it (in place)
        centre = np.array(pose[stance][:2]) + rotation(pose[stance][2]) @ np.array(
            [0.0, side[moving] * w / 2]
        )
        land = None
        for extra in np.arange(0.0, MAX_OUT, CLEARANCE_STEP):
            rel = np.array([stride, side[moving] * (w / 2 + offset + extra)])
            xy = centre + rotation(heading) @ rel
            cand = (float(xy[0]), float(xy[1]), float(heading))
            if (
                gap(
                    sole_polygon(cand, sole_size[moving]),
                    sole_polygon(pose[stance], sole_size[stance]),
                )
                >= gait.clearance
            ):
                land = cand
                break
        if land is None:
            raise ScenarioError(f"walk: step {i + 1} of the {moving} foot finds no clear place")
        out.append(Footstep(moving, pose[moving], land, t, t + gait.single, stance))
        pose[moving] = land
        t += gait.single + gait.double
        moving = stance
    return out
