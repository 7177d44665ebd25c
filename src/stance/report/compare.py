"""``stance compare RUN_DIR [RUN_DIR ...] [--out DIR]``: runs side by side.

Each run directory holds ``summary.json`` and ``log.npz`` (written by
``stance simulate``). The command prints one column per run with the headline
numbers, then writes ``compare.png`` (ZMP paths over the first run's support
polygon, torso x/y/z over time) and ``compare.json`` (the same table) into the folder
``--out`` (default ``runs/compare``; see :mod:`stance.outputs` for when an existing
folder is replaced). Lengths in the table are metres, as in the summaries.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from stance.outputs import atomic_folder, check_output_folder
from stance.report.run_folder import Run, load_run

BASE_KEYS = (
    "scenario",
    "law",
    "engine",
    "actuation",
    "completed",
    "t_end",
    "zmp_inside_support",
    "zmp_min_margin_m",
    "torso_tracking_rms_m",
    "torso_tracking_max_m",
    "contact_position_error_max_m",
)
DEFAULT_ENGINE = "stance"  # what stance.sim writes; MuJoCo runs say "mujoco"
MM = 1e3  # [mm/m]


# ----------------------------------------------------------------------------- table


def _flat(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary with one level of dict values flattened: ``foot_lift_max_m.right``."""
    out: dict[str, Any] = {}
    for k, v in summary.items():
        if isinstance(v, dict):
            for sub, x in v.items():
                out[f"{k}.{sub}"] = x
        else:
            out[k] = v
    return out


def _value(run: Run, key: str) -> Any:
    if key == "engine":
        return run.summary.get("engine", DEFAULT_ENGINE)
    if key in ("scenario", "law") and key not in run.summary:
        return run.log.meta.get(key)
    return _flat(run.summary).get(key)


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def table_keys(runs: list[Run]) -> list[str]:
    """The base keys, then every other key that is numeric in all summaries (sorted);
    per-foot values (one level of dicts) appear as ``key.foot``, booleans there too."""
    flats = [_flat(r.summary) for r in runs]
    common = set.intersection(*(set(f) for f in flats)) - set(BASE_KEYS)

    def ok(k: str, x: Any) -> bool:
        return _is_number(x) or ("." in k and isinstance(x, bool))

    extra = sorted(k for k in common if all(ok(k, f[k]) for f in flats))
    return list(BASE_KEYS) + extra


def run_names(runs: list[Run]) -> list[str]:
    """Column names: the folder names, or the full paths where two folders share a name."""
    names = [r.path.name or str(r.path) for r in runs]
    if len(set(names)) < len(names):
        return [str(r.path) for r in runs]
    return names


def compare_table(runs: list[Run]) -> dict[str, list[Any]]:
    """key -> one value per run (``None`` where a summary lacks the key)."""
    return {k: [_value(r, k) for r in runs] for k in table_keys(runs)}


def _cell(x: Any) -> str:
    if x is None:
        return "-"
    if _is_number(x) and not isinstance(x, int):
        return f"{x:.6g}"
    return str(x)


def format_table(names: list[str], table: dict[str, list[Any]]) -> str:
    """A plain-text table: one row per key, one column per run."""
    rows = [["", *names]] + [[k, *(_cell(v) for v in vals)] for k, vals in table.items()]
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(line.rstrip() for line in lines)


