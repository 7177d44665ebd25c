"""``stance compare RUN_DIR PLAY_LOG.csv``: a motion played on the robot beside its simulation.

``RUN_DIR`` is a folder written by ``stance simulate`` (``log.npz``: the goals the
servos track ``servo_goal``, which is what ``joint_trajectory.csv`` holds (``joint_ref``
in logs older than it), and the simulated joints ``q``); ``PLAY_LOG.csv`` is the log of ``stance robot play``
with its ``.json`` summary beside it (the servo map that turns ticks into
radians, the rate, the speed scale, the timing). Only the ``play`` rows count.

Per joint [rad], RMS and max over the play:

* ``robot``: present position read back minus the goal sent in the same cycle
  (how the servo follows; a servo lags its goal by about a cycle, so this is
  mostly speed x period);
* ``sim``: the simulated joint minus its reference at the same file time
  (``--actuation servo`` runs model the servo, torque runs the ideal joint);
* ``robot-sim``: the present position minus the simulated joint;
* ``goal-ref``: the goal sent minus the reference at the row's own time (the
  resampling and the rounding to ticks).

Errors against the simulation use the time each row was really sent.

Timing: rows, asked and achieved rate, lateness of the rows (p50/p99/max), the
played duration beside the simulated one divided by the speed scale, and the
robot's lag behind its goals: the delay in 0..``MAX_LAG`` that minimises the
RMS of present(t) - goal(t - delay) over every joint, on a 1 ms grid.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from stance.errors import StanceError
from stance.report.run_folder import load_log

MAX_LAG = 0.2  # [s]


def is_play_log(path: str | Path) -> bool:
    """A file with a stance robot play summary beside it."""
    p = Path(path)
    return p.is_file() and p.with_suffix(".json").is_file()


def split_played(paths: list[str]) -> tuple[list[str], list[str]]:
    """(run folders, play logs) of ``stance compare``'s arguments."""
    played = [p for p in paths if is_play_log(p)]
    return [p for p in paths if p not in played], played


def load_play(path: str | Path) -> dict[str, Any]:
    """The play rows of a play log: time [s], goal and present [rad] per joint, the summary."""
    p = Path(path)
    try:
        summary = json.loads(p.with_suffix(".json").read_text())
        servos = summary["servos"]
        with p.open(newline="") as fh:
            rows = [r for r in csv.DictReader(fh) if r.get("phase") == "play"]
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
        raise StanceError(f"{p}: not a stance robot play log with its .json ({exc})") from None
    if not rows:
        raise StanceError(f"{p}: no play rows (the play stopped before its motion started)")
    joints = [s["joint"] for s in servos]
    t = np.array([float(r["t"]) for r in rows])
    row_index = np.array([int(r["row"]) for r in rows])
    goal = np.full((len(rows), len(joints)), np.nan)
    present = np.full_like(goal, np.nan)
    for j, s in enumerate(servos):
        res = float(s.get("resolution", math.radians(300.0 / 1023.0)))
        for k, r in enumerate(rows):
            for arr, key in ((goal, "goal_"), (present, "present_")):
                v = r.get(key + s["joint"], "")
                if v:
                    arr[k, j] = s["sign"] * (int(v) - s["zero"]) * res
    return {
        "t": t,
        "row": row_index,
        "joints": joints,
        "goal": goal,
        "present": present,
        "summary": summary,
    }


def _rms_max(e: np.ndarray) -> tuple[float, float]:
    e = e[np.isfinite(e)]
    return (float(np.sqrt(np.mean(e**2))), float(np.max(np.abs(e)))) if e.size else (math.nan,) * 2


def robot_lag(t: np.ndarray, goal: np.ndarray, present: np.ndarray) -> float:
    """The delay [s] that best aligns present(t) with goal(t - delay) (1 ms grid)."""
    best, lag = math.inf, 0.0
    for d in np.arange(0.0, MAX_LAG + 1e-9, 1e-3):
        shifted = np.column_stack([np.interp(t - d, t, goal[:, j]) for j in range(goal.shape[1])])
        err = present - shifted
        err = err[np.isfinite(err)]
        rms = float(np.sqrt(np.mean(err**2))) if err.size else math.inf
        if rms < best - 1e-15:
            best, lag = rms, float(d)
    return lag


