"""Flags and keys that a motion ignores (issue 23, round three): refused, not accepted.

Each motion reads its own table (:mod:`stance.motions`: the weight shift ``[trajectory]``,
the lift-foot motion ``[lift]``, the walk ``[walk]``); a flag, a sweep axis or a scenario
file's table of another motion once changed nothing and was reported as done (``stance
check walk --dx 0.3`` printed "torso by (0.3, ...) feasible" for a move it never checked).
Now: one line naming what the motion does read, exit 2, nothing written. A push the run
never applies (its time after the run's end, or a time with no push) is refused too.
"""

from __future__ import annotations

import pytest

from input_cases import SCENARIO_DOC, assert_refused, mutate, write
from stance.cli import main
from stance.errors import ScenarioError
from stance.scenario import shipped_scenarios

SIM = ["simulate", "--quiet", "--no-figures"]
WALK = ["walk", "--quiet", "--no-figures"]
WALK_KEYS = ["valid for walk", "walk.steps", "walk.step_time", "stance walk --steps"]
LIFT_KEYS = ["valid for lift-foot", "lift.height", "lift.shift_time"]
SHIFT_KEYS = ["valid for weight-shift", "trajectory.dx", "--dx, --dy, --dz, --lower"]

# (id, argv, what the line names)
CASES = [
    ("check-walk-dx", ["check", "walk", "--dx", "0.3"],
     ["--dx 0.3", "the walk motion (scenario 'walk') does not read trajectory.dx", *WALK_KEYS]),
    ("check-lift-dx", ["check", "lift-foot", "--dx", "0.3"],
     ["--dx 0.3", "the lift-foot motion (scenario 'lift-foot') does not read trajectory.dx",
      *LIFT_KEYS]),
    ("check-lift-dy", ["check", "lift-foot", "--dy", "0.01"], ["--dy 0.01", *LIFT_KEYS]),
    ("check-lift-dz", ["check", "lift-foot", "--dz", "0.01"], ["--dz 0.01", "trajectory.dz"]),
    ("check-lift-tf", ["check", "lift-foot", "--tf", "2"], ["--tf 2", "trajectory.t_f"]),
    ("check-lift-toward", ["check", "lift-foot", "--toward", "right"],
     ["--toward right", "trajectory.toward", *LIFT_KEYS]),
    ("check-walk-lower", ["check", "walk", "--lower", "0.01"],
     ["--lower 0.01", "trajectory.lower", *WALK_KEYS]),
    ("simulate-lift-dx", [*SIM, "lift-foot", "--dx", "0.3"], ["--dx 0.3", *LIFT_KEYS]),
    ("simulate-walk-tf", [*SIM, "walk", "--tf", "0.5"], ["--tf 0.5", *WALK_KEYS]),
    ("simulate-walk-toward", [*SIM, "walk", "--toward", "left"], ["--toward left", *WALK_KEYS]),
    ("sweep-walk-grid-dx", ["sweep", "--walk", "--grid", "dx=0:0.1:3"],
     ["--grid dx: the walk motion", "trajectory.dx", *WALK_KEYS]),
    ("sweep-walk-legacy-dx", ["sweep", "--walk", "--dx", "0:0.1:3"],
     ["--dx: the walk motion", *WALK_KEYS]),
    ("sweep-walk-dz", ["sweep", "--walk", "--dz", "0.01", "--grid", "walk.steps=2,3"],
     ["--dz 0.01", *WALK_KEYS]),
    ("sweep-walk-tf", ["sweep", "--walk", "--tf", "2", "--grid", "walk.steps=2,3"],
     ["--tf 2", *WALK_KEYS]),
    ("sweep-lift-grid-dy", ["sweep", "lift-foot", "--grid", "dy=0,0.01"],
     ["--grid dy: the lift-foot motion", *LIFT_KEYS]),
    ("sweep-lift-legacy-dx", ["sweep", "lift-foot", "--dx", "0:0.02:2"], ["--dx", *LIFT_KEYS]),
    ("sweep-paper-walk-key", ["sweep", "--grid", "walk.steps=2,4"],
     ["--grid walk.steps: the weight-shift motion (scenario 'paper') does not read walk.steps",
      *SHIFT_KEYS]),
    ("sweep-shift-lift-key", ["sweep", "shift", "--grid", "lift.height=0.01,0.02"],
     ["--grid lift.height", "scenario 'shift'", *SHIFT_KEYS]),
    ("sweep-paper-walk-random", ["sweep", "--random", "walk.stride=0:0.05", "--samples", "2"],
     ["--random walk.stride", *SHIFT_KEYS]),
    ("sweep-paper-lift-element", ["sweep", "--grid", "lift.step.0=0,0.01"],
     ["--grid lift.step.0", "lift.step.0", *SHIFT_KEYS]),
    ("sweep-motion-axis", ["sweep", "--grid", "scenario.motion=weight-shift,lift-foot",
                           "--grid", "dx=0,0.01"],
     ["--grid dx: the lift-foot motion", *LIFT_KEYS]),
    ("sweep-push-time-no-push", ["sweep", "--grid", "push.time=0.1,0.2"],
     ["--grid push.time", "no push to time", "push.impulse"]),
    ("walk-push-after-the-run", [*WALK, "--steps", "2", "--push", "0,0.05,0", "--push-time",
                                 "100"],  # the issue's: a 3.1 s walk recorded the push (3.28 s now)
     ["push.time: got 100.0", "after the run (3.28 s)", "valid: push.time in [0, 3.23] s"]),
    ("walk-push-ends-after-the-run", [*WALK, "--steps", "2", "--duration", "1", "--push",
                                      "0,0.05,0", "--push-time", "0.98"],
     ["push.time: got 0.98", "would end at 1.03 s, after the run (1 s)",
      "valid: push.time in [0, 0.95] s"]),
    ("walk-push-time-no-push", [*WALK, "--steps", "2", "--push-time", "1"],
     ["--push-time 1: there is no push to time", "--push X,Y,Z"]),
    ("walk-push-duration-no-push", [*WALK, "--steps", "2", "--push-duration", "0.1"],
     ["--push-duration 0.1", "no push", "--push X,Y,Z"]),
]  # fmt: skip


