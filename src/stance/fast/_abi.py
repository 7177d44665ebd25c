"""The C ABI of ``stance_fast.cpp`` for ctypes: its version, status codes, the mirrored
structs of ``cpp/api.h`` (keep the field order: ``tests/test_fast_abi.py`` compares every
offset and size with the library's own ``sf_layout``), the function signatures and pointer
helpers."""

from __future__ import annotations

import ctypes as C
from pathlib import Path
from typing import Any

import numpy as np

from stance.errors import KinematicsError, StanceError

ABI_VERSION = 18  # SF_ABI_VERSION of cpp/api.h: a library of another version is not loaded
P_INT = C.POINTER(C.c_int)
P_DBL = C.POINTER(C.c_double)

# Status codes of the C++ side (enum Status).
OK, NONFINITE_STATE, H_NOT_PD, NONFINITE_ACC, CONTACT_ERROR = 0, 1, 2, 3, 4
RPY_SINGULAR, JTHETA_SINGULAR, QP_NOT_CONFIGURED = 5, 6, 7
MUJOCO_FAILED, FELL = 8, 9  # the MuJoCo loop's (cpp/mujoco_loop.hpp)
TRANSFERS = {"commanded": 0, "realized": 1, "direct": 2}
LAWS = {"paper": 0, "inverse-dynamics": 1, "qp": 2}  # enum LawKind
OBJECTIVES = {"task": 0, "joint": 1}  # SfQPConfig.objective
KINDS = {"ramp": 0, "swing": 1}  # eq. (5) profile kinds
_JOINT_CODES = {
    "JointModelFreeFlyer": 0,
    "JointModelRX": 1,
    "JointModelRY": 2,
    "JointModelRZ": 3,
    "JointModelPX": 4,
    "JointModelPY": 5,
    "JointModelPZ": 6,
}
LOG_KEYS = (
    "t",
    "q",
    "v",
    "q_paper",
    "tau",
    "wrenches",
    "zmp",
    "zmp_margin",
    "com",
    "torso_pos",
    "torso_rpy",
    "torso_ref",
    "foot_err",
    "contact_err",
    "contact_vel",
    "sigma_min",
    "damping",
    "joint_ref",
    "leg_extension",
    "ref_sigma_min",
    "sole_height",
    "sole_slip",
    "phase",
    "contact_active",
    "impulse",
    "tick_sigma",
    "tick_ext",
    "tick_limit",
    "limit_active",
    "law_status",
    "law_active",
    "plan_tau",
    "plan_v",
)

PLAN_KEYS = ("plan_tau", "plan_v")  # the QP plan's ticks (stance.fast.walk), not a log row's


class UnsupportedError(StanceError):
    """The compiled step does not cover this robot or scenario (the Python path does)."""


class _ModelSpec(C.Structure):
    _fields_ = [
        ("njoints", C.c_int),
        ("type", P_INT),
        ("parent", P_INT),
        ("placement", P_DBL),
        ("inertia", P_DBL),
        ("armature", P_DBL),
        ("gravity", P_DBL),
        ("nframes", C.c_int),
        ("frame_joint", P_INT),
        ("frame_placement", P_DBL),
    ]


class _Config(C.Structure):
    _fields_ = [
        ("nfeet", C.c_int),
        ("contact_frame", P_INT),
        ("target", P_DBL),
        ("bg_kp", P_DBL),
        ("bg_kd", P_DBL),
        ("damping", P_DBL),
        ("dt", C.c_double),
        ("control_dt", C.c_double),
        ("n_steps", C.c_int),
        ("every", C.c_int),
        ("ctrl_order", P_INT),
        ("leg_v", P_INT),
        ("x0", P_DBL),
        ("kp", C.c_double),
        ("kd", C.c_double),
        ("arm_kp", C.c_double),
        ("arm_kd", C.c_double),
        ("dls_threshold", C.c_double),
        ("dls_max_damping", C.c_double),
        ("n_other", C.c_int),
        ("other_joints", P_INT),
        ("law", C.c_int),
        ("hhat", P_DBL),
        ("base_weight", C.c_double),
        ("damping_step", C.c_double),
        ("use_load", C.c_int),
        ("load_start", P_INT),
        ("load_t", P_DBL),
        ("load_share", P_DBL),
        ("n_profiles", C.c_int),
        ("profile_owner", P_INT),
        ("profile_kind", P_INT),
        ("profile_axis", P_INT),
        ("profile_d", P_DBL),
        ("profile_tf", P_DBL),
        ("profile_t0", P_DBL),
        ("foot_moves", P_INT),
        ("n_phases", C.c_int),
        ("phase_active", P_INT),
        ("initial_phase", C.c_int),
        ("n_switches", C.c_int),
        ("switch_step", P_INT),
        ("switch_phase", P_INT),
        ("floor_z", C.c_double),
        ("hip_joint", P_INT),
        ("ankle_joint", P_INT),
        ("torso_start", P_DBL),
        ("max_contact_error", C.c_double),
        ("sole_joint", P_INT),
        ("sole_corners", P_DBL),
        ("corners0", P_DBL),
        ("lower", P_DBL),
        ("upper", P_DBL),
        ("limit_dt", C.c_double),
        ("other_q0", P_DBL),
        ("joint_limits", C.c_int),
        ("n_ref_rows", C.c_int),
        ("ref_row", P_INT),
        ("ref_rel", P_DBL),
        ("ref_world", P_DBL),
        ("ref_com", P_DBL),
        ("push_force", P_DBL),
        ("push_start", C.c_int),
        ("push_end", C.c_int),
    ]


