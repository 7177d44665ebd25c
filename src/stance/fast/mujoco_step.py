"""MuJoCo's substeps in one C call (issue 26 item 2): ``sf_mujoco_step`` (cpp/mujoco_step.hpp)
on the Python binding's own ``MjModel`` / ``MjData`` (their addresses: the same memory, the
same physics), for :class:`stance.engines.mujoco.MujocoEngine`.

One log step of the MuJoCo engine is ``[mujoco] substeps`` calls of ``mj_step``, each
followed (``wrench = "mean"``) by the floor-on-foot wrenches of every sole contact
(``mj_contactForce``, the contact frame, the moment about the foot's contact point); from
Python that is a binding call per substep and per contact and a dozen numpy calls per
substep, 3.3 x the cost of ``mj_step`` itself on the servo walk's scene (cProfile: 6.0 s
against 1.8 s). The library does them in
one call with the same operations in the same order (:func:`stance.engines.mujoco.
floor_wrenches`'s, the contacts summed in MuJoCo's order); the engine's Python step is the
reference (``--step python``) and ``tests/test_fast_mujoco_step.py`` holds them together.
"""

from __future__ import annotations

import ctypes as C
from typing import Any

import numpy as np

from stance.fast import library

P_INT = C.POINTER(C.c_int)
P_DBL = C.POINTER(C.c_double)


def unavailable_reason() -> str | None:
    """Why the compiled MuJoCo step cannot be used (one line), None when it can."""
    return library.unavailable_reason()


class MujocoStep:
    """``sf_mujoco_step`` on one scene and its data: call with the feet's contact points
    (k, 3) after ``qfrc_applied`` is set; it returns 0, or 1 when MuJoCo's first substep
    failed (the caller words it: :func:`stance.engines.mujoco._check`), and leaves the
    step's wrenches ``W`` (k, 6), ``counts`` (sole contacts, other floor contacts), the first
    substep's ``qacc`` (nv, MuJoCo's order) and ``limited`` (njnt flags)."""

    def __init__(self, model: Any, data: Any, floor: int, foot_of: np.ndarray, k: int,
                 substeps: int, mean: bool):  # fmt: skip
        lib = library._library()
        if lib is None:
            raise RuntimeError(library.unavailable_reason() or "the library is not built")
        self._fn = lib.sf_mujoco_step
        self._model, self._data = model, data  # kept alive: the C side holds their addresses
        self._m, self._d = model._address, data._address
        self.floor, self.k, self.substeps, self.mean = int(floor), k, int(substeps), int(mean)
        self.foot_of = np.ascontiguousarray(foot_of, dtype=np.intc)
        self.W = np.zeros((k, 6))
        self.counts = np.zeros(2, dtype=np.intc)
        self.qacc = np.zeros(model.nv)
        self.limited = np.zeros(model.njnt, dtype=np.intc)
        self._points = np.zeros((k, 3))
        self._args = (
            self.foot_of.ctypes.data_as(P_INT),
            self._points.ctypes.data_as(P_DBL),
            self.W.ctypes.data_as(P_DBL),
            self.counts.ctypes.data_as(P_INT),
            self.qacc.ctypes.data_as(P_DBL),
            self.limited.ctypes.data_as(P_INT),
        )

    def __call__(self, points: np.ndarray) -> int:
        self._points[:] = points
        foot_of, pts, W, counts, qacc, limited = self._args
        return int(
            self._fn(
                self._m,
                self._d,
                self.substeps,
                self.mean,
                self.floor,
                foot_of,
                pts,
                self.k,
                W,
                counts,
                qacc,
                limited,
            )  # fmt: skip
        )
