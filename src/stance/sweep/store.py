"""A sweep's folder: rows written as they come, so an interrupted sweep keeps what it did.

The folder follows :mod:`stance.outputs`' rules (a place is refused when it is protected,
foreign, or another command's run without ``--overwrite``; a previous sweep is replaced, an
unfinished one only with ``--overwrite``: ``--resume`` finishes it). It starts as a run
folder swapped in atomically (:func:`stance.outputs.atomic_folder`: the marker and
``sweep.json``), then fills in place, flat:

* ``.stance-run``: the marker; ``complete`` is false until every run has its row, and
  every file is listed *before* it is written, so that a folder cut by SIGKILL anywhere
  still counts as stance's (its ``.tmp`` files are removed by ``--resume``);
* ``sweep.json``: the definition (:meth:`stance.sweep.plan.Definition.as_json`) and the
  stance version;
* ``part-NNNNNN.parquet``: the rows of one finished task, each written to ``.tmp`` and
  renamed (a reader never sees half a part);
* at the end ``sweep.parquet`` (every row, by run; the parts are then removed),
  ``sweep.csv`` with ``--csv``, and the map ``sweep.png``.

Only the process that runs the sweep writes here (the workers return rows).
"""

from __future__ import annotations

import json
import os
import re
import socket
import sys
import time
from pathlib import Path
from typing import Any

from stance import __version__
from stance.errors import OutputError, OutputWriteError, ScenarioError, hold_signals
from stance.outputs import MARKER, atomic_folder, check_output_folder, lock_folder, read_marker

DEFINITION = "sweep.json"
RESULTS = "sweep.parquet"
CSV = "sweep.csv"
MAP = "sweep.png"
MARKER_TMP = MARKER + ".tmp"
DONE = ("ok", "error")  # statuses --resume keeps; "lost" runs go again


PART = re.compile(r"part-([0-9]{6})\.parquet")
STATUSES = (*DONE, "lost")


def _part_name(k: int) -> str:
    return f"part-{k:06d}.parquet"


def _is_part(name: str) -> bool:
    return PART.fullmatch(name) is not None


