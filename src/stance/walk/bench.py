"""The walk's benchmarks (issues 13 and 26): simulated seconds per wall second of the shipped
walk, shortened to N footsteps, in each engine, beside its peers in the same run, and the
compiled walk's agreement with the Python loop.

* ``stance``: our engine, the QP law under torques, ``--step auto`` (the compiled loop
  where the library is built; ``step`` says which ran); ``stance_python`` its peer, the
  Python loop, the reference;
* ``mujoco_torque``: MuJoCo, the QP law under torques (``bench/bench_walk.py`` only);
* ``mujoco_servo``: MuJoCo, the servos tracking the plan as ``robot play`` sends the goals
  (the goal stream at the player's rate), the controller at 200 Hz (``SERVO``);
* ``bare_mujoco``: ``mj_step`` alone on the same scene, the same substeps, for the same
  simulated time: what the physics costs, the bound of a MuJoCo run;
* ``parity``: the ``stance`` run against ``stance_python`` (the same walk in both loops), the
  largest difference over every logged array (NaN where both are NaN), against the
  compiled runs' 1e-10, and whether the events agree.

Wall times are of one run each, on whatever else the machine is doing: compare ratios of one
run, never across machines or sessions (``stance bench --walk`` prints the CPU).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from stance.engines.mujoco import build_scene
from stance.run.setup import make_setup
from stance.scenario import Scenario, load_scenario
from stance.sim import simulate
from stance.walk.plan import gait_of
from stance.walk_cli import walk_duration

SERVO = dict(engine="mujoco", actuation="servo", control_dt=0.005)
PARITY_TOL = 1e-10  # the compiled runs' bar against the Python loop (stance.fast.bench)


def walk_scenario(steps: int, **overrides: Any) -> Scenario:
    """The shipped walk with ``steps`` footsteps and its own duration."""
    s = load_scenario("walk").with_overrides(walk_steps=steps, **overrides)
    return s.with_overrides(duration=walk_duration(gait_of(s)))


def bare_mujoco(s: Scenario) -> float:
    """[s] wall time of ``mj_step`` alone over ``s``'s simulated time, on its scene and
    substeps, from its initial keyframe."""
    setup = make_setup(s)
    scene = build_scene(setup.robot.description, s, setup.q0_paper)
    d = mujoco.MjData(scene.model)
    mujoco.mj_resetDataKeyframe(scene.model, d, scene.model.key("initial").id)
    n = int(round(s.duration / s.dt)) * s.mj_substeps
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(scene.model, d)
    return time.perf_counter() - t0


CASES: dict[str, tuple[dict[str, Any], str]] = {
    "stance": (dict(engine="stance"), "auto"),
    "stance_python": (dict(engine="stance"), "python"),
    "mujoco_torque": (dict(engine="mujoco"), "auto"),
    "mujoco_servo": (SERVO, "auto"),
}
KEYED = ("stance", "stance_python", "mujoco_servo")  # stance bench --walk's runs


def speed(
    steps: int,
    cases: tuple[str, ...] = tuple(CASES),
    say: Callable[[str], None] | None = None,
    runs: dict[str, Any] | None = None,
) -> dict[str, dict[str, Any]]:
    """Each case's run of the ``steps``-footstep walk, and the bare ``mj_step`` peer: wall
    time, simulated s per wall s, which step ran, whether it fell; ``runs``, when given,
    receives each case's :class:`~stance.run.loop.Run`."""
    out: dict[str, dict[str, Any]] = {}
    for name in cases:
        kw, step = CASES[name]
        s = walk_scenario(steps, **kw)
        t0 = time.perf_counter()
        run = simulate(s, step=step)
        wall = time.perf_counter() - t0
        if runs is not None:
            runs[name] = run
        out[name] = {
            "step": run.summary["step"],
            "simulated_s": s.duration,
            "wall_s": wall,
            "sim_s_per_wall_s": s.duration / wall,
            "fell": bool(run.summary["fell"]),
            "steps_completed": run.summary.get("steps_completed"),
        }
        if say is not None:
            say(f"{name:<14} {s.duration:6.2f} s simulated in {wall:6.1f} s "
                f"({run.summary['step']}): {s.duration / wall:.3f} sim s per wall s")  # fmt: skip
    s = walk_scenario(steps, engine="mujoco")
    wall = bare_mujoco(s)
    out["bare_mujoco"] = {"simulated_s": s.duration, "wall_s": wall,
                          "sim_s_per_wall_s": s.duration / wall}  # fmt: skip
    if say is not None:
        say(f"{'bare mj_step':<14} {s.duration:6.2f} s simulated in {wall:6.1f} s: "
            f"{s.duration / wall:.3f} sim s per wall s")  # fmt: skip
    return out


def parity(ref: Any, out: Any) -> dict[str, Any]:
    """A compiled run ``out`` against the Python loop's ``ref`` of the same scenario (see the
    module docstring); ``agree`` None where ``out`` did not run compiled (``reason``)."""
    if out.summary["step"] != "compiled":
        from stance.fast import library

        return {"agree": None, "reason": library.unavailable_reason() or "not compiled"}
    worst, where = 0.0, ""
    if set(out.log.arrays) != set(ref.log.arrays) or len(out.log) != len(ref.log):
        worst, where = float("inf"), "the logs' arrays or rows differ"
    else:
        for key, a in ref.log.arrays.items():
            b = out.log[key]
            if not np.issubdtype(a.dtype, np.floating):  # flags, counts: equal or not
                d = 0.0 if np.array_equal(a, b) else float("inf")
            elif a.shape != b.shape or (np.isnan(a) != np.isnan(b)).any():
                d = float("inf")
            else:
                d = float(np.max(np.abs(np.nan_to_num(a) - np.nan_to_num(b)), initial=0.0))
            if d > worst:
                worst, where = d, key
    events_equal = ref.summary["events"] == out.summary["events"]
    return {
        "agree": bool(worst <= PARITY_TOL and events_equal),
        "max_abs_diff": worst,
        "worst_array": where,
        "events_equal": events_equal,
        "tolerance": PARITY_TOL,
    }


def walk_keys(steps: int, say: Callable[[str], None] | None = None) -> dict[str, Any]:
    """``stance bench --walk``'s keys: ``walk_sim_per_wall_{stance, stance_python,
    mujoco_servo, bare_mujoco}``, ``walk_parity`` and the runs behind them (``walk``)."""
    made: dict[str, Any] = {}
    runs = speed(steps, KEYED, say=say, runs=made)
    keys: dict[str, Any] = {
        f"walk_sim_per_wall_{name}": r["sim_s_per_wall_s"] for name, r in runs.items()
    }
    keys["walk_steps"] = steps
    keys["walk"] = runs
    keys["walk_parity"] = parity(made["stance_python"], made["stance"])
    return keys
