"""The ZMP from the contact wrenches, the support polygon, and a centroidal cross-check.

Wrench convention (see :mod:`stance.dynamics`): the wrench the floor applies on
each foot, at that foot's contact point, in world-aligned axes, ordered
(force [N], moment [N m]).

The ZMP is the point P of the floor plane ``z = floor_z`` about which the total
floor wrench has no horizontal moment: with the total force ``f`` and moment
``n_O`` about the world origin,

    P_x = (floor_z f_x - n_O,y) / f_z,     P_y = (floor_z f_y + n_O,x) / f_z.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from stance.model.build import RobotModel

MIN_NORMAL_FORCE = 1e-9  # [N] below this the ZMP is undefined (no load)


def total_wrench_at_origin(points: np.ndarray, wrenches: np.ndarray) -> np.ndarray:
    """Sum of wrenches (k, 6) applied at points (k, 3), moved to the world origin.  (6,)"""
    f = wrenches[:, :3].sum(axis=0)
    n = (wrenches[:, 3:] + _cross_rows(points, wrenches[:, :3])).sum(axis=0)
    return np.concatenate([f, n])


def _cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross(a, b)`` of two (k, 3) arrays: the same operations, without its overhead."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def zmp_from_wrench(wrench_origin: np.ndarray, floor_z: float) -> np.ndarray:
    """ZMP (x, y) on the plane z = floor_z of a total wrench (f, n) about the origin."""
    f, n = wrench_origin[:3], wrench_origin[3:]
    if f[2] <= MIN_NORMAL_FORCE:
        return np.array([np.nan, np.nan])
    return np.array([(floor_z * f[0] - n[1]) / f[2], (floor_z * f[1] + n[0]) / f[2]])


def zmp_from_contacts(points: np.ndarray, wrenches: np.ndarray, floor_z: float) -> np.ndarray:
    """ZMP (x, y) of contact wrenches (k, 6) at contact points (k, 3)."""
    return zmp_from_wrench(total_wrench_at_origin(points, wrenches), floor_z)


def centroidal_floor_wrench(
    robot: RobotModel, q: np.ndarray, v: np.ndarray, a: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The floor wrench implied by the motion: (f, n about the origin) and the CoM.

    Newton-Euler on the whole robot: ``f = m (c_ddot - g)``, ``n_G = dL_G/dt``
    (angular-momentum rate about the CoM, from Pinocchio's centroidal dynamics),
    ``n_O = n_G + c x f``. Returns ((6,), com (3,)).
    """
    model, data = robot.model, robot.data
    pin.computeCentroidalMomentumTimeVariation(model, data, q, v, a)
    m = data.mass[0]
    c = data.com[0].copy()
    dh = data.dhg  # rate of (linear, angular) momentum about the CoM, world axes
    f = dh.linear - m * model.gravity.linear
    n_o = dh.angular + np.cross(c, f)
    return np.concatenate([f, n_o]), c


def zmp_centroidal(
    robot: RobotModel, q: np.ndarray, v: np.ndarray, a: np.ndarray, floor_z: float
) -> np.ndarray:
    """ZMP (x, y) predicted from the CoM acceleration and angular-momentum rate."""
    w, _ = centroidal_floor_wrench(robot, q, v, a)
    return zmp_from_wrench(w, floor_z)


def centroidal_momenta(
    robot: RobotModel, Q: np.ndarray, V: np.ndarray, joints: tuple[int, ...] = ()
) -> tuple[np.ndarray, np.ndarray, dict[int, tuple[np.ndarray, np.ndarray]]]:
    """Per state (Q (N, nq), V (N, nv)): the centroidal momentum h (N, 6) (linear, angular
    about the CoM, world axes; Pinocchio's ``computeCentroidalMomentum``), the CoM c (N, 3),
    and the placements of ``joints`` from the same forward kinematics: joint id ->
    (R (N, 3, 3), p (N, 3)) in the world."""
    model, data = robot.model, robot.data
    n = len(Q)
    h, c = np.empty((n, 6)), np.empty((n, 3))
    placed = {j: (np.empty((n, 3, 3)), np.empty((n, 3))) for j in joints}
    for k in range(n):
        hg = pin.computeCentroidalMomentum(model, data, Q[k], V[k])
        h[k, :3], h[k, 3:] = hg.linear, hg.angular
        c[k] = data.com[0]
        for j, (R, p) in placed.items():
            M = data.oMi[j]
            R[k], p[k] = M.rotation, M.translation
    return h, c, placed


