"""stance view without a browser: the solids, the sampled frames, the scene and the page's
data, cross-checked against Pinocchio and the run's own log; the command line's errors."""

from __future__ import annotations

import base64
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from stance.cli import main
from stance.model.build import RobotModel
from stance.runlog import RunLog
from stance.view import frames as fr
from stance.view.page import GENERATED
from stance.view.runs import build_page, load_scenes
from stance.view.solids import link_radius, simple_solids, visual_model
from stance.view.tracks import decode_positions, quantise_positions
from stance.zmp import sole_corners_world
from view_fixtures import STEP_FORWARD, STEP_LANDING, paper_run, step_run, urdf_with_visuals


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.load()


def random_q(robot: RobotModel, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = pin.randomConfiguration(robot.model, -np.ones(robot.nq), np.ones(robot.nq))
    q[7:] = rng.uniform(robot.lower, robot.upper)
    return q


def payload_of(html: str) -> dict:
    m = re.search(r'<script id="stance-scene" type="application/json">(.*?)</script>', html, re.S)
    assert m, "the page embeds its scene"
    return json.loads(m.group(1))


# ----------------------------------------------------------------------------- solids


def test_link_radius_is_three_percent_of_the_bioloids_height(robot: RobotModel) -> None:
    # Table I by hand: shoulders at z = +0.0465; the sole 0.04 + 0.029 + 2 x 0.0755 below
    # the hip plus 0.033 below the ankle: z = -0.253, so the robot is 0.2995 m tall at q = 0
    assert link_radius(robot) == pytest.approx(0.03 * (0.0465 + 0.253), abs=1e-12)


def test_bones_end_on_the_child_joints(robot: RobotModel) -> None:
    """Each capsule from a joint to a child runs exactly from one joint origin to the other
    (Pinocchio's forward kinematics at a random posture)."""
    gm = simple_solids(robot)
    q = random_q(robot)
    data, gdata = robot.model.createData(), pin.GeometryData(gm)
    pin.updateGeometryPlacements(robot.model, data, gm, gdata, q)
    checked = 0
    for g, go in enumerate(gm.geometryObjects):
        if "_to_" not in go.name:
            continue
        parent, child = go.name.split("_to_")
        parent = "root" if parent == robot.description.base else parent
        M = gdata.oMg[g]
        half = go.geometry.halfLength
        ends = [M.act(np.array([0.0, 0.0, s * half])) for s in (-1, 1)]
        a = data.oMi[robot.model.getJointId(parent)].translation
        b = data.oMi[robot.model.getJointId(child)].translation
        np.testing.assert_allclose(ends, [a, b], atol=1e-12)
        checked += 1
    assert checked >= 14  # legs, arms, hips and shoulders


def test_soles_are_the_robot_files_sole_rectangles(robot: RobotModel) -> None:
    """The sole plates' bottom corners are the soles stance.zmp uses, at a random posture."""
    gm = simple_solids(robot)
    q = random_q(robot, seed=7)
    data, gdata = robot.model.createData(), pin.GeometryData(gm)
    pin.updateGeometryPlacements(robot.model, data, gm, gdata, q)
    expected = sole_corners_world(robot, q)
    for foot in robot.description.feet:
        g = gm.getGeometryId(f"{foot.name}_sole")
        hx, hy, hz = gm.geometryObjects[g].geometry.halfSide
        M = gdata.oMg[g]
        corners = [
            M.act(np.array([sx * hx, sy * hy, -hz]))
            for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))
        ]
        np.testing.assert_allclose(corners, expected[foot.name], atol=1e-12)
        assert 2 * hz == pytest.approx(foot.sole_thickness)


