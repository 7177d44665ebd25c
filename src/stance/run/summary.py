"""The summary of a run: a typed record of what happened, computed from its log.

:func:`summarize` reads the log (and how the run ended) and fills a :class:`Summary`;
``Summary.to_dict()`` is ``summary.json``. Contact feasibility and foot motion are their own
modules' work (:mod:`stance.run.feasibility`); this one gathers.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from stance.run.events import Event
from stance.run.feasibility import contact_feasibility, foot_motion
from stance.runlog import RunLog
from stance.scenario import Scenario


@dataclass
class Summary:
    scenario: str
    motion: str
    law: str
    engine: str
    actuation: str
    step: str  # which loop ran: "python" or "compiled"
    completed: bool
    failure: str | None
    t_end: float  # [s]
    zmp_inside_support: bool
    zmp_min_margin_m: float
    zmp_centroidal_max_diff_m: float
    torso_tracking_rms_m: float
    torso_tracking_max_m: float
    torso_final_error_m: list[float]
    contact_position_error_max_m: float
    contact_orientation_error_max_rad: float
    min_leg_singular_value: dict[str, float]
    max_leg_extension_m: dict[str, float]
    vertical_force_min_n: float
    vertical_force_max_n: float
    weight_n: float
    tau_max_nm: float
    torque_limit_ratio_max: float  # max of torque_ratios: |tau_j| / its actuator's, or the line
    joint_limit_violation_max_rad: float  # worst excursion past a limit of the robot file
    joint_tracking_max_rad: float
    law_fallback_ticks: int  # control ticks where the QP failed and the law fell back
    foot_lift_max_m: dict[str, float]
    foot_slip_max_m: dict[str, float]
    foot_penetration_max_m: dict[str, float]
    foot_tipping: dict[str, bool]
    foot_normal_force_min_n: dict[str, float]
    foot_cop_margin_min_m: dict[str, float]
    foot_friction_ratio_max: dict[str, float]
    foot_yaw_margin_min_m: dict[str, float]
    friction_coefficient: float
    contacts_feasible: bool
    contacts_first_failure: dict[str, Any] | None  # t, foot, condition, margin, tolerance
    contact_feasibility_tolerances: dict[str, float]
    events: list[dict[str, Any]]
    dt: float
    control_dt: float
    duration: float
    trajectory: dict[str, float]
    phases: list[dict[str, Any]]
    initial_projection: dict[str, Any]
    wall_time_s: float
    extra: dict[str, Any] = field(default_factory=dict)  # engine-specific (MuJoCo settings)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        extra = d.pop("extra")
        return d | extra


def summarize(
    log: RunLog,
    s: Scenario,
    events: list[Event],
    completed: bool,
    failure: str | None,
    wall: float,
    step: str,
    projection: dict[str, Any],
    extra: dict[str, Any] | None = None,
) -> Summary:
    feet = log.meta["feet"]
    n = len(log)
    err = log["torso_pos"] - log["torso_ref"]
    dist = np.linalg.norm(err, axis=1)
    ce = log["contact_err"].reshape(n, len(feet), 6)
    margin = log["zmp_margin"]
    zdiff = np.linalg.norm(log["zmp"] - log["zmp_centroidal"], axis=1)
    # a row whose step ends in an impulse (a touch-down or a joint stopping at a limit: the
    # impulse is in the next row's state, not in this row's wrench) is not compared
    jumps = np.flatnonzero(np.abs(log["impulse"]).sum(axis=(1, 2)) > 0) - 1
    zdiff[jumps[jumps >= 0]] = np.nan
    fz = log["wrenches"][:, :, 2].sum(axis=1)
    return Summary(
        scenario=s.name,
        motion=log.meta.get("motion", "weight-shift"),
        law=s.law,
        engine=s.engine,
        actuation=s.actuation,
        step=step,
        # the loop runs the duration rounded to whole steps: its last row within dt / 2 of it
        completed=bool(completed and n and log["t"][-1] >= s.duration - 0.5 * s.dt - 1e-9),
        failure=failure,
        t_end=float(log["t"][-1]) if n else 0.0,
        zmp_inside_support=bool(np.all(np.isfinite(margin)) and np.all(margin > 0)),
        zmp_min_margin_m=float(np.nanmin(margin)) if n else float("nan"),
        zmp_centroidal_max_diff_m=float(np.nanmax(zdiff)) if n else float("nan"),
        torso_tracking_rms_m=float(np.sqrt(np.mean(dist**2))),
        torso_tracking_max_m=float(dist.max()),
        torso_final_error_m=[float(x) for x in err[-1]],
        contact_position_error_max_m=_nanmax(np.abs(ce[:, :, :3])),
        contact_orientation_error_max_rad=_nanmax(np.abs(ce[:, :, 3:])),
        min_leg_singular_value={f: float(log["sigma_min"][:, i].min()) for i, f in enumerate(feet)},
        max_leg_extension_m={
            f: float(log["leg_extension"][:, i].max()) for i, f in enumerate(feet)
        },
        vertical_force_min_n=float(fz.min()),
        vertical_force_max_n=float(fz.max()),
        weight_n=float(log.meta["total_mass"] * 9.81),
        tau_max_nm=float(np.abs(log["tau"][:, 6:]).max()),
        torque_limit_ratio_max=_torque_ratio(log),
        joint_limit_violation_max_rad=_limit_violation(log),
        joint_tracking_max_rad=float(np.abs(log["q"][:, 7:] - log["joint_ref"]).max()),
        law_fallback_ticks=_fallback_ticks(log),
        **foot_motion(log),
        **contact_feasibility(log, s.mj_friction),
        events=[e.as_dict() for e in events],
        dt=s.dt,
        control_dt=s.control_dt,
        duration=s.duration,
        trajectory={"dx": s.dx, "dy": s.dy, "dz": s.dz, "t_f": s.t_f},
        phases=log.meta.get("phases", []),
        initial_projection=projection,
        wall_time_s=round(wall, 3),
        extra=extra or {},
    )


def _nanmax(x: np.ndarray) -> float:
    return float(np.nanmax(x)) if np.isfinite(x).any() else float("nan")


def torque_ratios(log: RunLog, limits: np.ndarray | None = None) -> np.ndarray | None:
    """Each row's joint torques against what their actuators give (N, n), None without
    limits or rows: ``|tau| / limits`` (default ``meta["torque_limits"]``); where the log has
    a servo torque-speed line (``meta["torque_line"]``: a robot on servos in torque
    actuation, :func:`stance.run.setup.servo_torque_line`) ``|tau + K_emf v'| / (L tau_s)``,
    the line the QP bounds (:mod:`stance.control.qp`), at its velocity ``v' = v + h a``:
    ``a = (v_next - v) / dt`` the row's realised acceleration and ``h`` the damping
    feedforward's step (``velocity_step``; h = dt: the next row's v), the last row at v."""
    line = log.meta.get("torque_line")
    if line is not None:
        limits = np.asarray(line["max_torque"], dtype=float)
    elif limits is None:
        limits = np.asarray(log.meta.get("torque_limits", []), dtype=float)
    if limits.size == 0 or not len(log["t"]):
        return None
    tau = log["tau"][:, 6:]
    if line is None:
        return np.abs(tau) / limits
    v = log["v"][:, 6:]
    v_end = v.copy()
    v_end[:-1] += line["velocity_step"] / log.meta["dt"] * (v[1:] - v[:-1])
    return np.abs(tau + np.asarray(line["emf"], dtype=float) * v_end) / limits


def _torque_ratio(log: RunLog) -> float:
    ratio = torque_ratios(log)
    return float("nan") if ratio is None else float(ratio.max())


def _limit_violation(log: RunLog) -> float:
    if not len(log):
        return 0.0
    qj = log["q"][:, 7:]
    lo, hi = np.asarray(log.meta["lower"]), np.asarray(log.meta["upper"])
    return float(max(0.0, (qj - hi).max(), (lo - qj).max()))


def _fallback_ticks(log: RunLog) -> int:
    """Ticks whose QP failed: rows where law_status turns (or stays, at a new tick) 1."""
    if "law_status" not in log.arrays or not len(log):
        return 0
    every = max(1, int(round(log.meta["control_dt"] / log.meta["dt"])))
    return int((log["law_status"][::every] > 0).sum())
