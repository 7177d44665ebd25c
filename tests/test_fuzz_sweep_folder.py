"""Property tests (hypothesis): a damaged sweep folder is read, resumed or refused in one
line (issue 23, round three), beside the examples of tests/test_sweep.py.

Three real sweeps, made once: a finished one, an unfinished one (interrupted after two of
its three runs: two parts, the marker not complete) and another sweep whose rows are swapped
in. Copies of the first two are mutated: ``sweep.json`` and the marker replaced by random
JSON or bytes, keys deleted, values replaced (the definition, the run count, the file list),
Parquet files truncated, emptied, swapped for the other sweep's, replaced by random bytes or
by rows of random columns, parts and ``.tmp`` leftovers added (listed in the marker or not)
or removed. :func:`read_results` gives the rows or a StanceError;
:meth:`SweepFolder.resume` with the sweep's definition (or with none: the folder's own, as
``--resume`` with no axes) gives a folder or a StanceError, never another exception; a
resume that is accepted runs to completion (as ``stance sweep --resume`` does, its closing
report included) with one row per run, or refuses the folder's rows in one line.

The runs themselves are the real ones, each computed once and then taken from a cache, so
that a case costs the folder's reading and writing, not the feasibility checks.
"""

from __future__ import annotations

import functools
import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import stance.sweep.runner as runner
from stance.cli import main
from stance.errors import StanceError
from stance.outputs import MARKER
from stance.sweep.api import run_sweep
from stance.sweep.cli import _report
from stance.sweep.execute import InProcess
from stance.sweep.plan import from_json, prepare
from stance.sweep.store import RESULTS, SweepFolder, read_results

EXAMPLES = int(os.environ.get("STANCE_FUZZ_EXAMPLES", "300"))  # more: a longer hunt
FUZZ = settings(
    max_examples=max(EXAMPLES // 4, 20),
    deadline=None,  # a case that reruns runs not yet cached computes them (~0.2 s each)
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
SHORT = ["--grid", "duration=0.1", "--grid", "t_f=0.1"]  # the paper's shift, short: fast checks

_real_run_one = runner.run_one
_rows: dict[tuple[str, int, tuple[Any, ...]], dict[str, Any]] = {}


def cached_run_one(job: runner.Job, index: int, values: tuple[Any, ...]) -> dict[str, Any]:
    """The real row of a run, computed once a session."""
    key = (repr(job), index, tuple(map(repr, values)))
    if key not in _rows:
        _rows[key] = _real_run_one(job, index, values)
    return dict(_rows[key])


@functools.cache
def sweeps() -> dict[str, Path]:
    """The finished, the unfinished and the other sweep (made once a session)."""
    root = Path(tempfile.mkdtemp(prefix="stance-fuzz-sweep-"))
    out = {k: root / k for k in ("finished", "unfinished", "other")}
    argv = ["sweep", *SHORT, "--quiet", "--batch", "1"]
    assert main([*argv, "--dx", "0:0.01:2", "--out", str(out["finished"])]) == 0
    assert main([*argv, "--dx", "0.02:0.03:2", "--out", str(out["other"])]) == 0

    def interrupted(job: runner.Job, index: int, values: tuple[Any, ...]) -> dict[str, Any]:
        if index == 2:
            raise KeyboardInterrupt  # Ctrl-C during the third run
        return cached_run_one(job, index, values)

    runner.run_one = interrupted
    try:
        assert main([*argv, "--dx", "0:0.01:3", "--out", str(out["unfinished"])]) == 130
    finally:
        runner.run_one = _real_run_one
    assert sorted(p.name for p in out["unfinished"].glob("part-*")) == [
        "part-000000.parquet",
        "part-000001.parquet",
    ]
    return out


@pytest.fixture(scope="module", autouse=True)
def cached_runs():
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(runner, "run_one", cached_run_one)
        yield


json_values = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-3, 10**9),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=8),
        st.sampled_from(["dx", "sweep", "run", "part-000000.parquet", "sweep.parquet"]),
    ),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=8,
)
LISTED = ["part-000007.parquet", "part-x.parquet", "part-1.parquet", "sweep.parquet",
          "../outside.tmp", "", ".", "sweep.csv", "part-000001.parquet.tmp", "sweep.json"]  # fmt: skip


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    if not isinstance(node, dict | list):
        return []
    items = node.items() if isinstance(node, dict) else enumerate(node)
    out = []
    for k, v in items:
        out.append((*prefix, k))
        out += _paths(v, (*prefix, k))
    return out


