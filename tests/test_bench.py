"""``stance bench --short``: it runs, reports every number, and checks agreement.

No timing is asserted (a busy CI machine must not fail): only that the numbers exist, are
positive and consistent with each other, and that the compiled step agrees with Python.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from stance.cli import main
from stance.fast import library as fast

KEYS = (
    "ours_step_us",
    "ours_dynamics_us",
    "mujoco_step_us",
    "pinocchio_constraint_us",
    "ratio_vs_mujoco",
    "ratio_dynamics_vs_pinocchio",
)


def _bench(capsys, *args: str) -> tuple[int, dict]:
    code = main(["bench", "--short", "--json", *args])
    return code, json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def short_json():
    """One short run for the module (captured by hand: capsys is function-scoped)."""
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["bench", "--short", "--json"])
    return code, json.loads(buf.getvalue())


def test_short_bench_reports_the_issue_keys(short_json):
    code, r = short_json
    assert code == 0
    for key in KEYS:
        assert isinstance(r[key], float) and r[key] > 0, key
    assert r["short"] is True and r["rounds"] >= 1
    assert r["machine"]["cores"] >= 1 and r["machine"]["cpu"]
    assert r["mujoco_contacts"] > 0  # MuJoCo stepped the scene with its sole contacts
    # the Python step is the slow reference, timed in the same run
    assert r["python_step_us"] > r["python_dynamics_us"] > 0


def test_short_bench_numbers_are_the_medians_of_its_rounds(short_json):
    _, r = short_json
    rounds = {k: np.array(v) for k, v in r["rounds_us"].items()}
    ours = "compiled_step" if r["engine"] == "compiled" else "python_step"
    dyn = "compiled_dynamics" if r["engine"] == "compiled" else "python_dynamics"
    assert all(len(v) == r["rounds"] for v in rounds.values() if len(v))
    assert r["ours_step_us"] == pytest.approx(np.median(rounds[ours]), rel=1e-12)
    assert r["mujoco_step_us"] == pytest.approx(np.median(rounds["mujoco_step"]), rel=1e-12)
    ratio = np.median(rounds[ours] / rounds["mujoco_step"])  # per-round ratios, then median
    assert r["ratio_vs_mujoco"] == pytest.approx(ratio, rel=1e-12)
    ratio = np.median(rounds[dyn] / rounds["pinocchio_constraint"])
    assert r["ratio_dynamics_vs_pinocchio"] == pytest.approx(ratio, rel=1e-12)


def test_short_bench_times_the_compiled_step_and_checks_agreement(compiled_library, short_json):
    _, r = short_json
    assert r["engine"] == "compiled" and r["compiled_unavailable"] is None
    ag = r["agreement"]
    assert ag["agree"] and ag["events_equal"]
    assert ag["max_abs_diff"] <= ag["tolerance"] == 1e-10
    assert set(ag["max_abs_diff_by_array"]) >= {"q", "v", "wrenches", "zmp"}


def test_short_bench_has_the_inverse_dynamics_and_lift_foot_rows(compiled_library, short_json):
    """The compiled inverse-dynamics law and the lift-foot scenario (contact schedule) get
    their own rows and ratios against mj_step of the same rounds; the inverse-dynamics run
    agrees with Python too."""
    _, r = short_json
    rounds = {k: np.array(v) for k, v in r["rounds_us"].items()}
    for row, key in (
        ("ours_id_step_us", "compiled_id_step"),
        ("ours_lift_step_us", "compiled_lift_step"),
    ):
        assert len(rounds[key]) == r["rounds"] and r[row] > 0
        assert r[row] == pytest.approx(np.median(rounds[key]), rel=1e-12)
    ratio = np.median(rounds["compiled_id_step"] / rounds["mujoco_step"])
    assert r["ratio_id_vs_mujoco"] == pytest.approx(ratio, rel=1e-12)
    ratio = np.median(rounds["compiled_lift_step"] / rounds["mujoco_step"])
    assert r["ratio_lift_vs_mujoco"] == pytest.approx(ratio, rel=1e-12)
    ag = r["agreement_id"]
    assert ag["agree"] and ag["events_equal"] and ag["max_abs_diff"] <= 1e-10


def test_short_bench_has_the_qp_rows(compiled_library, short_json):
    """The QP law a tick, compiled and Python, on the same states in the same rounds as
    mj_step, beside issue 26's goal of 3 x; the compiled loop under the QP law; and the
    QP run agrees with Python."""
    _, r = short_json
    rounds = {k: np.array(v) for k, v in r["rounds_us"].items()}
    for row, key in (
        ("qp_law_us", "compiled_qp_law"),
        ("python_qp_law_us", "python_qp_law"),
        ("ours_qp_step_us", "compiled_qp_step"),
    ):
        assert len(rounds[key]) == r["rounds"] and r[row] > 0
        assert r[row] == pytest.approx(np.median(rounds[key]), rel=1e-12)
    for ratio_key, key in (
        ("ratio_qp_law_vs_mujoco", "compiled_qp_law"),
        ("ratio_python_qp_law_vs_mujoco", "python_qp_law"),
        ("ratio_qp_step_vs_mujoco", "compiled_qp_step"),
    ):
        ratio = np.median(rounds[key] / rounds["mujoco_step"])
        assert r[ratio_key] == pytest.approx(ratio, rel=1e-12), ratio_key
    assert r["qp_law_goal_ratio"] == 3.0  # issue 26's
    assert r["qp_law_goal_met"] == (r["ratio_qp_law_vs_mujoco"] <= 3.0)
    ag = r["agreement_qp"]
    assert ag["agree"] and ag["events_equal"] and ag["max_abs_diff"] <= 1e-10


def test_bench_without_the_library_times_python_and_says_so(capsys, monkeypatch, tmp_path):
    monkeypatch.setenv("STANCE_FAST_DIR", str(tmp_path))
    fast._library.cache_clear()
    try:
        code, r = _bench(capsys)
    finally:
        monkeypatch.undo()
        fast._library.cache_clear()
    assert code == 0
    assert r["engine"] == "python" and "not built" in r["compiled_unavailable"]
    assert r["ours_step_us"] == r["python_step_us"]
    assert "agreement" not in r and "agreement_id" not in r
    assert r["ours_id_step_us"] is None and r["ratio_id_vs_mujoco"] is None
    assert r["qp_law_us"] is None and r["qp_law_goal_met"] is None
    assert r["python_qp_law_us"] > 0  # the Python law is timed anyway
    for key in KEYS:
        assert r[key] > 0, key


def test_bench_text_report_and_profile(compiled_library, capsys):
    assert main(["bench", "--short", "--profile"]) == 0
    out = capsys.readouterr().out
    texts = ("(a) our closed-loop step [compiled]", "ratio a/c", "agree", "profile [us]")
    for text in (*texts, "QP law a tick [compiled]", "QP law a tick [Python]"):
        assert text in out, text
