"""Scenario files: the experiment to run (initial posture, trajectory, gains, law, timing).

A scenario is TOML with the tables ``[scenario] [initial] [trajectory] [control]
[contact] [mujoco]`` (see ``scenarios/paper.toml``), and ``[lift]`` for the lift-foot
motion (``scenarios/lift-foot.toml``). Unknown keys are errors; every value is type- and
range-checked (:data:`RANGES`), and a message names the file, the key and the valid range.
The ``[mujoco]`` table is checked only when the MuJoCo engine runs.

``[scenario] motion`` says what the robot does: ``"weight-shift"`` (the paper: the torso
moves by eq. 5 with both feet on the floor, ``[trajectory]``) or ``"lift-foot"`` (shift the
weight over one foot, lift the other, hold, put it down, shift back, ``[lift]``).
``[initial]`` gives the posture as ``q`` (the paper's coordinates), ``posture = "standing"``
(computed for the robot, :mod:`stance.model.posture`) or ``posture = "robot"`` (the robot
file's: its SRDF reference, or standing); ``project = true`` puts it on the floor exactly
(:func:`stance.run.setup.project_to_floor`). ``initial.q`` is written for the scenario's
robot (``[scenario] robot``, default the Bioloid): a run on another robot uses it only when
that robot has the same joints (by name), and otherwise starts from the robot's own
posture (:func:`stance.run.setup.initial_posture`). ``[trajectory] toward = "left"`` (or
``--toward``) replaces dx and dy by the move that brings the torso over that foot's sole
centre, with the far foot unloaded on the way.

Shipped scenarios are selectable by name (:func:`shipped_scenarios`): ``paper``,
``lift-foot``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from stance.errors import ScenarioError
from stance.model.fields import NAME_PATTERN, NAME_RULE, is_number
from stance.motions import check_tables
from stance.scenario_keys import (  # noqa: F401 (re-exported: what callers import from here)
    ACTUATIONS,
    CHOICES,
    ENGINES,
    HOMES,
    LAWS,
    MJ_CONES,
    MJ_INTEGRATORS,
    MJ_WRENCHES,
    MOTIONS,
    POSTURES,
    RANGES,
    TABLES,
)
from stance.tomlfile import read_toml


@dataclass(frozen=True)
class Scenario:
    """One experiment. Times [s], lengths [m], gains [1/s^2] and [1/s]."""

    name: str = "paper"
    robot: str | None = None  # robot file; None: the embedded Bioloid
    duration: float = 1.0  # simulated time [s]
    dt: float = 1e-3  # integration step [s]
    control_dt: float = 1e-3  # controller period [s] (zero-order hold), a multiple of dt
    floor_z: float = -0.253  # [m]
    q0: tuple[float, ...] = ()  # paper coordinates (rpy, position, joints)
    project_initial: bool = True  # put q0 on the contact manifold (soles flat on the floor)
    posture: str = "q"  # "q": initial.q; "standing": computed; "robot": the robot file's
    initial_robot: str | None = None  # the robot file initial.q is for (None: the Bioloid)
    crouch: float = 0.1  # standing posture: hip-to-ankle shorter than the reach by this fraction
    motion: str = "weight-shift"  # see the module docstring
    dx: float = 0.05  # torso displacement [m], eq. (5a)
    dy: float = 0.028  # eq. (5b)
    dz: float = 0.003  # swing height, eq. (5c)
    lower: float = 0.0  # [m] the torso also goes down by this, an eq. (5a) ramp over t_f
    t_f: float = 1.0  # trajectory duration [s]
    toward: str = ""  # a foot: dx, dy move the torso over its sole centre ("" : dx, dy)
    law: str = "paper"
    kp: float = 900.0  # eq. (11)
    kd: float = 60.0
    arm_kp: float = 900.0  # joint PD of the arms to 0 (the paper gives no value)
    arm_kd: float = 60.0
    home: str = "initial"  # posture whose diag(H) is Hhat of eq. (12)
    reference_foot: str = "right"  # the foot eq. (11) is written for
    dls_threshold: float = 0.008  # sigma_min below which damping engages (see paper.toml)
    dls_max_damping: float = 0.05  # lambda at sigma_min = 0
    damping_feedforward: bool = True  # inverse dynamics: the engine's implicit joint friction
    servo_feedforward: bool = True  # QP law, servos: goals offset to give the planned torque
    goal_rate: float | str = "player"  # servos: goals at robot play's rate, or [Hz]; 0: every step
    servo_feedforward_smoothing: float = 0.05  # [s] at least; and two periods of the goal rate
    servo_compliance_slope: int = 0  # the servos' compliance slope for this motion; 0: robot file's
    contact_kp: float = 100.0  # Baumgarte, eq. (3)
    contact_kd: float = 20.0
    position_mask: tuple[int, ...] = (0, 0, 1, 1, 1, 0)  # x y z roll pitch yaw corrected?
    joint_limits: bool = True  # our engine holds joints at the robot file's limits
    max_contact_error: float = 0.01  # [m | rad] stop the run beyond this constraint error
    engine: str = "stance"  # "stance" (bilateral contacts, eq. 1-4) or "mujoco"
    actuation: str = "torque"  # "torque" (the law) or "servo" (AX-12A, stance.servo)
    # MuJoCo (engine "mujoco"): sole boxes in unilateral frictional contact with the floor
    mj_substeps: int = 4  # MuJoCo steps per dt (its timestep is dt / substeps)
    mj_friction: float = 0.8  # sliding friction coefficient, sole on floor
    mj_condim: int = 3  # contact dimension: 3 = normal + sliding friction
    mj_cone: str = "elliptic"
    mj_impratio: float = 10.0  # frictional-to-normal impedance ratio
    mj_solref: tuple[float, ...] = (0.002, 1.0)  # contact time constant [s], damping ratio
    mj_solimp: tuple[float, ...] = (0.95, 0.99, 0.001, 0.5, 2.0)  # dmin dmax width [m] mid power
    mj_integrator: str = "implicitfast"
    mj_limit_solref: tuple[float, ...] = (0.002, 1.0)  # joint limits [s], damping ratio
    mj_settle: bool = True  # start at rest on settled contacts (see stance.engines.mujoco)
    mj_wrench: str = "mean"  # a row's floor wrench: the step's "mean" or the "first" substep's
    # lift-foot motion ([lift]): shift, rise, hold, lower, return, each [s]
    lift_foot: str = "left"  # the foot that is lifted; the other carries the robot
    lift_height: float = 0.02  # [m]
    lift_shift_time: float = 1.0  # CoM over the stance sole
    lift_rise_time: float = 0.5
    lift_hold: float = 1.0
    lift_lower_time: float = 0.5
    lift_return_time: float = 1.0  # CoM back to its start
    lift_step: tuple[float, ...] = (0.0, 0.0)  # [m] the lifted foot lands moved by (x, y)
    # walking ([walk], stance.walk.plan)
    walk_steps: int = 20  # footsteps, the closing one included
    walk_stride: tuple[float, ...] = (0.05,)  # [m] forward per step (one value, or per step)
    walk_lateral: float = 0.0  # [m] sideways per step (+ left)
    walk_turn: float = 0.0  # [rad] heading change per step (+ left)
    walk_step_time: float = 0.5  # [s] single support + the double support after it
    walk_dsp_ratio: float = 0.2  # fraction of a step in double support
    walk_first_step: float = 0.5  # the first step's stride, as a fraction
    walk_start_time: float = 1.2  # [s] double support before the first step
    walk_end_time: float = 1.0  # [s] double support after the last step
    walk_swing_height: float = 0.02  # [m] the swing foot's clearance at mid-swing
    walk_swing_accel: float = 0.5  # share of the swing at each end that changes its speed
    walk_clearance: float = 0.005  # [m] between the soles, in the floor's plane
    walk_zmp_margin: float = 0.01  # [m] the planned ZMP stays this far inside the support
    walk_preview: float = 1.6  # [s] the preview horizon of the LIPM's preview control
    walk_adapt: bool = False  # DCM step adjustment from the measured state (stance.walk.adapt)
    walk_leg_length: float = 0.0  # [m] the leg [walk] is written for (0: this robot's), see
    # stance.walk.scale: another robot walks it scaled by Froude similarity
    # a push on the torso ([push]): impulse [N s] (world x, y, z) over duration from time
    push_time: float = 0.0  # [s]
    push_duration: float = 0.05  # [s]
    push_impulse: tuple[float, ...] = (0.0, 0.0, 0.0)  # [N s], zeros: no push
    # the QP law ([qp], stance.control.qp): task weights and the bounds' parameters
    qp_objective: str = "task"
    qp_torso_horizontal: float = 1.0
    qp_torso_height: float = 1e-2
    qp_torso_orientation: float = 1.0
    qp_swing_foot: float = 1.0
    qp_com: float = 1.0  # where the plan gives the CoM (a walk)
    qp_arms: float = 1e-2
    qp_posture: float = 1e-4
    qp_internal_forces: float = 1e-6
    qp_min_normal_force: float = 0.01  # [fraction of the weight]
    qp_cop_margin: float = 0.1  # [fraction of the sole's half-sizes]
    qp_limit_deceleration: float = 50.0  # [rad/s^2]
    qp_reach_margin: float = 0.01  # [fraction of the reach]
    qp_reach_deceleration: float = 2.0  # [m/s^2]
    qp_speed_margin: float = 0.1  # servos: joint speeds <= (1 - this) x the loaded speed
    source: str = "<default>"

    def with_overrides(self, **kw: Any) -> Scenario:
        """A copy with some fields replaced (None values ignored), validated again."""
        kw = {k: v for k, v in kw.items() if v is not None}
        return validate(replace(self, **kw))


def default_scenario_path() -> Path:
    return Path(str(resources.files("stance.scenarios").joinpath("paper.toml")))


def shipped_scenarios() -> dict[str, Path]:
    """The scenarios that come with stance, by name: ``{"paper": .../paper.toml, ...}``."""
    folder = Path(str(resources.files("stance.scenarios")))
    return {p.stem: p for p in sorted(folder.glob("*.toml"))}


def resolve_scenario(name_or_path: str | Path | None) -> Path:
    """A scenario file's path: a file that exists, or the name of a shipped scenario."""
    if name_or_path is None:
        return default_scenario_path()
    p = Path(name_or_path)
    shipped = shipped_scenarios()
    if str(name_or_path) in shipped and not p.exists():
        return shipped[str(name_or_path)]
    return p


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Load and validate a scenario file or a shipped scenario's name (``stance simulate
    --list``); ``None``: the paper's."""
    p = resolve_scenario(path)
    data = read_toml(p, ScenarioError, "scenario file", "a .toml scenario, or none for the paper's")
    kw: dict[str, Any] = {"source": str(p)}
    for table, content in data.items():
        if table not in TABLES:
            raise ScenarioError(f"{p}: [{table}]: unknown table (valid: {', '.join(TABLES)})")
        if not isinstance(content, dict):
            raise ScenarioError(f"{p}: {table}: must be a table")
        for key, value in content.items():
            if key not in TABLES[table]:
                raise ScenarioError(
                    f"{p}: {table}.{key}: unknown key (valid: {', '.join(TABLES[table])})"
                )
            kw[TABLES[table][key]] = tuple(value) if isinstance(value, list) else value
    if isinstance(kw.get("robot"), str) and kw["robot"] and "\0" not in kw["robot"]:
        rp = Path(kw["robot"])
        kw["robot"] = str(rp if rp.is_absolute() else (p.parent / rp))
        kw["initial_robot"] = kw["robot"]
    s = validate(Scenario(**kw))
    check_tables(s.motion, [t for t, content in data.items() if content], str(p))
    return s


