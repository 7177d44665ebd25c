"""The MuJoCo engine's substeps in one C call (issue 26 item 2: stance.fast.mujoco_step,
cpp/mujoco_step.hpp) against the engine's Python step, the reference.

Both run MuJoCo's own mj_step on the same model and data, so the physics is the same to the
bit: the states, the torques and the events of a run must be equal, not close. Only the
floor wrenches are computed on each side (mj_contactForce, the contact frame, the moment
about the foot's contact point, summed in MuJoCo's contact order): numpy's einsum and the C
loop may round the three-term sums differently, so they agree to a few ulps of the
wrenches' scale, here 1e-12 N (measured: 2.2e-16 over a 2-step servo walk). Cases: the walk
on the servos (its first 1.6 s: a foot lifts) with the mean wrench over 4 substeps, the paper's scenario with the first
substep's wrench and with a single substep, and a walk pushed until it falls (the other
geoms' floor contacts: the fall at the same step). All on the servos or under the paper's
law: the QP law in the loop is not repeatable to the bit from one run to the next (OpenBLAS's
threads, docs/performance.md), so a QP run's states could not be held equal.
"""

from __future__ import annotations

import numpy as np
import pytest

from stance import sim
from stance.scenario import load_scenario
from stance.walk.bench import SERVO, walk_scenario

WRENCH_TOL = 1e-12  # [N | N m] a few ulps of ~10 N (see the module docstring)
EXACT = ("q", "v", "tau", "servo_goal", "com")


@pytest.fixture(autouse=True)
def _lib(compiled_library):
    """Skip without the library, fail in CI (conftest.compiled_library)."""


CASES = {
    "servo-walk-mean-4": lambda: walk_scenario(2, **SERVO).with_overrides(duration=1.6),
    "paper-first": lambda: load_scenario().with_overrides(
        engine="mujoco", mj_wrench="first", duration=0.3
    ),
    "paper-1-substep": lambda: load_scenario().with_overrides(
        engine="mujoco", mj_substeps=1, duration=0.3
    ),
    "pushed-walk-falls": lambda: walk_scenario(2, **SERVO).with_overrides(
        duration=1.2, push_time=0.3, push_duration=0.05, push_impulse=(0.0, 1.0, 0.0)
    ),
}


def _substeps_only(s):
    """The Python loop and law with MuJoCo's substeps compiled (``auto`` compiles the law
    too: tests/test_fast_law.py)."""
    from stance.engines.mujoco import MujocoEngine
    from stance.run.loop import closed_loop
    from stance.run.setup import make_law, make_setup

    setup = make_setup(s)
    engine = MujocoEngine.from_setup(setup)
    try:
        assert engine.use_compiled_step()
        return closed_loop(setup, engine, make_law(setup))
    finally:
        engine.close()


@pytest.fixture(scope="module", params=sorted(CASES))
def runs(request):
    s = CASES[request.param]()
    return request.param, sim.simulate(s, step="python"), _substeps_only(s)


def test_the_compiled_substeps_give_the_python_steps_run(runs):
    name, ref, out = runs
    assert ref.summary["mujoco_substeps"] == "python"
    assert out.summary["mujoco_substeps"] == "compiled"
    assert len(out.log) == len(ref.log) and set(out.log.arrays) == set(ref.log.arrays)
    for key in EXACT:
        if key in ref.log.arrays:
            np.testing.assert_array_equal(out.log[key], ref.log[key], err_msg=key)
    for key, tol in (("wrenches", WRENCH_TOL), ("zmp", 1e-12)):  # zmp [m]: n / f of those
        a, b = ref.log[key], out.log[key]
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=key)
        np.testing.assert_allclose(np.nan_to_num(b), np.nan_to_num(a), rtol=0, atol=tol,
                                   err_msg=key)  # fmt: skip
    assert out.summary["events"] == ref.summary["events"]
    for key in ("completed", "failure", "fell"):  # fell: a walk's
        assert out.summary.get(key) == ref.summary.get(key), key
    assert out.summary["sole_contacts_max"] == ref.summary["sole_contacts_max"]


def test_the_cases_cover_what_they_claim(runs):
    """Each case exercises its path: feet on and off the floor, and the fall."""
    name, ref, out = runs
    assert np.abs(ref.log["wrenches"]).max() > 1.0  # the floor carries the robot
    if name == "pushed-walk-falls":
        assert ref.summary["fell"] and not ref.summary["completed"]
    else:
        assert ref.summary["completed"]
    if name.startswith("servo-walk"):
        assert (np.abs(ref.log["wrenches"]).reshape(len(ref.log), -1, 6)[:, :, 2] == 0).any()


def test_a_failed_substep_is_the_python_steps_failure(robot):
    """A torque MuJoCo cannot integrate: the same StepFailed from both steps."""
    from stance.engines.base import StepFailed
    from stance.engines.mujoco import MujocoEngine
    from stance.run.setup import make_setup

    s = load_scenario().with_overrides(engine="mujoco")
    setup = make_setup(s, robot)
    messages = []
    for compiled in (False, True):
        engine = MujocoEngine.from_setup(setup)
        try:
            if compiled:
                assert engine.use_compiled_step()
            tau = np.zeros(robot.nv)
            tau[6:] = 1e30
            with pytest.raises(StepFailed) as failed:
                for _ in range(5):
                    engine.step(tau)
            messages.append(str(failed.value))
        finally:
            engine.close()
    assert messages[0] == messages[1] and messages[0].startswith("MuJoCo")
