"""What the compiled loop is told of a run, as plain numbers and arrays: :class:`RunSetup`,
field for field the ``SfConfig`` of ``cpp/api.h`` (made from a Setup by
:func:`stance.fast.run.make_run_setup`)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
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
    "ref_row",
)
COUNTS = {  # SfConfig's counts: the length of an array
    "n_other": "other_joints",
    "n_profiles": "profile_owner",
    "n_phases": "phase_active",
    "n_switches": "switch_step",
    "n_ref_rows": "ref_com",
}


def _none(*shape: int) -> np.ndarray:
    return np.zeros(shape)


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
    law: int  # 0 paper, 1 inverse dynamics, 2 the QP law (its settings: QPSetup)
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
    # a walk's world references sampled at the steps where a law runs (stance.fast.walk):
    ref_row: np.ndarray = field(default_factory=lambda: _none(0))  # (n_steps + 1,) int, -1
    ref_rel: np.ndarray = field(default_factory=lambda: _none(0, 2, 18))  # (R, k, 18)
    ref_world: np.ndarray = field(default_factory=lambda: _none(0, 2, 12))  # (R, k, 12)
    ref_com: np.ndarray = field(default_factory=lambda: _none(0, 9))  # (R, 9)
    # a push on the torso: [N] on the base body's centre of mass, world axes, during the
    # steps push_start .. push_end - 1
    push_force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    push_start: int = 0
    push_end: int = 0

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


@dataclass(frozen=True, eq=False)
class QPSetup:
    """The QP law's part (``SfQPConfig`` of ``cpp/api.h``, :mod:`stance.control.qp`'s
    QPSettings and QPWeights), feet in contact order, made by
    :func:`stance.fast.run.make_qp_setup`."""

    objective: int  # 0 "task", 1 "joint"
    w_torso_horizontal: float
    w_torso_height: float
    w_torso_orientation: float
    w_swing_foot: float
    w_com: float  # the CoM task, with a plan's world references
    w_arms: float
    w_posture: float
    w_internal_forces: float  # [1/N^2]
    period: float  # [s]
    friction: float
    weight: float  # [N]
    torque_limits: np.ndarray  # (n,) [N m]
    velocity_limits: np.ndarray  # (n,) [rad/s]
    damping_step: float  # [s]
    emf: np.ndarray  # (n,) [N m s/rad] QPSettings.emf, zeros where None
    min_normal_force: float  # [fraction of the weight]
    cop_margin: float
    limit_deceleration: float  # [rad/s^2]
    reach_margin: float
    reach_deceleration: float  # [m/s^2]
    posture_kp: float
    posture_kd: float
    eps: float
    max_iter: int
    rho: float  # proxsuite's default_rho, default_mu_eq of a tick's first solve
    mu_eq: float
    q_posture: np.ndarray  # (n,) [rad]
    sole_size: np.ndarray  # (k, 2) [m]
    sole_placement: np.ndarray  # (k, 12) in the sole joint's frame
    reach_hip: np.ndarray  # (n_reach,) int, QPLaw.geoms order
    reach_ankle: np.ndarray  # (n_reach,) int
    reach: np.ndarray  # (n_reach,) [m]

    def fields(self) -> dict[str, Any]:
        """Its fields by the C type they cross as: ints and floats as numbers, the arrays
        as float64 or int32 (``reach_hip``, ``reach_ankle``), plus ``n_reach``."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        return out | {"n_reach": len(self.reach)}
