"""Walking in closed loop (issue 13): MuJoCo with real foot contacts and the AX-12A servo
model is the judge (forward, sideways, turning, a speed change and a stop, a push); our
engine against MuJoCo under the QP law and torques; the command's outputs.

Each run is one walk of the shipped ``walk`` scenario with overrides; the numbers asserted
are the issue's (no fall, 0.10 m/s, CoM paths within 10 mm, 0.05 N s)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from stance.cli import main
from stance.scenario import load_scenario
from stance.sim import simulate
from stance.walk.footsteps import Gait
from stance.walk.metrics import LIMIT_RATIO
from stance.walk.plan import gait_of
from stance.walk_cli import walk_duration

pytestmark = pytest.mark.slow(weight=3)  # minutes of simulation: scheduled first (conftest)

SERVO = dict(engine="mujoco", actuation="servo", control_dt=0.005)


def walk(**kw):
    s = load_scenario("walk").with_overrides(**kw)
    if "duration" not in kw:
        s = s.with_overrides(duration=walk_duration(gait_of(s)))
    return simulate(s)


def assert_walked(run, steps: int, stumbles: bool = False) -> None:
    """Completed, no fall, every step; and (unless ``stumbles``) no stumble at twice its
    bound (issue 25, :mod:`stance.walk.stumbles`)."""
    m = run.summary
    assert m["completed"], m["failure"]
    assert not m["fell"], (m["fall_time"], m["fall_reason"])
    assert m["steps_planned"] == m["steps_completed"] == steps
    assert stumbles or not m["stumbled"], m["stumbles"]


@pytest.fixture(scope="module")
def forward(tmp_path_factory) -> Path:
    """The shipped walk on the servos in MuJoCo, their goals at robot play's rate for the
    robot file's bus (38 Hz): 20 steps of 0.049 m every 0.6 s, a 10 mm swing, compliance
    slope 16 (the plan at 200 Hz)."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("walk") / "forward"
    args = ["walk", "--engine", "mujoco", "--actuation", "servo", "--control-dt", "0.005"]
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        rc = main([*args, "--quiet", "--out", str(out)])
    assert rc == 0
    (out.parent / "stdout.txt").write_text(printed.getvalue())
    return out


def test_twenty_steps_forward_on_the_servos_in_mujoco_at_the_players_rate(forward):
    m = json.loads((forward / "summary.json").read_text())
    assert (m["engine"], m["actuation"], m["law"]) == ("mujoco", "servo", "qp")
    assert m["servo_goals"]["rate_hz"] == 38.0 and m["servo_goals"]["played"]
    assert not m["fell"] and m["steps_planned"] == m["steps_completed"] == 20
    assert not m["stumbled"] and m["within_limits"], m["stumbles"]  # issue 25 (measured: none)
    assert m["speed_mps"] >= 0.08  # 0.049 m every 0.6 s: 0.082 m/s planned (0.0816)
    assert m["distance_m"] > 0.85  # 18 full strides, a half and the closing step (0.921)
    assert m["swing_clearance_min_m"] > 0.0075  # the 0.01 m swing, on the servos (8.8 mm)
    assert max(m["foot_slip_max_m_per_step"]) < 0.005
    for name in ("summary.json", "log.npz", "joint_trajectory.csv", "footprints.png", "gait.png"):
        assert (forward / name).is_file(), name
    assert f"see it in 3-D: stance view {forward}" in (forward.parent / "stdout.txt").read_text()
    marker = json.loads((forward / ".stance-run").read_text())  # a walk, not a simulate run
    assert marker["kind"] == "walk" and marker["complete"], marker


def test_ten_steps_sideways_on_the_servos(tmp_path):
    """At the factory compliance slope 32: at the shipped walk's 16 the landing foot strikes
    and a stance foot lifts 58 ms (2.9 x its bound), a stumble (docs/walking.md)."""
    run = walk(
        walk_steps=10, walk_stride=0.0, walk_lateral=0.02, servo_compliance_slope=32, **SERVO
    )
    assert_walked(run, 10)
    moved = run.log["torso_pos"][-1, :2] - run.log["torso_pos"][0, :2]
    assert moved[1] == pytest.approx(5 * 0.02, abs=0.01) and abs(moved[0]) < 0.01


def test_a_quarter_turn_in_place_on_the_servos():
    run = walk(walk_steps=9, walk_stride=0.0, walk_turn=np.pi / 2 / 8, **SERVO)
    assert_walked(run, 9)
    yaw = run.log["torso_rpy"][-1, 2] - run.log["torso_rpy"][0, 2]
    assert np.rad2deg(yaw) == pytest.approx(90.0, abs=5.0)
    moved = run.log["com"][-1, :2] - run.log["com"][0, :2]  # the torso's origin swings
    assert np.linalg.norm(moved) < 0.015  # in place (the feet's centre moves 6 mm)


