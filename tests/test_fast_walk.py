"""A walk in the compiled loop (issue 26) against the Python loop: the QP law with the
walk's world references (the controller's foot references relative to the torso, the CoM
task and the swinging foot's task in the world, sampled in Python where the law runs:
stance.fast.walk), its joint reference the law's own solve integrated (one QP a tick,
stance.run.reference.SolvedReference) with the servos' feedforward (a walk's file is for
servos), our engine, torque actuation.

Tick by tick (test_fast_qp's comparison): the compiled QP law and the Python's at 320
consecutive states of a Python walk through its first lift-off and swing, and around its
first touch-down, to test_fast_qp's 1e-9 of their scale (measured: 3.4e-12 on the
accelerations, 2.4e-13 on the torques; bounds bind at 4 of the ticks). Run by run: a walk
of 4 steps (4.48 s) in both loops, and one of 2 steps with the controller at 500 Hz and
the schedule's switches between its ticks, every logged array, the events and the summary
to 1e-10, as the other compiled runs (measured: 1.0e-11 on the wrenches [N], 2.3e-12 on
the torques, 2.6e-14 on the servo goals [rad]; 500 Hz: 5.8e-12 on the wrenches, 2.2e-14
on the servo goals).
"""

from __future__ import annotations

import numpy as np
import pytest

from stance import sim
from stance.fast import library as fast
from stance.fast.run import make_run_setup, unsupported
from stance.fast.walk import law_steps
from stance.run.setup import make_controller, make_law, make_setup
from stance.scenario import load_scenario
from stance.walk.plan import gait_of
from stance.walk_cli import walk_duration
from test_fast_qp import _compare, _pair, _within
from test_fast_runs import assert_same_arrays, assert_same_records

pytestmark = pytest.mark.slow(weight=1)  # half a minute of simulation: scheduled early

TOL = 1e-10  # every logged array, run against run (measured: see the module docstring)
STEPS = 4


def walk(steps: int = STEPS, **over):
    """The shipped walk, shortened to ``steps`` footsteps (and its duration: 4.48 s for 4)."""
    s = load_scenario("walk").with_overrides(walk_steps=steps, **over)
    return s.with_overrides(duration=walk_duration(gait_of(s)))


CASES = {
    "walk-4": walk,
    # the controller at 500 Hz, the schedule's switches between its ticks (at odd steps):
    # the law at each switch too, the plan on the control grid
    "walk-2-500hz": lambda: walk(2, control_dt=0.002, walk_start_time=1.201),
}
_RUNS: dict = {}


@pytest.fixture(autouse=True)
def _lib(compiled_library):
    """Skip without the library, fail in CI (conftest.compiled_library)."""


def _runs(name: str, robot):
    """(the Python run, the compiled run) of CASES[name], made once."""
    if name not in _RUNS:
        s = CASES[name]()
        _RUNS[name] = sim.simulate(s, robot, step="python"), sim.simulate(s, robot)
    return _RUNS[name]


@pytest.fixture(scope="module", params=sorted(CASES))
def runs(request, robot):
    if not fast.available():  # the autouse fixture skips (or fails in CI) each test
        return None, None
    return _runs(request.param, robot)


def test_a_walk_under_the_qp_law_is_compiled(robot):
    s = walk()
    setup = make_setup(s, robot)
    assert unsupported(setup) is None
    other = make_setup(s.with_overrides(law="inverse-dynamics"), robot)
    assert "world references" in str(unsupported(other))


def test_the_tables_hold_every_step_where_the_law_runs(robot):
    """Every multiple of the control period and every switch of the schedule has its row,
    with the Python's references there (a swinging foot's world pose, NaN on the floor)."""
    s = walk().with_overrides(control_dt=0.007)  # every 7th step: the switches fall between
    setup = make_setup(s, robot)
    law = make_law(setup)
    rs = make_run_setup(setup, law, make_controller(setup, "realized", limit_dt=s.control_dt))
    steps = law_steps(rs.n_steps, rs.every, rs.switch_step)
    assert np.all(rs.ref_row[steps] == np.arange(len(steps)))
    assert np.count_nonzero(rs.ref_row >= 0) == len(steps)
    assert len(rs.switch_step) >= 2 and np.any(rs.switch_step % 7)  # off the control grid
    refs = setup.plan.references
    for r in (0, len(steps) // 2, len(steps) - 1):
        t = steps[r] * s.dt
        for i, f in enumerate(rs.feet):
            np.testing.assert_array_equal(rs.ref_rel[r, i], np.concatenate(refs.relative(f, t)))
        np.testing.assert_array_equal(rs.ref_com[r], np.concatenate(refs.com(t)))
    air = np.isfinite(rs.ref_world[:, :, 0])
    assert air.any() and not air.all(axis=1).any()  # one foot at a time in the air


def test_the_law_tick_by_tick(robot):
    """300 consecutive ticks through the first lift-off and the swing, and the ticks around
    the first touch-down: the CoM and world swing-foot tasks in the QP."""
    log = _runs("walk-4", robot)[0].log
    s = walk()
    setup, law, engine = _pair(robot, s)
    assert engine.model().setup.ref_row.max() > 0
    air = np.flatnonzero(log["contact_active"].min(axis=1) == 0)
    lift = int(air[0])
    land = int(air[np.flatnonzero(np.diff(air) > 1)[0]]) + 1 if np.any(np.diff(air) > 1) else 0
    rows = np.concatenate([np.arange(lift - 50, lift + 250), np.arange(land - 10, land + 10)])
    worst = _compare(setup, law, engine, log, rows)
    _within(worst)
    assert worst["fallback"] == 0, worst


def test_every_array_equals_the_python_loop(runs):
    ref, out = runs
    assert ref.summary["step"] == "python" and out.summary["step"] == "compiled"
    assert out.summary["completed"], out.summary["failure"]
    assert_same_arrays(ref, out, TOL)


def test_the_walks_are_not_trivial(runs):
    _, out = runs
    log = out.log
    assert len(out.summary["plan"]["steps"]) in (2, STEPS)
    assert np.ptp(log["com"][:, 0]) > 0.02  # it walked forward (2 steps: 27 mm)
    assert (log["contact_active"] == 0).any(axis=0).all()  # each foot in the air
    assert np.abs(log["servo_goal"] - log["joint_ref"]).max() > 1e-3  # the feedforward
    assert "servo_goals" in out.summary


def test_events_summary_and_meta_equal_the_python_loop(runs):
    ref, out = runs
    assert_same_records(ref, out, _close, phase_polygons=False)


def _close(got, want, key) -> None:
    """Summaries equal, their floats to TOL (lists of dicts too: the walk's steps)."""
    if isinstance(want, dict):
        assert got.keys() == want.keys(), key
        for k, x in want.items():
            _close(got[k], x, f"{key}.{k}")
    elif isinstance(want, list | tuple):
        assert len(got) == len(want), key
        for i, (x, y) in enumerate(zip(got, want, strict=True)):
            _close(x, y, f"{key}[{i}]")
    elif isinstance(want, float):  # to TOL of their scale: foot_friction_ratio_max divides
        # a foot's tangential force by its normal one, which near a lift-off is small (13.9 at
        # 500 Hz: 1.7e-10 apart, 1.2e-11 of it)
        assert got == pytest.approx(want, rel=TOL, abs=TOL, nan_ok=True), key
    else:
        assert got == want, key