def _edit_json(draw: st.DrawFn, doc: Any) -> Any:
    """``doc`` with a key deleted, a value replaced, or a value added, at a drawn path."""
    paths = _paths(doc)
    if not paths:
        return draw(json_values)
    *up, key = draw(st.sampled_from(paths))
    node = doc
    for k in up:
        node = node[k]
    op = draw(st.sampled_from(["delete", "replace", "replace", "add"]))
    if op == "delete":
        del node[key]
    elif op == "replace":
        node[key] = draw(json_values)
    elif isinstance(node, list):
        node.insert(key, draw(json_values))
    else:
        node[draw(st.text(min_size=1, max_size=6))] = draw(json_values)
    return doc


@st.composite
def damages(draw: st.DrawFn) -> tuple[str, list[tuple[str, Any]]]:
    """(which sweep, the edits): 1-3 of them, each a file and what becomes of it."""
    base = draw(st.sampled_from(["finished", "unfinished"]))
    files = [MARKER, "sweep.json"] + sorted(
        p.name for p in sweeps()[base].iterdir() if p.suffix == ".parquet"
    )
    edits = []
    for _ in range(draw(st.integers(1, 3))):
        name = draw(st.sampled_from(files + ["extra part", "extra tmp"]))
        if name in (MARKER, "sweep.json"):
            how = draw(st.sampled_from(["edit", "edit", "edit", "json", "bytes", "delete"]))
            if name == MARKER and how == "edit":
                how = draw(st.sampled_from(["edit", "list", "unlist", "complete"]))
            if name == "sweep.json" and how == "edit":
                how = draw(st.sampled_from(["edit", "edit", "runs"]))
        elif name.startswith("extra"):
            how = draw(st.sampled_from(["listed", "unlisted"]))
        else:
            how = draw(st.sampled_from(["truncate", "empty", "swap", "bytes", "frame", "delete"]))
        event(f"damage: {name.split('-')[0]} {how}")
        edits.append((name, (how, draw(st.randoms(use_true_random=False)))))
    return base, edits


def _random_frame(rnd) -> pd.DataFrame:
    n = rnd.randint(0, 3)
    cols: dict[str, Any] = {}
    for c in rnd.sample(["run", "status", "dx", "duration", "t_f", "feasible", "x"], 4):
        kind = rnd.choice(["int", "float", "str", "bool"])
        if kind == "int":
            cols[c] = [rnd.choice([-1, 0, 1, 2, 3, 99]) for _ in range(n)]
        elif kind == "float":
            cols[c] = [rnd.choice([0.0, 0.005, 0.01, float("nan"), 1e300]) for _ in range(n)]
        elif kind == "str":
            cols[c] = [rnd.choice(["ok", "error", "lost", "", "x"]) for _ in range(n)]
        else:
            cols[c] = [rnd.choice([True, False]) for _ in range(n)]
    return pd.DataFrame(cols)


def apply(folder: Path, edits: list[tuple[str, Any]], draw_json) -> None:
    for name, (how, rnd) in edits:
        p = folder / name
        marker = folder / MARKER
        if name.startswith("extra"):
            extra = rnd.choice(
                [f"part-00000{rnd.randint(1, 4)}.parquet"]
                if name == "extra part"
                else ["part-000002.parquet.tmp", "sweep.parquet.tmp", ".stance-run.tmp"]
            )
            source = sweeps()["other"] / RESULTS
            shutil.copy(source, folder / extra)
            if how == "listed" and marker.is_file():
                _listing(marker, lambda files, e=extra: [*files, e])
            continue
        if not p.is_file():
            continue
        if how == "delete":
            p.unlink()
        elif how == "bytes":
            p.write_bytes(rnd.randbytes(rnd.randint(0, 60)))
        elif how == "json":
            p.write_text(json.dumps(draw_json(rnd)))
        elif how in ("edit", "runs", "list", "unlist", "complete"):
            try:
                doc = json.loads(p.read_text())
            except ValueError:
                continue
            if how == "edit":
                doc = draw_json(rnd, doc)
            elif how == "runs" and isinstance(doc, dict):
                doc["runs"] = rnd.choice([-1, 0, 1, 2, 4, 10**9, 1.5, "3", True, None])
            elif how == "list" and isinstance(doc, dict) and isinstance(doc.get("files"), list):
                doc["files"].append(rnd.choice(LISTED))
            elif how == "unlist" and isinstance(doc, dict) and doc.get("files"):
                doc["files"].pop(rnd.randrange(len(doc["files"])))
            elif how == "complete" and isinstance(doc, dict):
                doc["complete"] = not doc.get("complete")
            p.write_text(json.dumps(doc))
        elif how == "truncate":
            p.write_bytes(p.read_bytes()[: rnd.randint(0, p.stat().st_size)])
        elif how == "empty":
            p.write_bytes(b"")
        elif how == "swap":
            shutil.copy(sweeps()["other"] / RESULTS, p)
        elif how == "frame":
            _random_frame(rnd).to_parquet(p, index=False)