def momenta(
    robot: RobotModel, Q: np.ndarray, V: np.ndarray, joints: tuple[int, ...] = ()
) -> tuple[np.ndarray, np.ndarray, dict[int, tuple[np.ndarray, np.ndarray]]]:
    """:func:`centroidal_momenta`, faster: the momenta and CoMs the same floats (the same
    Pinocchio call a row, read once: 5x less Python), the joints' placements every row in
    one call of the compiled library where it is built (:func:`stance.fast.batch.
    centroidal_momenta`, the same algorithm to rounding: another build's vector code),
    else the loop above. The momenta stay Pinocchio's own, bit for bit: the ZMP from their
    rates differences them, which magnifies the library's rounding (1e-16) to 1e-15 m."""
    model, data = robot.model, robot.data
    n = len(Q)
    h, c = np.empty((n, 6)), np.empty((n, 3))
    step, com = pin.computeCentroidalMomentum, data.com
    for k in range(n):
        h[k] = step(model, data, Q[k], V[k]).vector  # (linear, angular)
        c[k] = com[0]
    if not joints:
        return h, c, {}
    from stance.fast.batch import centroidal_momenta as compiled

    out = compiled(robot, Q, V, joints)
    return h, c, (centroidal_momenta(robot, Q, V, joints) if out is None else out)[2]


def zmp_from_momentum(
    robot: RobotModel, Q: np.ndarray, V: np.ndarray, dt: float, floor_z: float
) -> np.ndarray:
    """ZMP (N, 2) of a sequence of states (Q (N, nq), V (N, nv), dt [s] apart) from the
    rate of their centroidal momentum alone (Pinocchio's ``computeCentroidalMomentum``):
    the floor's total wrench is ``f = dp/dt - m g`` and ``n_G = dL_G/dt`` about the CoM,
    with the forward difference of rows k and k+1 (the last row: the backward one). No
    acceleration or wrench of an engine enters, so it checks the wrenches independently:
    a first-order estimate of the push the motion itself needed during the step from k.
    """
    if len(Q) < 2:
        return np.full((len(Q), 2), np.nan)
    h, c, _ = momenta(robot, Q, V)
    return zmp_from_momentum_rates(h, c, robot, dt, floor_z)


def subtree_mass(model) -> float:
    """The robot's mass [kg] as Pinocchio's centroidal and CoM algorithms leave it in
    ``data.mass[0]``: each joint's subtree summed from the leaves up (the same additions in
    the same order, so the same float)."""
    mass = [0.0] + [float(model.inertias[i].mass) for i in range(1, model.njoints)]
    for i in range(model.njoints - 1, 0, -1):
        mass[model.parents[i]] += mass[i]
    return mass[0]


def zmp_from_momentum_rates(
    h: np.ndarray, c: np.ndarray, robot: RobotModel, dt: float, floor_z: float
) -> np.ndarray:
    """:func:`zmp_from_momentum` from the momenta h (N, 6) and CoMs c (N, 3), N >= 2."""
    n = len(h)
    out = np.full((n, 2), np.nan)
    m = subtree_mass(robot.model)  # data.mass[0] of the Python momenta, not left there by C
    g = robot.model.gravity.linear
    a = np.arange(n)
    a[-1] = n - 2  # the last row: the backward difference
    dh = (h[a + 1] - h[a]) / dt
    f = dh[:, :3] - m * g
    n_o = dh[:, 3:] + np.cross(c, f)
    loaded = f[:, 2] > MIN_NORMAL_FORCE  # as zmp_from_wrench, row by row
    with np.errstate(divide="ignore", invalid="ignore"):
        out[:, 0] = np.where(loaded, (floor_z * f[:, 0] - n_o[:, 1]) / f[:, 2], np.nan)
        out[:, 1] = np.where(loaded, (floor_z * f[:, 1] + n_o[:, 0]) / f[:, 2], np.nan)
    return out


