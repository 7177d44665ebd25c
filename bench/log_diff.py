"""The largest difference between the logs of two sets of runs: a check that a change meant
to keep the numbers (a speed-up) kept them.

Each folder holds run folders (``stance simulate ... --out A/paper``, ``stance walk ... --out
A/walk``, ...), each with its ``log.npz``; every run folder of A that B also has is compared,
array by array (NaN where both are NaN counts as equal). Prints, per run, the largest
absolute difference and the array it is in, then the worst; exits 1 when a run's arrays
differ in shape or keys.

Make both sets with ``OPENBLAS_NUM_THREADS=1``: OpenBLAS's threaded kernels are not
repeatable bit for bit, and the walks differ from run to run by up to 3e-11 (wrenches)
even then; compare a walk's outcomes against several runs of the reference.

    .venv/bin/python bench/log_diff.py RUNS_BEFORE RUNS_AFTER
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def largest_difference(a: Path, b: Path) -> tuple[float, str]:
    """(max |a - b| over every numeric array of two log.npz, the array's key)."""
    A, B = np.load(a, allow_pickle=True), np.load(b, allow_pickle=True)
    if set(A.files) != set(B.files):
        raise ValueError(f"{a} and {b}: different arrays {sorted(set(A.files) ^ set(B.files))}")
    worst, where = 0.0, ""
    for key in A.files:
        x, y = A[key], B[key]
        if x.dtype.kind not in "fiub":
            continue
        if x.shape != y.shape:
            raise ValueError(f"{key}: shapes {x.shape} and {y.shape}")
        x, y = x.astype(float), y.astype(float)
        if not np.array_equal(np.isnan(x), np.isnan(y)):
            return float("inf"), key + " (NaN pattern)"
        d = np.abs(np.nan_to_num(x) - np.nan_to_num(y))
        if d.size and d.max() > worst:
            worst, where = float(d.max()), key
    return worst, where


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    a = ap.parse_args()
    worst = 0.0
    for run in sorted(p for p in a.before.iterdir() if (p / "log.npz").exists()):
        other = a.after / run.name / "log.npz"
        if not other.exists():
            continue
        try:
            d, key = largest_difference(run / "log.npz", other)
        except ValueError as exc:
            print(f"{run.name}: {exc}")
            return 1
        rows = len(np.load(other)["t"])
        print(f"{run.name:<12} {rows:6d} rows  max |diff| {d:.3e}  {key}")
        worst = max(worst, d)
    print(f"worst {worst:.3e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