def test_a_urdfs_meshes_take_the_mesh_path(tmp_path: Path, robot: RobotModel) -> None:
    """A URDF with visuals: its mesh (meshcat's STL loader, scale on the node) and its box
    replace the simple solids."""
    from stance.view.scene import RunScene, build_commands

    gm = visual_model(robot, urdf_with_visuals(tmp_path, robot))
    assert gm.ngeoms == 2
    mesh = next(go for go in gm.geometryObjects if go.meshPath.endswith("plate.stl"))
    np.testing.assert_allclose(mesh.meshScale, [0.05, 0.03, 0.01])
    log = RunLog.load(paper_run() / "log.npz")
    frames = fr.run_frames(log, robot.model, gm, 10.0)
    scene = RunScene("r", "r", frames, robot.model, gm, link_radius(robot))
    commands, notes = build_commands([scene], (np.zeros(3) - 0.2, np.zeros(3) + 0.2))
    assert notes == []
    meshes = [
        c for c in commands
        if c["type"] == "set_object"
        and any(g.get("type") == "_meshfile" for g in c["object"]["geometries"])
    ]  # fmt: skip
    assert len(meshes) == 1 and meshes[0]["object"]["geometries"][0]["format"] == "stl"
    path = meshes[0]["path"]
    assert path == f"/meshcat/runs/r/robot/r_ankle_roll/{mesh.name}"  # on its body
    placed = [c for c in commands if c["type"] == "set_transform" and c["path"] == path]
    T = np.array(placed[0]["matrix"]).reshape(4, 4).T  # meshcat: column-major
    np.testing.assert_allclose(np.diag(T)[:3], [0.05, 0.03, 0.01])  # the mesh's scale
    np.testing.assert_allclose(T[:3, 3], [0.0, 0.0, -0.03])  # its origin in the URDF


def test_a_missing_mesh_is_one_line(tmp_path: Path, robot: RobotModel) -> None:
    from stance.errors import StanceError

    path = urdf_with_visuals(tmp_path, robot, mesh="gone.stl")
    with pytest.raises(StanceError) as exc:
        visual_model(robot, path)
    assert "\n" not in str(exc.value) and str(path) in str(exc.value)


# ----------------------------------------------------------------------------- frames


def test_rows_are_sampled_at_the_rate() -> None:
    t = np.arange(1001) * 1e-3  # the paper's run
    rows = fr.sample_rows(t, 100.0)
    np.testing.assert_array_equal(rows, np.arange(0, 1001, 10))
    assert fr.play_rate(t, 5000.0) == pytest.approx(1000.0)  # never above the log's rate
    long = np.arange(200_001) * 1e-3  # 200 s
    assert fr.play_rate(long, 100.0) * 200.0 == pytest.approx(fr.MAX_FRAMES - 1)
    assert fr.play_rate(long, 100.0, 1500) * 200.0 == pytest.approx(1499)  # 8 runs a page
    odd = fr.sample_rows(np.array([0.0, 0.004, 0.013, 0.02]), 100.0)
    np.testing.assert_array_equal(odd, [0, 2, 3])  # nearest rows to 0, 0.01, 0.02


def test_frames_follow_the_log(robot: RobotModel) -> None:
    """Sampled frames are the log's rows; the ZMP is the f_z-weighted mean of the feet's
    centres of pressure (an independent path through the same wrenches)."""
    log = RunLog.load(paper_run() / "log.npz")
    gm = simple_solids(robot)
    f = fr.run_frames(log, robot.model, gm)
    assert len(f.t) == 101 and f.rate == 100.0 and len(f.bodies) == 19
    np.testing.assert_allclose(f.t, log["t"][::10])
    np.testing.assert_allclose(f.com, log["com"][::10])
    fz = f.force[:, :, 2]
    mean = (f.cop * fz[..., None]).sum(axis=1) / fz.sum(axis=1)[:, None]
    np.testing.assert_allclose(mean, log["zmp"][::10], atol=1e-9)
    # each solid rides on its body: body pose x fixed placement is Pinocchio's own
    # updateGeometryPlacements, and the sole plates sit on the logged sole corners
    data, gdata = robot.model.createData(), pin.GeometryData(gm)
    for k in (0, 50, 100):
        pin.updateGeometryPlacements(robot.model, data, gm, gdata, log["q"][10 * k])
        for g, go in enumerate(gm.geometryObjects):
            b = f.bodies.index(robot.model.names[go.parentJoint])
            x, y, z, w = f.quat[k, b]
            body = pin.SE3(pin.Quaternion(w, x, y, z).toRotationMatrix(), f.pos[k, b])
            M = body * go.placement
            np.testing.assert_allclose(M.homogeneous, gdata.oMg[g].homogeneous, atol=1e-12)
            if go.name.endswith("_sole"):
                bottom = M.act(np.array([0.0, 0.0, -go.geometry.halfSide[2]]))
                foot = ["right", "left"].index(go.name[: -len("_sole")])
                want = log["sole_corners"][10 * k, foot].mean(axis=0)
                np.testing.assert_allclose(bottom, want, atol=1e-12)
    dots = (f.quat[1:] * f.quat[:-1]).sum(axis=2)
    assert np.all(dots > 0.9)  # neighbours in the same hemisphere, close


