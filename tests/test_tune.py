"""stance tune: its inputs refused in one line, a small study's table, figure and best walk,
resumed, and the walk it writes walked again as it was evaluated."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from stance.cli import main
from stance.errors import ScenarioError
from stance.scenario import load_scenario
from stance.sweep.keys import parse_value, resolve_key
from stance.tune.report import pareto, scenario_toml
from stance.tune.space import parse_dim, parse_perturbation, parse_space

# two short walks a trial (2 footsteps: about a second each in MuJoCo on the servos)
SMALL = ["--steps", "2", "--perturb", "nominal:", "--perturb", "slippery:robot.friction_scale=0.7"]
SMALL += ["--population", "2", "--quiet"]


@pytest.mark.parametrize(
    "args, words",
    [
        (["--space", "walk.stride=0.08:0.02"], "LOW 0.08 must be below HIGH 0.02"),
        (["--space", "walk.nope=0:1"], "unknown key"),
        (["--space", "control.law=0:1"], "takes a str; valid: a numeric key"),
        (["--space", "walk.stride=0.02"], "valid: KEY=LOW:HIGH"),
        (["--space", "walk.stride=0:0.1:log"], "a log range needs LOW > 0"),
        (["--space", "walk.stride=0.02:0.05", "--space", "walk.stride=0.02:0.06"], "given twice"),
        (["--perturb", "no name"], "valid: NAME:KEY=VALUE"),
        (["--perturb", "a:robot.friction_scale"], "is not KEY=VALUE"),
        (["--perturb", "a:", "--perturb", "a:robot.friction_scale=2"], "named twice"),
        (["--workers", "2", "--scheduler", "tcp://x:1"], "not both"),
    ],
)
def test_bad_input_is_one_line_and_nothing_is_written(args, words, tmp_path, capsys):
    out = tmp_path / "t"
    assert main(["tune", "--trials", "1", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err, err
    assert not out.exists()


def test_a_goal_rate_is_a_number_as_a_sweep_or_tune_key():
    key = resolve_key("control.goal_rate", "--grid")
    assert parse_value(key, "30", "--grid") == 30.0
    assert parse_value(key, "player", "--grid") == "player"
    assert parse_perturbation("slow:control.goal_rate=19").values[0][1] == 19.0


def test_the_default_space_is_the_walks_and_integer_keys_stay_whole():
    assert [d.name for d in parse_space(None)] == [
        "walk.stride",
        "walk.step_time",
        "walk.swing_height",
        "walk.dsp_ratio",
    ]
    assert parse_dim("walk.steps=2:6").integer


def test_a_scenario_file_written_whole_reads_back_the_same_scenario(tmp_path):
    import tomli_w

    s = load_scenario("walk").with_overrides(engine="mujoco", actuation="servo", walk_steps=3)
    path = tmp_path / "s.toml"
    path.write_text(tomli_w.dumps(scenario_toml(s)))
    back = load_scenario(path)
    differ = [
        f.name
        for f in dataclasses.fields(s)
        if f.name != "source" and getattr(back, f.name) != getattr(s, f.name)
    ]
    assert differ == []


def test_the_front_keeps_the_feasible_trials_nothing_beats():
    f = pd.DataFrame(
        {
            "speed_mps": [0.05, 0.04, 0.06, 0.07, 0.03],
            "zmp_margin_m": [0.004, 0.006, 0.001, 0.009, 0.008],
            "feasible": [True, True, True, False, True],
        }
    )
    assert list(pareto(f).index) == [2, 0, 1, 4]  # 3 is infeasible; none of the rest beaten
    f.loc[0, "zmp_margin_m"] = 0.0005  # now beaten by 2 (faster, larger margin)
    assert list(pareto(f).index) == [2, 1, 4]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune") / "study"
    rc = main(["tune", "--trials", "3", "--out", str(out), *SMALL])
    return out, rc


def test_a_study_writes_a_row_per_trial_the_front_and_the_best_walk(study):
    out, rc = study
    frame = pd.read_parquet(out / "trials.parquet")
    assert list(frame["trial"]) == [0, 1, 2]
    assert (frame["status"] == "ok").all(), frame["error"]
    assert (frame["nominal.steps_planned"] == 2).all()
    # the objectives are the worst of the walked perturbations', the constraints their
    # counts, a perturbation not walked (the first broke a constraint) counted as failing
    for _, r in frame.iterrows():
        broken = r["nominal.fell"] or r["nominal.stumbled"] or not r["nominal.within_limits"]
        broken = broken or r["nominal.steps_completed"] < 2
        assert r["skipped"] == (1 if broken else 0)
        walked = ["nominal"] + ([] if broken else ["slippery"])
        assert r["speed_mps"] == min(r[f"{p}.speed_mps"] for p in walked)
        fell = sum(bool(r[f"{p}.fell"] or r[f"{p}.steps_completed"] < 2) for p in walked)
        assert r["falls"] == fell + r["skipped"]
        if broken:
            assert pd.isna(r.get("slippery.speed_mps"))
    assert np.array_equal(frame["unplayable"], frame["play_refusal"].notna().astype(int))
    assert (out / "pareto.png").stat().st_size > 10_000
    feasible = frame[frame["feasible"]]
    assert rc == (0 if len(feasible) else 1)
    assert (out / "best.toml").exists() == bool(len(feasible))
    if len(feasible):  # the fastest feasible trial, as a scenario file
        best = feasible.sort_values("speed_mps").iloc[-1]
        s = load_scenario(out / "best.toml")
        assert s.walk_stride == (pytest.approx(best["walk.stride"]),)
        assert s.walk_step_time == pytest.approx(best["walk.step_time"])
        assert (s.engine, s.actuation, s.walk_steps) == ("mujoco", "servo", 2)


def test_a_trials_scenario_file_walks_again_as_the_tuner_saw_it(study, tmp_path):
    """A trial's scenario file (what best.toml is, for the fastest feasible one; here trial
    0's, feasible or not) walked by ``stance walk`` is the tuner's nominal walk: the same
    scenario, so the same walk to a physical scale (1 mm/s: the plan's Python parts run on
    numpy, whose threaded BLAS may round differently from run to run, and a walk on the
    servos can amplify that; on an icy floor two runs in one process differed by 0.03 rad)."""
    import argparse
    import json

    from stance.tune.cli import base_scenario
    from stance.tune.report import write_best
    from stance.tune.space import parse_perturbations
    from stance.tune.trial import TuneJob

    out, _ = study
    row = pd.read_parquet(out / "trials.parquet").iloc[0].to_dict()
    dims = parse_space(None)
    s = base_scenario(argparse.Namespace(scenario=None, steps=2))
    job = TuneJob(s, tuple(d.key for d in dims), dims=dims, perturbations=parse_perturbations(None))
    write_best(job, row, tmp_path / "trial.toml")
    run = tmp_path / "walk"
    rc = main(["walk", str(tmp_path / "trial.toml"), "--out", str(run), "--no-figures", "--quiet"])
    assert rc in (0, 1)  # 1: a walk outside its limits, which trial 0 may be
    summary = json.loads((run / "summary.json").read_text())
    assert summary["speed_mps"] == pytest.approx(row["nominal.speed_mps"], abs=1e-3)
    assert summary["steps_completed"] == row["nominal.steps_completed"]


def test_resume_continues_the_study_to_its_count_and_refuses_another_space(study, capsys):
    out, _ = study
    assert main(["tune", "--trials", "4", "--out", str(out), "--resume", *SMALL]) in (0, 1)
    assert list(pd.read_parquet(out / "trials.parquet")["trial"]) == [0, 1, 2, 3]
    capsys.readouterr()
    other = ["--space", "walk.stride=0.02:0.03"]
    assert main(["tune", "--trials", "5", "--out", str(out), "--resume", *SMALL, *other]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "valid: the same --space" in err, err
    assert main(["tune", "--trials", "5", "--out", str(out), *SMALL]) == 2
    assert "give --resume to continue it" in capsys.readouterr().err
    assert len(pd.read_parquet(out / "trials.parquet")) == 4  # nothing lost


def test_a_resume_without_a_study_is_refused(tmp_path, capsys):
    assert main(["tune", "--trials", "1", "--out", str(tmp_path), "--resume", *SMALL]) == 2
    assert "no study there" in capsys.readouterr().err


def test_a_folder_of_other_files_is_not_written_into(tmp_path, capsys):
    (tmp_path / "trials.parquet").write_text("mine")
    assert main(["tune", "--trials", "1", "--out", str(tmp_path), *SMALL]) == 2
    assert "holds other files and no study" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["trials.parquet"]
    assert (tmp_path / "trials.parquet").read_text() == "mine"


def test_a_trial_the_planner_refuses_is_an_error_row_not_a_crash(tmp_path):
    """A stride the walk refuses (beyond 0.5 m): the row says why; the study goes on."""
    out = tmp_path / "t"
    space = ["--space", "walk.stride=0.6:0.7"]
    assert main(["tune", "--trials", "2", "--out", str(out), *space, *SMALL]) == 1
    frame = pd.read_parquet(out / "trials.parquet")
    assert (frame["status"] == "error").all()
    assert frame["error"].str.contains("ScenarioError").all()


def test_trials_on_a_local_dask_cluster(tmp_path):
    out = tmp_path / "t"
    rc = main(["tune", "--trials", "2", "--workers", "2", "--out", str(out), *SMALL])
    assert rc in (0, 1)
    frame = pd.read_parquet(out / "trials.parquet")
    assert list(frame["trial"]) == [0, 1] and (frame["status"] == "ok").all()
    assert frame["worker"].nunique() >= 1


def test_the_errors_of_a_space_name_the_flag():
    with pytest.raises(ScenarioError, match="--space"):
        parse_dim("walk.stride")


def test_a_perturbation_the_simulation_refuses_counts_against_the_trial(tmp_path):
    """Goals at 3 Hz cannot follow the walk (the player's resampling refuses it): that
    perturbation is refused, said in its column, and the trial is infeasible, not an error."""
    out = tmp_path / "t"
    args = ["--steps", "2", "--perturb", "nominal:", "--perturb", "crawl:control.goal_rate=3"]
    assert main(["tune", "--trials", "1", "--out", str(out), *args, "--quiet"]) == 1
    f = pd.read_parquet(out / "trials.parquet")
    assert f["status"][0] == "ok" and f["refused"][0] == 1 and not f["feasible"][0]
    assert "resampl" in f["crawl.refused"][0] or "rad from the file" in f["crawl.refused"][0]
    assert f["speed_mps"][0] == 0.0 and f["nominal.steps_planned"][0] == 2


def test_every_perturbation_is_walked_with_walk_all(tmp_path):
    """The first perturbation a floor with a twentieth of the friction (the walk leaves its
    limits there: measured, the ZMP 16 mm outside): without --walk-all the second is not
    walked and counts as failing; with it, both walks are in the row."""
    icy = ["--perturb", "icy:robot.friction_scale=0.05", "--perturb", "nominal:"]
    args = ["--steps", "2", *icy, "--population", "2", "--quiet"]
    for flag, skipped in (("--walk-all", 0), ("--quiet", 1)):
        out = tmp_path / flag
        assert main(["tune", "--trials", "1", "--out", str(out), flag, *args]) == 1
        r = pd.read_parquet(out / "trials.parquet").iloc[0]
        assert not r["icy.within_limits"]  # the case: the first walk broke a constraint
        assert r["skipped"] == skipped
        assert (
            (r["nominal.steps_planned"] == 2)
            if not skipped
            else pd.isna(r.get("nominal.steps_planned"))
        )
        assert r["outside_limits"] >= 1 + skipped


def test_a_refused_robot_before_the_first_walk_is_not_counted_again_as_skipped(tmp_path):
    """The first robot refused (goals at 3 Hz), the second's walk broken (a twentieth of
    the friction): only the third, never tried, is skipped; the refused one counts once."""
    out = tmp_path / "t"
    ps = ["crawl:control.goal_rate=3", "icy:robot.friction_scale=0.05", "nominal:"]
    args = ["--steps", "2", *(x for p in ps for x in ("--perturb", p)), "--quiet"]
    assert main(["tune", "--trials", "1", "--out", str(out), *args]) == 1
    r = pd.read_parquet(out / "trials.parquet").iloc[0]
    assert r["status"] == "ok" and not r["icy.within_limits"]
    assert (r["refused"], r["skipped"]) == (1, 1)
    assert r["outside_limits"] == 2  # icy's own, and the skipped nominal counted as failing
