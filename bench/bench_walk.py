"""The walk's benchmarks (issue 13): simulated seconds per wall second of the 20-step walk in
each engine beside its peers in the same run (:mod:`stance.walk.bench`: ours compiled where
built and in the Python loop, MuJoCo under the QP's torques and on the servos, MuJoCo's
bare ``mj_step`` on the same scene for the same simulated time; ``stance bench --walk``
reports the same runs but MuJoCo under torques); and the largest lateral push the servo
walk survives in MuJoCo (bisection on the impulse, applied for 0.05 s at the base's centre
of mass in the middle of the third single support).

    .venv/bin/python bench/bench_walk.py [--steps 20] [--push] [--json out.json]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from stance.sim import simulate
from stance.walk.bench import SERVO, speed
from stance.walk.bench import walk_scenario as scenario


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
    res = {"speed": speed(a.steps, say=lambda line: print(line, flush=True))}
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
