"""The recorded runs of the README's "paper vs stance" table and how a fresh run is held to
them: ``fixtures/paper_runs_before.json``, written by ``fixtures/record_paper_runs.py`` on
the code before issue 11's restructuring, on another machine. Used by
``test_paper_runs.py`` (the GRyMA file) and ``test_urdf_bioloid.py`` (its URDF export).

The recording came from another CPU, so the comparison is to tolerances that hold across
machines (issue 22), in two parts (:func:`assert_reproduces`):

* **Before the run's first event** (its first discrete switch: damping engaged, a reach or
  joint limit, a singularity) every sampled trace of q, ZMP, wrenches, joint reference and
  torques agrees to :data:`TOL_SMOOTH` = 1e-9 absolute. Up to there only rounding differs
  between CPUs (OpenBLAS's kernels, MuJoCo's and our compiled step's vector code), carried by
  smooth dynamics: measured at most 1e-11 between the recording and this machine's default and
  ``OPENBLAS_CORETYPE=Prescott`` kernels (a 2-core AMD EPYC).
* **The whole run:** the same events (kinds, and times to the same control tick), the
  numbers in their texts to the last digit they print, and every summary number and sampled
  trace to :data:`REL_SCALE` = 1e-3 of its physical scale (:func:`scale`: 0.1 mm, 1 mrad,
  1e-3 of the robot's weight), the README table's own precision (it prints 0.1 mm and 1 ms).
  Past a switch the runs are not bit-equal across CPUs: a switch taken with a rounding's
  difference, in the near-straight leg of the inverse-dynamics run in MuJoCo, left wrenches
  4.4e-4 N (2.7e-5 of the weight), torques 5.4e-5 N m and the ZMP 6e-6 m apart at t = 0.6 s
  between the same three kernel sets; the tolerance is 17x the worst of those.

The runs use the old initial state (``initial.project = false``: the paper's rounded q0,
not put on the floor), no MuJoCo settling (``mujoco.settle = false``), no damping
feedforward in the inverse-dynamics law (``control.damping_feedforward = false``) and
MuJoCo's wrench of the first substep (``mujoco.wrench = "first"``) and no joint limits in
our engine (``contact.joint_limits = false``) with MuJoCo's own joint-limit stiffness
(``mujoco.limit_solref = [0.02, 1]``) and, in servo actuation, a new goal every step
(``control.goal_rate = 0``, not robot play's rate, issue 25) and no gearbox friction
(:func:`legacy_robot`: the Bioloid's estimated 0.011 N m came with issue 25), the things
added on purpose since; the summary keys
whose definition issue 18 changed are listed in :data:`REDEFINED` with the reason, and
compared nowhere else.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from stance.scenario import load_scenario

FIXTURE = Path(__file__).with_name("fixtures") / "paper_runs_before.json"
TOL_SMOOTH = 1e-9  # [any unit] before the first discrete switch: rounding only
REL_SCALE = 1e-3  # of a quantity's physical scale, over the whole run
LENGTH_SCALE = 0.1  # [m] the motion's size: the torso moves 0.05 m, a sole is 0.1 m long
TRACE_UNITS = {"q": "rad", "zmp": "m", "wrenches": "wrench", "joint_ref": "rad", "tau": "nm"}
RUNS = json.loads(FIXTURE.read_text())
REDEFINED = {
    # issue 18: contact feasibility per row, at each foot's current sole, in the full
    # contact wrench cone with stated tolerances (stance.run.feasibility), not at t = 0
    "contacts_feasible": "per row, current soles, wrench cone, tolerances",
    "foot_cop_margin_min_m": "per row, at the current sole (was: at t = 0)",
    "foot_friction_ratio_max": "per row, in the floor's plane; unloaded rows skipped",
    "foot_normal_force_min_n": "rows where the schedule has the foot down",
    # issue 18: the centroidal ZMP from the momentum of the logged states (was: fed by the
    # engine's own accelerations, equal to the wrench ZMP by construction in our engine)
    "zmp_centroidal_max_diff_m": "centroidal ZMP from the states' momentum",
}
NUMBER = re.compile(r"[-+]?\d+\.?\d*(?:e[-+]?\d+)?")


def flat(x):
    if isinstance(x, dict):
        return [flat(x[k]) for k in sorted(x)]
    return x


def legacy_scenario(key: str):
    law, engine, actuation = key.split("/")
    return load_scenario().with_overrides(
        law=law,
        engine=engine,
        actuation=actuation,
        project_initial=False,
        mj_settle=False,
        damping_feedforward=False,
        mj_wrench="first",
        joint_limits=False,
        mj_limit_solref=(0.02, 1.0),
        goal_rate=0,
    )


def legacy_robot(robot):
    """``robot`` as recorded: its servos' gearbox without the Coulomb friction the robot file
    has carried since issue 25 (an estimate; the recording had none)."""
    from dataclasses import replace

    from stance.model.build import RobotModel

    desc = robot.description
    if desc.servo_bus is None or desc.servo_bus.friction == 0.0:
        return robot
    return RobotModel(replace(desc, servo_bus=replace(desc.servo_bus, friction=0.0)))


def scale(unit: str, weight: float) -> float | None:
    """The physical scale of a quantity in ``unit`` (None: an input, compared exactly)."""
    return {
        "m": LENGTH_SCALE,
        "rad": 1.0,  # [rad]
        "n": weight,  # [N] the robot's weight
        "nm": weight * LENGTH_SCALE,  # [N m] the weight at the motion's size
        "ratio": 1.0,  # friction ratios, singular values: of order one or less
    }.get(unit)


def unit_of(name: str) -> str | None:
    for suffix in ("_nm", "_n", "_m", "_rad"):
        if name.endswith(suffix):
            return suffix[1:]
    if name in ("foot_friction_ratio_max", "min_leg_singular_value"):
        return "ratio"
    return None  # inputs (dt, duration, friction coefficient), counts, times


def trace_tolerance(name: str, weight: float, width: int) -> np.ndarray:
    """Per column: a wrench is a force then a torque per foot, q starts with the base's
    position (its other entries are angles or a quaternion's unit components)."""
    unit = TRACE_UNITS[name]
    if unit == "wrench":
        per_foot = [scale("n", weight)] * 3 + [scale("nm", weight)] * 3
        return REL_SCALE * np.array(per_foot * (width // 6))
    tol = np.full(width, REL_SCALE * scale(unit, weight))
    if name == "q":
        tol[:3] = REL_SCALE * LENGTH_SCALE
    return tol


def printed_unit(text: str) -> float:
    """One unit of the last digit a number was printed with: '0.0079' -> 1e-4."""
    mantissa, _, exponent = text.lower().partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 10.0 ** (int(exponent or 0) - decimals)


def step_for(key: str) -> str:
    """The paper law in our engine under torques runs compiled where the library is there
    (its parity with Python has its own tests, test_fast.py); every other run in Python."""
    from stance.fast import library

    compiled = key == "paper/stance/torque" and library.available()
    return "compiled" if compiled else "python"


def sampled(log, name: str) -> np.ndarray:
    """A log's array as the recording sampled it: every 50th row (50 ms)."""
    return log[name][::50]


def assert_reproduces(got: dict, traces: dict[str, np.ndarray], t: np.ndarray, expected: dict):
    """A fresh run's summary ``got`` and its ``traces`` (sampled at times ``t``, columns in
    the recording's order) against the recorded run ``expected`` (the module docstring)."""
    weight = expected["weight_n"]
    # the events: the same ones, at the same control tick, their numbers as printed
    assert len(got["events"]) == len(expected["events"])
    for e, x in zip(got["events"], expected["events"], strict=True):
        assert (e["kind"], e["t"]) == (x["kind"], pytest.approx(x["t"], abs=1e-9)), (e, x)
        new, old = NUMBER.findall(e["detail"]), NUMBER.findall(x["detail"])
        assert len(new) == len(old), (e, x)
        for a, b in zip(new, old, strict=True):
            assert abs(float(a) - float(b)) <= printed_unit(b) * (1 + 1e-9), (e, x)
    # the summary
    for name, value in expected.items():
        if name in ("events", "trace") or name in REDEFINED:
            continue
        if not isinstance(value, int | float | list | dict) or isinstance(value, bool):
            assert got[name] == value, name
            continue
        a = np.array(flat(got[name]), dtype=float)
        b = np.array(flat(value), dtype=float)
        assert a.shape == b.shape, name
        unit = unit_of(name)
        tol = TOL_SMOOTH if unit is None else REL_SCALE * scale(unit, weight)
        same_nan = np.array_equal(np.isnan(a), np.isnan(b))
        assert same_nan and np.nanmax(np.abs(a - b), initial=0.0) <= tol, (name, a, b, tol)
    # the traces: tight before the first switch, at the physical scale over the whole run
    smooth = t < expected["events"][0]["t"] - 1e-9
    assert smooth.sum() >= 5, "the comparison before the first event has samples"
    for name, rows in expected["trace"].items():
        a, b = traces[name], np.array(rows)
        assert a.shape == b.shape, name
        np.testing.assert_allclose(a[smooth], b[smooth], rtol=0, atol=TOL_SMOOTH, err_msg=name)
        flat_a, flat_b = a.reshape(len(a), -1), b.reshape(len(b), -1)
        tol = trace_tolerance(name, weight, flat_a.shape[1])
        worst = np.abs(flat_a - flat_b) / tol
        assert worst.max() <= 1.0, (name, float(worst.max()))
