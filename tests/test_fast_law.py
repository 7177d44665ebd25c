"""The compiled law in MuJoCo's step-by-step loop (issue 26 item 2: stance.fast.law) against
the Python law, the reference.

Run by run: the paper's scenario under each law (eq. 12, inverse dynamics, the QP) and the
walk's first 1.6 s (a foot lifts and swings) under the QP law, MuJoCo under torques, with
``--step python`` (the Python law) and ``auto`` (the library's law, MuJoCo's substeps in
one C call). The laws agree to rounding (tests/test_fast_qp.py: 1e-9 of their scale tick
by tick), and MuJoCo's contacts carry those differences into the states: measured 1.6e-14
rad on q, 1.5e-12 N m on the torques and 5.8e-11 N on the wrenches over these runs. The
tolerances (1e-10 rad, 1e-9 N m, 1e-8 N) are about 100 x those: a wrong weld, a stale
reference row or another law would be off by millimetres and newtons.
"""

from __future__ import annotations

import numpy as np
import pytest

from stance import sim
from stance.scenario import load_scenario
from stance.walk.bench import walk_scenario

TOL = {"q": 1e-10, "v": 1e-8, "tau": 1e-9, "wrenches": 1e-8}  # see the module docstring


@pytest.fixture(autouse=True)
def _lib(compiled_library):
    """Skip without the library, fail in CI (conftest.compiled_library)."""


def _paper(law: str):
    return load_scenario().with_overrides(engine="mujoco", law=law, duration=0.3)


CASES = {
    "paper": lambda: _paper("paper"),
    "inverse-dynamics": lambda: _paper("inverse-dynamics"),
    "qp": lambda: _paper("qp"),
    "walk-qp": lambda: walk_scenario(2, engine="mujoco").with_overrides(duration=1.6),
}


@pytest.fixture(scope="module", params=sorted(CASES))
def runs(request):
    s = CASES[request.param]()
    return request.param, sim.simulate(s, step="python"), sim.simulate(s, step="auto")


def test_the_compiled_law_gives_the_python_laws_run(runs):
    name, ref, out = runs
    assert ref.summary["law_step"] == "python" and out.summary["law_step"] == "compiled"
    assert out.summary["completed"] and ref.summary["completed"]
    assert len(out.log) == len(ref.log)
    for key, tol in TOL.items():
        np.testing.assert_allclose(out.log[key], ref.log[key], rtol=0, atol=tol, err_msg=key)
    for key in ("foot_err", "sigma_min", "law_status", "law_active", "joint_ref"):
        np.testing.assert_allclose(out.log[key], ref.log[key], rtol=0, atol=1e-8, err_msg=key)
    assert out.summary["events"] == ref.summary["events"]


def test_the_runs_are_not_trivial(runs):
    name, ref, _ = runs
    assert np.abs(ref.log["tau"]).max() > 0.1  # the law holds the robot up
    if name == "walk-qp":
        assert (ref.log["contact_active"] == 0).any()  # a foot swings
        assert np.ptp(ref.log["com"][:, 0]) > 0.005  # it moved forward


def test_on_the_servos_the_plan_run_ahead_is_the_compiled_law():
    """On the servos the law's torques are not applied (only its controller runs on the
    robot); its QP plans the joints ahead (PlannedReference), in the library with
    ``auto``: the same goals as the Python plan's, to rounding."""
    s = walk_scenario(2, engine="mujoco", actuation="servo").with_overrides(duration=0.6)
    ref, out = sim.simulate(s, step="python"), sim.simulate(s)
    assert ref.summary["law_step"] == "python" and out.summary["law_step"] == "compiled"
    for key in ("servo_goal", "joint_ref", "q"):
        np.testing.assert_allclose(out.log[key], ref.log[key], rtol=0, atol=1e-10, err_msg=key)
    assert np.ptp(ref.log["servo_goal"], axis=0).max() > 0.01  # the plan moves the joints
