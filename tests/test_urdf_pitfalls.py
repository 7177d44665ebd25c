"""The pitfalls of real URDFs (issue 14): one tiny URDF each in tests/urdf/, each with its
stated fix (a note, logged) or its one-line error naming the joint or link and what would
be valid (stance.model.urdf_fixes, stance.model.srdf, stance.model.posture)."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from stance.cli import main
from stance.errors import DescriptionError
from stance.model.build import RobotModel, load_robot
from stance.model.export import to_mjcf
from stance.model.posture import robot_posture

HERE = Path(__file__).with_name("urdf")


def robot_file(tmp_path: Path, urdf: str | Path, extra: str = "", name: str = "r.toml") -> Path:
    path = tmp_path / name
    path.write_text(f'[robot]\nname = "pitfall"\nurdf = "{Path(urdf).resolve()}"\n{extra}')
    return path


def load(tmp_path: Path, which: str, extra: str = "") -> RobotModel:
    return RobotModel.load(robot_file(tmp_path, HERE / f"pitfall_{which}.urdf", extra))


def refused(tmp_path: Path, capsys, path: Path, *words: str) -> str:
    """Refused by the loader and by ``stance model show`` in one line naming ``words``."""
    with pytest.raises(DescriptionError) as info:
        load_robot(path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(str(path)), msg
    for w in words:
        assert w in msg, msg
    assert main(["model", "show", str(path)]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err == f"stance: error: {msg}\n"
    return msg


def compiles_in_mujoco(robot: RobotModel) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(to_mjcf(robot.description))


def test_fixed_massless_links_are_merged_with_nothing_to_fix(tmp_path):
    plain = pin.buildModelFromUrdf(
        str(HERE / "pitfall_fixed_massless.urdf"), pin.JointModelFreeFlyer()
    )
    robot = load(tmp_path, "fixed_massless")
    assert robot.notes == () and robot.model.existFrame("imu")
    assert robot.model.inertias[2] == plain.inertias[2]
    compiles_in_mujoco(robot)


def test_a_massless_intermediate_link_gets_a_small_mass(tmp_path):
    robot = load(tmp_path, "massless_link")
    (note,) = robot.notes
    assert "link 'link1' has no mass" in note and "joint 'j1'" in note
    m = robot.model.inertias[robot.model.getJointId("j1")]
    assert 0 < m.mass <= 1e-6 * robot.total_mass * (1 + 1e-9)
    assert np.all(np.linalg.eigvalsh(m.inertia) > 0)
    mj = compiles_in_mujoco(robot)  # MuJoCo refuses a massless moving body
    assert mj.body("link1").mass[0] == pytest.approx(m.mass)


def test_a_massless_leaf_is_refused(tmp_path, capsys):
    path = robot_file(tmp_path, HERE / "pitfall_massless_leaf.urdf")
    refused(tmp_path, capsys, path, "link 'link1'", "joint 'j1'", "valid: an <inertial>")


def test_a_point_mass_gets_the_moments_of_a_small_sphere(tmp_path):
    robot = load(tmp_path, "point_mass")
    (note,) = robot.notes
    assert "link 'link1'" in note and "raised" in note
    eig = np.linalg.eigvalsh(robot.model.inertias[2].inertia)
    np.testing.assert_allclose(eig, 0.4 * 1.0 * 1e-3**2, rtol=1e-12)
    compiles_in_mujoco(robot)


def test_a_triangle_violation_is_projected_in_both_engines(tmp_path):
    raw = pin.buildModelFromUrdf(str(HERE / "pitfall_triangle.urdf"), pin.JointModelFreeFlyer())
    robot = load(tmp_path, "triangle")
    xml = to_mjcf(robot.description)
    head, body = xml.split('<body name="link1"')
    raw_body = re.sub(r'fullinertia="[^"]*"', 'fullinertia="0.01 0.01 0.05 0 0 0"', body, count=1)
    with pytest.raises(ValueError, match="A \\+ B >= C"):  # MuJoCo on the URDF's own body
        mujoco.MjModel.from_xml_string(head + '<body name="link1"' + raw_body)
    (note,) = robot.notes
    assert "violate the triangle inequality" in note and "link 'link1'" in note
    a, b, c = np.linalg.eigvalsh(robot.model.inertias[2].inertia)
    assert a + b >= c
    # the nearest valid moments: the Euclidean projection onto A + B = C (then a hair in)
    d = (0.05 - 0.01 - 0.01) / 3
    np.testing.assert_allclose([a, b, c], [0.01 + d, 0.01 + d, 0.05 - d], rtol=1e-8)
    assert robot.model.inertias[2].mass == raw.inertias[2].mass
    np.testing.assert_array_equal(robot.model.inertias[2].lever, raw.inertias[2].lever)
    mj = compiles_in_mujoco(robot)
    np.testing.assert_allclose(np.sort(mj.body_inertia[mj.body("link1").id]), [a, b, c], rtol=1e-9)


def test_a_negative_moment_is_refused(tmp_path, capsys):
    path = robot_file(tmp_path, HERE / "pitfall_negative_inertia.urdf")
    refused(
        tmp_path, capsys, path, "link 'link1'", "negative principal moment", "positive-definite"
    )


def test_a_mimic_joint_becomes_independent(tmp_path):
    robot = load(tmp_path, "mimic")
    (note,) = robot.notes
    assert "joint 'j2' mimics 'j1'" in note and "independent" in note
    assert robot.joint_names == ["j1", "j2"] and robot.nq == 7 + 2 and robot.nv == 6 + 2


def test_a_continuous_joint_becomes_revolute_in_minus_pi_pi(tmp_path):
    raw = pin.buildModelFromUrdf(str(HERE / "pitfall_continuous.urdf"), pin.JointModelFreeFlyer())
    assert raw.nq == 7 + 2  # Pinocchio's unbounded revolute: cos, sin
    robot = load(tmp_path, "continuous")
    (note,) = robot.notes
    assert "joint 'j1' is continuous" in note
    assert robot.nq == 7 + 1 and (robot.lower[0], robot.upper[0]) == (-np.pi, np.pi)
    assert robot.effort[0] == 10 and robot.velocity[0] == 5
    compiles_in_mujoco(robot)


def test_a_missing_effort_limit_is_refused_or_defaulted(tmp_path, capsys):
    path = robot_file(tmp_path, HERE / "pitfall_no_effort.urdf")
    refused(tmp_path, capsys, path, "joint 'j1' has no effort limit", "[defaults] effort")
    robot = load(tmp_path, "no_effort", "[defaults]\neffort = 7.5\n")
    (note,) = robot.notes
    assert "no effort limit in the URDF, 7.5 N m" in note and robot.effort[0] == 7.5


def test_a_floating_joint_is_refused(tmp_path, capsys):
    path = robot_file(tmp_path, HERE / "pitfall_floating.urdf")
    refused(tmp_path, capsys, path, "joint 'j1' is 'floating'", "valid: revolute, continuous")


FEET = """
[[foot]]
name = "left"
frame = "l_sole"
sole = [-0.04, 0.08, -0.03, 0.03]