def compare_played(run_dir: str | Path, play_path: str | Path) -> dict[str, Any]:
    """The comparison as a JSON-able dict (see the module docstring)."""
    d = Path(run_dir)
    log = load_log(d / "log.npz")
    play = load_play(play_path)
    s = play["summary"]
    scale = float(s.get("speed_scale", 1.0))
    names = list(log.meta.get("joint_names", []))
    missing = [j for j in play["joints"] if j not in names]
    if missing:
        raise StanceError(f"{play_path}: joints {', '.join(missing)} are not in the run {d}")
    idx = [names.index(j) for j in play["joints"]]
    t_sim = np.asarray(log["t"], dtype=float)
    t_file = play["t"] * scale  # [s] file time when each row was sent (row 0 at t = 0)
    nominal = play["row"] / float(s["rate"]) * scale  # [s] file time each row stands for
    jref = np.asarray(log["servo_goal" if "servo_goal" in log.arrays else "joint_ref"], dtype=float)
    ref = np.column_stack([np.interp(t_file, t_sim, jref[:, i]) for i in idx])
    ref_row = np.column_stack([np.interp(nominal, t_sim, jref[:, i]) for i in idx])
    q_sim = np.asarray(log["q"], dtype=float)
    offset = q_sim.shape[1] - len(names)  # the floating base comes first in q
    sim = np.column_stack([np.interp(t_file, t_sim, q_sim[:, offset + i]) for i in idx])
    goal, present = play["goal"], play["present"]
    joints = {}
    for j, name in enumerate(play["joints"]):
        joints[name] = {
            key: dict(zip(("rms", "max"), _rms_max(e), strict=True))
            for key, e in (
                ("robot", present[:, j] - goal[:, j]),
                ("sim", sim[:, j] - ref[:, j]),
                ("robot-sim", present[:, j] - sim[:, j]),
                ("goal-ref", goal[:, j] - ref_row[:, j]),
            )
        }
    timing = {
        "rows": len(play["t"]),
        "rate_asked": s.get("rate"),
        "rate_achieved": s.get("achieved_rate"),
        "late_ms": s.get("late_ms"),
        "played_s": float(play["t"][-1] - play["t"][0]),
        "simulated_s": float(t_sim[-1] - t_sim[0]) / scale,
        "robot_lag_s": robot_lag(play["t"], goal, present),
    }
    return {"run": str(d), "play_log": str(play_path), "joints": joints, "timing": timing}


def format_played(doc: dict[str, Any]) -> str:
    head = f"{'joint':<18} {'robot rms/max':>17} {'sim rms/max':>17} {'robot-sim rms/max':>19}"
    lines = [f"{doc['play_log']} beside {doc['run']} (joint errors [rad])", head]
    for name, e in doc["joints"].items():
        cells = [f"{e[k]['rms']:.4f}/{e[k]['max']:.4f}" for k in ("robot", "sim", "robot-sim")]
        lines.append(f"{name:<18} {cells[0]:>17} {cells[1]:>17} {cells[2]:>19}")
    tm, late = doc["timing"], doc["timing"]["late_ms"] or {}
    lines.append(
        f"timing: {tm['rows']} rows at {tm['rate_asked']:g} Hz asked, {tm['rate_achieved']:.2f} Hz "
        f"achieved; lateness p50/p99/max {late.get('p50', 0):.2f}/{late.get('p99', 0):.2f}/"
        f"{late.get('max', 0):.2f} ms; played {tm['played_s']:.3f} s for {tm['simulated_s']:.3f} s "
        f"simulated; the robot lags its goals by {tm['robot_lag_s'] * 1e3:.0f} ms"
    )
    return "\n".join(lines)


def report_played(
    run_dirs: list[str], played: list[str], out_dir: str, overwrite: bool = False
) -> int:
    """``stance compare`` with play logs: each beside the (single) run folder given; the
    report goes into ``out_dir`` through :func:`stance.outputs.atomic_folder`."""
    if len(run_dirs) != 1:
        raise StanceError(
            f"compare: give one run folder with the play log(s), got {len(run_dirs)} "
            "(valid: stance compare RUN_DIR PLAY_LOG.csv [PLAY_LOG.csv ...])"
        )
    docs = [compare_played(run_dirs[0], p) for p in played]
    for doc in docs:
        print(format_played(doc))
    from stance.outputs import atomic_folder

    with atomic_folder(out_dir, "compare", overwrite=overwrite) as tmp:
        (tmp / "played.json").write_text(
            json.dumps(_strict(docs), indent=2, allow_nan=False) + "\n"
        )
    print(f"wrote {Path(out_dir) / 'played.json'}")
    return 0


def _strict(x: Any) -> Any:
    """Strict JSON: numpy scalars as numbers, non-finite floats as null."""
    if isinstance(x, dict):
        return {k: _strict(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_strict(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
