"""URDF and MJCF exports (issue 2, item 6), cross-checked against Pinocchio and MuJoCo.

* The URDF, read by Pinocchio's own URDF parser, gives the RobotModel's frame
  placements and mass matrix (joints mapped by name: the parser orders them
  its own way).
* The MJCF compiles in MuJoCo, the scene steps 1 s without warnings, bodies,
  sites and inertias are those of the RobotModel, and the mass matrix equals
  Pinocchio's once the velocity conventions are mapped:
  MuJoCo's free-joint qvel is (linear velocity of the body origin in the WORLD
  frame, angular velocity in the BODY frame) (MuJoCo docs, "Floating objects";
  google-deepmind/mujoco#691), Pinocchio's v is (linear, angular) both in the
  body frame. So ``qvel = T v`` with ``T = diag(R_world_base, I_3, P)`` (P the
  joint permutation) and, kinetic energy being the same, ``M_pin = T^T M_mj T``.
  ``test_mjcf_velocity_convention`` checks this map on frame velocities first.
"""

from __future__ import annotations

import subprocess
import sys
import tomllib

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from stance.cli import main
from stance.model.build import RobotModel
from stance.model.description import default_robot_path, parse_description
from stance.model.export import (
    PAPER_Q0,
    mj_qpos_from_q,
    mj_qvel_from_v,
    mjcf_joint_order,
    to_mjcf,
    to_urdf,
)

N_CONFIGS = 5


def _random_q(robot, rng: np.random.Generator) -> np.ndarray:
    """Pinocchio q: random base pose, joints uniform within their limits.  (25,)"""
    quat = rng.standard_normal(4)
    return np.concatenate(
        [
            rng.uniform(-0.5, 0.5, 3),
            quat / np.linalg.norm(quat),
            rng.uniform(robot.lower, robot.upper),
        ]
    )


def _sym(M: np.ndarray) -> np.ndarray:
    """Pinocchio's crba fills the upper triangle only."""
    return np.triu(M) + np.triu(M, 1).T


def _frame_names(robot) -> list[str]:
    """Every named frame of the RobotModel but the universe and the root joint."""
    return [f.name for f in robot.model.frames if f.name not in ("universe", "root")]


# A harder robot than the Bioloid, for the cross-checks: another depth-first
# joint order (left arm first; Pinocchio's CRBA needs depth-first, see
# pinocchio#1897 and test_description), the elbows slide (Theta = 6),
# the knees have armature, frames sit on the torso and an arm, and the left sole
# is off-centre and of zero thickness.
_VARIANT_EDITS = [
    (
        '  "r_hip_yaw", "r_hip_roll", "r_hip_pitch", "r_knee", "r_ankle_pitch", "r_ankle_roll",\n'
        '  "l_hip_yaw", "l_hip_roll", "l_hip_pitch", "l_knee", "l_ankle_pitch", "l_ankle_roll",\n'
        '  "r_shoulder_pitch", "r_shoulder_roll", "r_elbow",\n'
        '  "l_shoulder_pitch", "l_shoulder_roll", "l_elbow",',
        '  "l_shoulder_pitch", "l_shoulder_roll", "l_elbow",\n'
        '  "l_hip_yaw", "l_hip_roll", "l_hip_pitch", "l_knee", "l_ankle_pitch", "l_ankle_roll",\n'
        '  "r_shoulder_pitch", "r_shoulder_roll", "r_elbow",\n'
        '  "r_hip_yaw", "r_hip_roll", "r_hip_pitch", "r_knee", "r_ankle_pitch", "r_ankle_roll",',
    ),
    (
        "d = [0.0, -0.068, 0.0]\ntheta = 3\nlimits = [-2.618, 2.618]",
        "d = [0.0, -0.068, 0.0]\ntheta = 6\nlimits = [-0.01, 0.01]",
    ),
    ("mass = 0.07906\n", "mass = 0.07906\narmature = 3e-5\n"),
    (
        'sole_frame = "left_sole"\nsole_center = [0.0, 0.0, -0.033]',
        'sole_frame = "left_sole"\nsole_center = [-0.016, 0.0, -0.033]',
    ),
    (
        "sole_size = [0.100, 0.060]\nsole_thickness = 0.0085\n\n# ----",
        "sole_size = [0.100, 0.060]\nsole_thickness = 0.0\n\n# ----",
    ),
]
_VARIANT_FRAMES = """
[[frame]]
name = "imu"
joint = "torso"
offset = [0.01, 0.0, 0.05]

[[frame]]
name = "r_hand"
joint = "r_elbow"
offset = [0.0, -0.06, 0.0]
"""