def test_positions_survive_quantisation(robot: RobotModel) -> None:
    log = RunLog.load(paper_run() / "log.npz")
    f = fr.run_frames(log, robot.model, simple_solids(robot))
    enc = quantise_positions(f.pos)
    assert enc["step"] == pytest.approx(1e-4)
    err = np.abs(decode_positions(enc, f.pos.shape) - f.pos).max()
    assert err <= 0.5e-4 + 1e-12


def test_a_step_has_three_phases_and_three_footprints(robot: RobotModel) -> None:
    log = RunLog.load(step_run() / "log.npz")
    f = fr.run_frames(log, robot.model, simple_solids(robot))
    assert [p.contacts for p in f.phases] == [("right", "left"), ("right",), ("right", "left")]
    assert [(p.foot, round(p.t, 3)) for p in f.footprints] == [
        ("right", 0.0), ("left", 0.0), ("left", STEP_LANDING)
    ]  # fmt: skip
    left = [p.corners for p in f.footprints if p.foot == "left"]
    moved = left[1].mean(axis=0) - left[0].mean(axis=0)
    assert moved[0] == pytest.approx(STEP_FORWARD, abs=1e-3) and abs(moved[1]) < 1e-3
    assert all(np.all(p.corners[:, 2] == log.meta["floor_z"]) for p in f.footprints)
    single = f.phases[1].polygon  # the right sole alone
    assert len(single) == 4
    # while the left foot is up, it carries nothing and shows no arrow
    up = (f.t > 0.25) & (f.t < 0.4)
    assert np.all(np.isnan(f.cop[up, 1])) and np.all(np.isfinite(f.cop[up, 0]))


def test_an_undefined_zmp_holds_the_last_defined_point() -> None:
    from stance.view.scene import _filled

    nan = np.nan
    path = _filled(np.array([[nan, nan], [1.0, 2.0], [nan, nan], [3.0, 4.0]]), -0.25)
    np.testing.assert_array_equal(path[:, :2], [[1, 2], [1, 2], [1, 2], [3, 4]])
    assert np.all(path[:, 2] == -0.25)
    assert np.all(_filled(np.full((3, 2), nan), 0.0) == 0.0)


def test_phases_without_polygons_get_the_soles_hull(robot: RobotModel) -> None:
    log = RunLog.load(step_run() / "log.npz")
    expected = [p["support_polygon"] for p in log.meta["phases"]]
    for p in log.meta["phases"]:
        del p["support_polygon"]
    phases = fr.read_phases(log, log["contact_active"])
    for got, want in zip(phases, expected, strict=True):
        np.testing.assert_allclose(got.polygon, want, atol=1e-9)


# ----------------------------------------------------------------------------- page


def test_the_page_is_deterministic_and_self_describing() -> None:
    a = build_page([paper_run()]).html
    b = build_page([paper_run()]).html
    assert a == b, "same run, same page, byte for byte"
    assert a.startswith("<!DOCTYPE html>\n" + GENERATED.decode())
    p = payload_of(a)
    run = p["runs"][0]
    assert run["frames"] == 101 and run["feet"] == ["right", "left"]
    assert p["duration"] == pytest.approx(1.0)
    kinds = [umsgpack.unpackb(base64.b64decode(c))["type"] for c in p["commands"]]
    assert kinds.count("set_object") > 40


def test_two_runs_get_their_own_colours_keys_and_offsets(tmp_path: Path) -> None:
    twin = tmp_path / "paper-paper"
    shutil.copytree(paper_run(), twin)
    scenes = load_scenes([paper_run(), twin])
    assert [s.key for s in scenes] == ["paper-paper", "paper-paper-2"]
    assert scenes[0].color != scenes[1].color
    p = payload_of(build_page([paper_run(), twin], layout="side").html)
    assert p["layout"] == "side"
    dy = p["runs"][1]["offset"][1] - p["runs"][0]["offset"][1]
    width = np.ptp(scenes[0].frames.pos[..., 1])
    assert dy > width  # side by side, not overlapping


# ----------------------------------------------------------------------------- command line


