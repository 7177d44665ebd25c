"""One run folder, read and checked once, before anything uses it.

A run folder is what ``stance simulate`` and ``stance walk`` write: ``summary.json`` and
``log.npz`` (:mod:`stance.runlog`). Every reader of run folders (``stance compare``,
``stance view``, ``stance compare RUN_DIR PLAY_LOG``) goes through :func:`load_run` or
:func:`load_log`, which refuse a folder that does not hold what its log declares, in one
line naming the file, the entry and what would be valid:

* sizes before reading: ``summary.json`` at most :data:`MAX_SUMMARY_BYTES` on disk; the
  log's arrays, from the ``.npy`` headers inside the ``.npz`` (shape and type, read without
  the data), at most :data:`MAX_META_BYTES` of metadata and, all together, what this
  machine's memory holds (:func:`stance.budgets.available_bytes`);
* the arrays: ``t`` and ``q`` present; numbers only; every array of the log's table of
  shapes (:func:`stance.runlog.array_shapes`) with the shape that ``t`` (N rows), ``q``
  (7 + n coordinates: the floating base, then n joints), the joint names and the feet of
  ``meta`` give it; ``t`` finite and increasing from row to row; the states (:data:`FINITE`)
  finite (other arrays may hold NaN where the table says so: ``ref_tick_sigma`` between
  ticks, a constraint error of a foot in the air);
* ``meta``: a JSON object whose entries the readers use have their types (names are
  strings, ``feet`` and ``joint_names`` distinct names in the arrays' counts, ``floor_z``
  a finite number, ``total_mass`` and the time steps positive, each phase's contacts among
  the feet, polygons and sole corners finite points);
* ``summary.json``: a JSON object whose entries of :class:`stance.run.summary.Summary`
  have the types it declares (a walk's own entries are checked by their readers).
"""

from __future__ import annotations

import json
import math
import types
import typing
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stance.budgets import available_bytes, human_bytes
from stance.errors import StanceError
from stance.runlog import ARRAY_KEYS, RunLog, array_shapes

SUMMARY = "summary.json"
LOG = "log.npz"
MAX_SUMMARY_BYTES = 16 * 2**20  # a run's summary is a few kB
MAX_META_BYTES = 64 * 2**20  # a walk's metadata (its plan) is well under 1 MB
REQUIRED = ("t", "q")
FINITE = ("t", "q", "v", "com", "torso_pos", "phase", "contact_active")
NAMES = ("robot", "robot_file", "scenario", "motion", "law", "engine", "actuation")
POSITIVE = ("total_mass", "dt", "control_dt")
VALID = "valid: a run folder written by stance simulate or stance walk"


@dataclass(frozen=True)
class Run:
    """One run directory: its summary and its log, checked (see the module docstring)."""

    path: Path
    summary: dict[str, Any]
    log: RunLog


def load_run(run_dir: str | Path) -> Run:
    """Read and check ``run_dir/summary.json`` and ``run_dir/log.npz``."""
    d = Path(run_dir)
    if not d.is_dir():
        raise StanceError(f"{d}: no such run directory ({VALID})")
    return Run(d, load_summary(d / SUMMARY), load_log(d / LOG))