# ---------------------------------------------------------------- support polygon


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points (monotone chain), counter-clockwise, no repeats.  (m, 2)"""
    return np.array(_hull([(x, y) for x, y in np.asarray(points, dtype=float)[:, :2].tolist()]))


def _hull(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """:func:`convex_hull` of points as Python floats, as a list."""
    pts = sorted(set(points))
    if len(pts) <= 2:
        return pts

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def sole_corners_world(robot: RobotModel, q: np.ndarray) -> dict[str, np.ndarray]:
    """Corners (4, 3) of every foot's sole rectangle in the world at Pinocchio q."""
    pin.forwardKinematics(robot.model, robot.data, q)
    return sole_corners_placed(robot)


def sole_corners_placed(
    robot: RobotModel, corners: dict[str, np.ndarray] | None = None
) -> dict[str, np.ndarray]:
    """:func:`sole_corners_world` at the joint placements ``robot.data`` holds now (after a
    forward kinematics); ``corners``: each foot's ``sole_corners()``, where the caller
    keeps them."""
    out = {}
    for foot in robot.description.feet:
        M = robot.data.oMi[robot.feet[foot.name].joint]
        local = foot.sole_corners() if corners is None else corners[foot.name]
        out[foot.name] = (M.rotation @ local.T).T + M.translation
    return out


