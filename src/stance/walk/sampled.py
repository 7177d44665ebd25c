"""A walk's references at many instants at once (issue 26): what
:class:`stance.walk.references.WalkReferences` gives at each ``t`` of an array, with numpy's
element-wise operations in the scalar code's order (the same floats where numpy's array
and scalar functions agree: the tests compare them), for the compiled loop's tables
(:mod:`stance.fast.walk`): a Python call per instant costs ~0.4 ms, the whole walk's table
this way ~50 ms (the plan's ZMP reference at every LIPM sample is made so too:
:func:`stance.walk.references.zmp_references`).

Rotations act through numpy's matmul on stacks of the scalar code's matrices (the same
BLAS call per matrix). A foot whose steps overlap (not ordered in time) is evaluated one
instant at a time.
"""

from __future__ import annotations

import numpy as np

from stance.walk.references import FD, WalkReferences, bumps


def _rotations(yaw: np.ndarray) -> np.ndarray:
    """``rotation(yaw)`` stacked.  (N, 2, 2)"""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)


def _turns(yaw: np.ndarray) -> np.ndarray:
    """WalkReferences._turn(yaw)[1] stacked: about z.  (N, 3, 3)"""
    R = np.zeros((len(yaw), 3, 3))
    R[:, :2, :2] = _rotations(yaw)
    R[:, 2, 2] = 1.0
    return R