def load_summary(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise StanceError(f"{path}: missing (a run directory holds {SUMMARY} and {LOG})")
    size = path.stat().st_size
    if size > MAX_SUMMARY_BYTES:
        raise StanceError(
            f"{path}: {human_bytes(size)}, not a run summary (one is a few kB; at most "
            f"{human_bytes(MAX_SUMMARY_BYTES)}); {VALID}"
        )
    try:
        summary = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise StanceError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(summary, dict):
        raise StanceError(f"{path}: must be a JSON object, got {type(summary).__name__}")
    _check_summary(path, summary)
    return summary


def load_log(path: Path) -> RunLog:
    if not path.is_file():
        raise StanceError(f"{path}: missing (a run directory holds {SUMMARY} and {LOG})")
    _headers(path)
    try:
        log = RunLog.load(path)  # meta's JSON errors are ValueErrors
    except (OSError, EOFError, ValueError, KeyError, RecursionError, zipfile.BadZipFile,
            zlib.error) as exc:  # fmt: skip
        raise StanceError(f"{path}: not a readable run log (.npz): {exc}") from None
    check_log(log, path)
    return log


# ----------------------------------------------------------------------------- the log


def _headers(path: Path) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Each array's shape and type from its ``.npy`` header, and the total declared size
    against the memory there is, before any data is read."""
    out: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
    total = 0
    try:
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                key = info.filename.removesuffix(".npy")
                if key == info.filename:
                    raise StanceError(f"{path}: holds {info.filename!r}, not an array (.npy)")
                with zf.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    read = (
                        np.lib.format.read_array_header_1_0
                        if version == (1, 0)
                        else np.lib.format.read_array_header_2_0
                    )
                    shape, _, dtype = read(fh)
                if dtype.hasobject:
                    raise StanceError(f"{path}: array {key!r} holds Python objects; {VALID}")
                out[key] = (tuple(shape), dtype)
                nbytes = math.prod(shape) * dtype.itemsize
                if key == "meta" and nbytes > MAX_META_BYTES:
                    raise StanceError(
                        f"{path}: meta takes {human_bytes(nbytes)}, over the "
                        f"{human_bytes(MAX_META_BYTES)} a run's metadata may take; {VALID}"
                    )
                total += nbytes
    except (OSError, EOFError, ValueError, zipfile.BadZipFile, zlib.error) as exc:
        raise StanceError(f"{path}: not a readable run log (.npz): {exc}") from None
    room = available_bytes()
    if total > room:
        raise StanceError(
            f"{path}: its arrays take {human_bytes(total)} unpacked, more than the "
            f"{human_bytes(room)} of memory this machine has free; valid: a smaller log "
            "(a shorter --duration), or a machine with more memory"
        )
    if not out:
        raise StanceError(f"{path}: an empty run log (no arrays); {VALID}")
    return out


def check_log(log: RunLog, path: Path | str) -> None:
    """Refuse a log whose arrays and metadata disagree (see the module docstring)."""
    a, meta = log.arrays, log.meta
    if not isinstance(meta, dict):
        raise StanceError(f"{path}: meta must be a JSON object, got {type(meta).__name__}")
    for key in REQUIRED:
        if key not in a:
            raise StanceError(f"{path}: no array {key!r} (every run log has t and q); {VALID}")
    for key, x in a.items():
        if x.dtype.kind not in "biuf":
            raise StanceError(f"{path}: array {key!r} holds {x.dtype} values, not numbers")
    t, q = a["t"], a["q"]
    if t.ndim != 1 or len(t) == 0:
        raise StanceError(f"{path}: t has shape {t.shape}; valid: one time per row, N >= 1")
    if q.ndim != 2 or q.shape[1] < 7:
        raise StanceError(
            f"{path}: q has shape {q.shape}; valid: (N, 7 + joints), the floating base first"
        )
    n = q.shape[1] - 7
    _names(path, meta, "joint_names", n, "joints (q's columns past the base)")
    k = _feet_count(a, meta)
    feet = _names(path, meta, "feet", k, "feet (the arrays' second axis)")
    shapes = array_shapes(len(t), q.shape[1], q.shape[1] - 1, n, k)
    for key in ARRAY_KEYS:
        if key in a and a[key].shape != shapes[key]:
            raise StanceError(
                f"{path}: array {key!r} has shape {a[key].shape}, the log's {len(t)} rows, "
                f"{n} joints and {k} feet give {shapes[key]}; {VALID}"
            )
    for key in FINITE:
        if key in a and not np.isfinite(a[key]).all():
            row = int(np.argwhere(~np.isfinite(a[key]))[0][0])
            raise StanceError(f"{path}: array {key!r} is NaN or infinite at row {row}; {VALID}")
    steps = np.diff(t)
    if len(t) > 1 and not (steps > 0).all():
        i = int(np.argmax(~(steps > 0)))
        raise StanceError(
            f"{path}: t does not increase at row {i + 1} ({t[i]:g} s, then {t[i + 1]:g} s); "
            "valid: times that increase from row to row"
        )
    _check_meta(path, meta, feet or [f"foot {i}" for i in range(k)])


def _feet_count(a: dict[str, np.ndarray], meta: dict[str, Any]) -> int:
    """The feet of the arrays' second axis (the first of them that has one), else meta's."""
    for key in ("contact_active", "wrenches", "sigma_min", "contact_points"):
        if key in a and a[key].ndim >= 2:
            return int(a[key].shape[1])
    return len(meta["feet"]) if isinstance(meta.get("feet"), list) else 0


def _names(path: Path | str, meta: dict, key: str, count: int, what: str) -> list[str] | None:
    if key not in meta:
        return None
    names = meta[key]
    if not (isinstance(names, list) and all(isinstance(x, str) for x in names)):
        raise StanceError(f"{path}: meta {key} must be a list of names, got {names!r:.60}")
    if len(set(names)) != len(names):
        raise StanceError(f"{path}: meta {key} names one twice: {names}")
    if len(names) != count:
        raise StanceError(
            f"{path}: meta {key} names {len(names)}, the log's arrays have {count} {what}; {VALID}"
        )
    return names


def _check_meta(path: Path | str, meta: dict[str, Any], feet: list[str]) -> None:
    def bad(key: str, valid: str) -> StanceError:
        return StanceError(f"{path}: meta {key} is {meta[key]!r:.60}; valid: {valid}")

    for key in NAMES:
        if key in meta and not isinstance(meta[key], str):
            raise bad(key, "a string")
    if "floor_z" in meta and not _finite(meta["floor_z"]):
        raise bad("floor_z", "a finite number [m]")
    for key in POSITIVE:
        if key in meta and not (_finite(meta[key]) and meta[key] > 0):
            raise bad(key, "a positive number")
    if "support_polygon" in meta and not _points(meta["support_polygon"], 2):
        raise bad("support_polygon", "a list of [x, y] points [m]")
    if "contact_points0" in meta and not _points(meta["contact_points0"], 3, len(feet)):
        raise bad("contact_points0", f"{len(feet)} [x, y, z] points, one a foot")
    for key, width, rows in (("soles", 3, 4), ("sole_size", 0, 2), ("leg_reach", 0, 0)):
        if key in meta and not _per_foot(meta[key], feet, width, rows):
            raise bad(key, f"an object with an entry for each foot of {feet}")
    if "phases" in meta:
        _check_phases(path, meta["phases"], feet)


def _check_phases(path: Path | str, phases: Any, feet: list[str]) -> None:
    where = f"{path}: meta phases"
    if not isinstance(phases, list):
        raise StanceError(f"{where} is {phases!r:.60}; valid: a list of phases")
    for i, p in enumerate(phases):
        if not isinstance(p, dict):
            raise StanceError(f"{where}[{i}] is {p!r:.60}; valid: an object")
        if "t_start" in p and not _finite(p["t_start"]):
            raise StanceError(f"{where}[{i}].t_start is {p['t_start']!r:.60}; valid: a time [s]")
        contacts = p.get("contacts", [])
        if not (isinstance(contacts, list) and all(c in feet for c in contacts)):
            raise StanceError(
                f"{where}[{i}].contacts is {contacts!r:.60}; valid: a list of the feet {feet}"
            )
        if p.get("support_polygon") and not _points(p["support_polygon"], 2):
            raise StanceError(f"{where}[{i}].support_polygon: valid: a list of [x, y] points")


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _points(x: Any, width: int, count: int | None = None) -> bool:
    """A list of ``count`` (any, if None) lists of ``width`` finite numbers."""
    ok = isinstance(x, list) and all(
        isinstance(p, list) and len(p) == width and all(_finite(c) for c in p) for p in x
    )
    return ok and (count is None or len(x) == count)


def _per_foot(x: Any, feet: list[str], width: int, rows: int) -> bool:
    """An object with each foot: a number (``rows`` 0), ``rows`` numbers (``width`` 0) or
    ``rows`` points of ``width``."""
    if not (isinstance(x, dict) and all(f in x for f in feet)):
        return False
    for f in feet:
        v = x[f]
        if rows == 0 and not _finite(v):
            return False
        if rows and width == 0 and not (isinstance(v, list) and len(v) == rows):
            return False
        if rows and width == 0 and not all(_finite(c) for c in v):
            return False
        if rows and width and not _points(v, width, rows):
            return False
    return True


# ----------------------------------------------------------------------------- the summary


def _check_summary(path: Path, summary: dict[str, Any]) -> None:
    from stance.run.summary import Summary

    hints = typing.get_type_hints(Summary)
    for key, value in summary.items():
        if key in hints and not _is(value, hints[key]):
            raise StanceError(
                f"{path}: {key} is {value!r:.60}; valid: {_describe(hints[key])} (as "
                "stance simulate writes it)"
            )


def _is(value: Any, hint: Any) -> bool:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any:
        return True
    if hint is type(None):
        return value is None
    if origin in (typing.Union, types.UnionType):
        return any(_is(value, h) for h in args)
    if hint is float:  # JSON: an integer is a number too; NaN and inf as Python writes them
        return isinstance(value, int | float) and not isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint in (bool, str):
        return isinstance(value, hint)
    if origin is list:
        return isinstance(value, list) and all(_is(v, args[0]) for v in value)
    if origin is dict:
        return isinstance(value, dict) and all(_is(v, args[1]) for v in value.values())
    return True  # pragma: no cover - a type the summary does not use


def _describe(hint: Any) -> str:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is list:
        return f"a list of {_describe(args[0])}s"
    if origin is dict:
        return f"an object of {_describe(args[1])}s"
    if args:
        return " or ".join(_describe(h) for h in args)
    names = {float: "number", int: "integer", bool: "true/false", str: "string"}
    return {type(None): "null"}.get(hint, names.get(hint, str(hint)))
