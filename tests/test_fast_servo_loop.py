"""Our engine on the servos with the whole loop in the library (issue 26 item 1:
stance.engines.compiled with stance.fast.servo_plan, cpp/servo_bank.hpp) against the
step-by-step loop, the reference.

Two peers, both the step-by-step loop as it runs where the library is built (a per-step
callback keeps a run there: the compiled law for the controller and the plan, the same plan
and goals, stance.fast.servo_plan using the loop's own functions, the servos in Python,
stance.servo.ServoBank):

* on the compiled engine's own step (CompiledEngine.step): the same dynamics, so what is
  compared is the loop, the servos' port and the log. Every array to ``TOL`` (1e-12;
  measured 1.1e-16 on the walk's torques, its states equal);
* on the Python engine (stance.engines.native): its dynamics agree with the compiled ones
  to rounding, but the servo walk on welded feet is chaotic at that scale (a velocity kick
  of 1e-15 rad/s to one joint of the Python run moves its joints by 3.6e-4 rad and its ZMP
  by 8 mm within 1.6 s: the friction's cap stops a joint within one step, the compliance
  law acts on whole ticks), so the two are compared at the servos' own scale: the same
  schedule (its events, its phases), the same outcome, the joints within one tick of the position sensor (the robot file's
  ``resolution``, 5.1e-3 rad; measured 5.3e-4 rad).

Cases: a 2-step walk's first 1.9 s (a foot lifts and lands: the impact), the same with
0.5 deg of play in every gear train (``[servo_bus] backlash``: stance.servo.Backlash's
port), and the paper's scenario.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from stance import sim
from stance.model.build import RobotModel
from stance.scenario import load_scenario
from stance.walk.bench import walk_scenario
from test_fast_mujoco_loop import assert_every_array, assert_records

TOL = 1e-12  # see the module docstring
EXACT = ("servo_goal", "joint_ref", "servo_saturated", "phase", "contact_active")
EXACT += ("limit_active", "ref_at_limit")


@pytest.fixture(autouse=True)
def _lib(compiled_library):
    """Skip without the library, fail in CI (conftest.compiled_library)."""


SERVO = dict(engine="stance", actuation="servo", control_dt=0.005)
CASES = {
    "walk": lambda: walk_scenario(2, **SERVO).with_overrides(duration=1.9),
    "paper-servos": lambda: load_scenario().with_overrides(actuation="servo", duration=0.5),
}


CASES["walk-backlash"] = CASES["walk"]
PLAY = 0.0087  # [rad] 0.5 deg of backlash (docs/physics.md "Gearbox values": it stumbles)


def robot_of(name: str) -> RobotModel:
    """The Bioloid, with the gears' play for a ``-backlash`` case."""
    robot = RobotModel.load()
    if not name.endswith("backlash"):
        return robot
    desc = robot.description
    return RobotModel(replace(desc, servo_bus=replace(desc.servo_bus, backlash=PLAY)))


def on_compiled_steps(s, robot):
    """The step-by-step loop on the compiled engine's step, with the library's law."""
    from stance.engines.compiled import CompiledEngine
    from stance.run.loop import choose_law, closed_loop
    from stance.run.setup import make_controller, make_law, make_setup

    setup = make_setup(s, robot)
    law = make_law(setup)
    engine = CompiledEngine(setup, law, make_controller(setup, "realized", limit_dt=s.control_dt))
    return closed_loop(setup, engine, choose_law(setup, law, engine, "auto", fused=False),
                       on_step=lambda k: None)  # fmt: skip


@pytest.fixture(scope="module", params=sorted(CASES))
def runs(request):
    s, robot = CASES[request.param](), robot_of(request.param)
    return request.param, on_compiled_steps(s, robot), sim.simulate(s, robot)


@pytest.fixture(scope="module", params=sorted(CASES))
def python_runs(request):
    s, robot = CASES[request.param](), robot_of(request.param)
    return request.param, sim.simulate(s, robot, on_step=lambda k: None), sim.simulate(s, robot)


def test_auto_runs_the_compiled_loop_on_the_servos(runs):
    name, ref, out = runs
    assert out.summary["step"] == "compiled" and ref.summary["step"] == "python", name
    assert ref.summary["law_step"] == "compiled" == out.summary["law_step"]


def test_the_python_engines_run_agrees_at_the_servos_scale(python_runs):
    name, ref, out = python_runs
    schedule = ("lift-off", "touch-down")  # (a threshold's, a ZMP leaving its polygon for
    # a row, may come or not at that scale)
    assert [(e.kind, e.t) for e in out.events if e.kind in schedule] == [
        (e.kind, e.t) for e in ref.events if e.kind in schedule
    ], name
    assert out.log["phase"].tolist() == ref.log["phase"].tolist()
    assert out.summary["completed"] == ref.summary["completed"]
    tick = robot_of(name).description.servo_bus.resolution  # [rad]
    assert np.abs(out.log["q"] - ref.log["q"]).max() < tick, name


def test_every_array_equals_the_step_by_step_loop(runs):
    name, ref, out = runs
    assert_every_array(name, ref, out, EXACT, lambda key: TOL)


def test_events_meta_and_summary_equal_the_step_by_step_loop(runs):
    name, ref, out = runs
    assert_records(name, ref, out, TOL)


def test_the_cases_cover_what_they_claim(runs):
    """The servos drive (some saturate on the walk), a foot lifts and lands with its impact."""
    name, ref, out = runs
    log = out.log
    if name != "walk-backlash":  # with the play it may stumble (docs/physics.md)
        assert out.summary["completed"], out.summary["failure"]
    assert np.abs(log["tau"][:, 6:]).max() > 0.1  # [N m] the servos carry the robot
    assert "servo_max_torque" in log.meta
    if name == "walk":
        assert (log["contact_active"] == 0).any()
        assert np.abs(log["impulse"]).max() > 0  # the touch-down's
        assert out.summary["servo_goals"]["played"] is True


def test_the_play_changes_the_run():
    """The backlash case exercises the play: the same walk without it drives differently."""
    s = CASES["walk"]()  # (the drives first reverse after 0.5 s)
    with_play = sim.simulate(s, robot_of("walk-backlash"))
    without = sim.simulate(s, robot_of("walk"))
    assert with_play.summary["step"] == "compiled" == without.summary["step"]
    assert np.abs(with_play.log["tau"] - without.log["tau"]).max() > 0.01  # [N m]