@pytest.mark.parametrize("argv, needles", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_flag_or_key_the_motion_ignores_is_refused(argv, needles, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # anything written would land here
    try:
        rc = main([*argv, "--out", str(tmp_path / "out")] if argv[0] != "check" else argv)
    except SystemExit as exc:
        rc = int(exc.code or 0)
    assert_refused(rc, capsys.readouterr().err, 2, *needles)
    assert list(tmp_path.iterdir()) == []  # nothing written


def _walk_doc(*edits):
    import tomllib

    doc = tomllib.loads(shipped_scenarios()["walk"].read_text())
    return mutate(doc, *edits)


# (id, the scenario file's document, command, what the line names)
FILES = [
    ("walk-with-trajectory", lambda: _walk_doc((("trajectory",), {"dx": 0.3})), "simulate",
     ["[trajectory]: the walk motion does not read the weight-shift motion's table",
      *WALK_KEYS, "or scenario.motion = 'weight-shift'"]),
    ("paper-with-walk", lambda: mutate(SCENARIO_DOC, (("walk",), {"steps": 4})), "check",
     ["[walk]: the weight-shift motion does not read the walk motion's table", *SHIFT_KEYS,
      "or scenario.motion = 'walk'"]),
    ("paper-with-lift", lambda: mutate(SCENARIO_DOC, (("lift",), {"height": 0.03})), "check",
     ["[lift]", *SHIFT_KEYS]),
    ("paper-as-lift-foot", lambda: mutate(SCENARIO_DOC, (("scenario", "motion"), "lift-foot"),
                                          (("scenario", "duration"), 4.5)), "check",
     ["[trajectory]: the lift-foot motion", *LIFT_KEYS]),
    ("push-after-the-run", lambda: mutate(SCENARIO_DOC, (("push",),
                                          {"time": 5.0, "impulse": [0.0, 0.05, 0.0]})),
     "simulate", ["push.time: got 5.0", "would end at 5.05 s, after the run (1 s)",
                  "valid: push.time in [0, 0.95] s"]),
    ("push-longer-than-the-run", lambda: mutate(SCENARIO_DOC, (("push",), {
        "time": 0.0, "duration": 2.0, "impulse": [0.0, 0.05, 0.0]})), "simulate",
     ["push.time: got 0.0", "valid: a push.duration within the run's 1 s"]),
]  # fmt: skip


@pytest.mark.parametrize("doc, command, needles", [c[1:] for c in FILES], ids=[c[0] for c in FILES])
def test_a_scenario_file_with_a_table_or_push_its_run_ignores_is_refused(
    doc, command, needles, tmp_path, capsys, monkeypatch
):
    path = write(tmp_path / "scenario.toml", doc())
    monkeypatch.chdir(tmp_path)
    argv = [command, str(path)]
    if command == "simulate":
        argv = [*SIM, str(path), "--out", str(tmp_path / "out")]
    assert_refused(main(argv), capsys.readouterr().err, 2, str(path), *needles)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scenario.toml"]


def test_a_weight_shift_still_takes_its_flags_and_a_walk_its_push(capsys, tmp_path):
    """What applies is not refused: the shift's flags on a weight shift, a push inside the
    walk's own duration (checked against it, not against the file's 12.1 s)."""
    import argparse

    from stance.walk_cli import register, scenario_of

    assert main(["check", "shift", "--dz", "0.002", "--tf", "0.2", "--lower", "0.001"]) == 0
    assert "torso by (" in capsys.readouterr().out
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    args = parser.parse_args(["walk", "--steps", "2", "--push", "0,0.05,0", "--push-time", "2"])
    s = scenario_of(args)
    assert s.push_time == 2.0 and s.duration == pytest.approx(3.28)  # the 2-step walk's
    args = parser.parse_args(["walk", "--steps", "2", "--push-time", "11"])  # the file's 12.1 s
    with pytest.raises(ScenarioError, match="no push to time"):
        scenario_of(args)


def test_check_samples_the_whole_motion_of_a_lift_or_a_walk(capsys):
    """A lift-foot or walk check samples the motion's whole duration, not the weight shift's
    t_f (1 s, before the foot even leaves the floor), and says what it checked: a lift too
    high for the knee (it bends past its limit at 1.23 s, in the rise) was "feasible"."""
    from stance.checks import check_scenario
    from stance.scenario import load_scenario

    s = load_scenario("lift-foot").with_overrides(lift_height=0.1)
    rep = check_scenario(s, first_only=True)
    assert rep.times[-1] == pytest.approx(s.duration) and rep.move is None
    assert not rep.feasible and rep.findings[0].t > 1.0
    assert rep.findings[0].kind == "joint limit" and "l_knee" in rep.findings[0].detail
    assert rep.as_dict()["torso_move_m"] is None
    assert main(["check", "lift-foot"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first == (
        "scenario 'lift-foot' on 'bioloid': the left foot lifted 0.02 m, the motion over 4.5 s"
    )


def test_a_check_over_a_motion_too_long_to_sample_names_its_duration(capsys):
    assert main(["check", "walk", "--duration", "2000"]) == 2
    assert_refused(
        2, capsys.readouterr().err, 2, "duration 2000 s sampled every 0.005 s", "--duration"
    )
