"""The six runs of the README's "paper vs stance" table reproduce the numbers recorded
before the core was restructured (issue 11), to tolerances that hold across machines:
``recorded_runs`` says what is compared and why each tolerance is what it is."""

from __future__ import annotations

import pytest

from recorded_runs import (
    RUNS,
    assert_reproduces,
    legacy_robot,
    legacy_scenario,
    sampled,
    step_for,
)
from stance.sim import simulate


@pytest.mark.parametrize("key", sorted(RUNS))
def test_run_reproduces_the_recorded_numbers(robot, key):
    run = simulate(legacy_scenario(key), legacy_robot(robot), step=step_for(key))
    traces = {name: sampled(run.log, name) for name in RUNS[key]["trace"]}
    assert_reproduces(run.summary, traces, sampled(run.log, "t"), RUNS[key])


def test_the_fixture_is_the_runs_of_the_table():
    """Six runs: both laws on both engines, and servos on both engines; none is trivial."""
    assert sorted(RUNS) == sorted(
        f"{law}/{engine}/{act}"
        for law, act in (("paper", "torque"), ("inverse-dynamics", "torque"), ("paper", "servo"))
        for engine in ("stance", "mujoco")
    )
    for run in RUNS.values():
        assert run["completed"] and run["events"] and run["torso_tracking_max_m"] > 1e-3
