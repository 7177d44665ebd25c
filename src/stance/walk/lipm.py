"""The CoM of a walk from its ZMP: the cart-table model and preview control (Kajita et al.,
"Biped walking pattern generation by using preview control of zero-moment point", ICRA
2003; the optimal preview servo of Katayama et al. 1985).

The cart-table (the linear inverted pendulum with the CoM at a constant height ``z_c``)
relates the horizontal CoM ``c`` and the ZMP ``p`` by ``p = c - (z_c / g) c_ddot``. Per axis,
with the CoM jerk ``u`` as input and a sampling period T::

    x = (c, c_dot, c_ddot),   x+ = A x + B u,   p = C x
    A = [[1, T, T^2/2], [0, 1, T], [0, 0, 1]],  B = (T^3/6, T^2/2, T),  C = (1, 0, -z_c/g)

The preview servo minimises ``sum Qe e^2 + dx' Qx dx + R du^2`` (e = p - p_ref, the
increments dx, du) on the system augmented with the integral of e; its solution is

    u(k) = -Gi sum_{i<=k} e(i) - Gx x(k) - sum_{j=1..N} Gp(j) p_ref(k + j)

with Gi, Gx from the discrete Riccati equation and the preview gains Gp(j) decaying to 0
over the horizon (``N T`` = ``preview`` seconds). Parameters (stated, Kajita's): Qe = 1,
Qx = 0, R = 1e-6, preview 1.6 s: the ZMP follows a step of its reference within a few
millimetres and the CoM starts moving before the ZMP reference does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.linalg import solve_discrete_are

GRAVITY = 9.81  # [m/s^2]


@dataclass(frozen=True)
class PreviewGains:
    T: float  # [s] sampling period
    z_c: float  # [m] CoM height above the floor
    Gi: float  # integral gain
    Gx: np.ndarray  # (3,) state gain
    Gp: np.ndarray  # (N,) preview gains, Gp[0] for j = 1
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray


def cart_table(T: float, z_c: float, g: float = GRAVITY):
    """(A (3, 3), B (3,), C (3,)) of the cart-table per axis (see the module docstring)."""
    A = np.array([[1.0, T, T * T / 2], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
    B = np.array([T**3 / 6, T * T / 2, T])
    C = np.array([1.0, 0.0, -z_c / g])
    return A, B, C


def preview_gains(
    T: float,
    z_c: float,
    preview: float = 1.6,
    Qe: float = 1.0,
    Qx: float = 0.0,
    R: float = 1e-6,
    g: float = GRAVITY,
) -> PreviewGains:
    """The optimal preview servo's gains (Katayama's augmented formulation)."""
    A, B, C = cart_table(T, z_c, g)
    # the augmented system: state (e sum, dx), input du
    Ab = np.zeros((4, 4))
    Ab[0, 0] = 1.0
    Ab[0, 1:] = C @ A
    Ab[1:, 1:] = A
    Bb = np.concatenate([[C @ B], B])[:, None]
    Ib = np.array([1.0, 0.0, 0.0, 0.0])[:, None]
    Q = np.zeros((4, 4))
    Q[0, 0] = Qe
    Q[1:, 1:] = Qx * np.eye(3)
    P = solve_discrete_are(Ab, Bb, Q, np.array([[R]]))
    S = float(R + (Bb.T @ P @ Bb)[0, 0])
    K = (Bb.T @ P @ Ab) / S  # (1, 4)
    Gi, Gx = float(K[0, 0]), K[0, 1:].copy()
    N = int(round(preview / T))
    Ac = Ab - Bb @ K
    X = -Ac.T @ P @ Ib
    Gp = np.empty(N)
    Gp[0] = -Gi
    for j in range(1, N):
        Gp[j] = float((Bb.T @ X)[0, 0]) / S
        X = Ac.T @ X
    return PreviewGains(T, z_c, Gi, Gx, Gp, A, B, C)


def com_from_zmp(
    gains: PreviewGains, p_ref: np.ndarray, x0: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The CoM (K, 3) (position, velocity, acceleration) and its ZMP (K,) for a ZMP
    reference p_ref (K,) sampled every T, per axis; the reference is held at its last
    value beyond its end (the preview needs N samples ahead).

    Kajita's preview servo: ``u_k = -Gi sum_i (p_i - ref_i) - Gx x_k - sum_j Gp_j
    ref_(k+j)``, ``x_(k+1) = A x_k + B u_k``. The preview sums for every k at once (one
    matrix-vector product on the reference's sliding windows), the recursion on Python
    floats (numpy's per-call cost on 3-vectors was the walk's setup: 0.19 -> 0.05 s for
    14 000 samples; the same CoM to 3e-14 m, rounding). Both run in the compiled library
    where it is built (:func:`stance.fast.batch.preview_servo`: these operations in this
    order, the same floats; numpy's matmul of the strided windows was 0.04 s an axis for
    the 20-step walk), else here."""
    K, N = len(p_ref), len(gains.Gp)
    ref = np.concatenate([p_ref, np.full(N, p_ref[-1])])
    x = np.array([p_ref[0], 0.0, 0.0]) if x0 is None else np.array(x0, dtype=float)
    from stance.fast.batch import preview_servo

    coef = np.concatenate(
        [np.ravel(m) for m in (gains.A, gains.B, gains.C, gains.Gx)] + [[gains.Gi]]
    )
    done = preview_servo(coef, x, ref, gains.Gp, K)
    if done is not None:
        return done[1], done[2]
    sums = sliding_window_view(ref[1:], N)[:K] @ gains.Gp  # summed term after term
    return _servo_loop(gains, x, ref, sums)


def _servo_loop(
    gains: PreviewGains, x: np.ndarray, ref: np.ndarray, sums: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`com_from_zmp`'s recursion on Python floats (the reference of the library's)."""
    K = len(sums)
    preview = sums.tolist()
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = gains.A.tolist()
    b0, b1, b2 = np.ravel(gains.B).tolist()
    c0, c1, c2 = np.ravel(gains.C).tolist()
    g0, g1, g2 = np.ravel(gains.Gx).tolist()
    gi, refs = float(gains.Gi), ref.tolist()
    x0_, x1, x2 = (float(v) for v in x)
    rows: list[tuple[float, float, float]] = []
    zmp: list[float] = []
    e_sum = 0.0
    for k in range(K):
        rows.append((x0_, x1, x2))
        p = c0 * x0_ + c1 * x1 + c2 * x2
        zmp.append(p)
        e_sum += p - refs[k]
        u = -gi * e_sum - (g0 * x0_ + g1 * x1 + g2 * x2) - preview[k]
        x0_, x1, x2 = (
            a00 * x0_ + a01 * x1 + a02 * x2 + b0 * u,
            a10 * x0_ + a11 * x1 + a12 * x2 + b1 * u,
            a20 * x0_ + a21 * x1 + a22 * x2 + b2 * u,
        )
    return np.array(rows).reshape(K, 3), np.array(zmp)
