"""The README's "paper vs stance" table, made from runs so that it cannot go stale (issue 18).

``python -m stance.report.paper_table`` runs the paper's scenario under every law, engine
and actuation of the table and prints it; ``--write README.md`` puts it between the
README's markers (``<!-- paper-table -->`` ... ``<!-- /paper-table -->``), and the test
``tests/test_paper_table.py`` checks that the README's numbers are what the runs give.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

from stance.scenario import load_scenario

START, END = "<!-- paper-table -->", "<!-- /paper-table -->"
# (row label, scenario overrides)
RUNS: list[tuple[str, dict[str, str]]] = [
    ("stance, paper's law (eq. 12)", {"law": "paper"}),
    ("MuJoCo, paper's law (eq. 12)", {"law": "paper", "engine": "mujoco"}),
    ("stance, inverse dynamics", {"law": "inverse-dynamics"}),
    ("MuJoCo, inverse dynamics", {"law": "inverse-dynamics", "engine": "mujoco"}),
    ("stance, AX-12A servos, paper's reference", {"actuation": "servo"}),
    ("MuJoCo, AX-12A servos, paper's reference", {"actuation": "servo", "engine": "mujoco"}),
    ("stance, QP (torques)", {"law": "qp"}),
    ("MuJoCo, QP (torques)", {"law": "qp", "engine": "mujoco"}),
    ("stance, AX-12A servos, QP's reference", {"law": "qp", "actuation": "servo"}),
    (
        "MuJoCo, AX-12A servos, QP's reference",
        {"law": "qp", "actuation": "servo", "engine": "mujoco"},
    ),
]
FALL_TILT = 30.0  # [deg] a torso tilted more has fallen (the walking issue's criterion)


def facts(label: str, summary: dict[str, Any], log) -> dict[str, Any]:
    """The numbers a row shows, from one run."""
    tilt = float(np.degrees(np.abs(log["torso_rpy"][:, :2]).max()))
    target = np.array([summary["trajectory"]["dx"], summary["trajectory"]["dy"], 0.0])
    end = log["torso_pos"][-1] - log["torso_pos"][0]
    first: dict[str, dict[str, Any]] = {}
    for e in summary["events"]:
        first.setdefault(e["kind"], e)
    return {
        "label": label,
        "engine": summary["engine"],
        "zmp_inside": bool(summary["zmp_inside_support"]),
        "zmp_margin_mm": 1e3 * summary["zmp_min_margin_m"],
        "zmp_out_t": first.get("zmp outside", {}).get("t"),
        "rms_mm": 1e3 * summary["torso_tracking_rms_m"],
        "max_mm": 1e3 * summary["torso_tracking_max_m"],
        "end_mm": (1e3 * end).tolist(),
        "target_mm": (1e3 * target).tolist(),
        "tilt_deg": tilt,
        "lift_mm": 1e3 * max(summary["foot_lift_max_m"].values()),
        "slip_mm": 1e3 * max(summary["foot_slip_max_m"].values()),
        "singular_t": first.get("singularity", {}).get("t"),
        "limit": first.get("joint limit", {}).get("detail"),
        "feasible": bool(summary["contacts_feasible"]),
        "failure": summary["contacts_first_failure"],
        "violation_mrad": 1e3 * summary["joint_limit_violation_max_rad"],
        "torque_ratio": summary["torque_limit_ratio_max"],
        "actuation": summary["actuation"],
    }


def outcome(f: dict[str, Any]) -> str:
    parts = []
    if f["tilt_deg"] > FALL_TILT:
        parts.append(f"**falls**: torso tilts {f['tilt_deg']:.0f}°")
    if f["engine"] == "mujoco":
        parts.append(
            f"feet lift {f['lift_mm']:.2f} mm, slip {f['slip_mm']:.2f} mm"
            if f["lift_mm"] > 1 or f["slip_mm"] > 1
            else "feet flat"
        )
    elif not f["feasible"]:
        x = f["failure"]
        parts.append(
            f"a real floor could not: {x['foot']} foot's {x['condition']} at {x['t']:.3f} s"
        )
    if f["singular_t"] is not None:
        parts.append(f"singularity at {f['singular_t']:.3f} s")
    if f["violation_mrad"] > 1:
        parts.append(f"a joint {f['violation_mrad']:.0f} mrad past its limit")
    elif f["limit"]:
        m = re.search(r"(\w+) (?:held )?at its limit", f["limit"])
        parts.append(f"{m.group(1) if m else 'a joint'} held at its limit")
    e, t = f["end_mm"], f["target_mm"]
    parts.append(
        f"torso ends at ({e[0]:+.1f}, {e[1]:+.1f}, {e[2]:+.1f}) mm for ({t[0]:+.0f}, {t[1]:+.0f}, 0)"
    )
    # torque actuation: against the servos' speed-torque line (what the QP bounds, the
    # back-EMF at the joint's speed included); servo actuation: the servos' output over stall
    limit = "of the servos' speed-torque line" if f["actuation"] == "torque" else "of stall"
    parts.append(f"torques ≤ {f['torque_ratio']:.2f} {limit}")
    return "; ".join(parts)


def table(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| | ZMP inside support (min margin) | torso error RMS / max | outcome |",
        "|---|---|---|---|",
        '| the paper | yes (Fig. 4) | not given | "no singularity met", ran on the robot |',
    ]
    for f in rows:
        if f["zmp_inside"]:
            zmp = f"yes ({f['zmp_margin_mm']:.1f} mm)"
        else:
            when = f" at {f['zmp_out_t']:.3f} s" if f["zmp_out_t"] is not None else ""
            zmp = f"**no**: leaves{when} ({f['zmp_margin_mm']:.1f} mm)"
        lines.append(
            f"| {f['label']} | {zmp} | {f['rms_mm']:.1f} / {f['max_mm']:.1f} mm | {outcome(f)} |"
        )
    return "\n".join(lines)


def run_all(progress: bool = False) -> list[dict[str, Any]]:
    from stance.sim import simulate

    base = load_scenario()
    out = []
    for label, over in RUNS:
        if progress:
            print(f"  {label} ...", file=sys.stderr, flush=True)
        run = simulate(base.with_overrides(**over))
        out.append(facts(label, run.summary, run.log))
    return out


def replace_in(text: str, new: str) -> str:
    """``text`` with the part between the markers replaced by ``new``."""
    pattern = re.compile(re.escape(START) + r".*?" + re.escape(END), re.S)
    if not pattern.search(text):
        raise ValueError(f"no {START} ... {END} markers")
    return pattern.sub(START + "\n" + new + "\n" + END, text)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m stance.report.paper_table", description=__doc__)
    p.add_argument("--write", metavar="README", help="put the table into this file")
    args = p.parse_args(argv)
    text = table(run_all(progress=True))
    if args.write:
        path = Path(args.write)
        path.write_text(replace_in(path.read_text(), text))
        print(f"wrote the table into {path}")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
