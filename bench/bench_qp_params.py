"""The compiled QP law at QPSettings' proximal parameters against the same library at
proxsuite's defaults (``rho`` 1e-6, ``mu_eq`` 1e-3: the law's path before them, one solve a
tick, no duality-gap test), beside ``mj_step``, in one process.

Each round replays 100 states of the paper's QP run through both compiled laws (their order
alternating round by round) and steps the exported MuJoCo scene 1001 times
(``stance.fast.bench``'s (g) and (c)); it prints the medians per tick, the median of the
per-round ratios to ``mj_step`` and of this step over the base (docs/performance.md, "The
QP's tick").

    .venv/bin/python bench/bench_qp_params.py [--rounds 15]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import mujoco
import numpy as np

from stance import sim
from stance.engines.compiled import CompiledEngine
from stance.fast.bench import bench_scenario, mujoco_scene
from stance.run.setup import make_controller, make_law, make_setup


def _model(s, **settings):
    setup = make_setup(s)
    law = make_law(setup)
    if settings:
        law.settings = replace(law.settings, **settings)
    ref = make_controller(setup, "realized", limit_dt=s.control_dt)
    return CompiledEngine(setup, law, ref).model(), setup


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=15)
    a = ap.parse_args()
    s = bench_scenario().with_overrides(duration=1.0)
    s_qp = s.with_overrides(law="qp")
    base, setup = _model(s_qp, rho=1e-6, mu_eq=1e-3)
    new, _ = _model(s_qp)
    log = sim.simulate(s, step="compiled").log
    qlog = sim.simulate(s_qp, step="compiled").log
    rows = np.linspace(0, len(qlog) - 1, 100).astype(int)
    T, Q, V = qlog["t"][rows], qlog["q"][rows], qlog["v"][rows]
    m, d, reset = mujoco_scene(setup.robot, s, log["tau"][0])
    diff = np.abs(base.qp_replay(T, Q, V) - new.qp_replay(T, Q, V)).max()
    print(f"torques, base against this step: {diff:.2e} N m at most")
    R: dict[str, list[float]] = {"base": [], "new": [], "mj": []}
    for r in range(a.rounds):
        for key in ("base", "new") if r % 2 == 0 else ("new", "base"):
            c = base if key == "base" else new
            t0 = time.perf_counter()
            c.qp_replay(T, Q, V)
            R[key].append((time.perf_counter() - t0) / len(rows) * 1e6)
        reset()
        t0 = time.perf_counter()
        for _ in range(len(log)):
            mujoco.mj_step(m, d)
        R["mj"].append((time.perf_counter() - t0) / len(log) * 1e6)
    mj = np.array(R["mj"])
    for key in ("base", "new"):
        x = np.array(R[key])
        print(f"{key}: {np.median(x):.1f} us a tick, {np.median(x / mj):.2f} x mj_step")
    ratio = np.median(np.array(R["new"]) / np.array(R["base"]))
    print(f"mj_step {np.median(mj):.1f} us; this step over the base {ratio:.3f}")


if __name__ == "__main__":
    main()