@pytest.fixture(scope="module")
def variant() -> RobotModel:
    text = default_robot_path().read_text()
    for old, new in _VARIANT_EDITS:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    data = tomllib.loads(text + _VARIANT_FRAMES)
    return RobotModel(parse_description(data, source="variant"))


@pytest.fixture(params=["robot", "variant"])
def any_robot(request) -> RobotModel:
    """The Bioloid, then the harder variant."""
    return request.getfixturevalue(request.param)


def test_the_variant_is_harder(variant):
    desc = variant.description
    assert desc.joint_names[0] == "l_shoulder_pitch"
    assert mjcf_joint_order(desc) == desc.joint_names  # depth-first: MuJoCo keeps it
    assert desc.joint("l_elbow").theta == 6 and desc.joint("l_knee").armature == 3e-5
    assert {"imu", "r_hand"} <= set(_frame_names(variant))


# ----------------------------------------------------------------------------- URDF


@pytest.fixture(scope="module")
def urdf_model(robot) -> pin.Model:
    return pin.buildModelFromXML(to_urdf(robot.description), pin.JointModelFreeFlyer())


def _urdf_q_and_perm(robot, urdf_model, q):
    """q in the URDF model's order, and perm with v_urdf[perm] = v (by joint name)."""
    qu = np.empty(urdf_model.nq)
    qu[:7] = q[:7]
    perm = list(range(6))
    for name in robot.joint_names:
        j = urdf_model.joints[urdf_model.getJointId(name)]
        qu[j.idx_q] = q[robot.q_index(name)]
        perm.append(j.idx_v)
    return qu, np.array(perm)


def test_urdf_has_the_robot_files_names_limits_and_damping(robot, urdf_model):
    desc = robot.description
    assert set(urdf_model.names) == {"universe", "root_joint", *desc.joint_names}
    assert urdf_model.nq == robot.nq and urdf_model.nv == robot.nv
    for f in ("right_foot_tip", "left_foot_tip", "right_sole", "left_sole", "r_knee_link"):
        assert urdf_model.existFrame(f), f
    for j in desc.joints:
        iv = urdf_model.joints[urdf_model.getJointId(j.name)].idx_v
        iq = urdf_model.joints[urdf_model.getJointId(j.name)].idx_q
        assert urdf_model.lowerPositionLimit[iq] == j.lower
        assert urdf_model.upperPositionLimit[iq] == j.upper
        assert urdf_model.velocityLimit[iv] == j.velocity
        assert urdf_model.effortLimit[iv] == j.effort
        assert urdf_model.damping[iv] == j.damping == 0.1
    assert pin.computeTotalMass(urdf_model) == pytest.approx(desc.total_mass, rel=1e-15)


def test_urdf_frames_and_mass_matrix_match_the_robot_model(any_robot, rng):
    robot = any_robot
    urdf_model = pin.buildModelFromXML(to_urdf(robot.description), pin.JointModelFreeFlyer())
    for j in robot.description.joints:  # URDF has no armature: copy it, by name
        urdf_model.armature[urdf_model.joints[urdf_model.getJointId(j.name)].idx_v] = j.armature
    du = urdf_model.createData()
    names = _frame_names(robot)
    assert len(names) >= 2 * 18 + 1 + 4  # joint + body frames, torso, contact + sole frames
    for _ in range(N_CONFIGS):
        q = _random_q(robot, rng)
        qu, perm = _urdf_q_and_perm(robot, urdf_model, q)
        pin.framesForwardKinematics(robot.model, robot.data, q)
        pin.framesForwardKinematics(urdf_model, du, qu)
        for name in names:
            a = robot.data.oMf[robot.model.getFrameId(name)].homogeneous
            b = du.oMf[urdf_model.getFrameId(name)].homogeneous
            np.testing.assert_allclose(b, a, atol=1e-10, rtol=0, err_msg=name)
        M = _sym(pin.crba(robot.model, robot.data, q))
        Mu = _sym(pin.crba(urdf_model, du, qu))
        np.testing.assert_allclose(Mu[np.ix_(perm, perm)], M, atol=1e-10, rtol=0)


