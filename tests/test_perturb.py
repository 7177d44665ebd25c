"""Model perturbations (stance.perturb) and the runs that use them (stance.sweep.runner).

The perturbed Pinocchio model equals the one built from a robot file with the same change
(an independent route through the description); a run with the identity perturbation
equals :func:`stance.sim.simulate` exactly; with a real one the compiled and the Python
loops still agree (the compiled engine takes the perturbed model and the nominal law).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from stance.errors import ScenarioError
from stance.model.build import RobotModel
from stance.perturb import perturbed
from stance.scenario import load_scenario
from stance.sim import simulate
from stance.sweep.runner import flatten, simulate_world

KNEE = "r_knee"


def _scaled_file_robot(robot: RobotModel, joint: str, mass=1.0, damping=1.0, armature=1.0):
    """The robot built from its description with the joint's numbers scaled there."""
    desc = robot.description
    joints = []
    for j in desc.joints:
        if j.name == joint:
            ine = j.inertial
            inertial = replace(
                ine, mass=ine.mass * mass, inertia=tuple(x * mass for x in ine.inertia)
            )
            j = replace(
                j, inertial=inertial, damping=j.damping * damping, armature=j.armature * armature
            )
        joints.append(j)
    return RobotModel(replace(desc, joints=tuple(joints)))


@pytest.mark.parametrize("quantity", ["mass_scale", "damping_scale", "armature_scale"])
def test_perturbed_model_equals_the_scaled_robot_file(robot, quantity):
    p = perturbed(robot, {(KNEE, quantity): 1.37})
    ref = _scaled_file_robot(robot, KNEE, **{quantity.split("_")[0]: 1.37})
    for i in range(1, robot.model.njoints):
        a, b = p.model.inertias[i], ref.model.inertias[i]
        assert a.mass == pytest.approx(b.mass, rel=1e-15)
        np.testing.assert_allclose(a.lever, b.lever, atol=1e-16)
        np.testing.assert_allclose(a.inertia, b.inertia, rtol=1e-14, atol=1e-18)
    np.testing.assert_allclose(p.damping, ref.damping, rtol=1e-15)
    np.testing.assert_allclose(p.armature, ref.armature, rtol=1e-15)
    np.testing.assert_allclose(p.model.armature, ref.model.armature, rtol=1e-15)
    q = robot.q_from_paper(np.asarray(load_scenario("paper").q0))
    import pinocchio as pin

    H = pin.crba(p.model, p.data, q)
    np.testing.assert_allclose(H, pin.crba(ref.model, ref.data, q), rtol=1e-13, atol=1e-15)
    # the original is untouched
    assert robot.model.inertias[robot.model.getJointId(KNEE)].mass == pytest.approx(
        robot.description.joints[robot.joint_names.index(KNEE)].inertial.mass
    )


def test_mass_scale_of_the_base_and_refusals(robot):
    p = perturbed(robot, {("root", "mass_scale"): 2.0})
    base = robot.description.base_inertial.mass
    assert p.total_mass == pytest.approx(robot.total_mass + base, rel=1e-12)
    with pytest.raises(ScenarioError, match="no joint 'knee'; valid: root, r_hip_yaw"):
        perturbed(robot, {("knee", "mass_scale"): 1.1})
    with pytest.raises(ScenarioError, match="not a 1-DoF joint"):
        perturbed(robot, {("root", "damping_scale"): 1.1})
    with pytest.raises(ScenarioError, match=r"valid: a number in \[0, 100\]"):
        perturbed(robot, {(KNEE, "mass_scale"): -1.0})


def _numbers(summary: dict) -> dict:
    drop = ("wall_time_s",)
    return {k: v for k, v in flatten(summary).items() if k not in drop}


@pytest.fixture(scope="module")
def short_paper():
    return load_scenario("paper").with_overrides(
        duration=0.15, t_f=0.15, joint_limits=False, dx=0.02, dy=0.01
    )


def test_identity_perturbation_is_the_plain_run(robot, short_paper):
    plain = simulate(short_paper, robot, step="python").summary
    same = simulate_world(short_paper, short_paper, robot, {(KNEE, "mass_scale"): 1.0}, "python")
    assert _numbers(same.summary) == _numbers(plain)