def _jsonable(x: Any) -> Any:
    """Non-finite floats become ``null`` so that compare.json is strict JSON."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_json(runs: list[Run], table: dict[str, list[Any]], path: Path) -> Path:
    """compare.json: the key order and one object per run, written atomically."""
    from stance.report.common import atomic_output

    names = run_names(runs)
    doc = {
        "keys": list(table),
        "runs": [
            {"name": n, "dir": str(r.path)} | {k: _jsonable(v[i]) for k, v in table.items()}
            for i, (n, r) in enumerate(zip(names, runs, strict=True))
        ],
    }
    with atomic_output(path) as tmp:
        tmp.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")
    return path


# ----------------------------------------------------------------------------- figure


def plot_compare(runs: list[Run], path: Path) -> Path:
    """compare.png: ZMP paths over the first run's support polygon; torso x, y, z [mm] vs t."""
    from stance.report.common import closed, new_figure, save_figure

    names = run_names(runs)
    fig = new_figure(13.0, 7.5)
    axd = fig.subplot_mosaic([["zmp", "x"], ["zmp", "y"], ["zmp", "z"]], width_ratios=[1.1, 1])
    poly = runs[0].log.meta.get("support_polygon")
    ax = axd["zmp"]
    if poly is not None and len(poly) >= 3:
        p = closed(np.asarray(poly, dtype=float)) * MM
        ax.fill(p[:, 0], p[:, 1], color="tab:olive", alpha=0.15)
        ax.plot(p[:, 0], p[:, 1], "-", color="tab:olive", label=f"support polygon ({names[0]})")
    for i, (name, run) in enumerate(zip(names, runs, strict=True)):
        color = f"C{i % 10}"
        if "zmp" in run.log.arrays:
            z = np.asarray(run.log["zmp"], dtype=float) * MM
            ax.plot(z[:, 0], z[:, 1], "-", color=color, label=name)
        _plot_torso(axd, run, name, color)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title("ZMP from above")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    axd["x"].legend(fontsize=7)
    axd["z"].set_xlabel("t [s]")
    return save_figure(fig, path)


def _plot_torso(axd: dict[str, Any], run: Run, name: str, color: str) -> None:
    """Actual (solid) and desired (dotted) torso position per axis [mm]."""
    arrays = run.log.arrays
    if "t" not in arrays or "torso_pos" not in arrays:
        return
    t = np.asarray(arrays["t"], dtype=float)
    for a, key in enumerate("xyz"):
        axd[key].plot(t, arrays["torso_pos"][:, a] * MM, "-", color=color, label=name)
        if "torso_ref" in arrays:
            axd[key].plot(t, arrays["torso_ref"][:, a] * MM, ":", color=color, lw=1)
        axd[key].set_ylabel(f"torso {key} [mm]")
        axd[key].grid(alpha=0.3)


# ----------------------------------------------------------------------------- CLI


DEFAULT_OUT = "runs/compare"


def compare(
    run_dirs: list[str | Path], out_dir: str | Path, overwrite: bool = False
) -> tuple[str, list[Path]]:
    """Load the runs, build the table, write compare.png and compare.json into ``out_dir``
    (a run folder of kind "compare", replaced atomically: :mod:`stance.outputs`)."""
    check_output_folder(out_dir, "compare", overwrite=overwrite)
    runs = [load_run(d) for d in run_dirs]
    table = compare_table(runs)
    out = Path(out_dir)
    with atomic_folder(out, "compare", overwrite=overwrite) as tmp:
        plot_compare(runs, tmp / "compare.png")
        write_json(runs, table, tmp / "compare.json")
    written = [out / "compare.png", out / "compare.json"]
    return format_table(run_names(runs), table), written


def _run(args: argparse.Namespace) -> int:
    from stance.report.played import report_played, split_played  # a robot's play log

    run_dirs, played = split_played(args.run_dirs)
    if played:
        return report_played(run_dirs, played, args.out, overwrite=args.overwrite)
    text, written = compare(args.run_dirs, args.out, overwrite=args.overwrite)
    print(text)
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``stance compare`` to the CLI."""
    p = subparsers.add_parser(
        "compare",
        help="compare simulation runs side by side (or a robot's play log beside its run)",
        description="Print a table of the runs' summaries; write compare.png and compare.json.",
    )
    p.add_argument(
        "run_dirs",
        nargs="+",
        metavar="RUN_DIR",
        help="folders with summary.json, log.npz; or one folder and stance robot play logs",
    )
    p.add_argument(
        "--out",
        default=DEFAULT_OUT,
        metavar="DIR",
        help=f"folder for the report (default: {DEFAULT_OUT}); an existing one is replaced "
        "only when it holds a previous comparison",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="also replace a previous run of another stance command there (never a folder "
        "with files stance did not write)",
    )
    p.set_defaults(func=_run)