def test_robot_model_crba_equals_rnea(any_robot, rng):
    """Pinocchio's CRBA (which needs a depth-first joint order) against RNEA columns."""
    robot = any_robot
    assert robot.model.check(robot.data)
    zero = np.zeros(robot.nv)
    for _ in range(N_CONFIGS):
        q = _random_q(robot, rng)
        bias = pin.rnea(robot.model, robot.data, q, zero, zero)
        cols = [pin.rnea(robot.model, robot.data, q, zero, e) - bias for e in np.eye(robot.nv)]
        M = _sym(pin.crba(robot.model, robot.data, q))
        np.testing.assert_allclose(M, np.column_stack(cols), atol=1e-12, rtol=0)


# ----------------------------------------------------------------------------- MJCF


@pytest.fixture(scope="module")
def mj_model(robot) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(to_mjcf(robot.description))


@pytest.fixture(scope="module")
def mj_scene(robot) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(to_mjcf(robot.description, scene=True, q0_paper=PAPER_Q0))


def _mj_names(m: mujoco.MjModel, objtype: mujoco.mjtObj, n: int) -> list[str]:
    return [mujoco.mj_id2name(m, objtype, i) for i in range(n)]


def test_mjcf_has_the_robot_files_names(robot, mj_model):
    desc = robot.description
    joints = _mj_names(mj_model, mujoco.mjtObj.mjOBJ_JOINT, mj_model.njnt)
    assert joints == ["root", *mjcf_joint_order(desc)]
    assert sorted(joints[1:]) == sorted(desc.joint_names)
    bodies = _mj_names(mj_model, mujoco.mjtObj.mjOBJ_BODY, mj_model.nbody)
    assert set(bodies) == {"world", "torso", *(n + "_link" for n in desc.joint_names)}
    sites = _mj_names(mj_model, mujoco.mjtObj.mjOBJ_SITE, mj_model.nsite)
    assert set(sites) == {"right_foot_tip", "left_foot_tip", "right_sole", "left_sole"}
    assert mj_model.nq == robot.nq and mj_model.nv == robot.nv
    assert mj_model.opt.timestep == 0.001


def test_mjcf_joint_damping_armature_and_ranges(robot, mj_model):
    for j in robot.description.joints:
        jid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, j.name)
        dof = mj_model.jnt_dofadr[jid]
        assert mj_model.dof_damping[dof] == j.damping == 0.1
        assert mj_model.dof_armature[dof] == j.armature
        assert mj_model.jnt_limited[jid] == 1
        np.testing.assert_array_equal(mj_model.jnt_range[jid], [j.lower, j.upper])
        np.testing.assert_array_equal(mj_model.jnt_axis[jid], j.axis)


def test_mjcf_inertias_are_exact(robot, mj_model):
    desc = robot.description
    for body, ine in [("torso", desc.base_inertial)] + [
        (j.name + "_link", j.inertial) for j in desc.joints
    ]:
        b = mj_model.body(body)
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, b.iquat)
        R = R.reshape(3, 3)
        I_mj = R @ np.diag(b.inertia) @ R.T  # principal axes back to body axes
        assert b.mass[0] == pytest.approx(ine.mass, rel=1e-15)
        np.testing.assert_allclose(b.ipos, ine.com, atol=1e-15)
        np.testing.assert_allclose(I_mj, ine.inertia_matrix(), atol=1e-14 * np.abs(b.inertia).max())


def test_mjcf_only_soles_collide_with_the_robot(robot, mj_model):
    """Sole boxes: size from sole_size and sole_thickness, bottom face on the sole centre."""
    for foot in robot.description.feet:
        g = mj_model.geom(foot.sole_frame + "_box")
        assert g.type[0] == mujoco.mjtGeom.mjGEOM_BOX
        np.testing.assert_allclose(
            g.size, [foot.sole_size[0] / 2, foot.sole_size[1] / 2, foot.sole_thickness / 2]
        )
        np.testing.assert_allclose(g.pos - [0, 0, g.size[2]], foot.sole_center, atol=1e-15)
        assert mj_model.body(g.bodyid[0]).name == foot.joint + "_link"
    soles = {mj_model.geom(f.sole_frame + "_box").id for f in robot.description.feet}
    for gid in range(mj_model.ngeom):
        if gid not in soles:  # may touch a floor (conaffinity 2 there), never the robot
            assert mj_model.geom_conaffinity[gid] == 0
            assert mj_model.geom_contype[gid] & 1 == 0