[[foot]]
name = "right"
frame = "r_sole"
sole = [-0.04, 0.08, -0.03, 0.03]
"""


def biped_file(tmp_path: Path, reference: str, urdf: Path = HERE / "biped.urdf") -> Path:
    extra = f'srdf = "{(HERE / "biped.srdf").resolve()}"\nreference = "{reference}"\n{FEET}'
    return robot_file(tmp_path, urdf, extra, name=f"{reference}.toml")


def test_an_srdf_naming_a_joint_the_urdf_lacks_is_refused(tmp_path, capsys):
    path = biped_file(tmp_path, "ghost")
    refused(tmp_path, capsys, path, "group_state 'ghost' names joint 'l_tail'", "valid: l_")


def test_an_unknown_reference_is_refused(tmp_path, capsys):
    path = biped_file(tmp_path, "sitting")
    refused(tmp_path, capsys, path, "robot.reference: 'sitting'", "crouch, ghost, lean")


def test_the_reference_posture_stands_flat_on_the_floor(tmp_path):
    robot = RobotModel.load(biped_file(tmp_path, "crouch"))
    q, what = robot_posture(robot, floor_z=-0.1)
    assert what == "SRDF reference 'crouch'"
    np.testing.assert_allclose(q[7:], [-0.4, 0.8, -0.4, -0.4, 0.8, -0.4])
    from stance.zmp import sole_corners_world

    for corners in sole_corners_world(robot, q).values():
        np.testing.assert_allclose(corners[:, 2], -0.1, atol=1e-12)


def test_a_reference_whose_soles_disagree_is_refused_naming_the_tilt(tmp_path):
    robot = RobotModel.load(biped_file(tmp_path, "lean"))  # one hip 0.05 rad off
    with pytest.raises(DescriptionError) as info:
        robot_posture(robot, 0.0)
    msg = str(info.value)
    assert "reference 'lean'" in msg and "sole is tilted 1.432 deg" in msg, msg
    assert "valid: both soles flat" in msg


def test_a_sole_frame_whose_z_is_not_up_is_refused(tmp_path):
    text = (HERE / "biped.urdf").read_text()
    tilted = text.replace(
        '<child link="l_sole"/><origin xyz="0 0 -0.03" rpy="0 0 0"/>',
        '<child link="l_sole"/><origin xyz="0 0 -0.03" rpy="1.5707963 0 0"/>',
    )
    assert tilted != text
    urdf = tmp_path / "tilted.urdf"
    urdf.write_text(tilted)
    for reference, says in (("crouch", "90.0 deg apart"), ("auto", "90.0 deg from up")):
        robot = RobotModel.load(biped_file(tmp_path, reference, urdf))
        with pytest.raises(DescriptionError) as info:
            robot_posture(robot, 0.0)
        msg = str(info.value)
        assert "foot 'left'" in msg and "'l_sole'" in msg and says in msg, msg


# ----------------------------------------------------------------------------- issue 23

BAD_NUMBERS = [
    # (id, the point-mass URDF's text -> a wrong one, words of the one-line refusal)
    ("mass-nan", ('<mass value="1"/>', '<mass value="nan"/>'), ["link 'link1': mass", "finite"]),
    ("mass-negative", ('<mass value="1"/>', '<mass value="-1"/>'), ["mass -1 kg", "0 .. 10000"]),
    ("mass-1e300", ('<mass value="1"/>', '<mass value="1e300"/>'), ["mass 1e+300 kg"]),
    ("mass-word", ('<mass value="1"/>', '<mass value="heavy"/>'), ["1 finite number"]),
    ("ixx-nan", ('<inertia ixx="0" ', '<inertia ixx="nan" '), ["inertia ixx='nan'"]),
    ("ixx-huge", ('<inertia ixx="0" ', '<inertia ixx="1e30" '), ["ixx=1e+30", "at most"]),
    ("axis-zero", ('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>'),
     ["joint 'j1': axis '0 0 0' has no direction", "non-zero"]),
    ("axis-nan", ('<axis xyz="0 1 0"/>', '<axis xyz="0 nan 0"/>'), ["axis xyz='0 nan 0'"]),
    ("axis-two", ('<axis xyz="0 1 0"/>', '<axis xyz="0 1"/>'), ["3 finite numbers"]),
    ("origin-inf", ('<origin xyz="0 0 -0.2"/>', '<origin xyz="0 0 inf"/>'),
     ["joint 'j1': origin xyz='0 0 inf'"]),
    ("limit-nan", ('lower="-1"', 'lower="nan"'), ["joint 'j1': limit lower='nan'"]),
]  # fmt: skip


@pytest.mark.parametrize(
    "edit, words", [c[1:] for c in BAD_NUMBERS], ids=[c[0] for c in BAD_NUMBERS]
)
def test_a_urdf_number_that_is_not_physical_is_refused(tmp_path, capsys, edit, words):
    """A NaN mass was reported as an 8 kg robot, -1 and 1e300 kg 'fixed' with a note, a zero
    axis accepted: each is an input error, one line naming the link or joint."""
    text = (HERE / "pitfall_point_mass.urdf").read_text()
    assert edit[0] in text
    urdf = tmp_path / "bad.urdf"
    urdf.write_text(text.replace(edit[0], edit[1], 1))
    refused(tmp_path, capsys, robot_file(tmp_path, urdf), *words)


def test_a_urdf_or_srdf_past_the_size_cap_is_refused_before_it_is_read(tmp_path, capsys):
    """A 2 GB sparse URDF exhausted memory: the size is checked first (no bytes read)."""
    from stance.model.urdf_fixes import MAX_XML_BYTES

    urdf = tmp_path / "huge.urdf"
    with urdf.open("wb") as fh:
        fh.truncate(2 << 30)  # sparse: no disk used
    refused(tmp_path, capsys, robot_file(tmp_path, urdf), "huge.urdf is 2048 MiB",
            f"at most {MAX_XML_BYTES >> 20} MiB")  # fmt: skip
    srdf = tmp_path / "huge.srdf"
    with srdf.open("wb") as fh:
        fh.truncate(2 << 30)
    extra = f'srdf = "{srdf}"\nreference = "half_sitting"\n'
    path = robot_file(tmp_path, HERE / "biped.urdf", extra, name="s.toml")
    with pytest.raises(DescriptionError, match="huge.srdf is 2048 MiB"):
        load_robot(path)


def test_a_urdf_with_too_many_joints_is_refused(tmp_path, capsys):
    from stance.model.urdf_fixes import MAX_MOVING_JOINTS

    n = MAX_MOVING_JOINTS + 1
    inertial = '<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
    links = "".join(f'<link name="l{i}">{inertial}</link>' for i in range(n + 1))
    joints = "".join(
        f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
        '<axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
        for i in range(n)
    )
    urdf = tmp_path / "chain.urdf"
    urdf.write_text(f'<robot name="chain">{links}{joints}</robot>')
    refused(tmp_path, capsys, robot_file(tmp_path, urdf), f"{n} moving joints",
            f"at most {MAX_MOVING_JOINTS}")  # fmt: skip


def test_two_feet_on_one_frame_are_refused(tmp_path, capsys):
    """Both feet on the same frame diverged at 0.064 s; now the robot file is refused."""
    text = (HERE / "biped.toml").read_text()
    frames = re.findall(r'^frame = "([^"]+)"', text, flags=re.M)
    assert len(set(frames)) == 2, frames
    toml = tmp_path / "biped.toml"
    toml.write_text(text.replace(f'frame = "{frames[1]}"', f'frame = "{frames[0]}"'))
    for f in ("biped.urdf", "biped.srdf"):
        (tmp_path / f).write_text((HERE / f).read_text())
    refused(tmp_path, capsys, toml, f"both on frame {frames[0]!r}", "a frame of its own")


def test_the_three_joint_leg_biped_simulates_and_checks_a_weight_shift(tmp_path, capsys):
    """The suite's own biped (3 joints a leg: no 6-D foot pose) gave a traceback in
    `simulate shift` (a singular touch-down impact) and `check shift` spent minutes in its
    way-out search (every infeasible sample ran the IK's whole budget). Now: a run, and a
    verdict with its way out (each trial stops at its first finding)."""
    biped = str(HERE / "biped.toml")
    argv = ["simulate", "shift", "--robot", biped, "--quiet", "--no-figures"]
    assert main([*argv, "--out", str(tmp_path / "run")]) in (0, 1)
    assert "Traceback" not in capsys.readouterr().err
    assert main(["check", "shift", "--robot", biped]) == 1
    out = capsys.readouterr().out
    assert "NOT feasible" in out and "way out:" in out


def test_a_trial_of_the_way_out_stops_at_its_first_finding(tmp_path):
    from stance.checks import check_scenario
    from stance.scenario import load_scenario

    s = load_scenario("shift").with_overrides(robot=str(HERE / "biped.toml"))
    full, first = check_scenario(s), check_scenario(s, first_only=True)
    assert not full.feasible and not first.feasible
    assert first.findings[0] == full.findings[0] and len(first.findings) <= len(full.findings)
    assert sum(map(len, first.extension.values())) < sum(map(len, full.extension.values()))
