"""The QP law's cost built task by task (:mod:`stance.control.qp`): each task
``sum_i w_i ((J a)_i - target_i)^2`` adds ``J^T W J`` to the Hessian and ``-J^T W target`` to
the gradient, by index into the columns it acts on (no zero-padded rows), with the floating-
point operations of the padded form (the same floats: BLAS sums a product in an order that
depends on its shape, so the gradient's product keeps the padded shape).
"""

from __future__ import annotations

import numpy as np


class TaskCost:
    """Accumulates ``sum_i w_i ((J a)_i - target_i)^2`` into the cost (Hq, gq) by index:
    the same floating-point operations as a task over every column, zero-padded."""

    def __init__(self, Hq: np.ndarray, gq: np.ndarray):
        self.Hq, self.gq = Hq, gq

    def block(self, cols: np.ndarray, J: np.ndarray, target: np.ndarray, weight) -> None:
        """A task on the columns ``cols`` of a (J: rows x len(cols)); ``weight`` a float or
        one per row."""
        if isinstance(weight, float | int):
            WJ, Wt = weight * J, weight * target
        else:
            W = np.asarray(weight, dtype=float)
            WJ, Wt = W[:, None] * J, W * target
        self.Hq[cols[:, None], cols] += J.T @ WJ
        M = np.zeros((J.shape[0], self.Hq.shape[0]))  # the matrix-vector product of the
        M[:, cols] = J  # padded rows (BLAS sums a short product in another order)
        self.gq -= M.T @ Wt

    def full(self, J: np.ndarray, target: np.ndarray, weight: float) -> None:
        """A task on every acceleration (J: rows x nv); no internal force."""
        nv = J.shape[1]
        if nv == self.Hq.shape[0]:
            self.Hq += J.T @ (weight * J)
            self.gq -= J.T @ (weight * target)
        else:
            self.block(np.arange(nv), J, target, weight)

    def diagonal(self, idx: np.ndarray, target: np.ndarray, weight: float) -> None:
        """``weight * ||a[idx] - target||^2``: the identity task."""
        self.Hq[idx, idx] += weight
        self.gq[idx] -= weight * target

    def add_diagonal(self, start: int, stop: int, weight: float) -> None:
        """``weight`` added to the diagonal of Hq from ``start`` to ``stop`` (a
        regularisation)."""
        n = self.Hq.shape[0] + 1  # the diagonal's stride in the flat (contiguous) Hq
        self.Hq.reshape(-1)[start * n : stop * n : n] += weight