class _Log(C.Structure):
    _fields_ = [(k, P_DBL) for k in LOG_KEYS]


class _Result(C.Structure):
    _fields_ = [
        ("status", C.c_int),
        ("rows", C.c_int),
        ("step", C.c_int),
        ("value", C.c_double),
    ]


class _Dynamics(C.Structure):
    _fields_ = [
        ("a", P_DBL),
        ("wrenches", P_DBL),
        ("contact_acc", P_DBL),
        ("uc", P_DBL),
        ("ec", P_DBL),
        ("vc", P_DBL),
        ("kkt_rcond", C.c_double),
        ("rank_deficient", C.c_int),
        ("limit_active", P_DBL),
        ("impulse_after", P_DBL),
        ("stopped", C.c_int),
    ]


class _Foot(C.Structure):
    _fields_ = [
        ("x", C.c_double * 6),
        ("x_ref", C.c_double * 6),
        ("error", C.c_double * 6),
        ("u_x", C.c_double * 6),
        ("u_q", C.c_double * 6),
        ("sigma_min", C.c_double),
        ("damping", C.c_double),
    ]


class _QPConfig(C.Structure):
    _fields_ = [
        ("objective", C.c_int),
        ("w_torso_horizontal", C.c_double),
        ("w_torso_height", C.c_double),
        ("w_torso_orientation", C.c_double),
        ("w_swing_foot", C.c_double),
        ("w_com", C.c_double),
        ("w_arms", C.c_double),
        ("w_posture", C.c_double),
        ("w_internal_forces", C.c_double),
        ("period", C.c_double),
        ("friction", C.c_double),
        ("weight", C.c_double),
        ("torque_limits", P_DBL),
        ("velocity_limits", P_DBL),
        ("damping_step", C.c_double),
        ("emf", P_DBL),
        ("min_normal_force", C.c_double),
        ("cop_margin", C.c_double),
        ("limit_deceleration", C.c_double),
        ("reach_margin", C.c_double),
        ("reach_deceleration", C.c_double),
        ("posture_kp", C.c_double),
        ("posture_kd", C.c_double),
        ("eps", C.c_double),
        ("max_iter", C.c_int),
        ("rho", C.c_double),
        ("mu_eq", C.c_double),
        ("q_posture", P_DBL),
        ("sole_size", P_DBL),
        ("sole_placement", P_DBL),
        ("n_reach", C.c_int),
        ("reach_hip", P_INT),
        ("reach_ankle", P_INT),
        ("reach", P_DBL),
    ]


class _QPTick(C.Structure):
    _fields_ = [
        ("a", P_DBL),
        ("wrenches", P_DBL),
        ("status", C.c_int),
        ("active", C.c_int),
        ("n_x", C.c_int),
        ("n_eq", C.c_int),
        ("n_in", C.c_int),
        ("iterations", C.c_int),
        ("solver_status", C.c_int),
        ("resolves", C.c_int),
    ]


class _Servos(C.Structure):
    _fields_ = [
        ("resolution", C.c_double),
        ("margin", C.c_double),
        ("slope", C.c_double),
        ("punch", C.c_double),
        ("torque_limit", C.c_double),
        ("stall_torque", C.c_double),
        ("backlash", C.c_double),
        ("no_load_speed", C.c_double),
        ("friction", C.c_double),
        ("inertia", P_DBL),
        ("emf", P_DBL),
        ("setpoint0", P_DBL),
        ("goal", P_DBL),
        ("speed", P_DBL),
        ("saturated", P_DBL),
    ]


