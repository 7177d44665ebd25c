"""The Bioloid's own URDF export, loaded back through the URDF path (issue 14), gives the six
runs of the README's table: the numbers recorded in ``fixtures/paper_runs_before.json`` (the
same ones tests/test_paper_runs.py holds the GRyMA file to).

Pinocchio's URDF parser orders the joints depth-first with the children of a link by name
(left leg, left arm, right leg, right arm), not in the paper's order 1..18, so the traces of
joint arrays are compared by joint name; the paper's ``initial.q`` is mapped by name too
(:func:`stance.run.setup.scenario_q_for`).

Held to the recording as the GRyMA file is (``recorded_runs``): to 1e-9 before the run's
first event, to the physical scale over the whole run. One run is not bit-equal past a
switch: MuJoCo under the inverse-dynamics law. Its states equal the GRyMA run's to 1e-13
(the joint order changes the order of Pinocchio's sums, and the parser's inertias differ
from the table's by an ulp) until t = 0.589 s, after its first event at 0.57 s, where one
step jumps the difference to 3e-11 (a discrete change, MuJoCo's contact set or the law's
damping switch, taken on one side of its threshold) and the states then differ by up to
7e-7 rad, torques by up to 3e-5 N m: the same spread as between CPUs.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from recorded_runs import (
    RUNS,
    assert_reproduces,
    legacy_robot,
    legacy_scenario,
    sampled,
    step_for,
)
from stance.model.build import RobotModel
from stance.model.description import default_robot_path
from stance.model.export import to_urdf
from stance.sim import simulate

pytestmark = pytest.mark.slow(weight=1)  # minutes of simulation: scheduled first (conftest)

FEET = """
[[foot]]
name = "right"
frame = "right_sole"
sole = [-0.05, 0.05, -0.03, 0.03]
contact_frame = "right_foot_tip"
sole_thickness = 0.0085

[[foot]]
name = "left"
frame = "left_sole"
sole = [-0.05, 0.05, -0.03, 0.03]
contact_frame = "left_foot_tip"
sole_thickness = 0.0085
"""


@pytest.fixture(scope="module")
def urdf_bioloid(tmp_path_factory, robot) -> RobotModel:
    """The Bioloid exported to URDF, with a URDF robot file: its feet and its servo tables."""
    folder = tmp_path_factory.mktemp("bioloid-urdf")
    (folder / "bioloid.urdf").write_text(to_urdf(robot.description))
    gryma = default_robot_path().read_text()
    servos = gryma[gryma.index("[servo_bus]") :]
    text = f'[robot]\nname = "bioloid"\nurdf = "bioloid.urdf"\n{FEET}\n{servos}'
    path = folder / "bioloid.toml"
    path.write_text(text)
    return RobotModel.load(path)


def test_the_urdf_robot_is_the_gryma_robot(robot, urdf_bioloid):
    """Same joints (by name), limits, inertias, frames; no fix was needed."""
    u = urdf_bioloid
    assert sorted(u.joint_names) == sorted(robot.joint_names) and u.notes == ()
    assert u.joint_names != robot.joint_names  # Pinocchio's order: children by name
    assert u.total_mass == robot.total_mass
    for n in robot.joint_names:
        a, b = robot.model.getJointId(n), u.model.getJointId(n)
        assert robot.model.inertias[a] == u.model.inertias[b], n
        assert robot.model.jointPlacements[a] == u.model.jointPlacements[b], n
        i, k = robot.joint_names.index(n), u.joint_names.index(n)
        assert (robot.lower[i], robot.upper[i], robot.damping[i]) == (
            u.lower[k],
            u.upper[k],
            u.damping[k],
        )
    q = pin.neutral(robot.model)
    qu = pin.neutral(u.model)
    for f in robot.feet:
        np.testing.assert_array_equal(
            robot.description.foot(f).sole_corners(), u.description.foot(f).sole_corners()
        )
        pin.framesForwardKinematics(robot.model, robot.data, q)
        pin.framesForwardKinematics(u.model, u.data, qu)
        for a, b in ((robot.feet[f].contact_frame, u.feet[f].contact_frame),):
            assert robot.data.oMf[a] == u.data.oMf[b]


@pytest.mark.parametrize("key", sorted(RUNS))
def test_urdf_bioloid_reproduces_the_recorded_runs(robot, urdf_bioloid, key):
    s = legacy_scenario(key).with_overrides(robot=urdf_bioloid.description.source)
    run = simulate(s, legacy_robot(urdf_bioloid), step=step_for(key))
    assert run.summary["initial_posture"] == "initial.q"
    # joint columns by name: the GRyMA order from the URDF model's
    perm = np.array([urdf_bioloid.joint_names.index(n) for n in robot.joint_names])
    traces = {}
    for name in RUNS[key]["trace"]:
        trace = sampled(run.log, name)
        if name == "q":
            trace = np.concatenate([trace[:, :7], trace[:, 7:][:, perm]], axis=1)
        elif name == "tau":
            trace = np.concatenate([trace[:, :6], trace[:, 6:][:, perm]], axis=1)
        elif name == "joint_ref":
            trace = trace[:, perm]
        traces[name] = trace
    assert_reproduces(run.summary, traces, sampled(run.log, "t"), RUNS[key])