def _listing(marker: Path, edit) -> None:
    try:
        doc = json.loads(marker.read_text())
        doc["files"] = edit(doc["files"])
    except (ValueError, TypeError, KeyError):
        return
    marker.write_text(json.dumps(doc))


def one_line(exc: StanceError) -> None:
    msg = str(exc)
    assert msg and "\n" not in msg, msg


def resume_total(folder: Path, definition: dict[str, Any] | None, capsys) -> str:
    """Resume ``folder`` as ``stance sweep --resume`` does: refused in one line, or run to
    completion with one row per run and the marker complete. What happened, for events."""
    try:
        sf = SweepFolder.resume(folder, definition)
    except StanceError as exc:
        one_line(exc)
        return "resume refused"
    try:
        d = from_json(sf.stored_definition or {})
        runs = prepare(d)
    except StanceError as exc:  # the folder's own definition, changed, refused by its checks
        sf.close()
        one_line(exc)
        return "resumed, definition refused"
    try:
        frame = run_sweep(d, runs, InProcess(), sf)
    except StanceError as exc:  # the folder's rows are not this sweep's
        one_line(exc)
        return "resumed, rows refused"
    assert frame["run"].tolist() == list(range(len(runs))), frame["run"].tolist()
    assert frame["status"].isin(["ok", "error"]).all()
    assert json.loads((folder / MARKER).read_text())["complete"] is True
    assert not [p.name for p in folder.iterdir() if p.name.endswith(".tmp")]
    again = read_results(folder)
    assert again["run"].tolist() == frame["run"].tolist()
    _report(frame, d, folder)  # the closing lines read the rows' columns
    capsys.readouterr()
    return "resumed to completion"


@FUZZ
@given(case=damages(), data=st.data(), own=st.booleans())
def test_a_damaged_sweep_folder_is_read_resumed_or_refused(case, data, own, capsys) -> None:
    base, edits = case
    folder = Path(tempfile.mkdtemp(prefix="stance-fuzz-case-")) / "sw"
    shutil.copytree(sweeps()[base], folder)

    def draw_json(rnd, doc=None):
        return data.draw(json_values) if doc is None else _edit_json(data.draw, doc)

    apply(folder, edits, draw_json)
    try:
        rows = read_results(folder)
    except StanceError as exc:
        one_line(exc)
        event("read_results refused")
    else:
        assert "run" in rows
        event("read_results read")
    definition = None if own else json.loads((sweeps()[base] / "sweep.json").read_text())
    event(resume_total(folder, definition and definition["definition"], capsys))
    shutil.rmtree(folder.parent)


def test_the_undamaged_sweeps_resume_to_completion(capsys) -> None:
    for base in ("finished", "unfinished"):
        folder = Path(tempfile.mkdtemp(prefix="stance-fuzz-case-")) / "sw"
        shutil.copytree(sweeps()[base], folder)
        assert resume_total(folder, None, capsys) == "resumed to completion"


# ----------------------------------------------------------- found by the generated cases


def _copy(base: str) -> Path:
    folder = Path(tempfile.mkdtemp(prefix="stance-fuzz-case-")) / "sw"
    shutil.copytree(sweeps()[base], folder)
    return folder


def _json_edit(name: str, fn):
    def edit(folder: Path) -> None:
        doc = json.loads((folder / name).read_text())
        fn(folder, doc)
        (folder / name).write_text(json.dumps(doc))

    return edit


def _rows_file(name: str, frame: dict[str, list[Any]]):
    return lambda folder: pd.DataFrame(frame).to_parquet(folder / name, index=False)