def test_a_walk_that_speeds_up_slows_down_and_stops_with_the_com_at_rest():
    strides = (0.02,) * 4 + (0.045,) * 4 + (0.02,) * 3 + (0.0,)
    run = walk(walk_steps=12, walk_stride=strides, **SERVO)
    assert_walked(run, 12)
    log = run.log
    t, com = log["t"], log["com"]
    last = t >= t[-1] - 0.1
    speed = np.linalg.norm(np.diff(com[last, :2], axis=0), axis=1) / np.diff(t[last])
    assert speed.max() < 0.005  # [m/s] at rest
    assert log["contact_active"][-1].all()  # in double support
    # the speed follows the strides: faster over the long strides than over the short
    steps = run.summary["plan"]["steps"]
    x = np.interp([s["t_land"] for s in steps], t, log["torso_pos"][:, 0])
    pace = np.diff(x)  # [m] a step
    assert pace[4:8].mean() > 1.4 * pace[1:4].mean()


AGREEMENT_STEPS = 6  # the start, four single supports at full stride, the closing step


def _com_path(engine: str):
    run = walk(engine=engine, walk_steps=AGREEMENT_STEPS)
    return run.summary, run.log["com"]


def test_our_engine_and_mujoco_walk_the_same_com_path_under_the_qp_law():
    """Torques, six steps of the shipped walk: the CoM paths agree within 10 mm the whole
    way (measured: 0.84 mm, RMS 0.24 mm; the old 0.055 m gait: 1.5 mm over twenty steps).
    The two runs go in two processes at once."""
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(2) as pool:
        (s_ours, ours), (s_theirs, theirs) = pool.map(_com_path, ("stance", "mujoco"))
    for m in (s_ours, s_theirs):
        assert m["completed"], m["failure"]
        assert not m["fell"] and m["steps_completed"] == AGREEMENT_STEPS
    gap = np.linalg.norm(ours - theirs, axis=1)
    assert gap.max() < 0.010, gap.max()


def test_a_lateral_push_mid_walk_is_survived_and_a_large_one_is_not():
    """0.05 N s on the torso in single support (the issue's floor; bench/bench_walk.py
    finds the largest), the goals at the player's rate: survived, with no stumble (issue 25;
    measured: none); ten times that topples the robot, so the push does act."""
    kw = dict(walk_steps=6, push_time=2.4, push_duration=0.05, **SERVO)
    small = walk(push_impulse=(0.0, 0.05, 0.0), **kw)
    assert_walked(small, 6)
    assert small.summary["push"]["impulse_n_s"] == [0.0, 0.05, 0.0]
    large = walk(push_impulse=(0.0, 0.5, 0.0), **kw)
    assert large.summary["fell"] and large.summary["fall_time"] > 2.4


def test_a_push_is_the_same_impulse_in_both_engines():
    """Our engine applies J^T f at the base's centre of mass as MuJoCo applies xfrc_applied:
    the push changes the CoM's velocity by the same amount in both (each against its own run
    without the push; the feet on the floor take most of the 0.02 N s, which alone would
    give the 1.6 kg robot 12.5 mm/s). Measured: 2.8 and 2.9 mm/s."""
    kw = dict(walk_steps=2, duration=0.6, push_time=0.3, push_duration=0.02)
    change = {}
    for engine in ("stance", "mujoco"):
        dv = []
        for impulse in (0.0, 0.02):
            run = walk(engine=engine, push_impulse=(0.0, impulse, 0.0), **kw)
            t, com = run.log["t"], run.log["com"]
            i, j = np.searchsorted(t, [0.29, 0.33])
            v = (com[[i + 1, j + 1], 1] - com[[i, j], 1]) / (t[[i + 1, j + 1]] - t[[i, j]])
            dv.append(v[1] - v[0])
        change[engine] = dv[1] - dv[0]
    assert 0.001 < change["stance"] < 0.0125
    assert change["stance"] == pytest.approx(change["mujoco"], rel=0.15)


