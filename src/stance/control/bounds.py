"""Bounds on joint accelerations that a control tick can always respect (issue 12).

Over the control period ``T`` the joint moves as the semi-implicit step does:
``v+ = v + T a``, ``q+ = q + T v+``. Three bounds per joint, their intersection kept:

* **velocity**: ``|v+| <= v_max`` (the servo's no-load speed at the supply voltage);
* **position, viable** (the joint can always stop before its limit): after the tick a
  constant deceleration ``A`` must still be able to stop it, ``v+^2 <= 2 A (q_max - q+)``.
  Solved for ``a`` (exactly, the quadratic's root)::

      a <= (-(v + A T) + sqrt(A^2 T^2 + 2 A (q_max - q))) / T
      a >= (-(v - A T) - sqrt(A^2 T^2 + 2 A (q - q_min))) / T

  (the discrete-time viability bound of Del Prete, "Joint position and velocity bounds in
  discrete-time acceleration/torque control of robot manipulators", IEEE RA-L 2018, in its
  semi-implicit form). At the limit at rest it gives ``a <= 0``; moving toward the limit, a
  deceleration;
* where two bounds cross (a state no bound set can keep, e.g. after a disturbance), the
  position bound wins: the joint brakes.

The same viability bound keeps a leg from straightening (:func:`reach_bound`): the distance
``d`` from hip to ankle with ``d_max`` a stated fraction of the reach, ``A`` in m/s^2.
"""

from __future__ import annotations

import math

import numpy as np


def viable_upper(x: np.ndarray, v: np.ndarray, x_max: np.ndarray, A, T: float) -> np.ndarray:
    """The largest acceleration after which a deceleration A can still stop x before x_max."""
    room = np.maximum(x_max - x, 0.0)
    return (-(v + A * T) + np.sqrt(A**2 * T**2 + 2 * A * room)) / T


def joint_bounds(
    q: np.ndarray,
    v: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    v_max: np.ndarray,
    A: float,
    T: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(a_min, a_max) (n,) for joint positions q (n,), rates v (n,) [rad, rad/s], limits,
    speed limits v_max (n,) [rad/s], deceleration A [rad/s^2], period T [s]."""
    hi_pos = viable_upper(q, v, upper, A, T)
    lo_pos = -viable_upper(-q, -v, -lower, A, T)
    hi_vel = (v_max - v) / T
    lo_vel = (-v_max - v) / T
    lo, hi = np.maximum(lo_pos, lo_vel), np.minimum(hi_pos, hi_vel)
    cross = lo > hi
    if cross.any():  # keep the position bounds (brake), drop the speed bound there
        lo[cross] = np.minimum(lo_pos[cross], hi_pos[cross])
        hi[cross] = np.maximum(lo_pos[cross], hi_pos[cross])
    return lo, hi


def reach_bound(d: float, d_dot: float, d_max: float, A: float, T: float) -> float:
    """The largest second derivative of a leg's hip-to-ankle distance d [m] (rate d_dot)
    after which it can still stop before d_max, decelerating at A [m/s^2]
    (:func:`viable_upper` of one distance, on floats)."""
    room = max(d_max - d, 0.0)
    return (-(d_dot + A * T) + math.sqrt(A**2 * T**2 + 2 * A * room)) / T