def test_perturbed_run_compiled_equals_python(robot, short_paper, compiled_library):
    scales = {(KNEE, "mass_scale"): 1.5, ("l_ankle_pitch", "damping_scale"): 3.0}
    py = simulate_world(short_paper, short_paper, robot, scales, "python")
    cc = simulate_world(short_paper, short_paper, robot, scales, "compiled")
    assert cc.summary["step"] == "compiled" and py.summary["step"] == "python"
    for key in ("q", "v", "tau", "wrenches"):
        np.testing.assert_allclose(cc.log[key], py.log[key], rtol=1e-9, atol=1e-10, err_msg=key)
    plain = simulate(short_paper, robot, step="compiled")
    assert not np.allclose(cc.log["q"], plain.log["q"], atol=1e-9)  # it did change the run
    knee = robot.description.joints[robot.joint_names.index(KNEE)].inertial.mass
    assert cc.summary["weight_n"] == pytest.approx(plain.summary["weight_n"] + 0.5 * knee * 9.81)


def test_the_controller_keeps_the_nominal_model(robot, short_paper):
    """The law is designed on the nominal robot: the paper law's Hhat does not move."""
    from stance.run.setup import make_law, make_setup

    law = make_law(make_setup(short_paper, robot))
    heavy = perturbed(robot, {(KNEE, "mass_scale"): 3.0})
    law_heavy = make_law(make_setup(short_paper, heavy))
    assert not np.allclose(law.Hhat, law_heavy.Hhat)  # a law made on it would differ
    run = simulate_world(short_paper, short_paper, robot, {(KNEE, "mass_scale"): 3.0}, "python")
    same_law = simulate(short_paper, heavy, step="python")  # law and plant both heavy
    assert not np.allclose(run.log["tau"], same_law.log["tau"], atol=1e-9)


def test_perturbations_work_on_a_urdf_robot():
    """The perturbation is made on the Pinocchio model, whatever the robot file's kind."""
    urdf = RobotModel.load(Path(__file__).parent / "urdf" / "biped.toml")
    jid = urdf.model.getJointId("l_knee")
    p = perturbed(urdf, {("l_knee", "mass_scale"): 2.0, ("l_knee", "damping_scale"): 0.5})
    assert p.total_mass == pytest.approx(urdf.total_mass + urdf.model.inertias[jid].mass)
    iv = urdf.model.joints[jid].idx_v
    assert p.damping[iv - 6] == pytest.approx(0.5 * urdf.damping[iv - 6])


def test_the_mujoco_model_takes_the_same_perturbation(robot, rng):
    """stance.engines.mujoco.perturb_model on the exported MJCF: MuJoCo's forward dynamics
    (gravity, the joints' damping, random torques) equals Pinocchio's ABA on the perturbed
    model at random states (an independent route: MuJoCo's own body tables)."""
    import mujoco
    import pinocchio as pin

    from stance.engines.mujoco import perturb_model, to_mj_forces
    from stance.model.export import a_from_mj_qacc, mj_qpos_from_q, mj_qvel_from_v, to_mjcf

    scales = {(KNEE, "mass_scale"): 2.5, ("root", "mass_scale"): 0.7}
    scales |= {("l_hip_pitch", "damping_scale"): 4.0, ("r_ankle_roll", "armature_scale"): 3.0}
    p = perturbed(robot, scales)
    m = mujoco.MjModel.from_xml_string(to_mjcf(robot.description))
    total = m.body_mass.sum()
    perturb_model(m, p.perturbations)
    assert m.body_mass.sum() == pytest.approx(p.total_mass, rel=1e-12)
    assert abs(m.body_mass.sum() - total) > 0.03  # it did change MuJoCo's model (37 g)
    d, desc = mujoco.MjData(m), robot.description
    rel = []
    for _ in range(4):
        quat = rng.standard_normal(4)
        q = np.concatenate([rng.uniform(-0.5, 0.5, 3), quat / np.linalg.norm(quat)])
        q = np.concatenate([q, rng.uniform(robot.lower, robot.upper)])
        v = rng.standard_normal(robot.nv)
        tau = np.concatenate([np.zeros(6), rng.standard_normal(robot.n_joints)])
        d.qpos[:], d.qvel[:] = mj_qpos_from_q(desc, q), mj_qvel_from_v(desc, q, v)
        d.qfrc_applied[:] = to_mj_forces(desc, tau)
        mujoco.mj_forward(m, d)
        a_mj = a_from_mj_qacc(desc, q, v, d.qacc)
        damping = np.concatenate([np.zeros(6), p.damping])
        a_pin = pin.aba(p.model, p.data, q, v, tau - damping * v)
        rel.append(np.abs(a_mj - a_pin).max() / np.abs(a_pin).max())
    assert max(rel) < 1e-8, rel