class _MujocoLoop(C.Structure):
    _fields_ = [
        ("torque", C.c_int),
        ("substeps", C.c_int),
        ("mean", C.c_int),
        ("floor", C.c_int),
        ("base_body", C.c_int),
        ("foot_of", P_INT),
        ("perm", P_INT),
        ("joint_of", P_INT),
        ("pushing", P_INT),
        ("push", P_DBL),
        ("q_ref0", P_DBL),
        ("q_before", P_DBL),
        ("servos", C.POINTER(_Servos)),
    ]


# the structs of cpp/api.h in the order of sf_layout's ``which``
STRUCTS: dict[str, type[C.Structure]] = {
    "SfModelSpec": _ModelSpec,
    "SfConfig": _Config,
    "SfLog": _Log,
    "SfResult": _Result,
    "SfDynamics": _Dynamics,
    "SfFoot": _Foot,
    "SfQPConfig": _QPConfig,
    "SfQPTick": _QPTick,
    "SfServos": _Servos,
    "SfMujocoLoop": _MujocoLoop,
}


class AbiMismatch(OSError):
    """The library was built for another ABI version (a stale or foreign build)."""


def open_library(path: Path) -> C.CDLL:
    """Open the library, check its ABI version (:data:`ABI_VERSION`), declare its functions.
    Raises OSError (it does not load) or :class:`AbiMismatch`."""
    lib = C.CDLL(str(path))
    try:
        version = int(lib.sf_version())
    except AttributeError:
        raise AbiMismatch("it has no sf_version (not a stance_fast library)") from None
    if version != ABI_VERSION:
        raise AbiMismatch(
            f"ABI version {version}, this stance needs {ABI_VERSION}: rebuild it with "
            "python -m stance.fast build --force"
        )
    declare(lib)
    return lib


def declare(lib: C.CDLL) -> None:
    """The signatures of the library's functions."""
    vp, i, d = C.c_void_p, C.c_int, C.c_double
    lib.sf_version.restype = i
    lib.sf_layout.argtypes = [i, C.POINTER(C.c_longlong), i, C.c_char_p, i]
    lib.sf_new.restype = vp
    lib.sf_new.argtypes = [C.POINTER(_ModelSpec), C.POINTER(_Config)]
    lib.sf_free.argtypes = [vp]
    lib.sf_run.argtypes = [vp, P_DBL, C.POINTER(_Log), C.POINTER(_Result), P_DBL]
    lib.sf_set_contacts.argtypes = [vp, P_INT, P_DBL, P_DBL]
    lib.sf_polygon.argtypes = [vp, P_DBL, i]
    lib.sf_step.argtypes = [vp, P_DBL, P_DBL, P_DBL, P_DBL, P_DBL, C.POINTER(_Dynamics)]
    lib.sf_impact.argtypes = [vp, P_DBL, P_DBL, P_DBL, P_DBL]
    lib.sf_dynamics_replay.argtypes = [vp, i, P_DBL, P_DBL, P_DBL, P_DBL, P_DBL]
    lib.sf_command.argtypes = [
        vp, d, P_DBL, P_DBL, i, P_INT, P_DBL, C.POINTER(_Foot), C.POINTER(_Result)
    ]  # fmt: skip
    lib.sf_law.argtypes = [
        vp, d, P_DBL, P_DBL, P_DBL, P_DBL, C.POINTER(_Foot), P_DBL, C.POINTER(_Result)
    ]  # fmt: skip
    lib.sf_row.argtypes = [
        vp, d, P_DBL, P_DBL, P_DBL, P_DBL, P_DBL, C.POINTER(_Log), C.POINTER(_Result)
    ]  # fmt: skip
    lib.sf_reference.argtypes = [vp, d, i, P_DBL, P_DBL, P_DBL]
    lib.sf_load_share.restype = d
    lib.sf_load_share.argtypes = [vp, i, d]
    lib.sf_profile.argtypes = [vp, P_DBL, P_DBL, P_DBL, i, P_DBL]
    lib.sf_mujoco_step.argtypes = [vp, vp, i, i, i, P_INT, P_DBL, i, P_DBL, P_INT, P_DBL, P_INT]
    lib.sf_mujoco_step.restype = i
    lib.sf_floor_margins.argtypes = [i, i, P_DBL, P_INT, P_INT, P_DBL, P_DBL]
    lib.sf_floor_margins.restype = None
    lib.sf_qp_configure.argtypes = [vp, C.POINTER(_QPConfig)]
    lib.sf_qp_law.argtypes = [
        vp, d, P_DBL, P_DBL, P_DBL, P_DBL, C.POINTER(_Foot), C.POINTER(_QPTick),
        C.POINTER(_Result),
    ]  # fmt: skip
    lib.sf_qp_replay.argtypes = [vp, i, P_DBL, P_DBL, P_DBL, P_DBL, C.POINTER(_Result)]
    lib.sf_qp_profile.argtypes = [vp, d, P_DBL, P_DBL, i, P_DBL]
    lib.sf_run_servos.argtypes = [
        vp,
        P_DBL,
        C.POINTER(_Servos),
        C.POINTER(_Log),
        C.POINTER(_Result),
    ]
    lib.sf_plan_ahead.argtypes = [
        vp, i, P_DBL, P_INT, P_DBL, P_DBL, P_DBL, P_DBL, P_DBL, P_DBL, P_DBL, P_DBL,
        C.POINTER(_Result),
    ]  # fmt: skip
    lib.sf_mujoco_loop_new.restype = vp
    lib.sf_mujoco_loop_new.argtypes = [vp, vp, vp, C.POINTER(_MujocoLoop), C.POINTER(_Log)]
    lib.sf_mujoco_loop_run.argtypes = [vp, i, C.POINTER(_Result)]
    lib.sf_mujoco_loop_sole_contacts.argtypes = [vp]
    lib.sf_mujoco_loop_free.argtypes = [vp]
    lib.sf_mujoco_loop_free.restype = None
    # issue 26: the recorder's post-pass and the walk's setup (stance.fast.sequences)
    lib.sf_centroidal_momenta.argtypes = [
        C.POINTER(_ModelSpec), i, P_DBL, P_DBL, i, P_INT, P_DBL, P_DBL, P_DBL, P_DBL
    ]  # fmt: skip
    lib.sf_centroidal_momenta.restype = i
    lib.sf_rate_limited.argtypes = [i, i, P_DBL, P_DBL]
    lib.sf_rate_limited.restype = None
    lib.sf_preview_servo.argtypes = [i, i, P_DBL, P_DBL, P_DBL, P_DBL, P_DBL, P_DBL, P_DBL]
    lib.sf_preview_servo.restype = None


