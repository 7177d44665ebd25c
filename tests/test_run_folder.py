"""A run folder is checked once, before any reader uses it (stance.report.run_folder).

Every broken folder of issue 23's list, through both readers on the command line (``stance
view --html`` and ``stance compare``): exit 2, one line naming the file and what is wrong,
nothing written. Then generated cases (hypothesis): a real run's log and summary with its
arrays reshaped, reordered, poisoned with NaN or inf, or dropped, and its metadata entries
replaced by random JSON values; the folder is refused with a StanceError or every reader
(the viewer's frames, the compare table and figure) takes it without another exception.
"""

from __future__ import annotations

import functools
import json
import math
import os
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from stance.cli import main
from stance.errors import StanceError
from stance.model.build import RobotModel
from stance.model.description import default_robot_path
from stance.report import compare
from stance.report.run_folder import MAX_SUMMARY_BYTES, load_run
from stance.runlog import RunLog
from stance.scenario import load_scenario
from stance.sim import simulate
from stance.sim_cli import write_run
from stance.view.frames import run_frames
from stance.view.solids import visual_model

EXAMPLES = int(os.environ.get("STANCE_FUZZ_EXAMPLES", "300"))
FUZZ = settings(
    max_examples=max(EXAMPLES // 3, 20),
    deadline=5000,  # [ms]: a case reads a log and builds frames
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


@functools.cache
def short_run() -> Path:
    """The paper's scenario for 0.05 s (51 rows): a real run folder, small."""
    scenario = load_scenario("paper").with_overrides(duration=0.05)
    robot = RobotModel.load(scenario.robot)
    d = Path(tempfile.mkdtemp(prefix="stance-run-folder-")) / "run"
    write_run(simulate(scenario, robot, progress=False), d, robot, figures=False)
    return d


def _copy(tmp_path: Path, name: str = "broken") -> Path:
    run = tmp_path / name
    shutil.copytree(short_run(), run)
    return run


def _edit_log(run: Path, edit) -> None:
    log = RunLog.load(run / "log.npz")
    edit(log)
    log.save(run / "log.npz")


def _refused(run: Path, tmp_path: Path, capsys, says: str) -> None:
    """Both readers refuse ``run`` with one line that contains ``says``; nothing written."""
    good = short_run()
    for args, out in (
        (["view", str(run), "--html", str(tmp_path / "p.html")], tmp_path / "p.html"),
        (["compare", str(good), str(run), "--out", str(tmp_path / "cmp")], tmp_path / "cmp"),
    ):
        rc = main(args)
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2, (args, err)
        assert err[-1].startswith("stance: error: ") and says in err[-1], err
        assert "Traceback" not in "\n".join(err) and len(err) <= 2  # a progress line first
        assert not out.exists()


def _set(key: str, fn):
    def edit(log: RunLog) -> None:
        log.arrays[key] = fn(log.arrays[key].copy())

    return edit


def _nan_at(i: int, value: float):
    def put(x: np.ndarray) -> np.ndarray:
        x.reshape(len(x), -1)[i, 0] = value
        return x

    return put


def _meta(**entries):
    def edit(log: RunLog) -> None:
        log.meta.update(entries)

    return edit


BROKEN_LOGS = [
    ("t-nan", _set("t", _nan_at(5, math.nan)), "array 't' is NaN or infinite at row 5"),
    ("t-decreasing", _set("t", lambda t: t[::-1].copy()), "t does not increase at row 1"),
    ("t-constant", _set("t", lambda t: np.zeros_like(t)), "t does not increase at row 1"),
    ("lengths", _set("zmp", lambda z: z[:10]), "array 'zmp' has shape (10, 2)"),
    ("q-nan", _set("q", _nan_at(3, math.nan)), "array 'q' is NaN or infinite at row 3"),
    ("q-inf", _set("q", _nan_at(0, math.inf)), "array 'q' is NaN or infinite at row 0"),
    ("floor-text", _meta(floor_z="abc"), "meta floor_z is 'abc'; valid: a finite number"),
    ("one-foot", _meta(feet=["right"]), "meta feet names 1, the log's arrays have 2 feet"),
    ("wrenches-1", _set("wrenches", lambda w: w[:, :1]), "array 'wrenches' has shape (51, 1, 6)"),
    ("phase-foot", _meta(phases=[{"t_start": 0, "contacts": ["nose"]}]), "contacts is ['nose']"),
    ("q-text", _set("q", lambda q: q.astype(str)), "array 'q' holds <U"),
    ("mass-0", _meta(total_mass=0), "meta total_mass is 0; valid: a positive number"),
    ("names", _meta(joint_names=["a"] * 18), "meta joint_names names one twice"),
]


@pytest.mark.parametrize("edit,says", [c[1:] for c in BROKEN_LOGS], ids=[c[0] for c in BROKEN_LOGS])
def test_a_broken_log_is_refused_by_every_reader(tmp_path, capsys, edit, says) -> None:
    run = _copy(tmp_path)
    _edit_log(run, edit)
    _refused(run, tmp_path, capsys, says)


def test_a_meta_that_is_not_an_object_is_refused(tmp_path, capsys) -> None:
    run = _copy(tmp_path)
    log = RunLog.load(run / "log.npz")
    np.savez_compressed(run / "log.npz", meta=np.array("[1, 2]"), **log.arrays)
    _refused(run, tmp_path, capsys, "meta must be a JSON object, got list")


@pytest.mark.parametrize("content", [b"", b"PK\x05\x06" + bytes(18)], ids=["no-bytes", "no-member"])
def test_an_empty_log_is_refused(tmp_path, capsys, content) -> None:
    run = _copy(tmp_path)
    (run / "log.npz").write_bytes(content)
    _refused(run, tmp_path, capsys, "log.npz")


def test_a_header_that_declares_more_than_memory_is_refused_before_reading(
    tmp_path, capsys
) -> None:
    """A 300-byte .npz whose t declares 10**13 rows: refused from its header, not allocated."""
    run = _copy(tmp_path)
    header = "{'descr': '<f8', 'fortran_order': False, 'shape': (10000000000000,), }"
    npy = b"\x93NUMPY\x01\x00" + len(header.ljust(117) + "\n").to_bytes(2, "little")
    npy += (header.ljust(117) + "\n").encode()
    with zipfile.ZipFile(run / "log.npz", "w") as zf:
        zf.writestr("t.npy", npy)
    _refused(run, tmp_path, capsys, "of memory this machine has free")


def test_text_where_the_summary_has_numbers_is_refused(tmp_path, capsys) -> None:
    run = _copy(tmp_path)
    summary = json.loads((run / "summary.json").read_text())
    summary["zmp_min_margin_m"] = "wide"
    (run / "summary.json").write_text(json.dumps(summary))
    _refused(run, tmp_path, capsys, "zmp_min_margin_m is 'wide'; valid: number")


def test_a_sparse_2_gb_summary_is_refused_unread(tmp_path, capsys) -> None:
    run = _copy(tmp_path)
    with open(run / "summary.json", "r+b") as fh:
        fh.truncate(2 * 2**30)  # sparse: no disk used
    assert (run / "summary.json").stat().st_size > MAX_SUMMARY_BYTES
    _refused(run, tmp_path, capsys, "not a run summary (one is a few kB")


def test_a_walks_folder_passes_the_check(tmp_path, capsys) -> None:
    """A walk's arrays, meta (its plan) and summary (its own entries) are what the check
    expects, as the paper run's are (every test above starts from one)."""
    out = tmp_path / "walk"
    argv = ["walk", "--steps", "2", "--duration", "0.4", "--out", str(out), "--no-figures"]
    assert main([*argv, "--quiet"]) == 0  # 0.4 s of it: the walk's plan, arrays and entries
    run = load_run(out)
    assert run.log.meta["motion"] == "walk" and len(run.log) == 401
    assert run.log.meta["plan"]["steps"] and "steps_planned" in run.summary


# ----------------------------------------------------------------------------- fuzz

json_values = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(10**6), 10**6),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=8),
        st.sampled_from(["right", "left", "paper"]),
    ),
    lambda inner: (
        st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=10,
)
ARRAY_EDITS = ("drop", "rows", "columns", "nan", "inf", "reverse", "flat", "int", "bool")