class SweepFolder:
    """The run folder of one sweep (see the module docstring)."""

    def __init__(self, path: Path, files: list[str], n_runs: int, lock: int | None = None):
        self.path = path
        self.lock = lock  # the folder's lock (stance.outputs.lock_folder) while writing
        self._set_files(files, n_runs)

    def _set_files(self, files: list[str], n_runs: int) -> None:
        self.files, self.n_runs = files, n_runs
        parts = [int(m.group(1)) for f in files if (m := PART.fullmatch(f))]
        self.next_part = max(parts, default=-1) + 1

    # ------------------------------------------------------------------ opening
    @staticmethod
    def check(path: str | os.PathLike[str], overwrite: bool = False) -> Path:
        """Refuse a place a new sweep may not go (before any work); the resolved path."""
        target = check_output_folder(path, "sweep", overwrite=overwrite)
        marker = read_marker(target) if target.is_dir() else None
        if marker is not None and marker["kind"] == "sweep" and not marker.get("complete", True):
            if not overwrite:
                raise OutputError(
                    f"--out {path}: holds an unfinished sweep; add --resume to finish it "
                    "(the same sweep), --overwrite to replace it, or choose another folder"
                )
        return target

    @classmethod
    def create(
        cls,
        path: str | os.PathLike[str],
        definition: dict[str, Any],
        n_runs: int,
        overwrite: bool = False,
    ) -> SweepFolder:
        """A new sweep folder at ``path`` (refused or replacing as the module doc says)."""
        target = cls.check(path, overwrite)
        doc = {"stance": __version__, "runs": n_runs, "definition": definition}
        lock = None
        try:
            with atomic_folder(path, "sweep", overwrite=overwrite) as tmp:
                lock = lock_folder(tmp)  # held from before the folder is swapped in
                (tmp / DEFINITION).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
        except BaseException:
            if lock is not None:
                os.close(lock)
            raise
        folder = cls(target, [DEFINITION, MARKER_TMP], n_runs, lock)
        folder._write_marker(complete=False)
        return folder

    @classmethod
    def resume(cls, path: str | os.PathLike[str], definition: dict[str, Any] | None) -> SweepFolder:
        """The unfinished (or finished) sweep at ``path``, whose definition must equal
        ``definition`` (None: take the folder's); half-written files are removed."""
        target = check_output_folder(path, "sweep")
        marker = read_marker(target) if target.is_dir() else None
        if marker is None or marker["kind"] != "sweep" or not (target / DEFINITION).is_file():
            raise OutputError(f"--resume: {path} holds no sweep to resume (no {DEFINITION})")
        # the lock before anything in it is touched; the folder object owns it from the start
        folder = cls(target, [], 0, lock_folder(target))
        try:
            folder._resume(path, definition)
        except BaseException:
            folder.close()
            raise
        return folder

    def _resume(self, path: str | os.PathLike[str], definition: dict[str, Any] | None) -> None:
        target = self.path
        marker = read_marker(target) or {"files": []}
        doc = _definition_doc(target, path)
        if definition is not None and doc["definition"] != definition:
            diff = _first_difference(doc["definition"], definition)
            raise ScenarioError(
                f"--resume: the sweep in {path} differs from this command's at {diff}; valid: "
                "the same sweep (or --resume with no axes: the folder's own), or a new --out"
            )
        # before anything moves: the definition reads back and makes the runs it says, the
        # marker names files of this folder, and every readable rows file is a sweep's rows
        n_runs = _run_count(doc, Path(path) / DEFINITION)
        for f in marker["files"]:
            if not f or "/" in f or "\0" in f or f in (".", ".."):  # "../x.tmp" was deleted
                raise OutputError(
                    f"--resume: {Path(path) / MARKER}: lists {f[:60]!r}, not a file of the "
                    "folder; valid: the marker `stance sweep` wrote, or a new --out"
                )
        files = [f for f in marker["files"] if (target / f).exists() or f == MARKER_TMP]
        cut = set()  # rows files that are not readable Parquet: their runs run again
        for f in files:
            p = target / f
            if (_is_part(f) or f == RESULTS) and p.is_file():
                shown = f"--resume: {Path(path) / f}"
                if not _readable(p) or _rows_of(p, n_runs, shown, resumable=True) is None:
                    cut.add(f)
        self._set_files(sorted(set(files) | {DEFINITION, MARKER_TMP}), n_runs)
        for f in list(self.files):
            p = target / f
            if f.endswith(".tmp") and p.is_file():
                p.unlink()
            if _is_part(f) and f in cut:
                p.unlink(missing_ok=True)  # cut by a kill while being renamed? run again
                self.files.remove(f)
            elif f == RESULTS and f in cut:  # truncated: its runs
                print(  # have no rows now, so they run again (as lost runs do)
                    f"stance: note: --resume: {p} is not readable Parquet (truncated?); its "
                    "runs run again",
                    file=sys.stderr,
                )
                p.unlink()
                self.files.remove(f)
        self._write_marker(complete=False)
        self.stored_definition = doc["definition"]

    stored_definition: dict[str, Any] | None = None

    # ------------------------------------------------------------------ writing
    def _write_marker(self, complete: bool) -> None:
        doc = {
            "stance": "run",
            "kind": "sweep",
            "version": __version__,
            "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "complete": complete,
            "files": sorted(set(self.files) | {MARKER_TMP}),
        }
        tmp = self.path / MARKER_TMP
        tmp.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
        os.replace(tmp, self.path / MARKER)

    def _commit(self, name: str, write, optional: bool = False) -> None:
        """Write file ``name`` through ``name.tmp``, each listed in the marker first. With
        ``optional``, a ``write`` that writes nothing (a map of rows without its outcome)
        leaves no ``name`` (a previous one removed with it): a sweep whose every run failed
        ended in "writing sweep.png failed (No such file or directory)", unfinished, before
        (issue 23's fuzz tests)."""
        tmp = self.path / (name + ".tmp")
        with hold_signals():
            try:
                self.files = sorted(set(self.files) | {name, name + ".tmp"})
                self._write_marker(complete=False)
                write(tmp)
                if optional and not tmp.exists():
                    (self.path / name).unlink(missing_ok=True)
                    self.files = sorted(set(self.files) - {name, name + ".tmp"})
                    self._write_marker(complete=False)
                    return
                os.replace(tmp, self.path / name)
                self.files.remove(name + ".tmp")
                self._write_marker(complete=False)
            except OSError as exc:  # a full disk, ulimit -f, an I/O error
                tmp.unlink(missing_ok=True)
                (self.path / MARKER_TMP).unlink(missing_ok=True)
                raise OutputWriteError(
                    f"{self.path}: writing {name} failed ({exc.strerror or exc}); the runs "
                    "finished before are kept: --resume runs the rest once there is room"
                ) from None

    def write_rows(self, rows: list[dict[str, Any]]) -> str:
        """One part with ``rows`` (a finished task's); returns its name."""
        import pandas as pd

        name = _part_name(self.next_part)
        self.next_part += 1
        frame = pd.DataFrame(rows)
        self._commit(name, lambda p: frame.to_parquet(p, index=False))
        return name

    def rows(self):
        """Every row so far (a DataFrame, by run; a later row of a run replaces an earlier)."""
        return read_rows(self.path, self.files, self.n_runs)

    def finish(self, csv: bool = False, figure=None) -> Any:
        """``sweep.parquet`` (and ``sweep.csv``, and the figure ``figure(frame, path)``
        writes), then the parts removed; the marker says complete when every run has a row."""
        frame = self.rows()
        self._commit(RESULTS, lambda p: frame.to_parquet(p, index=False))
        if csv:
            self._commit(CSV, lambda p: frame.to_csv(p, index=False))
        if figure is not None and len(frame):
            self._commit(MAP, lambda p: figure(frame, p), optional=True)
        with hold_signals():
            for f in [f for f in self.files if _is_part(f)]:
                (self.path / f).unlink(missing_ok=True)
                self.files.remove(f)
            complete = len(frame) == self.n_runs
            self._write_marker(complete=complete)
        self.close()
        return frame

    def close(self) -> None:
        """Release the folder's lock (the sweep is done with it)."""
        if self.lock is not None:
            os.close(self.lock)
            self.lock = None

    def __del__(self) -> None:
        self.close()