def _mj_forward(m: mujoco.MjModel, qpos: np.ndarray, qvel: np.ndarray | None = None):
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    if qvel is not None:
        d.qvel[:] = qvel
    mujoco.mj_forward(m, d)
    return d


def _compile(robot: RobotModel) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(to_mjcf(robot.description))


def test_mjcf_placements_match_pinocchio(any_robot, rng):
    robot, mj_model = any_robot, _compile(any_robot)
    bodies = ["torso", *(n + "_link" for n in robot.joint_names)]
    sites = _mj_names(mj_model, mujoco.mjtObj.mjOBJ_SITE, mj_model.nsite)
    for _ in range(N_CONFIGS):
        q = _random_q(robot, rng)
        d = _mj_forward(mj_model, mj_qpos_from_q(robot.description, q))
        pin.framesForwardKinematics(robot.model, robot.data, q)
        for name in bodies + sites:
            M = robot.data.oMf[robot.frame_id(name)]
            obj = d.body(name) if name in bodies else d.site(name)
            np.testing.assert_allclose(obj.xpos, M.translation, atol=1e-12, err_msg=name)
            np.testing.assert_allclose(obj.xmat.reshape(3, 3), M.rotation, atol=1e-12, err_msg=name)


def test_mjcf_velocity_convention(any_robot, rng):
    """qvel = (R v_lin, omega, qdot): the same site velocities as Pinocchio's v."""
    robot, mj_model = any_robot, _compile(any_robot)
    desc = robot.description
    for _ in range(N_CONFIGS):
        q, v = _random_q(robot, rng), rng.standard_normal(robot.nv)
        d = _mj_forward(mj_model, mj_qpos_from_q(desc, q), mj_qvel_from_v(desc, q, v))
        pin.forwardKinematics(robot.model, robot.data, q, v)
        pin.updateFramePlacements(robot.model, robot.data)
        for site in ("right_foot_tip", "left_sole"):
            res = np.empty(6)  # (angular, linear), world axes, at the site
            mujoco.mj_objectVelocity(mj_model, d, mujoco.mjtObj.mjOBJ_SITE, d.site(site).id, res, 0)
            tw = pin.getFrameVelocity(
                robot.model, robot.data, robot.frame_id(site), pin.LOCAL_WORLD_ALIGNED
            )
            np.testing.assert_allclose(res[3:], tw.linear, atol=1e-11)
            np.testing.assert_allclose(res[:3], tw.angular, atol=1e-11)
        # the naive map (qvel = v up to the joint order) would be wrong: the check can fail
        naive = mj_qvel_from_v(desc, q, v)
        naive[:3] = v[:3]
        d = _mj_forward(mj_model, mj_qpos_from_q(desc, q), naive)
        res = np.empty(6)
        mujoco.mj_objectVelocity(mj_model, d, mujoco.mjtObj.mjOBJ_BODY, d.body("torso").id, res, 0)
        assert np.abs(res[3:] - robot.data.oMi[1].rotation @ v[:3]).max() > 1e-3


def _velocity_map(m: mujoco.MjModel, robot, q: np.ndarray) -> np.ndarray:
    """T with qvel = T v, built from the compiled MuJoCo model's own joint names.  (nv, nv)"""
    T = np.zeros((robot.nv, robot.nv))
    T[:3, :3] = pin.Quaternion(q[3:7]).normalized().toRotationMatrix()
    T[3:6, 3:6] = np.eye(3)
    for name in robot.joint_names:
        T[m.jnt_dofadr[m.joint(name).id], robot.v_index(name)] = 1.0
    return T


def test_mjcf_mass_matrix_matches_pinocchio(any_robot, rng):
    """Armature 0 for the Bioloid; the variant's knee armature is in both (Pinocchio's
    crba adds model.armature, MuJoCo's qM dof_armature)."""
    robot, m = any_robot, _compile(any_robot)
    for j in robot.description.joints:
        assert m.dof_armature[m.jnt_dofadr[m.joint(j.name).id]] == j.armature
        assert robot.model.armature[robot.v_index(j.name)] == j.armature
    assert np.all(m.dof_armature[:6] == 0) and np.all(robot.model.armature[:6] == 0)
    if robot.description.name == "bioloid" and robot.description.source != "variant":
        assert np.all(m.dof_armature == 0)  # the check: armature 0
    rel = []
    for _ in range(N_CONFIGS):
        q = _random_q(robot, rng)
        d = _mj_forward(m, mj_qpos_from_q(robot.description, q))
        M_mj = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M_mj)
        T = _velocity_map(m, robot, q)
        M_pin = _sym(pin.crba(robot.model, robot.data, q))
        err = np.abs(T.T @ M_mj @ T - M_pin).max() / np.abs(M_pin).max()
        rel.append(err)
    assert max(rel) < 1e-8, rel