def support_polygon(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """Convex hull of all soles in world x-y, counter-clockwise.  (m, 2)"""
    corners = np.vstack(list(sole_corners_world(robot, q).values()))
    return convex_hull(corners[:, :2])


def polygon_edges(polygon: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A polygon's (m, 2) vertices, edge vectors to the next vertex and edge lengths, as
    :func:`signed_margin` uses them (for a caller that asks about one polygon often)."""
    e = np.roll(polygon, -1, axis=0) - polygon
    return polygon, e, np.linalg.norm(e, axis=1)


def signed_margin(
    point: np.ndarray,
    polygon: np.ndarray,
    edges: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> float:
    """Distance from ``point`` to the boundary of a convex CCW polygon: + inside, - outside.
    A polygon of two vertices is a segment (0 on it, - off it), of one a point (- off it),
    of none: NaN. ``edges``: :func:`polygon_edges` of that polygon, where the caller keeps
    them."""
    p = np.asarray(point, dtype=float)[:2]
    if not np.isfinite(p).all() or len(polygon) == 0:
        return float("nan")
    if len(polygon) <= 2:  # one corner or one edge on the floor: that point or segment
        a, b = (np.asarray(polygon[i], dtype=float)[:2] for i in (0, -1))
        e = b - a
        s = np.clip((p - a) @ e / (e @ e), 0.0, 1.0) if e @ e > 0 else 0.0
        return -float(np.linalg.norm(a + s * e - p)) + 0.0  # + 0.0: no -0.0 on the edge
    a, e, length = polygon_edges(polygon) if edges is None else edges
    # signed distance to each edge's supporting line, + on the inner (left) side
    side = (e[:, 0] * (p[1] - a[:, 1]) - e[:, 1] * (p[0] - a[:, 0])) / length
    if (side >= 0).all():
        return float(side.min())
    # outside: distance to the nearest point of any edge segment
    s = np.clip(((p - a) * e).sum(axis=1) / length**2, 0.0, 1.0)
    nearest = a + s[:, None] * e
    return -float(np.linalg.norm(nearest - p, axis=1).min())


def _margin(p: list[float], polygon: list[tuple[float, float]]) -> float:
    """:func:`signed_margin` of a point to a polygon of three or more vertices, as Python
    floats: the same operations on each edge (a Python loop is 5 x numpy's on 8 points)."""
    px, py = p
    m = len(polygon)
    edges = []
    inside = True
    least = math.inf
    for i in range(m):
        ax, ay = polygon[i]
        bx, by = polygon[(i + 1) % m]
        ex, ey = bx - ax, by - ay
        length = math.sqrt(ex * ex + ey * ey)
        side = (ex * (py - ay) - ey * (px - ax)) / length
        inside = inside and side >= 0
        least = min(least, side)
        edges.append((ax, ay, ex, ey, length))
    if inside:
        return least
    near = math.inf
    for ax, ay, ex, ey, length in edges:
        s = ((px - ax) * ex + (py - ay) * ey) / (length * length)
        s = min(max(s, 0.0), 1.0)
        dx, dy = ax + s * ex - px, ay + s * ey - py
        near = min(near, math.sqrt(dx * dx + dy * dy))
    return -near


def signed_margins(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """:func:`signed_margin` of each point (N, 2) to one polygon, at once (the same
    operations, element-wise).  (N,)"""
    P = np.asarray(points, dtype=float)[:, :2]
    if len(polygon) <= 2:
        return np.array([signed_margin(p, polygon) for p in P])
    a, e, length = polygon_edges(polygon)
    side = (e[:, 0] * (P[:, 1, None] - a[:, 1]) - e[:, 1] * (P[:, 0, None] - a[:, 0])) / length
    out = side.min(axis=1)
    outside = ~(side >= 0).all(axis=1)
    if outside.any():
        d = P[outside, None, :] - a
        s = np.clip((d * e).sum(axis=2) / length**2, 0.0, 1.0)
        nearest = a + s[:, :, None] * e
        out[outside] = -np.linalg.norm(nearest - P[outside, None, :], axis=2).min(axis=1)
    out[~np.isfinite(P).all(axis=1)] = np.nan
    return out


def floor_support_margin(
    zmp: np.ndarray,
    corners: np.ndarray,
    on_floor: np.ndarray,
    loaded: np.ndarray,
) -> np.ndarray:
    """Row by row, the signed margin (:func:`signed_margin`) of the ZMP (N, 2) to the support
    polygon the floor actually gives: the convex hull of the sole corners on the floor
    (``on_floor`` (N, k, 4) bool; ``corners`` (N, k, 4, 3) world [m]) of the feet it presses
    (``loaded`` (N, k) bool). A foot tilted onto an edge supports on that edge's corners,
    not on its whole sole; a loaded foot none of whose corners counts as on the floor, on
    its lowest corner(s). NaN where the ZMP is undefined or no foot is pressed. (N,)"""
    n = len(zmp)
    out = np.full(n, np.nan)
    rows = np.flatnonzero(np.isfinite(zmp).all(axis=1) & loaded.any(axis=1))
    # as Python floats, row by row (numpy's per-call cost on 8 points was the walk's
    # post-pass): the same hulls and the same operations as signed_margin's
    xy, z = corners[rows, :, :, :2].tolist(), corners[rows, :, :, 2].tolist()
    down_all, pressed, points = on_floor[rows].tolist(), loaded[rows].tolist(), zmp[rows].tolist()
    for j, r in enumerate(rows.tolist()):
        pts: list[tuple[float, float]] = []
        for k, on in enumerate(pressed[j]):
            if not on:
                continue
            down = down_all[j][k]
            if not any(down):
                lowest = min(z[j][k])
                down = [h <= lowest for h in z[j][k]]
            pts += [(x, y) for (x, y), d in zip(xy[j][k], down, strict=True) if d]
        hull = _hull(pts)
        out[r] = (
            _margin(points[j], hull) if len(hull) >= 3 else signed_margin(zmp[r], np.array(hull))
        )
    return out
