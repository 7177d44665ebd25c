"""Run folders -> the viewer's scene: each run's robot, visual geometry and frames.

A run folder is what ``stance simulate`` writes (``summary.json`` and ``log.npz``, read by
:func:`stance.report.run_folder.load_run`, which checks them). Its robot is the robot file named in the log
(``meta["robot_file"]``), or ``--robot FILE`` for a run whose file moved or an old log that
does not name it; the model must fit the log (same coordinates, same joint names), or the
run is refused with one line saying so. Runs of one robot file share one model.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pinocchio as pin

from stance.errors import StanceError
from stance.model.build import RobotModel
from stance.report.run_folder import load_run
from stance.view.frames import DEFAULT_RATE, MAX_FRAMES, PAGE_FRAMES, run_frames
from stance.view.scene import RUN_COLORS, RunScene
from stance.view.solids import link_radius, visual_model
from stance.view.tracks import scene_payload

MAX_RUNS = len(RUN_COLORS)


@dataclass(frozen=True)
class Page:
    """A built page and what the builder has to say about it."""

    html: str
    notes: list[str]
    rates: list[float]  # [Hz] the rate each run is played at


def robot_for(run_dir: Path, meta: dict, robot_file: str | None) -> tuple[RobotModel, Path]:
    """The run's robot model and the file it came from (see the module docstring)."""
    named = robot_file or meta.get("robot_file")
    if not named:
        raise StanceError(
            f"{run_dir / 'log.npz'}: the log does not name its robot file (a run from "
            "before the viewer); valid: --robot FILE, the robot file the run used"
        )
    path = Path(named)
    if not path.is_file():
        how = "--robot" if robot_file else "the log's robot_file"
        raise StanceError(
            f"{run_dir}: {how} {path} is not a file; valid: --robot FILE, the robot file "
            "the run used"
        )
    robot = RobotModel.load(path)
    names = meta.get("joint_names")
    if names is not None and list(names) != robot.joint_names:
        raise StanceError(
            f"{run_dir}: the log's joints ({len(names)}) are not those of robot file {path} "
            f"({robot.n_joints}); valid: --robot FILE, the robot file the run used"
        )
    return robot, path


def unique_keys(dirs: list[Path]) -> list[str]:
    """Node names for the runs: folder names, made unique with ``-2``, ``-3``, ..."""
    out: list[str] = []
    for d in dirs:
        base = "".join(c if c.isalnum() or c in "-_." else "_" for c in (d.resolve().name or "run"))
        key, n = base, 2
        while key in out:
            key, n = f"{base}-{n}", n + 1
        out.append(key)
    return out


def load_scenes(
    run_dirs: list[str | Path], robot_file: str | None = None, rate: float = DEFAULT_RATE
) -> list[RunScene]:
    """Every run folder as a :class:`RunScene`, in order, each with its colour, sampled at
    ``rate`` [Hz] within the page's frame budget (:mod:`stance.view.frames`)."""
    if not run_dirs:
        raise StanceError("stance view: no run folder given; valid: one or more RUN_DIR")
    if len(run_dirs) > MAX_RUNS:
        raise StanceError(
            f"stance view: {len(run_dirs)} runs; valid: at most {MAX_RUNS} (one colour each)"
        )
    dirs = [Path(d) for d in run_dirs]
    models: dict[Path, tuple[RobotModel, pin.GeometryModel]] = {}
    scenes = []
    for i, (d, key) in enumerate(zip(dirs, unique_keys(dirs), strict=True)):
        run = load_run(d)
        robot, path = robot_for(d, run.log.meta, robot_file)
        if path.resolve() not in models:
            models[path.resolve()] = (robot, visual_model(robot, path))
        robot, gm = models[path.resolve()]
        budget = min(MAX_FRAMES, PAGE_FRAMES // len(dirs))
        try:
            frames = run_frames(run.log, robot.model, gm, rate, budget)
        except StanceError as exc:
            raise StanceError(f"{d / 'log.npz'}: {exc}") from None
        scenes.append(
            RunScene(
                key=key,
                label=d.name or str(d),
                frames=frames,
                model=robot.model,
                geometry=gm,
                radius=link_radius(robot),
                color=RUN_COLORS[i],
            )
        )
    return scenes


def build_page(
    run_dirs: list[str | Path],
    robot_file: str | None = None,
    rate: float = DEFAULT_RATE,
    layout: str = "overlay",
    live: dict | None = None,
) -> Page:
    """The page of the runs (:func:`stance.view.page.page_html`); ``live``: the server's
    ``{"version": ...}`` for a page it serves."""
    from stance.view.page import page_html

    scenes = load_scenes(run_dirs, robot_file, rate)
    payload, notes = scene_payload(scenes, layout, live)
    title = "stance view: " + ", ".join(s.label for s in scenes)
    source = ", ".join(str(Path(d)) for d in run_dirs)
    return Page(page_html(payload, title, source), notes, [s.frames.rate for s in scenes])
