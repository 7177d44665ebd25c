"""MuJoCo with the whole loop in the library (issue 26 item 2: stance.fast.mujoco_loop,
cpp/mujoco_loop.hpp) against MuJoCo's step-by-step loop, the reference.

The peer is the step-by-step loop as it runs where the library is built (a per-step
callback keeps a run there): the compiled law for the controller and the plan, MuJoCo's
substeps in one C call. Both plan the same reference with the same library law (the
compiled QP is repeatable to the bit), so the goals, hence the servos' torques and
MuJoCo's physics, are the same to the bit. What each side converts or sums on its own
agrees to rounding: Pinocchio's q from MuJoCo's qpos (the quaternion normalised by numpy's
norm or a C sum of squares: an ulp), hence v (R^T qvel), the logged torques (drive - K_emf
v), the kinematics and the ZMP; ``TOL`` is 1e-12 (rad, m, N, N m: a few hundred ulps of
the largest quantities, ~10 N). The centroidal ZMP is a finite difference of momenta over
dt = 1 ms, which multiplies those ulps by 1e3 over the normal force: ``CENTROIDAL_TOL``.

Under torques the law reads the state, so those ulps of q and v reach the torques and
MuJoCo's physics: the runs agree to ``TORQUE_TOL`` (1e-10, rad, m, N, N m, the bar the
compiled law in MuJoCo's loop meets against the Python law for the same reason,
tests/test_fast_law.py; measured on the QP walk's 1.6 s: 1.5e-14 rad on q, 5.4e-13 N m on
the torques, 1.1e-11 N on the wrenches) instead of to the bit, and the flags equal.
"""

from __future__ import annotations

import numpy as np
import pytest

from stance import sim
from stance.run.goal_stream import held_goals
from stance.scenario import load_scenario
from stance.walk.bench import SERVO, walk_scenario

TOL = 1e-12  # see the module docstring
CENTROIDAL_TOL = 1e-9  # [m] zmp_centroidal: TOL / dt over the normal force, with margin
TORQUE_TOL = 1e-10  # under torques (see the module docstring)
EXACT = ("servo_goal", "joint_ref", "servo_saturated")
FLAGS = ("phase", "contact_active", "limit_active", "law_status", "ref_at_limit")


@pytest.fixture(autouse=True)
def _lib(compiled_library):
    """Skip without the library, fail in CI (conftest.compiled_library)."""


CASES = {
    "walk": lambda: walk_scenario(2, **SERVO).with_overrides(duration=1.6),
    "walk-goal-every-step": lambda: walk_scenario(2, **SERVO).with_overrides(
        duration=1.3, goal_rate=0
    ),
    "paper-servos": lambda: load_scenario().with_overrides(
        engine="mujoco", actuation="servo", duration=0.4
    ),
    "pushed-walk-falls": lambda: walk_scenario(2, **SERVO).with_overrides(
        duration=1.2, push_time=0.3, push_duration=0.05, push_impulse=(0.0, 1.0, 0.0)
    ),
    "torque-walk-qp": lambda: walk_scenario(2, engine="mujoco").with_overrides(duration=1.6),
    "torque-paper": lambda: load_scenario().with_overrides(engine="mujoco", duration=0.5),
    "torque-inverse-dynamics-unsettled": lambda: load_scenario().with_overrides(
        engine="mujoco", law="inverse-dynamics", duration=0.5, mj_settle=False
    ),
}


@pytest.fixture(scope="module", params=sorted(CASES))
def runs(request):
    s = CASES[request.param]()
    step_by_step = sim.simulate(s, on_step=lambda k: None)
    return request.param, step_by_step, sim.simulate(s)


def test_auto_runs_the_fused_loop_and_its_peer_the_step_by_step_one(runs):
    name, ref, out = runs
    assert out.summary["step"] == "compiled" and ref.summary["step"] == "python", name
    assert ref.summary["law_step"] == "compiled" == out.summary["law_step"]
    assert ref.summary["mujoco_substeps"] == "compiled" == out.summary["mujoco_substeps"]


def test_every_array_equals_the_step_by_step_loop(runs):
    name, ref, out = runs
    torque = name.startswith("torque")
    exact = FLAGS if torque else EXACT + FLAGS
    tol = TORQUE_TOL if torque else TOL
    assert_every_array(name, ref, out, exact, lambda key: CENTROIDAL_TOL
                       if key == "zmp_centroidal" else tol)  # fmt: skip


