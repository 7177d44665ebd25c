"""stance sweep in this process: keys, grids, rows, failures as rows, the folder, --resume,
maps, one-line refusals. (On Dask: tests/test_sweep_dask.py.)"""

from __future__ import annotations

import csv
import json

import numpy as np
import pandas as pd
import pytest

from stance.cli import main
from stance.errors import ScenarioError
from stance.scenario import MOTIONS
from stance.scenario_keys import TABLES
from stance.sweep import parse_grid, read_results, sweep
from stance.sweep.keys import ALIASES, resolve_key, scenario_keys
from stance.sweep.plan import Definition, axis_from_values, parse_axis, parse_random
from stance.sweep.store import MARKER_TMP

# the paper's weight shift, short, on the compiled step (joint limits are not compiled)
SHORT = ["--grid", "contact.joint_limits=false", "--grid", "duration=0.1", "--grid", "t_f=0.1"]


def test_parse_grid():
    np.testing.assert_allclose(parse_grid("0:0.06:4", "dx"), [0, 0.02, 0.04, 0.06])
    np.testing.assert_allclose(parse_grid("0.01", "dx"), [0.01])
    for bad in ("0:1", "a:b:c", "0:1:0"):
        with pytest.raises(ScenarioError, match="START:STOP:COUNT"):
            parse_grid(bad, "dx")


def test_sweep_writes_csv_and_map(tmp_path, capsys):
    out = tmp_path / "sw"
    argv = ["sweep", "--dx", "0.02:0.05:2", "--dy", "0.02", "--out", str(out), "--quiet", "--csv"]
    assert main(argv) == 0
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert [r["feasible"] for r in rows] == ["True", "False"]  # 0.05 m is the paper's case
    assert float(rows[1]["first_failure_t"]) > 0
    assert (out / "sweep.png").stat().st_size > 1000
    assert "1 of 2 grid points feasible" in capsys.readouterr().out
    assert read_results(out)["feasible"].tolist() == [True, False]


