"""What ``stance tune`` leaves beside its study: the Pareto front as a figure, and the best
walk as a scenario file.

* the front: the feasible trials (every constraint met, :mod:`stance.tune.trial`) that no
  other feasible trial beats on both objectives (speed and ZMP margin, both maximised);
* ``DIR/pareto.png``: every trial's speed against its ZMP margin, the feasible ones filled,
  the playable-but-infeasible ones hollow, the unplayable ones as crosses, the front joined;
* ``DIR/best.toml``: the fastest trial of the front, written as a whole scenario file (every
  key of the tuned scenario, the trial's values in it), which ``stance walk best.toml``
  walks as the tuner did and whose ``joint_trajectory.csv`` ``stance robot play`` takes.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from stance.motions import MOTION_TABLE
from stance.scenario import Scenario
from stance.scenario_keys import TABLES
from stance.sweep.keys import apply
from stance.tune.trial import TuneJob


def pareto(frame) -> Any:
    """The feasible trials on the front (a sub-frame, fastest first)."""
    if frame.empty or "feasible" not in frame:
        return frame.iloc[0:0]
    ok = frame[frame["feasible"].fillna(False).astype(bool)]
    keep = []
    for i, r in ok.iterrows():
        beaten = (
            (ok["speed_mps"] >= r["speed_mps"])
            & (ok["zmp_margin_m"] >= r["zmp_margin_m"])
            & ((ok["speed_mps"] > r["speed_mps"]) | (ok["zmp_margin_m"] > r["zmp_margin_m"]))
        )
        if not beaten.any():
            keep.append(i)
    return ok.loc[keep].sort_values("speed_mps", ascending=False)


def plot_front(frame, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    ok = frame[frame["status"] == "ok"] if "status" in frame else frame
    if not ok.empty:
        feasible = ok["feasible"].astype(bool)
        playable = ok["unplayable"] == 0
        mm = 1000 * ok["zmp_margin_m"].clip(lower=-0.05)
        ax.scatter(ok["speed_mps"][feasible], mm[feasible], c="C0", s=22, label="feasible")
        sel = ~feasible & playable
        ax.scatter(ok["speed_mps"][sel], mm[sel], facecolors="none", edgecolors="C1", s=22,
                   label="playable, a constraint broken")  # fmt: skip
        sel = ~playable
        ax.scatter(ok["speed_mps"][sel], mm[sel], c="C3", marker="x", s=18, label="unplayable")
        front = pareto(frame)
        if not front.empty:
            ax.plot(front["speed_mps"], 1000 * front["zmp_margin_m"], "k-", lw=1, label="front")
    ax.set_xlabel("speed [m/s] (the slowest perturbation's)")
    ax.set_ylabel("ZMP margin [mm] (the least, clipped at -50)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def scenario_toml(s: Scenario) -> dict[str, dict[str, Any]]:
    """Every key of ``s`` a scenario file may hold for its motion, by table (the other
    motions' tables, which the reader refuses, and values absent from TOML, None and empty
    ones, left out: the reader's defaults are those)."""
    doc: dict[str, dict[str, Any]] = {}
    others = {t for m, t in MOTION_TABLE.items() if m != s.motion}  # tables it does not read
    for table, keys in TABLES.items():
        if table in others:
            continue
        for key, field in keys.items():
            v = getattr(s, field)
            if v is None or v == () or v == "":
                continue
            if isinstance(v, tuple):
                v = list(v)
            if isinstance(v, float) and not math.isfinite(v):
                continue
            doc.setdefault(table, {})[key] = v
    return doc


def best_scenario(job: TuneJob, row: dict[str, Any]) -> Scenario:
    """The scenario of a trial's row (the tuned one with the row's values)."""
    params = {d.key: row[d.name] for d in job.dims}
    designed, _, _ = apply(job.scenario, params)
    return designed


def write_best(job: TuneJob, row: dict[str, Any], path: Path) -> Scenario:
    """``path``: the trial's whole scenario file (a comment says where it came from)."""
    import tomli_w

    s = best_scenario(job, row)
    doc = scenario_toml(s)
    doc["scenario"]["name"] = f"{s.name}-tuned"
    head = (
        f"# stance tune: trial {row['trial']}, {row['speed_mps']:.4f} m/s on the slowest "
        f"perturbation, ZMP margin {1000 * row['zmp_margin_m']:.1f} mm; every constraint met\n"
    )
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(head + tomli_w.dumps(doc))
    os.replace(tmp, path)
    return s