@st.composite
def broken_logs(draw: st.DrawFn) -> tuple[dict, dict]:
    log = RunLog.load(short_run() / "log.npz")
    arrays, meta = dict(log.arrays), dict(log.meta)
    for _ in range(draw(st.integers(1, 3))):
        if draw(st.booleans()):
            key = draw(st.sampled_from(sorted(arrays)))
            x, how = arrays[key], draw(st.sampled_from(ARRAY_EDITS))
            if how == "drop":
                del arrays[key]
                continue
            x = x.copy()
            if how == "rows":
                x = x[: draw(st.integers(0, len(x) + 3))]
            elif how == "columns" and x.ndim > 1:
                x = x[:, : draw(st.integers(0, x.shape[1]))]
            elif how in ("nan", "inf") and x.size:
                x.reshape(-1)[draw(st.integers(0, x.size - 1))] = (
                    math.nan if how == "nan" else -math.inf
                )
            elif how == "reverse":
                x = x[::-1]
            elif how == "flat":
                x = x.reshape(-1)
            elif how in ("int", "bool"):
                x = x.astype(how)
            arrays[key] = x
        else:
            key = draw(st.sampled_from(sorted(meta)))
            meta[key] = draw(json_values)
    return arrays, meta


@functools.cache
def _robot() -> tuple[RobotModel, object]:
    path = default_robot_path()
    robot = RobotModel.load(path)
    return robot, visual_model(robot, Path(path))


@given(case=broken_logs())
@FUZZ
def test_a_mutated_run_folder_is_refused_or_read_by_every_reader(case, tmp_path_factory) -> None:
    arrays, meta = case
    run = tmp_path_factory.mktemp("fuzz") / "run"
    shutil.copytree(short_run(), run)
    RunLog(arrays, meta).save(run / "log.npz")
    try:
        loaded = load_run(run)
    except StanceError:
        event("refused")
        return
    event("read")
    robot, visuals = _robot()
    try:
        run_frames(loaded.log, robot.model, visuals)
    except StanceError:
        pass  # the viewer's own check: the robot does not fit the log
    table = compare.compare_table([loaded, loaded])
    compare.format_table(compare.run_names([loaded, loaded]), table)
    compare.write_json([loaded, loaded], table, run / "compare.json")