FOUND = [  # (id, sweep, damage, what the one line says) - each a traceback or a silent yes
    ("runs-99", "finished", _json_edit("sweep.json", lambda f, d: d.update(runs=99)),
     "sweep.json: says runs = 99, its definition makes 2"),
    ("runs-1", "unfinished", _json_edit("sweep.json", lambda f, d: d.update(runs=1)),
     "sweep.json: says runs = 1, its definition makes 3"),
    ("no-run-column", "finished", _rows_file(RESULTS, {"a": [1]}), "sweep.parquet: not a sweep's "
     "rows (no run column)"),
    ("no-status", "unfinished", _rows_file("part-000000.parquet", {"run": [0]}),
     "part-000000.parquet: not a sweep's rows (no status column)"),
    ("run-text", "finished", _rows_file(RESULTS, {"run": ["a"], "status": ["ok"]}),
     "its run column holds str, not whole numbers"),
    ("run-nan", "unfinished", _rows_file("part-000000.parquet", {"run": [math.nan], "status": ["ok"]}),
     "its run column holds float64, not whole numbers"),
    ("run-99", "finished", _rows_file(RESULTS, {"run": [99, -1], "status": ["ok", "ok"]}),
     "not a sweep's rows (a row of run 99, the sweep has runs 0 .. 1)"),
    ("status-int", "unfinished", _rows_file("part-000001.parquet", {"run": [1], "status": [3]}),
     "a row of status 3; valid statuses: ok, error, lost"),
    ("swapped", "finished", lambda f: shutil.copy(sweeps()["other"] / RESULTS, f / RESULTS),
     "the row of run 0 has dx = 0.02, this sweep's run 0 has dx = 0.0"),
    ("outside", "unfinished", _json_edit(MARKER, lambda f, d: d["files"].append("../out.tmp")),
     ".stance-run: lists '../out.tmp', not a file of the folder"),
    ("simulate", "finished", _json_edit("sweep.json", lambda f, d: d["definition"].update(
        simulate=True, check=False)), "its rows have no 'completed' column"),
]  # fmt: skip


@pytest.mark.parametrize("base,damage,says", [c[1:] for c in FOUND], ids=[c[0] for c in FOUND])
def test_found_a_damaged_sweep_folder_is_one_line(base, damage, says, capsys) -> None:
    """`stance sweep --resume` (the folder's own sweep) refuses in one line, exit 2, and a
    file outside the folder that the marker names is left alone (it was deleted)."""
    folder = _copy(base)
    (folder.parent / "out.tmp").write_text("not the sweep's")
    damage(folder)
    capsys.readouterr()  # the sweeps' own lines, when this test made them
    assert main(["sweep", "--out", str(folder), "--resume", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("stance: error: ") and says in err[0], err
    assert (folder.parent / "out.tmp").read_text() == "not the sweep's"


def test_found_a_listed_file_named_like_a_part_is_not_a_part(capsys) -> None:
    """`part-x.parquet` listed in the marker: int('x.parq') was a ValueError traceback."""
    folder = _copy("unfinished")
    shutil.copy(folder / "part-000000.parquet", folder / "part-x.parquet")
    _json_edit(MARKER, lambda f, d: d["files"].append("part-x.parquet"))(folder)
    assert main(["sweep", "--out", str(folder), "--resume", "--quiet"]) == 0
    assert read_results(folder)["run"].tolist() == [0, 1, 2]
    capsys.readouterr()


@pytest.mark.parametrize("content", [b"", b"PAR1 cut short"], ids=["empty", "cut"])
def test_found_read_results_of_an_unreadable_file_is_one_line(content) -> None:
    folder = _copy("finished")
    (folder / RESULTS).write_bytes(content)
    with pytest.raises(StanceError, match=r"sweep.parquet: not readable Parquet \(ArrowInvalid"):
        read_results(folder)


def test_found_a_sweep_whose_every_run_failed_finishes(tmp_path, capsys, monkeypatch) -> None:
    """No outcome to map: the map is left out. It was "writing sweep.png failed (No such
    file or directory) ... once there is room", exit 1, and the folder unfinished."""
    from stance.sweep.execute import failed_row

    monkeypatch.setattr(runner, "run_one", lambda job, i, v: failed_row(job, i, v, "error", "X"))
    out = tmp_path / "sw"
    assert main(["sweep", "--dx", "0:0.01:2", *SHORT, "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "no feasible in these results: no map" in err and "writing" not in err, err
    assert "2 runs failed" in err and not (out / "sweep.png").exists()
    marker = json.loads((out / MARKER).read_text())
    assert marker["complete"] is True and "sweep.png" not in marker["files"]
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "sweep.json", RESULTS]