def _key_of(field_name: str) -> str:
    for table, keys in TABLES.items():
        for k, f in keys.items():
            if f == field_name:
                return f"{table}.{k}"
    return field_name


FLAGS = (
    "project_initial",
    "damping_feedforward",
    "servo_feedforward",
    "mj_settle",
    "joint_limits",
    "walk_adapt",
)  # booleans
Q0_LAYOUT = "base roll, pitch, yaw [rad], base x, y, z [m], then every joint [rad]"
BASE_POSITION = 100.0  # [m] |x|, |y|, |z| of the base in q0
JOINT_ANGLE = 4 * math.pi  # [rad] |q| of a joint in q0 (the robot's limits are checked later)


def _interval(spec: tuple[float, float, bool, str]) -> str:
    lo, hi, lo_in, unit = spec
    return f"{'[' if lo_in else '('}{lo:g}, {hi:g}]" + (f" {unit}" if unit else "")


def _short(v: Any, n: int = 60) -> str:
    r = repr(v)
    return r if len(r) <= n else r[: n - 3] + "..."


def validate(s: Scenario) -> Scenario:
    """Check types and ranges; raise ScenarioError naming the key and the valid range.

    The ``[mujoco]`` table is checked only when the MuJoCo engine runs (``engine =
    "mujoco"``): the stance engine never reads it. Checks that need the robot (two feet,
    ``reference_foot``, the length of ``initial.q``, the soles on the floor) are in
    :mod:`stance.setup_checks`.
    """

    def fail(field_name: str, msg: str) -> None:
        raise ScenarioError(f"{s.source}: {_key_of(field_name)}: {msg}")

    for name, spec in RANGES.items():
        if name.startswith("mj_"):
            continue
        v = getattr(s, name)
        if not is_number(v):
            fail(name, f"must be a finite number, got {_short(v)}")
        lo, hi, lo_in, _ = spec
        if not ((lo <= v if lo_in else lo < v) and v <= hi):
            fail(name, f"got {v!r}; valid: {_interval(spec)}")
    if s.dt > s.duration:
        fail("dt", f"got {s.dt}; valid: 0 < dt <= duration ({s.duration})")
    if s.dt > s.t_f:
        fail("dt", f"got {s.dt}; valid: 0 < dt <= t_f ({s.t_f})")
    ratio = s.control_dt / s.dt
    if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
        fail("control_dt", f"got {s.control_dt}; valid: a whole multiple of dt ({s.dt})")
    if s.control_dt > s.duration * (1 + 1e-9):
        fail("control_dt", f"got {s.control_dt}; valid: at most the duration ({s.duration} s)")
    for name, valid in CHOICES.items():
        v = getattr(s, name)
        if not isinstance(v, str) or v not in valid:
            fail(name, f"got {_short(v)}; valid: {', '.join(valid)}")
    if not isinstance(s.name, str) or not NAME_PATTERN.fullmatch(s.name):
        fail("name", f"got {_short(s.name)}; valid: {NAME_RULE}")
    if s.robot is not None and (not isinstance(s.robot, str) or not s.robot or "\0" in s.robot):
        fail("robot", f"got {_short(s.robot)}; valid: a path to a robot file (a string)")
    if not isinstance(s.toward, str) or (s.toward and not NAME_PATTERN.fullmatch(s.toward)):
        fail("toward", f"got {_short(s.toward)}; valid: the name of a foot of the robot, or ''")
    if not isinstance(s.reference_foot, str) or not NAME_PATTERN.fullmatch(s.reference_foot):
        fail("reference_foot", f"got {_short(s.reference_foot)}; valid: one of the robot's feet")
    gr = s.goal_rate
    if not (gr == "player" or (is_number(gr) and (gr == 0 or 1.0 <= float(gr) <= 1e4))):
        fail(
            "goal_rate",
            f"got {_short(gr)}; valid: \"player\" (robot play's rate for the robot file's bus), "
            "0 (a goal every simulation step) or a rate [Hz] >= 1",
        )
    slope = s.servo_compliance_slope
    if not (_is_int(slope) and slope in (0, 2, 4, 8, 16, 32, 64, 128)):
        fail(
            "servo_compliance_slope",
            f"got {_short(slope)}; valid: 0 (the robot file's) or a slope the AX-12A uses: 2, "
            "4, 8, 16, 32, 64, 128 [tick]",
        )
    for name in FLAGS:
        if not isinstance(getattr(s, name), bool):
            fail(name, f"got {_short(getattr(s, name))}; valid: true or false")
    if s.posture == "q":
        _validate_q0(s, fail)
    elif s.q0:
        fail("q0", f'give either initial.q or initial.posture = "{s.posture}", not both')
    _validate_lift(s, fail)
    if not _is_int(s.walk_steps) or not 2 <= s.walk_steps <= 1000:
        fail("walk_steps", f"got {_short(s.walk_steps)}; valid: an integer in 2..1000")
    if is_number(s.walk_stride):  # one stride for every step
        s = replace(s, walk_stride=(float(s.walk_stride),))  # type: ignore[arg-type]
    elif isinstance(s.walk_stride, list):  # one per step, from Python
        s = replace(s, walk_stride=tuple(s.walk_stride))
    st = s.walk_stride
    if not (isinstance(st, tuple) and st and all(is_number(x) and abs(x) <= 0.5 for x in st)):
        fail("walk_stride", f"got {_short(st)}; valid: a stride [m] within 0.5, or a list of them")
    if len(st) > 1 and len(st) != s.walk_steps:
        fail("walk_stride", f"has {len(st)} values; valid: one, or one per step ({s.walk_steps})")
    mask = s.position_mask
    if (
        not isinstance(mask, tuple)
        or len(mask) != 6
        or any(isinstance(m, bool) or m not in (0, 1) for m in mask)
    ):
        shown = list(mask) if isinstance(mask, tuple) else mask
        fail(
            "position_mask",
            f"got {_short(shown)}; valid: six 0/1 flags for x y z roll pitch yaw",
        )
    if s.engine == "mujoco":
        validate_mujoco(s)
    return s


