"""stance view in headless Chromium (tests/headless.py): the offline page of the paper's run
draws the robot and moves it, plays, shows phase and ZMP margin, fetches nothing, stays
under 10 MB and opens in under 3 s; two runs side by side; a step's phases and footprints;
the live server starts, serves a headless client on 127.0.0.1, follows a re-written run
and stops cleanly."""

from __future__ import annotations

import re
import shutil
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import headless
from stance.cli import main
from stance.runlog import RunLog
from view_fixtures import STEP_LANDING, paper_run, step_run, urdf_with_visuals

MAX_BYTES = 10_000_000
READY = "window.stanceView && stanceView.ready"
PAPER_ROOT = "/meshcat/runs/paper-paper"


@pytest.fixture(scope="module")
def browser():
    reason = headless.available()
    if reason:
        pytest.skip(reason)
    with headless.Chromium(offline=True, allow=("127.0.0.1",)) as b:
        yield b


def write_page(path: Path, *runs: Path, layout: str = "overlay") -> Path:
    args = ["view", *map(str, runs), "--html", str(path), "--layout", layout]
    assert main(args) == 0
    return path


@pytest.fixture(scope="module")
def paper_page(tmp_path_factory) -> Path:
    return write_page(tmp_path_factory.mktemp("view") / "paper.html", paper_run())


@pytest.fixture(scope="module")
def paper_tab(browser, paper_page):
    """The paper's page, open and ready (paused at t = 0), and how long it took [s]."""
    tab = browser.open(paper_page.as_uri() + "#paused=1")
    tab.wait_for(READY)
    return tab


def differ(a, b, box=None) -> np.ndarray:
    """Pixels (bool mask) where two screenshots differ visibly, within ``box`` if given."""
    d = np.abs(np.asarray(a, dtype=int) - np.asarray(b, dtype=int)).sum(axis=2) > 40
    if box is not None:
        x0, y0, x1, y1 = box
        inside = np.zeros_like(d)
        inside[max(0, int(y0)) : int(y1) + 1, max(0, int(x0)) : int(x1) + 1] = True
        return d & inside
    return d


def rect(tab, run: int = 0) -> tuple[float, float, float, float]:
    r = tab.evaluate(f"stanceView.robotRect({run})")
    return r["x0"], r["y0"], r["x1"], r["y1"]


def shot_at(tab, t: float):
    tab.evaluate(f"stanceView.seek({t})")
    tab.evaluate("stanceView.rendered()")
    return tab.screenshot()


# ----------------------------------------------------------------------------- the page


def test_the_paper_page_is_small_and_reports_its_load_time(browser, paper_page, paper_tab):
    """The size is asserted; the time to open is measured by ``bench/bench_view.py`` against
    meshcat's bare viewer in the same run, not asserted here: a loaded machine stretches any
    duration (issue 22). The page reports it (navigation start to the first frame
    presented), after its player's marks, in order."""
    size = paper_page.stat().st_size
    times = [paper_tab.evaluate("stanceView.loadMs") / 1e3]
    tab = browser.open(paper_page.as_uri() + "#paused=1")
    tab.wait_for(READY)
    times.append(tab.evaluate("stanceView.loadMs") / 1e3)
    marks = tab.evaluate("stanceView.marks")
    tab.call("Page.close")
    order = [marks[k] for k in ("start", "player", "viewer", "scene", "posed", "ready")]
    assert order == sorted(order) and marks["ready"] / 1e3 == times[-1], marks
    print(f"\npaper page: {size / 1e6:.2f} MB, opened in {times} s")
    assert size < MAX_BYTES
    assert all(np.isfinite(t) and t > 0 for t in times), times


def test_the_robot_is_drawn_and_moves(paper_tab) -> None:
    tab = paper_tab
    tab.evaluate("stanceView.pause(); stanceView.isolate('robot')")
    try:
        start, end = shot_at(tab, 0.0), None
        box0 = rect(tab)
        end = shot_at(tab, 1.0)
        box1 = rect(tab)
        tab.evaluate(f"stanceView.setVisible('{PAPER_ROOT}/robot', false)")
        empty = shot_at(tab, 1.0)
    finally:
        tab.evaluate(
            f"stanceView.setVisible('{PAPER_ROOT}/robot', true); stanceView.isolate('all')"
        )
    area = (box1[2] - box1[0]) * (box1[3] - box1[1])
    drawn = differ(end, empty, box1).sum()
    assert drawn > 0.1 * area, f"the robot covers {drawn} of {area:.0f} pixels of its box"
    union = (
        min(box0[0], box1[0]),
        min(box0[1], box1[1]),
        max(box0[2], box1[2]),
        max(box0[3], box1[3]),
    )
    moved = differ(start, end, union).sum()
    assert moved > 0.02 * area, f"only {moved} pixels of the robot changed in 1 s"
    outside = differ(start, end).sum() - moved
    assert outside < 0.001 * start.size[0] * start.size[1], "pixels changed away from the robot"
    centre0, centre1 = (box0[0] + box0[2]) / 2, (box1[0] + box1[2]) / 2
    assert abs(centre1 - centre0) > 2, "its box moved on screen (the torso moves 5 cm)"