def test_sweep_bad_grid_is_one_line(capsys):
    assert main(["sweep", "--dx", "0:1", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--dx" in err[0]


# ----------------------------------------------------------------------------- keys


def test_every_scenario_key_is_an_axis():
    keys = scenario_keys()
    assert len(keys) == sum(len(t) for t in TABLES.values())
    for name, field in keys.items():
        assert resolve_key(name, "--grid").field == field
    for name in ("initial.q", "lift.step", "mujoco.solref"):  # lists: by element
        key = resolve_key(f"{name}.1", "--grid")
        assert (key.field, key.index) == (keys[name], 1)
    for alias, canonical in ALIASES.items():
        assert resolve_key(alias, "--grid").canonical == canonical
    k = resolve_key("robot.r_knee.mass_scale", "--grid")
    assert (k.joint, k.quantity, k.is_perturbation) == ("r_knee", "mass_scale", True)


@pytest.mark.parametrize(
    "spec, needles",
    [
        ("knee_gain=1:2:3", ["unknown key", "valid: dx, dy", "trajectory.dx", "control.kp",
                             "qp.torso_height", "robot.<joint>.mass_scale", "robot.friction_scale"]),
        ("initial.q=1,2", ["run 0 of 2 (initial.q=1)", "initial.q: got 1.0; valid: a list"]),
        ("dx=0:1", ["--grid dx=0:1", "START:STOP:COUNT"]),
        ("dx=a,b", ["'a' is not a finite number"]),
        ("contact.joint_limits=maybe", ["true or false"]),
        ("law=paper,fuzzy", ["control.law", "valid: paper, inverse-dynamics, qp"]),
        ("robot.knee.mass_scale=1.1", ["no joint 'knee'", "valid: root, r_hip_yaw"]),
        ("dx", ["KEY=START:STOP:COUNT"]),
    ],
)  # fmt: skip
def test_bad_axes_are_refused_in_one_line(spec, needles, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "--grid", spec, "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    for n in needles:
        assert n in err[0], (n, err[0])
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_a_mujoco_sweep_perturbs_the_mujoco_model(tmp_path, monkeypatch):
    """robot.<joint>.* reaches MuJoCo's model too (stance.engines.mujoco.perturb_model): a
    heavier knee changes the MuJoCo run; the nominal scale is the plain run."""
    import pandas as pd

    monkeypatch.chdir(tmp_path)
    argv = ["sweep", "--simulate", "--grid", "engine=mujoco", "--grid", "duration=0.02"]
    argv += ["--grid", "t_f=0.02", "--grid", "robot.r_knee.mass_scale=1.0,3.0", "--quiet"]
    assert main([*argv, "--out", "out"]) == 0
    rows = pd.read_parquet("out/sweep.parquet").sort_values("robot.r_knee.mass_scale")
    assert list(rows["status"]) == ["ok", "ok"]
    nominal, heavy = (rows.iloc[i] for i in (0, 1))
    assert heavy["vertical_force_max_n"] > nominal["vertical_force_max_n"] + 0.5  # MuJoCo's floor
    assert heavy["torso_final_error_m.2"] != nominal["torso_final_error_m.2"]


def test_walk_selects_the_walk_scenario_once_it_exists(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    if "walk" not in MOTIONS:  # issue 13 not merged yet: one clear line, nothing faked
        assert main(["sweep", "--walk", "--grid", "dt=0.001"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "not in stance yet" in err[0]
    else:
        from stance.sweep.api import walk_scenario

        assert walk_scenario()  # a shipped scenario of the walk motion


def test_runs_are_the_grid_in_c_order_then_the_draws():
    from stance.scenario import load_scenario

    d = Definition(
        load_scenario("paper"),
        (parse_axis("dx=0:0.02:3"), parse_axis("law=paper,qp")),
        (parse_random("dy=0:0.01"),),
        samples=2,
        seed=7,
    )
    runs = d.runs()
    assert d.n_runs == len(runs) == 12
    assert [r[:2] for r in runs[:4]] == [(0.0, "paper"), (0.0, "paper"), (0.0, "qp"), (0.0, "qp")]
    draws = [r[2] for r in runs[:2]]
    assert all(r[2] == draws[i % 2] for i, r in enumerate(runs))  # paired: the same draws
    assert runs == d.runs() and all(0 <= x <= 0.01 for x in draws)
    other = Definition(d.scenario, d.axes, d.randoms, samples=2, seed=8).runs()
    assert [r[2] for r in other[:2]] != draws


def test_the_run_cap_names_the_axes(capsys):
    argv = ["sweep", "--grid", "dx=0:0.01:40", "--grid", "dy=0:0.01:30", "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "40 (--grid dx) x 30 (--grid dy) = 1,200 points" in err and "--max-runs" in err


# ----------------------------------------------------------------------------- rows


def test_library_sweep_of_the_lift_foot_motion():
    """Any motion's own keys are axes: the lift-foot scenario's [lift] table, today."""
    grid = {
        "lift.height": [0.01, 0.02],
        "dt": 0.002,
        "lift.shift_time": 0.06,
        "lift.rise_time": 0.04,
        "lift.hold": 0.0,
        "lift.lower_time": 0.04,
        "lift.return_time": 0.06,
        "duration": 0.2,
    }
    df = sweep("lift-foot", grid=grid)
    assert isinstance(df, pd.DataFrame) and len(df) == 2
    assert (df["status"] == "ok").all(), df["error"].tolist()
    assert df["motion"].tolist() == ["lift-foot"] * 2
    assert df["lift.height"].tolist() == [0.01, 0.02]
    events = [json.loads(e) for e in df["events"]]
    assert all({"lift-off", "touch-down"} <= {e["kind"] for e in ev} for ev in events)
    margin = df["zmp_min_margin_m"].to_numpy()  # this lift is brutal: 40 ms up, 40 ms down
    assert margin[1] < margin[0]  # twice as high in the same time asks more of the floor


def test_failed_runs_are_rows_with_their_failure(tmp_path, capsys):
    out = tmp_path / "sw"
    argv = ["sweep", "--simulate", *SHORT, "--grid", "actuation=torque,servo",
            "--step", "compiled", "--out", str(out), "--quiet"]  # fmt: skip
    assert main(argv) == 1  # a run failed: exit 1, and its row says why
    df = read_results(out)
    assert df["status"].tolist() == ["ok", "error"]
    # the paper's motion in 0.1 s is too fast for the servos' goals at the player's 38 Hz
    # (stance.run.goal_stream: its resampling would leave the file's path)
    assert "servo goals at 38 Hz" in df["error"][1] and pd.isna(df["error"][0])
    assert df["completed"][0] and pd.isna(df["completed"][1])
    assert "1 run failed" in capsys.readouterr().err


def test_perturbations_and_friction_are_rows(tmp_path):
    df = sweep(
        "paper",
        grid={
            "robot.r_knee.mass_scale": [1.0, 2.0],
            "robot.friction_scale": [1.0, 0.5],
            "contact.joint_limits": False,
            "duration": 0.1,
            "t_f": 0.1,
        },
    )
    assert (df["status"] == "ok").all(), df["error"].tolist()
    w = df["weight_n"].to_numpy()
    assert w[0] == w[1] < w[2] == w[3]
    assert df["friction_coefficient"].tolist() == [0.8, 0.4, 0.8, 0.4]
    assert df["step"].eq("compiled").all()


# ----------------------------------------------------------------------------- the folder


def _parts(out):
    return sorted(p.name for p in out.glob("part-*.parquet"))


def test_interrupted_sweep_keeps_its_rows_and_resume_runs_the_rest(tmp_path, capsys, monkeypatch):
    import stance.sweep.runner as runner

    out = tmp_path / "sw"
    argv = ["sweep", "--simulate", *SHORT, "--grid", "dx=0:0.03:6", "--batch", "1", "--out",
            str(out), "--quiet"]  # fmt: skip
    real = runner.run_one

    def interrupted(job, index, values):
        if index == 3:
            raise KeyboardInterrupt  # Ctrl-C during the fourth run
        return real(job, index, values)

    monkeypatch.setattr(runner, "run_one", interrupted)
    assert main(argv) == 130
    assert "3 of 6 runs kept" in capsys.readouterr().err
    assert _parts(out) == ["part-000000.parquet", "part-000001.parquet", "part-000002.parquet"]
    marker = json.loads((out / ".stance-run").read_text())
    assert marker["complete"] is False and "part-000002.parquet" in marker["files"]
    before = read_results(out)
    assert before["run"].tolist() == [0, 1, 2]
    # a new sweep may not replace an unfinished one by accident
    assert main(argv) == 2
    assert "--resume" in capsys.readouterr().err
    # another sweep may not resume it
    assert main([*argv[:-3], "--grid", "dy=0.01", "--out", str(out), "--resume", "--quiet"]) == 2
    assert "differs" in capsys.readouterr().err
    monkeypatch.setattr(runner, "run_one", real)
    ran: list[int] = []

    def counting(job, index, values):
        ran.append(index)
        return real(job, index, values)

    monkeypatch.setattr(runner, "run_one", counting)
    assert main([*argv, "--resume"]) == 0
    assert ran == [3, 4, 5]  # only the missing ones
    after = read_results(out)
    assert after["run"].tolist() == list(range(6)) and (after["status"] == "ok").all()
    pd.testing.assert_frame_equal(after.iloc[:3][before.columns], before)  # kept as they were
    assert _parts(out) == [] and (out / "sweep.parquet").is_file()
    assert json.loads((out / ".stance-run").read_text())["complete"] is True
    # --resume with no axis finishes the folder's own sweep (here: nothing left)
    ran.clear()
    assert main(["sweep", "--out", str(out), "--resume", "--quiet"]) == 0 and ran == []


def test_resume_after_a_kill_mid_write(tmp_path, capsys):
    """SIGKILL can cut a part's write: its .tmp (listed in the marker) is removed, a part
    that cannot be read is run again; the folder never holds a file the marker lacks."""
    out = tmp_path / "sw"
    argv = ["sweep", "--simulate", *SHORT, "--grid", "dx=0:0.03:3", "--batch", "1", "--out",
            str(out), "--quiet"]  # fmt: skip
    assert main(argv) == 0
    frame = read_results(out)
    (out / "sweep.parquet").unlink()
    frame.iloc[[0]].to_parquet(out / "part-000000.parquet")
    (out / "part-000001.parquet").write_bytes(b"PAR1 cut short")
    (out / "part-000002.parquet.tmp").write_bytes(b"half")
    marker = json.loads((out / ".stance-run").read_text())
    names = ["part-000000.parquet", "part-000001.parquet", "part-000002.parquet.tmp"]
    marker |= {"complete": False, "files": [*marker["files"], *names, MARKER_TMP]}
    (out / ".stance-run").write_text(json.dumps(marker))
    assert main([*argv, "--resume"]) == 0
    again = read_results(out)
    assert again["run"].tolist() == [0, 1, 2] and (again["status"] == "ok").all()
    assert sorted(p.name for p in out.iterdir()) == [
        ".stance-run",
        "sweep.json",
        "sweep.parquet",
        "sweep.png",
    ]
    cols = ["zmp_min_margin_m", "torso_tracking_rms_m"]
    np.testing.assert_array_equal(again[cols].to_numpy(), frame[cols].to_numpy())


def test_maps_of_one_two_and_more_axes(tmp_path):
    from stance.sweep.maps import plot_map

    rng = np.random.default_rng(1)
    n = 24
    frame = pd.DataFrame(
        {
            "run": range(n),
            "dx": np.repeat([0.0, 0.01, 0.02, 0.03], 6),
            "dy": np.tile([0.0, 0.01, 0.02], 8),
            "law": ["paper", "qp"] * 12,
            "status": ["ok"] * (n - 1) + ["error"],
            "zmp_min_margin_m": rng.uniform(0.01, 0.03, n),
            "feasible": rng.uniform(size=n) > 0.5,
            "first_failure_t": rng.uniform(size=n),
        }
    )
    for axes, outcome in (
        (["dx"], "zmp_min_margin_m"),
        (["dx"], "feasible"),
        (["dx", "dy"], "feasible"),
        (["dx", "law"], "zmp_min_margin_m"),
        (["dx", "dy", "law"], "zmp_min_margin_m"),
        (["dx", "dy", "law"], "feasible"),
    ):
        path = tmp_path / f"{'-'.join(axes)}-{outcome}.png"
        plot_map(frame, axes, outcome, path, "test")
        assert path.stat().st_size > 5000


def test_map_outcome_is_checked_before_running(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "--simulate", *SHORT, "--map", "feasible"]) == 2
    assert "--check" in capsys.readouterr().err
    assert main(["sweep", "--simulate", *SHORT, "--map", "wobble"]) == 2
    assert "valid: feasible, contacts-feasible" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_axis_from_python_values():
    a = axis_from_values("law", ["paper", "qp"])
    assert a.values == ("paper", "qp")
    assert axis_from_values("dx", "0:0.02:3").values == (0.0, 0.01, 0.02)
    assert axis_from_values("contact.joint_limits", False).values == (False,)
    with pytest.raises(ScenarioError, match="valid: a float value"):
        axis_from_values("dx", [True])


def test_a_sweep_killed_by_sigkill_keeps_its_parts_and_resumes(tmp_path):
    """A real process, killed without warning mid-sweep: what it finished is there, the
    folder is still stance's, and --resume completes it."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "sw"
    argv = [sys.executable, "-m", "stance.cli", "sweep", "--simulate", *SHORT, "--grid",
            "dx=0:0.03:12", "--batch", "1", "--step", "python", "--out", str(out), "--quiet"]  # fmt: skip
    p = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while len(_parts(out)) < 2 and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.02)
        os.kill(p.pid, signal.SIGKILL)  # the process this test started
    finally:
        p.wait()
    kept = read_results(out)
    assert 2 <= len(kept) < 12 and (kept["status"] == "ok").all()
    assert json.loads((out / ".stance-run").read_text())["complete"] is False
    assert main(["sweep", "--out", str(out), "--resume", "--quiet"]) == 0
    done = read_results(out)
    assert done["run"].tolist() == list(range(12)) and (done["status"] == "ok").all()
    pd.testing.assert_frame_equal(done.iloc[: len(kept)][kept.columns], kept.iloc[: len(kept)])


def test_a_walk_lasts_the_walk_its_keys_make():
    """As `stance walk`: fewer steps or a longer step time give the walk's own duration
    (the start's double support, the steps, the end's), unless a duration is given."""
    from stance.scenario import load_scenario
    from stance.sweep.keys import apply
    from stance.walk.plan import gait_of
    from stance.walk_cli import walk_duration

    base = load_scenario("walk")
    steps, step_time = resolve_key("walk.steps", "--grid"), resolve_key("walk.step_time", "-g")
    designed, _, _ = apply(base, {steps: 4, step_time: 0.6})
    g = gait_of(designed)
    assert designed.duration == pytest.approx(1.2 + 3 * 0.6 + 0.6 * 0.8 + 1.0)  # by hand
    assert designed.duration == pytest.approx(walk_duration(g))
    fixed, _, _ = apply(base, {steps: 4, resolve_key("duration", "--grid"): 2.0})
    assert fixed.duration == 2.0
    assert apply(load_scenario("paper"), {resolve_key("dx", "--grid"): 0.02})[0].duration == 1.0


def test_a_sweep_holds_its_folder_and_a_second_stance_is_refused(tmp_path, capsys, monkeypatch):
    """Issue 23: two sweeps on one folder at once (a --resume beside the running one) lost
    rows. A sweep holds an exclusive lock on its folder while it writes (flock on the folder,
    released however the process ends); a --resume, a new sweep with --overwrite or a run
    replacing the folder meanwhile is refused in one line, and nothing in it changes."""
    import os

    from stance.outputs import folder_in_use, lock_folder
    from stance.sweep.store import SweepFolder

    out = tmp_path / "sw"
    argv = ["sweep", "--simulate", *SHORT, "--grid", "dx=0:0.01:2", "--step", "python",
            "--out", str(out), "--quiet"]  # fmt: skip
    held = []
    write_rows = SweepFolder.write_rows

    def watched(self, rows):
        held.append(folder_in_use(self.path))  # as another process sees it, mid-sweep
        return write_rows(self, rows)

    monkeypatch.setattr(SweepFolder, "write_rows", watched)
    assert main(argv) == 0
    assert held and all(held) and not folder_in_use(out)  # held while writing, then released
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    lock = lock_folder(out)  # another stance, still writing there
    try:
        for other in (
            ["sweep", "--out", str(out), "--resume", "--quiet"],
            [*argv, "--overwrite"],
            ["simulate", "--quiet", "--no-figures", "--out", str(out), "--overwrite"],
        ):
            assert main(other) == 2, other
            err = capsys.readouterr().err
            assert "in use by a running stance" in err and len(err.strip().splitlines()) == 1
            assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    finally:
        os.close(lock)
    assert main(["sweep", "--out", str(out), "--resume", "--quiet"]) == 0  # free again


SWEEP_INPUTS = [
    # issue 23: each was a traceback, exit 1 for an input, or hours of work before a refusal
    ("seed-negative", ["--random", "dx=0:0.01", "--samples", "2", "--seed", "-1"],
     "--seed: got '-1'; valid: a whole number >= 0"),
    ("scheduler-no-port", ["--dx", "0:0.01:2", "--dy", "0", "--scheduler", "not-an-address"],
     "--scheduler not-an-address: not an address"),
    ("scheduler-bracket", ["--dx", "0:0.01:2", "--dy", "0", "--scheduler", "tcp://[::1"],
     "--scheduler tcp://[::1: not an address"),
    ("workers-1000", ["--dx", "0:0.01:2", "--dy", "0", "--workers", "1000"],
     "--workers 1000: more processes than"),
    ("max-runs-1e8", ["--random", "dx=0:0.01", "--samples", "1e8", "--max-runs", "1e8"],
     "--max-runs: got '1e8'; valid: 1 .. 100,000"),
]  # fmt: skip


@pytest.mark.parametrize(
    "extra, says", [c[1:] for c in SWEEP_INPUTS], ids=[c[0] for c in SWEEP_INPUTS]
)
def test_bad_sweep_options_are_one_line_and_exit_2(extra, says, tmp_path, capsys):
    out = tmp_path / "sw"
    try:
        rc = main(["sweep", *extra, "--out", str(out), "--quiet"])
    except SystemExit as exc:  # the parser's own refusals
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2 and says in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


@pytest.fixture
def finished(tmp_path):
    out = tmp_path / "sw"
    argv = ["sweep", "--simulate", *SHORT, "--grid", "dx=0:0.01:2", "--step", "python",
            "--out", str(out), "--quiet"]  # fmt: skip
    assert main(argv) == 0
    return out


@pytest.mark.parametrize(
    "damage, says",
    [
        (lambda d: d.write_text("{not json"), "not JSON"),
        (lambda d: d.write_text('{"runs": 2}'), "no 'definition' object"),
        (lambda d: d.write_text('{"definition": {}, "runs": 2}'), "does not read back"),
        (lambda d: d.write_text("[]"), "no 'definition' object"),
    ],
    ids=["not-json", "no-definition", "empty-definition", "a-list"],
)
def test_resume_of_a_damaged_definition_is_one_line(finished, damage, says, capsys):
    damage(finished / "sweep.json")
    before = {p.name: p.read_bytes() for p in finished.iterdir()}
    capsys.readouterr()
    rc = main(["sweep", "--out", str(finished), "--resume", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and says in err and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err and {p.name: p.read_bytes() for p in finished.iterdir()} == before


def test_resume_with_a_truncated_result_runs_its_runs_again(finished, capsys):
    results = finished / "sweep.parquet"
    results.write_bytes(results.read_bytes()[:100])
    capsys.readouterr()
    assert main(["sweep", "--out", str(finished), "--resume", "--quiet"]) == 0
    assert "not readable Parquet" in capsys.readouterr().err
    done = read_results(finished)
    assert done["run"].tolist() == [0, 1] and (done["status"] == "ok").all()


def test_a_walk_outside_the_robots_limits_or_fallen_says_so_in_its_row(capsys, tmp_path):
    """Issue 23: a walk's row carries ``within_limits`` (stance.walk.metrics) and the closing
    lines say which runs left the robot's limits; a walk's fall (a tilt, a drop: no fall
    event) is the row's ``fell``."""
    from types import SimpleNamespace

    from stance.sweep.cli import _report
    from stance.sweep.runner import summary_columns

    walk = {"completed": True, "fell": True, "events": [], "within_limits": False}
    cols = summary_columns(walk)
    assert cols["fell"] is True and cols["within_limits"] is False
    row = {"status": "ok", "error": "", "completed": True, "torso_tracking_rms_m": 0.003,
           "zmp_min_margin_m": -0.136, "fell": False}  # fmt: skip
    frame = pd.DataFrame([
        {**row, "run": 0, "walk.step_time": 0.05, "within_limits": False},
        {**row, "run": 1, "walk.step_time": 0.5, "within_limits": True, "zmp_min_margin_m": 0.02},
    ])  # fmt: skip
    d = SimpleNamespace(columns=["walk.step_time"], check=False, simulate=True)
    assert _report(frame, d, tmp_path) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("2 runs: 2 completed (1 of them outside the robot's limits), 0 fail")
    assert "walk.step_time=0.05  completed OUTSIDE LIMITS, rms" in out[1]
    assert "walk.step_time=0.5  completed, rms" in out[2]


@pytest.mark.parametrize("limit", [4096, 16384], ids=["4k", "16k"])
def test_a_file_size_limit_midway_is_one_line_and_resume_finishes(tmp_path, limit):
    """``ulimit -f`` (the same OSError as a full disk): writing a part fails; one line, exit
    1, no temporary file left; ``--resume`` with room finishes the sweep."""
    import resource
    import subprocess
    import sys

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    argv = [sys.executable, "-m", "stance.cli", "sweep", "--dx", "0:0.01:3", "--out", "sw"]
    r = subprocess.run(
        [*argv, "--simulate"], cwd=tmp_path, capture_output=True, text=True, preexec_fn=cap
    )
    last = r.stderr.strip().splitlines()[-1]
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert last.startswith("stance: error: ") and "/sw: writing part-" in last
    assert "File too large" in last
    assert "--resume runs the rest" in last
    assert not [p.name for p in (tmp_path / "sw").iterdir() if p.name.endswith(".tmp")]
    assert main(["sweep", "--dx", "0:0.01:3", "--simulate", "--out", str(tmp_path / "sw"),
                 "--resume", "--quiet"]) == 0  # fmt: skip
    assert read_results(tmp_path / "sw")["status"].tolist() == ["ok"] * 3
