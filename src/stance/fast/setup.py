"""What the compiled loop is told of a run, as plain numbers and arrays: :class:`RunSetup`,
field for field the ``SfConfig`` of ``cpp/api.h`` (made from a Setup by
:func:`stance.fast.run.make_run_setup`)."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

# RunSetup's arrays, by the C type the library reads them as
INT_ARRAYS = (
    "ctrl_order",
    "other_joints",
    "load_start",
    "profile_owner",
    "profile_kind",
    "profile_axis",
    "foot_moves",
    "phase_active",
    "switch_step",
    "switch_phase",
    "hip_joint",
    "ankle_joint",
    "sole_joint",
)
COUNTS = {  # SfConfig's counts: the length of an array
    "n_other": "other_joints",
    "n_profiles": "profile_owner",
    "n_phases": "phase_active",
    "n_switches": "switch_step",
}


@dataclass(frozen=True, eq=False)
class RunSetup:
    """Everything the C++ loop needs besides the model (feet in contact order, k of them)."""

    feet: tuple[str, ...]  # contact order: the log's
    target: np.ndarray  # (k, 12) where each foot stands at t = 0, on the floor plane
    bg_kp: np.ndarray  # (6,) Baumgarte gains
    bg_kd: np.ndarray  # (6,)
    dt: float  # [s]
    control_dt: float  # [s]
    n_steps: int
    every: int  # steps per control period
    ctrl_order: np.ndarray  # (k,) int: the controller's feet order (reference first)
    x0: np.ndarray  # (k, 6) initial foot poses relative to the torso
    kp: float
    kd: float
    arm_kp: float
    arm_kd: float
    dls_threshold: float
    dls_max_damping: float
    other_joints: np.ndarray  # (n_other,) int
    law: int  # 0 paper, 1 inverse dynamics
    hhat: np.ndarray  # (n,) eq. (12)
    base_weight: float  # inverse dynamics
    damping_step: float  # [s]
    use_load: int  # 1: wrenches follow the load shares
    load_start: np.ndarray  # (k + 1,) int offsets into load_t / load_share
    load_t: np.ndarray  # [s]
    load_share: np.ndarray
    profile_owner: np.ndarray  # (p,) int: 0 the torso, 1 + i foot i
    profile_kind: np.ndarray  # (p,) int: 0 ramp, 1 swing
    profile_axis: np.ndarray  # (p,) int
    profile_d: np.ndarray  # (p,)
    profile_tf: np.ndarray  # (p,) [s]
    profile_t0: np.ndarray  # (p,) [s]
    foot_moves: np.ndarray  # (k,) int: 1 where the foot has its own motion
    phase_active: np.ndarray  # (n_phases, k) int
    initial_phase: int
    switch_step: np.ndarray  # (n_switches,) int
    switch_phase: np.ndarray  # (n_switches,) int
    floor_z: float  # [m]
    hip_joint: np.ndarray  # (k,) int
    ankle_joint: np.ndarray  # (k,) int
    torso_start: np.ndarray  # (3,)
    max_contact_error: float
    sole_joint: np.ndarray  # (k,) int
    sole_corners: np.ndarray  # (k, 4, 3) in the joint frame [m]
    corners0: np.ndarray  # (k, 4, 2) world x-y at t = 0 [m]
    lower: np.ndarray  # (n,) joint limits [rad | m]
    upper: np.ndarray  # (n,)
    limit_dt: float  # [s] the joint reference's limit step, 0: none
    other_q0: np.ndarray  # (n_other,) the arms' PD targets: their start angles [rad]
    joint_limits: int = 0  # 1: the dynamics hold joints at lower/upper (stance.joint_limits)

    @property
    def initial_active(self) -> np.ndarray:
        """(k,) 1 where the foot is on the floor at t = 0."""
        return self.phase_active[self.initial_phase]

    def _items(self) -> list[tuple[str, Any]]:
        return [(f.name, getattr(self, f.name)) for f in fields(self) if f.name != "feet"]

    def int_arrays(self) -> dict[str, np.ndarray]:
        return {key: np.asarray(val) for key, val in self._items() if key in INT_ARRAYS}

    def float_arrays(self) -> dict[str, np.ndarray]:
        return {
            key: np.asarray(val, dtype=float)
            for key, val in self._items()
            if isinstance(val, np.ndarray) and key not in INT_ARRAYS
        }

    def numbers(self) -> dict[str, float | int]:
        out: dict[str, float | int] = {
            key: val for key, val in self._items() if not isinstance(val, np.ndarray)
        }
        return out | {key: len(getattr(self, arr)) for key, arr in COUNTS.items()}