def _validate_q0(s: Scenario, fail: Any) -> None:
    q0 = s.q0
    if not isinstance(q0, tuple) or len(q0) < 6 or not all(is_number(x) for x in q0):
        fail("q0", f"got {_short(q0)}; valid: a list of finite numbers ({Q0_LAYOUT})")
    rpy, pos, joints = q0[:3], q0[3:6], q0[6:]
    if not (abs(rpy[0]) <= math.pi and abs(rpy[1]) < math.pi / 2 and abs(rpy[2]) <= math.pi):
        fail(
            "q0",
            f"base roll, pitch, yaw {list(rpy)}; valid: |roll|, |yaw| <= pi, |pitch| < pi/2 "
            "(roll-pitch-yaw is singular at pitch = +-pi/2)",
        )
    if not all(abs(x) <= BASE_POSITION for x in pos):
        fail("q0", f"base position {list(pos)}; valid: each within +-{BASE_POSITION:g} m")
    for i, x in enumerate(joints):
        if not abs(x) <= JOINT_ANGLE:
            fail("q0", f"joint {i + 1} = {x!r}; valid: within +-4 pi rad (and its limits)")


def _validate_lift(s: Scenario, fail: Any) -> None:
    """The [lift] table (read by the lift-foot motion; its times must fit the duration) and
    the [push] table (a push must end within the run)."""
    if not isinstance(s.lift_foot, str) or not NAME_PATTERN.fullmatch(s.lift_foot):
        fail("lift_foot", f"got {_short(s.lift_foot)}; valid: the name of a foot of the robot")
    pi = s.push_impulse
    if not (_numbers(pi, 3) and all(abs(x) <= 100.0 for x in pi)):
        fail("push_impulse", f"got {_short(pi)}; valid: [x, y, z] [N s], each within 100")
    end = s.push_time + s.push_duration
    if any(pi) and end > s.duration + 1e-9:  # a push the run never (wholly) applies
        fail(
            "push_time",
            f"got {s.push_time!r}: the push (push.duration {s.push_duration:g} s) would end at "
            f"{end:g} s, after the run ({s.duration:g} s); valid: "
            + (
                f"push.time in [0, {s.duration - s.push_duration:g}] s"
                if s.push_duration <= s.duration
                else f"a push.duration within the run's {s.duration:g} s"
            ),
        )
    st = s.lift_step
    if not _numbers(st, 2) or max(abs(x) for x in st) > 0.5:
        shown = list(st) if isinstance(st, tuple) else st
        fail("lift_step", f"got {_short(shown)}; valid: [x, y] [m], each within 0.5")
    if s.motion == "lift-foot":
        end = (
            s.lift_shift_time
            + s.lift_rise_time
            + s.lift_hold
            + s.lift_lower_time
            + s.lift_return_time
        )
        if s.duration < end - 1e-12:
            fail("duration", f"got {s.duration}; valid: >= {end:g} s, the lift-foot motion's end")


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _numbers(x: Any, n: int) -> bool:
    return isinstance(x, tuple) and len(x) == n and all(is_number(v) for v in x)