def test_time_phase_and_zmp_margin_are_shown(paper_tab) -> None:
    tab = paper_tab
    log = RunLog.load(paper_run() / "log.npz")
    tab.evaluate("stanceView.pause(); stanceView.seek(0.5)")
    tab.evaluate("stanceView.rendered()")
    text = tab.evaluate("document.getElementById('stance-legend').innerText")
    clock = tab.evaluate("document.getElementById('stance-clock').innerText")
    assert clock == "0.500 / 1.000 s"
    assert "phase 1/1: right + left" in text
    shown = float(re.search(r"ZMP margin ([+-][0-9.]+) mm", text).group(1))
    assert shown == pytest.approx(log["zmp_margin"][500] * 1e3, abs=0.051)


def test_play_pause_speed_and_slider(paper_tab) -> None:
    tab = paper_tab
    tab.evaluate("document.getElementById('stance-speed').value = '0.25';"
                 "document.getElementById('stance-speed').onchange()")  # fmt: skip
    for _ in range(3):  # a machine that stalls 3 s between two calls plays the 1 s run out
        tab.evaluate("stanceView.pause(); stanceView.seek(0)")
        # waits on the page's own clock, not on sleeps (issue 22): the playback time is the
        # sum of the frames' intervals times the speed, so at 0.25x it is at most a quarter
        # of the page time since the click, however few frames a loaded machine renders
        clicked = tab.evaluate("document.getElementById('stance-play').click(); performance.now()")
        tab.wait_for("stanceView.state().t >= 0.1", timeout=60)
        s, now = tab.evaluate("[stanceView.state(), performance.now()]")
        assert s["speed"] == 0.25
        assert s["t"] <= 0.25 * (now - clicked) / 1000 + 1e-9, (s["t"], now - clicked)
        # the state before and after the pause click in one script: no frame between them
        before, t_paused = tab.evaluate(
            "(() => { const a = stanceView.state();"
            " document.getElementById('stance-play').click(); return [a, stanceView.state().t] })()"
        )
        if before["playing"] and before["t"] < 1.0:
            break
    else:
        pytest.fail("the playback had reached its end before each of three pause clicks")
    assert t_paused == before["t"]
    for _ in range(5):  # ten frames rendered while paused: the clock stands still
        tab.evaluate("stanceView.rendered()")
    assert tab.evaluate("stanceView.state()") == {**s, "t": t_paused, "playing": False}
    tab.evaluate("const s = document.getElementById('stance-time'); s.value = '750'; s.oninput()")
    assert tab.evaluate("stanceView.state().t") == pytest.approx(0.75)
    tab.evaluate("stanceView.play()")  # from 0.75 at 1x: ends at 1 s and stops there
    tab.wait_for("!stanceView.state().playing", timeout=60)
    assert tab.evaluate("stanceView.state().t") == pytest.approx(1.0)


def test_the_page_loads_nothing_from_the_network(browser, paper_page, paper_tab) -> None:
    """Every request the page made (after loading and playing) is the page itself or a
    data: URL; and the check sees a request when there is one (a page with an image from
    the network)."""
    own = paper_page.as_uri()
    urls = paper_tab.requests()
    assert urls and urls[0].startswith(own)
    assert [u for u in urls if not (u.startswith(own) or u.startswith("data:"))] == []
    html = paper_page.read_text()
    assert not re.search(r"<link\b|<(?:script|img|iframe)\b[^>]*\ssrc=", html)
    leaky = paper_page.with_name("leaky.html")
    leaky.write_text(html.replace("<body>", '<body><img src="http://example.invalid/x.png">', 1))
    tab = browser.open(leaky.as_uri())
    tab.wait_for(READY)
    assert "http://example.invalid/x.png" in tab.requests()
    tab.call("Page.close")


def test_two_runs_side_by_side(browser, tmp_path: Path) -> None:
    twin = tmp_path / "paper-mujoco"  # the same run twice: the layout alone separates them
    shutil.copytree(paper_run(), twin)
    page = write_page(tmp_path / "two.html", paper_run(), twin, layout="side")
    tab = browser.open(page.as_uri() + "#paused=1&t=0.5")
    tab.wait_for(READY)
    tab.evaluate("stanceView.isolate('robot')")
    a, b = rect(tab, 0), rect(tab, 1)
    assert a[2] < b[0], f"run 0 {a} left of run 1 {b}"
    full = shot_at(tab, 0.5)
    for i, box in enumerate((a, b)):
        tab.evaluate(
            f"stanceView.setVisible('/meshcat/runs/{['paper-paper', 'paper-mujoco'][i]}/robot', false)"
        )
        gone = shot_at(tab, 0.5)
        tab.evaluate(
            f"stanceView.setVisible('/meshcat/runs/{['paper-paper', 'paper-mujoco'][i]}/robot', true)"
        )
        d = differ(full, gone)
        other = (b, a)[i]
        assert differ(full, gone, box).sum() > 500 and differ(full, gone, other).sum() == 0
        assert d.sum() == differ(full, gone, box).sum()
    colours = [
        np.asarray(full, dtype=int)[int(box[1]) : int(box[3]), int(box[0]) : int(box[2])].reshape(
            -1, 3
        )
        for box in (a, b)
    ]
    blueish = [np.mean(c[:, 2] > c[:, 0] + 40) for c in colours]
    assert blueish[0] > 0.05 and blueish[1] < 0.01, "a colour per run (blue, then orange)"
    tab.call("Page.close")


