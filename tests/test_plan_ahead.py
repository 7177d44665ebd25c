"""A QP plan's joint reference run ahead in one library call (stance.run.reference.
ReplayedReference's bulk path, cpp/plan_ahead.hpp) against the same plan tick by tick
(PlannedReference.advance on the library's law, stance.fast.law.CompiledLaw), the reference.

Both call the same compiled QP in the same order on the same states, so they differ only
where each side computes something of its own: where a landing foot is welded (Python's
ContactSet.from_state or the library's placement: an ulp of its yaw and position), and the
legs' extensions. Those ulps feed the next ticks' QPs, which proxsuite solves to its
tolerance; ``TOL`` (1e-10 rad, N m) is the bar the compiled runs meet against the Python
loop for the same reason (tests/test_fast_runs.py). Cases: a servo walk through its first
touch-downs, with and without the servos' feedforward.
"""

from __future__ import annotations

import numpy as np
import pytest

from stance.run.goal_stream import servo_goals
from stance.run.reference import ReplayedReference
from stance.run.setup import make_controller, make_law, make_reference, make_setup
from stance.walk.bench import SERVO, walk_scenario

TOL = 1e-10  # see the module docstring


@pytest.fixture(autouse=True)
def _lib(compiled_library):
    """Skip without the library, fail in CI (conftest.compiled_library)."""


def _plans(s):
    from stance.fast.law import CompiledLaw

    setup = make_setup(s)
    n_steps, every = int(round(s.duration / s.dt)), int(round(s.control_dt / s.dt))
    contacts = setup.initial_contacts()
    sigma0 = np.full(len(setup.feet), 0.5)
    out = []
    for bulk in (False, True):
        law = CompiledLaw(setup, make_law(setup), make_controller(setup, "realized"))
        ref = make_reference(setup, sigma0, contacts, law)
        out.append(ReplayedReference(ref, setup.plan.schedule, n_steps, every, s.dt, bulk=bulk))
    return setup, out


@pytest.mark.parametrize("feedforward", [True, False])
def test_the_plan_in_one_call_is_the_plan_tick_by_tick(feedforward):
    s = walk_scenario(2, **SERVO).with_overrides(duration=1.6, servo_feedforward=feedforward)
    setup, (ticks, bulk) = _plans(s)
    for key in ("joints_at", "goals_at", "sigma_at"):
        np.testing.assert_allclose(getattr(bulk, key), getattr(ticks, key), rtol=0, atol=TOL,
                                   err_msg=key)  # fmt: skip
    assert len(bulk.ticks) == len(ticks.ticks) == len(bulk.joints_at) - 1
    for a, b in zip(ticks.ticks, bulk.ticks, strict=True):
        np.testing.assert_allclose(b.sigma, a.sigma, rtol=0, atol=TOL)
        np.testing.assert_allclose(b.extension, a.extension, rtol=0, atol=TOL)
        np.testing.assert_array_equal(b.at_limit, a.at_limit)
    # the case is what it claims: the plan walks (a foot leaves and lands), with goals
    # off the joints where the feedforward is on
    phases = {tuple(setup.plan.schedule.phases[setup.plan.schedule.index_at(t, s.dt)].contacts)
              for t in np.arange(len(bulk.ticks)) * s.control_dt}  # fmt: skip
    assert len(phases) >= 2
    assert np.ptp(bulk.joints_at, axis=0).max() > 0.05  # [rad] the legs moved
    off = np.abs(bulk.goals_at - bulk.joints_at).max()
    assert (off > 1e-3) == feedforward, off


def test_the_servo_runs_use_the_plan_in_one_call():
    """servo_goals' reference under the library's law is the bulk plan's."""
    from stance.fast.law import CompiledLaw

    s = walk_scenario(2, **SERVO).with_overrides(duration=0.5)
    setup = make_setup(s)
    law = CompiledLaw(setup, make_law(setup), make_controller(setup, "realized"))
    calls = []
    ref = make_reference(setup, np.full(2, 0.5), setup.initial_contacts(), law)
    original = ref.law.plan_ahead  # the plan's own law (law's twin)

    def spy(*args):
        calls.append(1)
        return original(*args)

    ref.law.plan_ahead = spy
    servo_goals(setup, ref, int(round(s.duration / s.dt)), int(round(s.control_dt / s.dt)))
    assert calls == [1]