def test_mjcf_scene_keyframe_is_the_paper_posture(robot, mj_scene):
    d = mujoco.MjData(mj_scene)
    mujoco.mj_resetDataKeyframe(mj_scene, d, mj_scene.key("initial").id)
    mujoco.mj_forward(mj_scene, d)
    q = robot.q_from_paper(PAPER_Q0)
    pin.framesForwardKinematics(robot.model, robot.data, q)
    for site in ("right_foot_tip", "left_foot_tip", "right_sole", "left_sole"):
        np.testing.assert_allclose(
            d.site(site).xpos, robot.data.oMf[robot.frame_id(site)].translation, atol=1e-12
        )
        assert abs(d.site(site).xpos[2] - (-0.253)) < 1e-4, site
    assert mj_scene.geom("floor").pos[2] == -0.253
    # the free body is placed at the same posture, so the default qpos is sane too
    np.testing.assert_allclose(mj_scene.qpos0[:7], d.qpos[:7])


def test_mjcf_scene_steps_one_second_without_warnings(mj_scene):
    d = mujoco.MjData(mj_scene)
    mujoco.mj_resetDataKeyframe(mj_scene, d, mj_scene.key("initial").id)
    while d.time < 1.0 - 1e-9:
        mujoco.mj_step(mj_scene, d)
    assert d.time == pytest.approx(1.0)
    assert list(d.warning.number) == [0] * len(d.warning.number)
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))


def test_mjcf_default_scene_stands_on_the_floor(robot):
    """Without a posture: joints at 0 and the soles on the floor."""
    m = mujoco.MjModel.from_xml_string(to_mjcf(robot.description, scene=True, floor_z=-0.3))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert d.site("right_sole").xpos[2] == pytest.approx(-0.3, abs=1e-12)
    np.testing.assert_array_equal(d.qpos[7:], 0.0)


def test_mjcf_rejects_a_posture_of_the_wrong_size(robot):
    from stance.errors import StanceError

    with pytest.raises(StanceError, match="valid: 24 finite paper coordinates"):
        to_mjcf(robot.description, scene=True, q0_paper=np.zeros(7))


# ------------------------------------------------------------------------------ CLI


def test_cli_export_writes_files_atomically(robot, tmp_path, capsys):
    out = tmp_path / "bioloid.urdf"
    assert main(["model", "export", "--format", "urdf", "-o", str(out)]) == 0
    assert out.read_text() == to_urdf(robot.description)
    assert (
        main(["model", "export", "--format", "mjcf", "--scene", "-o", str(tmp_path / "s.xml")]) == 0
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bioloid.urdf", "s.xml"]  # no temp files
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "s.xml"))
    # the MuJoCo engine's start: the paper's q0 with its soles put flat on the floor (2.4 um)
    np.testing.assert_allclose(m.key("initial").qpos[:3], PAPER_Q0[3:6], atol=1e-5)


def test_cli_export_to_stdout(robot, capsys):
    assert main(["model", "export", "--format", "mjcf"]) == 0
    assert capsys.readouterr().out == to_mjcf(robot.description)


@pytest.mark.parametrize(
    "args, field",
    [
        (["--format", "urdf", "-o", "/nonexistent-dir/x.urdf"], "/nonexistent-dir/x.urdf"),
        (["--format", "mjcf", "--scene", "--q0", "1,2,3"], "--q0"),
        (["--format", "urdf", "--scene"], "--scene"),
    ],
)
def test_cli_export_errors_are_one_line(args, field, capsys):
    assert main(["model", "export", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and field in err and "valid" in err, err


def test_cli_export_subprocess(tmp_path):
    out = tmp_path / "b.xml"
    r = subprocess.run(
        [sys.executable, "-m", "stance.cli", "model", "export", "--format", "mjcf", "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    mujoco.MjModel.from_xml_path(str(out))
