"""SVD and inverse of the small matrices of a control tick, without ``numpy.linalg``'s
per-call overhead (a leaf: numpy only).

``numpy.linalg.svd`` and ``inv`` spend more time checking and converting their argument than
LAPACK spends on a 6 x 6 matrix; a QP tick calls them a dozen times. These call the same
LAPACK kernels that numpy.linalg calls (its ``_umath_linalg`` gufuncs, the routines behind
``svd`` and ``inv``), so the results are the same floats (tests/test_small_linalg.py). Where
a result is not finite (LAPACK did not converge, a singular matrix) the call is repeated
through numpy.linalg, which raises its ``LinAlgError``; where numpy lacks the module, numpy.linalg
is used throughout.

Only for real 2-D float64 arrays; anything else goes to numpy.linalg.
"""

from __future__ import annotations

import importlib
from typing import Any

import numpy as np

try:  # numpy's own LAPACK gufuncs (numpy 1.8 to 2.x)
    _lapack: Any = importlib.import_module("numpy.linalg._umath_linalg")
except ImportError:  # pragma: no cover - a numpy without it: the public functions
    _lapack = None


def _plain(a) -> bool:
    return (
        _lapack is not None
        and isinstance(a, np.ndarray)
        and a.ndim == 2
        and a.dtype == np.float64
        and a.size > 0
    )


def svd(a: np.ndarray, full_matrices: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``np.linalg.svd(a, full_matrices)``: (U, s, Vt)."""
    if not _plain(a):
        return tuple(np.linalg.svd(a, full_matrices=full_matrices))  # type: ignore[return-value]
    gufunc = _lapack.svd_f if full_matrices else _lapack.svd_s
    with np.errstate(all="ignore"):  # non-convergence: NaN, then numpy.linalg's error
        u, s, vt = gufunc(a, signature="d->ddd")
    if not np.isfinite(s).all():
        return tuple(np.linalg.svd(a, full_matrices=full_matrices))  # type: ignore[return-value]
    return u, s, vt


def inv(a: np.ndarray) -> np.ndarray:
    """``np.linalg.inv(a)`` of a square matrix."""
    if not _plain(a) or a.shape[0] != a.shape[1]:
        return np.linalg.inv(a)
    with np.errstate(all="ignore"):
        out = _lapack.inv(a, signature="d->d")
    if not np.isfinite(out).all():
        return np.linalg.inv(a)  # singular: its LinAlgError
    return out