def validate_mujoco(s: Scenario) -> None:
    """The [mujoco] table: ranges MuJoCo would otherwise clamp or reject silently.
    Called by :func:`validate` when ``engine = "mujoco"``."""

    def fail(field_name: str, msg: str) -> None:
        raise ScenarioError(f"{s.source}: {_key_of(field_name)}: {msg}")

    if not _is_int(s.mj_substeps) or not 1 <= s.mj_substeps <= 1000:
        fail("mj_substeps", f"got {_short(s.mj_substeps)}; valid: an integer in 1..1000")
    if not _is_int(s.mj_condim) or s.mj_condim not in (1, 3, 4, 6):
        fail("mj_condim", f"got {_short(s.mj_condim)}; valid: 1, 3, 4 or 6")
    for name in ("mj_friction", "mj_impratio"):
        v = getattr(s, name)
        lo, hi, lo_in, _ = spec = RANGES[name]
        if not is_number(v) or not ((lo <= v if lo_in else lo < v) and v <= hi):
            fail(name, f"got {_short(v)}; valid: {_interval(spec)}")
    for name, valid in (
        ("mj_cone", MJ_CONES),
        ("mj_integrator", MJ_INTEGRATORS),
        ("mj_wrench", MJ_WRENCHES),
    ):
        v = getattr(s, name)
        if not isinstance(v, str) or v not in valid:
            fail(name, f"got {_short(v)}; valid: {', '.join(valid)}")
    step = s.dt / s.mj_substeps
    sr = s.mj_solref
    if not _numbers(sr, 2) or not (2 * step - 1e-15 <= sr[0] <= 1.0) or not 0 < sr[1] <= 100:
        fail(
            "mj_solref",
            f"got {_short(list(sr) if isinstance(sr, tuple) else sr)}; valid: [time constant "
            f"in [2 x MuJoCo's timestep ({2 * step:g} s), 1] s, damping ratio in (0, 100]]",
        )
    lr = s.mj_limit_solref
    if not _numbers(lr, 2) or not (2 * step - 1e-15 <= lr[0] <= 1.0) or not 0 < lr[1] <= 100:
        fail(
            "mj_limit_solref",
            f"got {_short(list(lr) if isinstance(lr, tuple) else lr)}; valid: [time constant "
            f"in [2 x MuJoCo's timestep ({2 * step:g} s), 1] s, damping ratio in (0, 100]]",
        )
    si = s.mj_solimp
    if not (
        _numbers(si, 5)
        and 0 < si[0] <= si[1] < 1
        and 0 < si[2] <= 1
        and 0 < si[3] < 1
        and 1 <= si[4] <= 100
    ):
        fail(
            "mj_solimp",
            f"got {_short(list(si) if isinstance(si, tuple) else si)}; valid: [dmin, dmax, "
            "width, mid, power] with 0 < dmin <= dmax < 1, 0 < width <= 1 m, 0 < mid < 1, "
            "1 <= power <= 100",
        )


def q0_array(s: Scenario) -> np.ndarray:
    return np.array(s.q0, dtype=float)