def _definition_doc(target: Path, shown: str | os.PathLike[str]) -> dict[str, Any]:
    """``sweep.json`` of a folder to resume, checked: one line when it is not the JSON that
    :meth:`SweepFolder.create` wrote (a traceback before, issue 23)."""
    p = target / DEFINITION
    why = ""
    try:
        if p.stat().st_size > 16 << 20:  # [bytes] a definition is kilobytes
            why = "larger than 16 MiB"
        else:
            doc = json.loads(p.read_text(encoding="utf-8"))
            if not isinstance(doc, dict) or not isinstance(doc.get("definition"), dict):
                why = "no 'definition' object"
            elif not (isinstance(doc.get("runs"), int) and doc["runs"] >= 0):
                why = "no whole 'runs' count"
            else:
                return doc
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        why = f"not JSON ({type(exc).__name__})"
    raise OutputError(
        f"--resume: {Path(shown) / DEFINITION}: {why}; valid: the sweep.json `stance sweep` "
        "wrote, or start the sweep again in a new --out"
    )


def _run_count(doc: dict[str, Any], shown: Path) -> int:
    """The runs of the definition in ``doc`` (sweep.json), which must read back as a
    sweep and make as many runs as ``doc["runs"]`` says (a count changed by hand kept a
    finished sweep unfinished for ever, issue 23's fuzz tests)."""
    from stance.sweep.plan import from_json

    try:
        n = from_json(doc["definition"]).n_runs
    except Exception as exc:  # any JSON: KeyError, TypeError, AttributeError, StanceError...
        raise OutputError(
            f"--resume: {shown}: its definition does not read back ({type(exc).__name__}: "
            f"{str(exc)[:200]}); valid: the sweep.json `stance sweep` wrote, or start the "
            "sweep again in a new --out"
        ) from None
    if not isinstance(n, int) or n != doc["runs"]:
        raise OutputError(
            f"--resume: {shown}: says runs = {doc['runs']!r}, its definition makes "
            f"{_brief(n)}; valid: the sweep.json `stance sweep` wrote, or start the sweep "
            "again in a new --out"
        )
    return n


def _readable(p: Path) -> bool:
    try:
        import pyarrow.parquet as pq

        pq.read_metadata(p)
        return True
    except Exception:
        return False


def _rows_of(p: Path, n_runs: int | None, shown: str, resumable: bool = False):
    """The rows in ``p`` (a part or ``sweep.parquet``): a one-line OutputError when they are
    not a sweep's rows (no whole ``run`` in 0 .. runs - 1, no ``status``), or, unless
    ``resumable`` (--resume runs a truncated file's runs again), not readable Parquet.
    A KeyError, an ArrowInvalid or rows of run -1 and 99 before (issue 23's fuzz tests)."""
    import pandas as pd

    try:
        frame = pd.read_parquet(p)
    except Exception as exc:  # pyarrow's ArrowInvalid, OSError, ...
        if resumable:
            return None
        raise OutputError(
            f"{shown}: not readable Parquet ({type(exc).__name__}; truncated?); valid: the "
            "rows `stance sweep` wrote (--resume runs a truncated file's runs again)"
        ) from None
    why = ""
    if "run" not in frame or "status" not in frame:
        why = f"no {'run' if 'run' not in frame else 'status'} column"
    elif len(frame) and not pd.api.types.is_integer_dtype(frame["run"]):
        why = f"its run column holds {frame['run'].dtype}, not whole numbers"
    elif len(frame) and n_runs is not None and not frame["run"].between(0, n_runs - 1).all():
        bad = frame.loc[~frame["run"].between(0, n_runs - 1), "run"].iloc[0]
        why = f"a row of run {bad}, the sweep has runs 0 .. {n_runs - 1}"
    elif len(frame) and not frame["status"].isin(STATUSES).all():
        bad = frame.loc[~frame["status"].isin(STATUSES), "status"].iloc[0]
        why = f"a row of status {_brief_value(bad)}; valid statuses: {', '.join(STATUSES)}"
    if why:
        raise OutputError(
            f"{shown}: not a sweep's rows ({why}); valid: the rows `stance sweep` wrote, or "
            "start the sweep again in a new --out"
        )
    return frame


