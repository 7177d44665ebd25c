"""Whole-array calls of a run's setup and post-pass in the library (issue 26: the Python
around the compiled 20-step walk's loop), each None where the library is not built, so that
the caller runs its Python function, which stays the reference:

* :func:`centroidal_momenta`: :func:`stance.zmp.centroidal_momenta` (momenta, CoMs and
  joint placements for every row, one Pinocchio pass a row in C++; the same algorithm, the
  floats to rounding: ``tests/test_fast_batch.py`` bounds it). The recorder takes the
  placements from it (:func:`stance.zmp.momenta`), the momenta from Pinocchio's Python
  binding: the ZMP from their rates must be the Python's to 1e-13;
* :func:`rate_limited`: :func:`stance.run.reference.rate_limited` (the servo goals held to
  a speed, a sequential recursion over the rows);
* :func:`preview_servo`: :func:`stance.walk.lipm.com_from_zmp`, its preview sums and its
  recursion.

The last two are the Python's operations in its order without fused multiply-adds
(cpp/sequences.hpp): the same floats, bit for bit. Like :mod:`stance.fast.margins`, a
library that is not built is not an error here: CI fails the missing build itself
(:func:`stance.run.loop.choose_engine`, ``tests/conftest.py``).
"""

from __future__ import annotations

import ctypes as C
from typing import Any

import numpy as np

from stance.fast import library
from stance.fast._abi import UnsupportedError, _d, _i, _pd, _pi


def _lib() -> C.CDLL | None:
    return library._library() if library.available() else None


def centroidal_momenta(
    robot, Q: np.ndarray, V: np.ndarray, joints: tuple[int, ...] = ()
) -> tuple[np.ndarray, np.ndarray, dict[int, tuple[np.ndarray, np.ndarray]]] | None:
    """:func:`stance.zmp.centroidal_momenta` in one call: (h (N, 6), c (N, 3), joint id ->
    (R (N, 3, 3), p (N, 3))); None where the library is not built or does not build this
    robot's joints."""
    lib = _lib()
    if lib is None:
        return None
    from stance.fast._lib import model_spec

    keep: list[np.ndarray] = []

    def arr(x: Any, integer: bool = False) -> Any:
        a = _i(x) if integer else _d(x)
        keep.append(a)
        return _pi(a) if integer else _pd(a)

    try:
        spec = model_spec(robot, (), arr)
    except UnsupportedError:
        return None
    q, v = _d(Q), _d(V)
    n, nj = len(q), len(joints)
    if q.shape != (n, robot.nq) or v.shape != (n, robot.nv):
        raise ValueError(f"Q {q.shape}, V {v.shape}; valid: (N, {robot.nq}), (N, {robot.nv})")
    ids = _i(joints)
    h, c = np.empty((n, 6)), np.empty((n, 3))
    R, p = np.empty((n, nj, 3, 3)), np.empty((n, nj, 3))
    st = lib.sf_centroidal_momenta(C.byref(spec), n, _pd(q), _pd(v), nj, _pi(ids),
                                   _pd(h), _pd(c), _pd(R), _pd(p))  # fmt: skip
    if st != 0:
        raise ValueError(f"sf_centroidal_momenta: status {st} (joints {joints})")
    placed = {j: (R[:, i], p[:, i]) for i, j in enumerate(joints)}
    return h, c, placed


def rate_limited(goals: np.ndarray, speed: np.ndarray, dt: float) -> np.ndarray | None:
    """:func:`stance.run.reference.rate_limited` in one call (the same floats); None where
    the library is not built."""
    lib = _lib()
    if lib is None:
        return None
    out = np.array(goals, dtype=float, order="C")
    if out.ndim != 2:
        raise ValueError(f"goals {out.shape}; valid: (K, n)")
    step = np.ascontiguousarray(np.broadcast_to(np.asarray(speed, dtype=float) * dt, out.shape[1]))
    lib.sf_rate_limited(out.shape[0], out.shape[1], _pd(step), _pd(out))
    return out


def preview_servo(
    coef: np.ndarray, x0: np.ndarray, ref: np.ndarray, gp: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """:func:`stance.walk.lipm.com_from_zmp` over ``k`` samples: ``coef`` (19,) A (3, 3)
    row-major, B, C, Gx (3,) each and Gi; ``x0`` (3,) the first state; ``ref`` (k + N,)
    the reference held N samples past its end; ``gp`` (N,) the preview gains. The preview
    sums (k,), the states (k, 3) and their ZMP (k,), the same floats as numpy's matmul and
    the Python loop; None where the library is not built."""
    lib = _lib()
    if lib is None:
        return None
    c, x, r, g = _d(coef), _d(x0), _d(ref), _d(gp)
    n = len(g)
    if c.shape != (19,) or x.shape != (3,) or r.shape != (k + n,):
        raise ValueError(
            f"coef {c.shape}, x0 {x.shape}, ref {r.shape}; valid: (19,), (3,), ({k + n},)"
        )
    sums, rows, zmp = np.empty(k), np.empty((k, 3)), np.empty(k)
    lib.sf_preview_servo(k, n, _pd(c), _pd(x), _pd(r), _pd(g), _pd(sums), _pd(rows), _pd(zmp))
    return sums, rows, zmp
