"""The walk metrics' ZMP margin to the floor's support, every row in one C call
(``sf_floor_margins``, cpp/support.hpp): :func:`stance.zmp.floor_support_margin`'s hulls
and margins, the same operations row by row, for the post-pass of a walk (14 000 rows of
the 20-step walk: 1.3 s of Python, a third of the compiled walk's wall time). The Python
function stays the reference; ``tests/test_fast_margins.py`` holds them equal.
"""

from __future__ import annotations

import ctypes as C

import numpy as np

from stance.fast import library

P_INT = C.POINTER(C.c_int)
P_DBL = C.POINTER(C.c_double)


def floor_support_margin(
    zmp: np.ndarray, corners: np.ndarray, on_floor: np.ndarray, loaded: np.ndarray
) -> np.ndarray | None:
    """:func:`stance.zmp.floor_support_margin` in the library, None where it is not built."""
    if not library.available():
        return None
    lib = library._library()
    assert lib is not None
    n, k = loaded.shape
    c = np.ascontiguousarray(corners, dtype=float).reshape(n, k, 4, 3)
    down = np.ascontiguousarray(on_floor, dtype=np.intc).reshape(n, k, 4)
    pressed = np.ascontiguousarray(loaded, dtype=np.intc)
    z = np.ascontiguousarray(zmp, dtype=float)[:, :2].copy()
    out = np.empty(n)
    lib.sf_floor_margins(n, k, c.ctypes.data_as(P_DBL), down.ctypes.data_as(P_INT),
                         pressed.ctypes.data_as(P_INT), z.ctypes.data_as(P_DBL),
                         out.ctypes.data_as(P_DBL))  # fmt: skip
    return out