def assert_every_array(name, ref, out, exact, tol_of) -> None:
    """Every logged array of ``out`` that of ``ref``: the same keys, rows and shapes, those
    in ``exact`` equal, the rest NaN where it is NaN and within ``tol_of(key)``."""
    assert set(out.log.arrays) == set(ref.log.arrays)
    assert len(out.log) == len(ref.log), name
    for key, a in ref.log.arrays.items():
        b = out.log[key]
        assert b.shape == a.shape, key
        if key in exact:
            np.testing.assert_array_equal(b, a, err_msg=f"{name}: {key}")
            continue
        np.testing.assert_array_equal(np.isnan(b), np.isnan(a), err_msg=f"{name}: {key}")
        np.testing.assert_allclose(np.nan_to_num(b), np.nan_to_num(a), rtol=0,
                                   atol=tol_of(key), err_msg=f"{name}: {key}")  # fmt: skip


def test_events_meta_and_summary_equal_the_step_by_step_loop(runs):
    name, ref, out = runs
    assert_records(name, ref, out, TORQUE_TOL if name.startswith("torque") else TOL)


def assert_records(name, ref, out, tol: float) -> None:
    """The same events, meta and summary (but the wall time and which loop ran), floats
    to ``tol``."""
    assert [e.as_dict() for e in out.events] == [e.as_dict() for e in ref.events], name
    assert out.log.meta.keys() == ref.log.meta.keys()
    for key, val in ref.log.meta.items():
        _close(out.log.meta[key], val, f"meta.{key}", tol)
    for key, val in ref.summary.items():
        if key not in ("wall_time_s", "step"):
            _close(out.summary[key], val, key, tol)


def _close(got, want, key, tol: float) -> None:
    """Equal, floats to ``tol`` (a polygon's vertices, the ZMP's extremes)."""
    if isinstance(want, dict):
        assert got.keys() == want.keys(), key
        for k, x in want.items():
            _close(got[k], x, f"{key}.{k}", tol)
    elif isinstance(want, list | tuple):
        assert len(got) == len(want), key
        for x, y in zip(got, want, strict=True):
            _close(x, y, key, tol)
    elif isinstance(want, float):
        assert got == pytest.approx(want, rel=0, abs=tol, nan_ok=True), key
    else:
        assert got == want, key


def test_the_cases_cover_what_they_claim(runs):
    """Feet on and off the floor, the servos saturating, a new goal every step, the fall."""
    name, ref, out = runs
    log = out.log
    assert np.abs(log["wrenches"]).max() > 1.0  # the floor carries the robot
    if name == "pushed-walk-falls":
        assert out.summary["fell"] and not out.summary["completed"]
        assert [e.kind for e in out.events][-1] == "fall"
    else:
        assert out.summary["completed"], out.summary["failure"]
    if name.startswith("walk"):
        assert (log["contact_active"] == 0).any()  # a foot in the air
        assert np.isfinite(log["ref_tick_sigma"]).any()  # the reference's ticks were filled
    goals = out.summary.get("servo_goals", {})
    assert (goals.get("rate_hz") == 0) == (name == "walk-goal-every-step"), goals
    if name == "torque-walk-qp":  # the QP plan's servo goals, its feedforward on the joints
        assert np.abs(log["servo_goal"] - log["joint_ref"]).max() > 1e-3
        assert goals.get("played") is False
    assert ("settle" in out.summary) == (not name.endswith("unsettled"))


def test_held_goals_is_the_stream_at_every_row():
    """held_goals (every row at once) is GoalStream.at row by row, the robot file's Moving
    Speed where at gives none."""
    from stance.run.goal_stream import servo_goals
    from stance.run.setup import make_law, make_reference, make_setup
    from stance.servo import params_of

    s = walk_scenario(2, **SERVO).with_overrides(duration=0.6)
    setup = make_setup(s)
    law = make_law(setup)
    n_steps, every = int(round(s.duration / s.dt)), int(round(s.control_dt / s.dt))
    contacts = setup.initial_contacts()
    sigma0 = np.full(len(setup.feet), 1.0)
    stream, ref, _ = servo_goals(
        setup, make_reference(setup, sigma0, contacts, law), n_steps, every
    )
    assert stream is not None
    N = n_steps + 1
    tick = -(-np.arange(N) // every)
    t = np.arange(N) * s.dt
    moving = params_of(setup.robot.description).moving_speed
    goals, speed = held_goals(stream, t, ref.goals_at[tick], moving)
    before = 0
    for k in range(N):
        g, v = stream.at(k * s.dt, ref.goals_at[tick[k]])
        np.testing.assert_array_equal(goals[k], g)
        np.testing.assert_array_equal(speed[k], np.full(len(g), moving) if v is None else v)
        before += v is None
    assert 0 < before < N  # rows before the first goal arrives, and after