def layout(lib: C.CDLL) -> dict[str, tuple[int, list[tuple[str, int, int]]]]:
    """What the library says of its structs: name -> (size, [(field, offset, size)])."""
    out = {}
    for which in range(len(STRUCTS)):
        nums = (C.c_longlong * 256)()
        names = C.create_string_buffer(4096)
        n = lib.sf_layout(which, nums, 256, names, 4096)
        if n < 0:
            raise AbiMismatch(f"sf_layout({which}) failed")
        name, fields = names.value.decode().split(":")
        out[name] = (
            int(nums[0]),
            [
                (f, int(nums[2 + 2 * j]), int(nums[3 + 2 * j]))
                for j, f in enumerate(fields.split(","))
            ],
        )
    return out


def ctypes_layout(cls: type[C.Structure]) -> tuple[int, list[tuple[str, int, int]]]:
    """The same for a ctypes mirror."""
    fields = [(f[0], getattr(cls, f[0]).offset, getattr(cls, f[0]).size) for f in cls._fields_]
    return C.sizeof(cls), fields


def _d(x: Any) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float64)


def _i(x: Any) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.int32)


def _pd(a: np.ndarray) -> Any:
    return a.ctypes.data_as(P_DBL)


def _pi(a: np.ndarray) -> Any:
    return a.ctypes.data_as(P_INT)


def _se3_rows(M) -> np.ndarray:
    """(12,) rotation row-major then translation."""
    return np.concatenate([np.asarray(M.rotation).reshape(-1), np.asarray(M.translation)])


def kinematics_error(status: int, pitch: float) -> KinematicsError:
    """The KinematicsError stance.kinematics raises for the same failure."""
    if status == RPY_SINGULAR:
        return KinematicsError(
            f"RPY undefined at pitch = {np.degrees(pitch):+.4f} deg (roll and yaw align at "
            "pitch = +-90 deg); valid: |pitch| < 90 deg"
        )
    return KinematicsError(
        f"J_theta is singular at pitch = {np.degrees(pitch):+.4f} deg; valid: |pitch| < 90 deg"
    )