def test_walk_options_reach_the_plan(capsys, tmp_path):
    """--steps, --stride, --lateral, --turn, --step-time, --dsp-ratio land in [walk] and the
    duration follows the walk; a scenario that is not a walk is refused in one line."""
    import argparse

    from stance.walk_cli import register, scenario_of

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    args = parser.parse_args(
        ["walk", "--steps", "7", "--stride", "0.04", "--lateral", "0.01", "--turn", "0.1",
         "--step-time", "0.6", "--dsp-ratio", "0.3"]
    )  # fmt: skip
    s = scenario_of(args)
    assert (s.walk_steps, s.walk_stride, s.walk_lateral, s.walk_turn) == (7, (0.04,), 0.01, 0.1)
    assert (s.walk_step_time, s.walk_dsp_ratio) == (0.6, 0.3)
    g: Gait = gait_of(s)
    assert s.duration == pytest.approx(g.start_time + 6 * 0.6 + 0.7 * 0.6 + g.end_time)
    assert main(["walk", "paper", "--quiet", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "valid: a walk scenario" in err[0]
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("after", [0.0, 0.3])
def test_a_walks_end_is_no_outlier_and_its_two_zmps_agree(after):
    """The references' central differences at the run's end, and after the walk when the
    run goes on (``after`` [s]), stay inside the planned CoM: the last rows' torques and
    ZMP follow the rows before (a CoM clamped beyond its last sample once made the law's
    acceleration spike there, 0.80 against 0.21 N m, and the ZMP leave the support by
    53 mm); the wrenches' ZMP and the centroidal one (issue 18) agree over the whole walk
    (measured 0.02 mm)."""
    s = load_scenario("walk").with_overrides(walk_steps=3, law="inverse-dynamics")
    end = walk_duration(gait_of(s))
    run = walk(walk_steps=3, law="inverse-dynamics", duration=end + after)
    log, m = run.log, run.summary
    assert m["completed"] and not m["fell"]
    tau = np.abs(log["tau"]).max(axis=1)
    k = int(round(end / s.dt))
    assert tau[k - 50 :].max() <= 1.01 * tau[k - 50 : k].max()
    assert np.abs(np.diff(log["zmp_margin"][k - 50 :])).max() < 1e-4
    assert m["zmp_inside_support"] and m["contacts_feasible"]
    assert m["zmp_centroidal_max_diff_m"] < 0.5e-3


def test_a_walk_far_outside_the_robots_limits_is_not_done(tmp_path, capsys):
    """Issue 23: two steps of 0.055 m every 0.05 s (20 mm swing) did not fall in our engine but
    put the ZMP far outside the support and the torques and joint speeds far over their
    limits (136 mm, 5.5 and 2.7 times); it said "no fall" and exited 0. Now each limit is a
    line, the walk's line says it is not a walk this robot can do, ``within_limits`` is false
    and the exit code 1 (simulate's too). The gait here is 0.1 s steps: at 0.05 s the run is
    chaotic (the ZMP 29 to 90 mm outside after different tests in one process; since the
    QP's torques follow the servos' speed-torque line it diverges at the first touch-down),
    at 0.1 s it completes, the ZMP 58 mm outside and a torque 2.2 x its limit (measured).
    The QP bounds joint speeds, so a completed QP walk keeps them; their line is tested on a
    log made by hand (tests/test_walk_plan.py)."""
    from stance.sim_cli import run_done

    out = tmp_path / "fast"
    argv = ["walk", "--step-time", "0.1", "--steps", "2", "--no-figures", "--quiet"]
    argv += ["--stride", "0.055", "--swing-height", "0.02"]
    assert main([*argv, "--out", str(out)]) == 1
    printed = capsys.readouterr().out
    m = json.loads((out / "summary.json").read_text())
    assert m["completed"] and not m["fell"] and not m["within_limits"]
    assert not run_done(m) and run_done(m | {"within_limits": True, "stumbled": False})
    assert not run_done(m | {"within_limits": True, "stumbled": True})  # simulate's too
    got = {e["limit"]: e for e in m["limits_exceeded"]}
    assert {"zmp", "torque"} <= set(got)
    assert got["zmp"]["worst"] > 2 * got["zmp"]["tolerance"]  # 9.3 mm
    assert got["torque"]["worst"] > LIMIT_RATIO
    for e in got.values():
        assert f"  outside the robot's limits: {e['detail']}\n" in printed
    assert "the ZMP leaves the support polygon by up to " in got["zmp"]["detail"]
    assert "walk: 2 of 2 steps, no fall, but NOT a walk this robot can do" in printed
    assert "no fall\n" not in printed


def test_a_walk_whose_duration_is_no_whole_count_of_steps_completes_its_last_step():
    """A step time of 0.6119 s makes the walk last 3.91332 s: the run's last row is at
    3.913 s (the duration rounded to whole steps, run.loop), and its last step is still
    completed (it was counted 2 of 3 before: the last row half a step short of the
    duration)."""
    s = load_scenario("walk").with_overrides(walk_steps=3, walk_step_time=0.6119, **SERVO)
    s = s.with_overrides(duration=gait_of(s).duration)
    run = simulate(s)
    assert run.log["t"][-1] < s.duration  # the case: the last row before the duration
    assert not run.summary["fell"] and run.summary["completed"]  # the run too (it said not)
    assert run.summary["steps_completed"] == run.summary["steps_planned"] == 3