def soles(refs: WalkReferences, foot: str, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``refs.sole(foot, t)`` at each t: centres (N, 3) [m], yaws (N,) [rad]."""
    index = refs._by_foot.get(foot)
    if index is None:  # its steps overlap: the scalar code
        pairs = [refs.sole(foot, float(x)) for x in t]
        return np.array([p for p, _ in pairs]), np.array([y for _, y in pairs])
    ids, lifts, lands = index
    rest = np.searchsorted(np.asarray(lands), t, side="right")  # bisect_right
    poses = [refs.start[foot]] + [refs.steps[i].land for i in ids]
    p = np.array([(x, y, refs.floor_z) for x, y, _ in poses])[rest]  # copies: the same floats
    yaw = np.array([w for _, _, w in poses], dtype=float)[rest]
    j = np.searchsorted(np.asarray(lifts), t, side="right") - 1
    swinging = j >= 0
    swinging[swinging] &= t[swinging] <= np.asarray(lands)[j[swinging]]
    for jj in np.unique(j[swinging]):
        m = swinging & (j == jj)
        i = ids[jj]
        s = refs.steps[i]
        tau = (t[m] - s.t_lift) / (s.t_land - s.t_lift)
        x, y, w = refs.swing_xys(s, tau, refs.detour[i])
        p[m, 0], p[m, 1] = x, y
        p[m, 2] = refs.floor_z + refs.height * bumps(tau)
        yaw[m] = w
    return p, yaw


def contact_frames(refs: WalkReferences, foot: str, t: np.ndarray, sole=None):
    """``refs.contact_frame(foot, t)`` at each t: (N, 3), (N,); ``sole`` soles(refs, foot,
    t) where already made."""
    p, yaw = soles(refs, foot, t) if sole is None else sole
    return p + np.matmul(_turns(yaw), refs.tip[foot]), yaw


def com(refs: WalkReferences, t: np.ndarray) -> np.ndarray:
    """``refs.com(t)`` at each t: position, velocity, acceleration.  (N, 9)"""
    T = refs.T
    k = np.minimum(np.maximum(t, 0.0) // T, len(refs.times) - 2).astype(int)
    tau = np.minimum(np.maximum(t - refs.times[k], 0.0), T)
    out = np.zeros((len(t), 9))
    for axis, X in enumerate((refs.com_x, refs.com_y)):
        c, v, a = X[k, 0], X[k, 1], X[k, 2]
        j = (X[k + 1, 2] - a) / T
        out[:, axis] = c + v * tau + a * tau**2 / 2 + j * tau**3 / 6
        out[:, 3 + axis] = v + a * tau + j * tau**2 / 2
        out[:, 6 + axis] = a + j * tau
    out[:, 2] = refs.c0[2]
    return out


def torso(refs: WalkReferences, t: np.ndarray, c: np.ndarray | None = None, sole=None):
    """``refs.torso(t)`` at each t: positions (N, 3), headings (N,); ``c`` com(refs, t),
    ``sole`` foot -> soles(refs, foot, t), where already made."""
    c = com(refs, t) if c is None else c
    sole = {f: soles(refs, f, t) for f in refs.start} if sole is None else sole
    yaw = np.asarray(0.5 * sum(sole[f][1] for f in refs.start))  # the scalar sum
    xy = c[:, :2] - np.matmul(_rotations(yaw), refs.offset)
    out = np.empty((len(t), 3))
    out[:, :2] = xy
    out[:, 2] = refs.torso0[2]
    return out, yaw


def _relative_poses(refs: WalkReferences, feet: tuple[str, ...], t: np.ndarray, frames) -> list:
    """Each foot's pose relative to the torso at each t (N, 6), the torso and the soles made
    once for all feet; each foot's contact frames appended to ``frames[foot]``."""
    sole = {f: soles(refs, f, t) for f in refs.start}
    p_t, yaw_t = torso(refs, t, sole=sole)
    out = []
    for f in feet:
        frames.setdefault(f, []).append(contact_frames(refs, f, t, sole[f]))
        out.append(_relative_pose(refs, p_t, yaw_t, frames[f][-1]))
    return out


def _relative_pose(refs: WalkReferences, p_t, yaw_t, frame) -> np.ndarray:
    p_f, yaw_f = frame
    out = np.zeros((len(p_t), 6))
    RT = np.swapaxes(_rotations(yaw_t), -1, -2)
    out[:, :2] = np.matmul(RT, (p_f[:, :2] - p_t[:, :2])[:, :, None])[:, :, 0]
    out[:, 2] = p_f[:, 2] - p_t[:, 2]
    out[:, 5] = yaw_f - yaw_t
    return out


def relative(refs: WalkReferences, foot: str, t: np.ndarray) -> np.ndarray:
    """``refs.relative(foot, t)`` at each t: pose, rate, acceleration.  (N, 18)"""
    return relatives(refs, (foot,), t)[0]


def relatives(
    refs: WalkReferences, feet: tuple[str, ...], t: np.ndarray, frames: dict | None = None
) -> list[np.ndarray]:
    """:func:`relative` of each of ``feet`` (the torso and the soles made once for all);
    ``frames``, where given, receives foot -> its contact frames at t - FD, t, t + FD (for
    :func:`world_of`)."""
    frames = {} if frames is None else frames
    shifted = [_relative_poses(refs, feet, t + d, frames) for d in (-FD, 0.0, FD)]
    return [
        np.concatenate([b, (c - a) / (2 * FD), (c - 2 * b + a) / FD**2], axis=1)
        for a, b, c in zip(*shifted, strict=True)
    ]


def world_foot(refs: WalkReferences, foot: str, t: np.ndarray) -> np.ndarray:
    """``refs.world_foot(foot, t)`` at each t: p, p_dot, p_ddot, yaw, its rate and
    acceleration.  (N, 12)"""
    return world_of([contact_frames(refs, foot, t + d) for d in (-FD, 0.0, FD)])


def world_of(frames: list) -> np.ndarray:
    """:func:`world_foot` from the contact frames at t - FD, t, t + FD (:func:`relatives`
    makes them): element-wise, so a subset of rows is the subset's own.  (N, 12)"""
    (a, ya), (b, yb), (c, yc) = frames
    out = np.empty((len(b), 12))
    out[:, :3], out[:, 3:6], out[:, 6:9] = b, (c - a) / (2 * FD), (c - 2 * b + a) / FD**2
    out[:, 9], out[:, 10], out[:, 11] = yb, (yc - ya) / (2 * FD), (yc - 2 * yb + ya) / FD**2
    return out