def test_html_writes_replaces_its_own_and_refuses_others(tmp_path: Path, capsys) -> None:
    page = tmp_path / "paper.html"
    assert main(["view", str(paper_run()), "--html", str(page)]) == 0
    assert "self-contained" in capsys.readouterr().out
    first = page.read_bytes()
    assert main(["view", str(paper_run()), "--html", str(page)]) == 0  # its own: replaced
    assert page.read_bytes() == first
    foreign = tmp_path / "notes.html"
    foreign.write_text("mine")
    assert main(["view", str(paper_run()), "--html", str(foreign)]) == 2
    assert foreign.read_text() == "mine"
    assert "--overwrite" in capsys.readouterr().err
    # issue 23: a user's page that quotes stance's mark further down is still the user's
    quoting = tmp_path / "about.html"
    text = "<!DOCTYPE html>\n<html>\n" + "<p>notes</p>\n" * 27 + GENERATED.decode() + " -->\n"
    quoting.write_text(text)
    assert main(["view", str(paper_run()), "--html", str(quoting)]) == 2
    assert quoting.read_text() == text and "--overwrite" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args, says",
    [
        (["/no/such/run"], "no such run directory"),
        (["{run}", "--robot", "/no/robot.toml"], "is not a file"),
        (["{run}", "--robot", "{other}"], "not those of robot file"),
        (["{run}", "--rate", "0"], "valid: 1 to 1000"),
        (["{run}", "--port", "70000"], "valid: 0 (any free port) to 65535"),
        (["{run}", "--port", "1", "--html", "x.html"], "not allowed with argument"),
        (["{run}"] * 9, "at most 8"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(args, says, tmp_path: Path, capsys) -> None:
    other = tmp_path / "other.toml"  # a robot whose joints are not the run's
    from stance.model.description import default_robot_path

    other.write_text(re.sub(r"_knee\b", "_shin", default_robot_path().read_text()))
    args = [a.format(run=paper_run(), other=other) for a in args]
    out = tmp_path / "page.html"
    if "--html" not in args and "--port" not in args:
        args += ["--html", str(out)]
    try:
        rc = main(["view", *args])
    except SystemExit as exc:  # the parser's own errors
        rc = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert says in err[-1] and "Traceback" not in "\n".join(err)
    assert not out.exists()


def test_a_log_without_states_is_one_line_naming_it(tmp_path: Path, capsys) -> None:
    run = tmp_path / "broken"
    shutil.copytree(paper_run(), run)
    log = RunLog.load(run / "log.npz")
    del log.arrays["q"]
    log.save(run / "log.npz")
    assert main(["view", str(run), "--html", str(tmp_path / "p.html")]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert f"{run / 'log.npz'}: no array 'q'" in err
    assert not (tmp_path / "p.html").exists()


def test_overwrite_without_html_is_refused(capsys) -> None:
    assert main(["view", str(paper_run()), "--overwrite", "--no-browser"]) == 2
    assert "valid only with --html" in capsys.readouterr().err


def test_simulate_prints_the_view_command(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    main(["simulate", "--duration", "0.01", "--no-figures", "--quiet", "--out", str(out)])
    lines = capsys.readouterr().out.splitlines()
    assert f"  see it in 3-D: stance view {out}" in lines


def test_a_urdf_robot_file_gets_its_meshes_and_its_solids_from_the_model() -> None:
    """TALOS (example-robot-data): the viewer draws the URDF's own meshes (found under the
    package folder above the URDF), and the simple solids, read from the pin.Model, put a
    bone from every joint to each child at any posture (forward kinematics)."""
    talos = RobotModel.load(Path(__file__).parents[1] / "src/stance/robots/talos.toml")
    gm = visual_model(talos)
    assert gm.ngeoms > 20
    assert any(str(go.meshPath).lower().endswith(".stl") for go in gm.geometryObjects)
    solids = simple_solids(talos)
    q = pin.neutral(talos.model)
    q[7:] = np.random.default_rng(1).uniform(talos.lower, talos.upper)
    data, gdata = talos.model.createData(), pin.GeometryData(solids)
    pin.updateGeometryPlacements(talos.model, data, solids, gdata, q)
    bones = 0
    for g, go in enumerate(solids.geometryObjects):
        if "_to_" in go.name:
            parent, child = go.name.split("_to_")
            half = go.geometry.halfLength
            ends = [gdata.oMg[g].act(np.array([0.0, 0.0, s * half])) for s in (-1, 1)]
            want = [data.oMi[talos.model.getJointId(n)].translation for n in (parent, child)]
            np.testing.assert_allclose(ends, want, atol=1e-12)
            bones += 1
    offsets = [talos.model.jointPlacements[j].translation for j in range(2, talos.model.njoints)]
    assert bones == sum(np.linalg.norm(d) > 1e-6 for d in offsets) > 10  # not at the parent's
    assert {f"{f}_sole" for f in talos.feet} <= {go.name for go in solids.geometryObjects}