def test_a_steps_phases_footprints_and_forces(browser, tmp_path: Path) -> None:
    page = write_page(tmp_path / "step.html", step_run())
    tab = browser.open(page.as_uri() + "#paused=1")
    tab.wait_for(READY)
    root = "/meshcat/runs/step"

    def visible(path: str) -> bool:
        parts = [p for p in (root + "/" + path).split("/") if p]
        return tab.evaluate(f"viewer.scene_tree.find({parts!r}).object.visible")

    def at(t: float) -> str:
        tab.evaluate(f"stanceView.seek({t})")
        tab.evaluate("stanceView.rendered()")
        return tab.evaluate("document.getElementById('stance-legend').innerText")

    assert "phase 2/3: right" in at(0.3)
    assert [visible(f"support/{i}") for i in range(3)] == [False, True, False]
    assert [visible(f"footprints/{j}") for j in range(3)] == [True, True, False]
    assert visible("forces/right/shaft") and not visible("forces/left/shaft")
    assert "phase 3/3: right + left" in at(STEP_LANDING + 0.1)
    assert [visible(f"support/{i}") for i in range(3)] == [False, False, True]
    assert [visible(f"footprints/{j}") for j in range(3)] == [True, True, True]
    assert visible("forces/left/shaft")
    tab.call("Page.close")


def test_a_urdf_mesh_is_drawn_by_meshcats_loader(browser, tmp_path: Path) -> None:
    """The mesh path end to end: a URDF's STL on the right foot, through Pinocchio's
    geometry model and meshcat's loader, is a mesh of its 4 triangles in the page."""
    from stance.model.build import RobotModel
    from stance.view.frames import run_frames
    from stance.view.page import page_html
    from stance.view.scene import RunScene
    from stance.view.solids import link_radius, visual_model
    from stance.view.tracks import scene_payload

    robot = RobotModel.load()
    gm = visual_model(robot, urdf_with_visuals(tmp_path, robot))
    log = RunLog.load(paper_run() / "log.npz")
    frames = run_frames(log, robot.model, gm, 20.0)
    scene = RunScene("urdf", "urdf", frames, robot.model, gm, link_radius(robot))
    payload, notes = scene_payload([scene])
    page = tmp_path / "urdf.html"
    page.write_text(page_html(payload, "urdf"))
    tab = browser.open(page.as_uri() + "#paused=1")
    tab.wait_for(READY)
    mesh = next(go.name for go in gm.geometryObjects if go.meshPath.endswith(".stl"))
    parts = ["meshcat", "runs", "urdf", "robot", "r_ankle_roll", mesh, "<object>"]
    count = tab.evaluate(
        f"viewer.scene_tree.find({parts!r}).object.geometry.attributes.position.count"
    )
    assert count == 12, "4 triangles, 3 vertices each"
    assert tab.console_errors() == []
    tab.call("Page.close")


# ----------------------------------------------------------------------------- the server


def test_the_live_server_serves_follows_and_stops(browser, tmp_path: Path) -> None:
    run = tmp_path / "paper-paper"
    shutil.copytree(paper_run(), run)
    cmd = [sys.executable, "-m", "stance.cli", "view", str(run), "--port", "0", "--no-browser"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()  # "stance view: serving 1 run(s) at http://... (Ctrl-C ...)"
        m = re.search(r"at (http://127\.0\.0\.1:(\d+)/) ", line)
        assert m, (
            f"no address in {line!r} (stderr: {proc.stderr.read() if proc.poll() is not None else ''})"
        )
        url, port = m.group(1), int(m.group(2))
        tab = browser.open(url + "#paused=1")
        tab.wait_for(READY)
        assert tab.evaluate("stanceView.runs") == ["paper-paper"]
        first = tab.evaluate("stanceView.version")
        x0 = rect(tab)
        # the run is written again (the torso 0.1 m further in x): the page follows
        log = RunLog.load(run / "log.npz")
        log.arrays["q"][:, 0] += 0.1
        log.save(run / "log.npz")
        tab.wait_for(f"{READY} && stanceView.version && stanceView.version !== {first!r}", 20)
        assert rect(tab) != x0
        urls = tab.requests()
        assert [u for u in urls if not (u.startswith(url) or u.startswith("data:"))] == []
        assert any(u.startswith(url + "version") for u in urls)
        tab.call("Page.close")
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            out, err = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
    assert proc.returncode == 0, err
    assert "stance view: stopped" in err and "Traceback" not in err
    with socket.socket() as s:
        assert s.connect_ex(("127.0.0.1", port)) != 0, "the port is closed"