def _brief_value(x: Any) -> str:
    r = repr(x.item() if hasattr(x, "item") and getattr(x, "ndim", 1) == 0 else x)
    return r if len(r) <= 40 else r[:37] + "..."


def read_rows(folder: Path, files: list[str] | None = None, n_runs: int | None = None):
    """The rows of a sweep folder: ``sweep.parquet`` and the parts after it, one per run;
    a file that is not a sweep's rows is a one-line OutputError naming it."""
    import pandas as pd

    names = files if files is not None else sorted(os.listdir(folder))
    parts = [f for f in names if _is_part(f)]
    wanted = [RESULTS] if RESULTS in names else []
    frames = [
        _rows_of(folder / f, n_runs, str(folder / f))
        for f in wanted + sorted(parts)
        if (folder / f).is_file()
    ]
    if not frames:
        return pd.DataFrame({"run": pd.Series([], dtype="int64")})
    frame = (
        pd.concat([f for f in frames if len(f)], ignore_index=True)
        if any(len(f) for f in frames)
        else frames[0]
    )
    frame = frame.drop_duplicates("run", keep="last").sort_values("run", kind="stable")
    return frame.reset_index(drop=True)


def read_results(folder: str | os.PathLike[str]):
    """The results of a sweep folder as a pandas DataFrame (a finished or unfinished one)."""
    p = Path(folder)
    if read_marker(p) is None or not (p / DEFINITION).is_file():
        raise OutputError(f"{folder}: not a stance sweep folder (no {MARKER} and {DEFINITION})")
    return read_rows(p, n_runs=_stated_runs(p))


def _stated_runs(p: Path) -> int | None:
    """The run count of sweep.json when its definition makes that many runs; None where
    sweep.json is damaged (the rows are then read without the range check: a reader still
    gets the rows of a folder whose definition was lost)."""
    try:
        return _run_count(_definition_doc(p, p), p / DEFINITION)
    except OutputError:
        return None


def check_kept(
    frame: Any, columns: list[str], runs: list[tuple[Any, ...]], needed: list[str], where: Path
) -> None:
    """The rows ``--resume`` keeps are this sweep's: each one's axis values are its run's,
    and a run that went (``ok``) has the ``needed`` columns of this sweep's kind (check,
    simulation). Rows of another sweep's file, or of a definition changed by hand, were
    kept as this sweep's, or ended the report in a KeyError (issue 23's fuzz tests)."""
    if not len(frame):
        return
    missing = [c for c in columns if c not in frame]
    if not missing and (frame["status"] == "ok").any():
        missing = [c for c in needed if c not in frame]
    if missing:
        raise OutputError(
            f"--resume: {where}: its rows have no {missing[0]!r} column, which this sweep's "
            "rows have; valid: the folder this sweep wrote (another sweep's file?), or a new "
            "--out"
        )
    names = list(frame.columns)
    for row in frame.itertuples(index=False, name=None):
        r = dict(zip(names, row, strict=True))
        i = int(r["run"])
        for c, v in zip(columns, runs[i], strict=True):
            got = r[c]
            if not _same(got, v):
                raise OutputError(
                    f"--resume: {where}: the row of run {i} has {c} = {_brief_value(got)}, this "
                    f"sweep's run {i} has {c} = {_brief_value(v)}; valid: the rows this sweep "
                    "wrote (another sweep's file?), or a new --out"
                )


def _same(got: Any, want: Any) -> bool:
    """A value read back from Parquet is the run's value (NaN is NaN)."""
    import numpy as np
    import pandas as pd

    try:
        na = pd.isna(got), pd.isna(want)
        if all(isinstance(x, bool | np.bool_) for x in na) and na[0] and na[1]:
            return True
        return bool(got == want)
    except (TypeError, ValueError):  # an array, or a type without ==
        return False


def _first_difference(a: Any, b: Any, where: str = "") -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                return _first_difference(a.get(k), b.get(k), f"{where}.{k}" if where else k)
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            if x != y:
                return _first_difference(x, y, f"{where}[{i}]")
    return f"{where or 'the definition'} ({_brief(a)} there, {_brief(b)} here)"


def _brief(x: Any) -> str:
    r = json.dumps(x)
    return r if len(r) <= 60 else r[:57] + "..."
