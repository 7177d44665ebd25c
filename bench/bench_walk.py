"""The walk's benchmarks (issue 13): simulated seconds per wall second of the 20-step walk in
each engine (the QP law under torques in both, and on the servos in MuJoCo; ours in the
compiled loop where it is built, issue 26, and in the Python loop, its peer in the same
run), beside a peer in the same run: MuJoCo's bare ``mj_step`` on the same scene for the
same simulated time (what the physics alone costs); and the largest lateral push the servo
walk survives
in MuJoCo (bisection on the impulse, applied for 0.05 s at the base's centre of mass in the
middle of the third single support).

    .venv/bin/python bench/bench_walk.py [--steps 20] [--push] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time

import mujoco
import numpy as np

from stance.engines.mujoco import build_scene
from stance.run.setup import make_setup
from stance.scenario import load_scenario
from stance.sim import simulate
from stance.walk.plan import gait_of
from stance.walk_cli import walk_duration

SERVO = dict(engine="mujoco", actuation="servo", control_dt=0.005)


def scenario(steps: int, **kw):
    s = load_scenario("walk").with_overrides(walk_steps=steps, **kw)
    return s.with_overrides(duration=walk_duration(gait_of(s)))


def bare_mujoco(s) -> float:
    """[s] wall time of mj_step alone over the run's simulated time (same scene, substeps)."""
    setup = make_setup(s)
    scene = build_scene(setup.robot.description, s, setup.q0_paper)
    d = mujoco.MjData(scene.model)
    mujoco.mj_resetDataKeyframe(scene.model, d, scene.model.key("initial").id)
    n = int(round(s.duration / s.dt)) * s.mj_substeps
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(scene.model, d)
    return time.perf_counter() - t0


def speed(steps: int) -> dict:
    out = {}
    for name, kw, step in (
        ("stance_qp_torque", dict(engine="stance"), "auto"),  # compiled where built
        ("stance_qp_torque_python", dict(engine="stance"), "python"),
        ("mujoco_qp_torque", dict(engine="mujoco"), "auto"),
        ("mujoco_qp_servo", SERVO, "auto"),
    ):
        s = scenario(steps, **kw)
        t0 = time.perf_counter()
        run = simulate(s, step=step)
        wall = time.perf_counter() - t0
        out[name] = {
            "step": run.summary["step"],
            "simulated_s": s.duration,
            "wall_s": wall,
            "sim_s_per_wall_s": s.duration / wall,
            "fell": run.summary["fell"],
            "steps_completed": run.summary["steps_completed"],
        }
        print(f"{name:<18} {s.duration:6.2f} s simulated in {wall:6.1f} s: "
              f"{s.duration / wall:.3f} sim s per wall s", flush=True)  # fmt: skip
    bare = bare_mujoco(scenario(steps, engine="mujoco"))
    out["mujoco_bare_mj_step"] = {
        "wall_s": bare,
        "sim_s_per_wall_s": scenario(steps).duration / bare,
    }
    print(
        f"{'bare mj_step':<18} {out['mujoco_bare_mj_step']['sim_s_per_wall_s']:.2f} sim s per wall s"
    )
    return out


def largest_push(tol: float = 0.005, hi: float = 0.5) -> dict:
    """Bisection on the lateral impulse [N s] between one survived and one that topples."""

    def survives(impulse: float) -> bool:
        s = scenario(
            6, push_time=2.4, push_duration=0.05, push_impulse=(0.0, impulse, 0.0), **SERVO
        )
        ok = not simulate(s).summary["fell"]
        print(f"  push {impulse:.4f} N s: {'survived' if ok else 'fell'}", flush=True)
        return ok

    lo = 0.0
    if survives(hi):
        return {"largest_survived_n_s": hi, "note": "the search's ceiling"}
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if survives(mid) else (lo, mid)
    return {"largest_survived_n_s": lo, "smallest_fall_n_s": hi, "tolerance_n_s": tol}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--push", action="store_true", help="also search the largest push")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    res = {"speed": speed(a.steps)}
    if a.push:
        res["push"] = largest_push()
        print(f"largest lateral push survived: {res['push']['largest_survived_n_s']:.3f} N s")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(
                res,
                fh,
                indent=2,
                default=lambda x: x.item() if isinstance(x, np.generic) else str(x),
            )


if __name__ == "__main__":
    main()
