"""``stance bench --walk`` (issue 26 item 4): the walk's simulated seconds per wall second in
each engine, beside bare ``mj_step``, and the compiled walk's parity with the Python loop.

No timing is asserted (a busy machine must not fail): only that each key is its run's
simulated time over its wall time, that the runs walked, that the parity compares every
array (a changed array is caught) and that the command's exit code follows the parity.
"""

from __future__ import annotations

import contextlib
import io
import json

import pytest

from stance.cli import main
from stance.walk import bench

STEPS = 2  # the shortest walk the command takes (2.88 s simulated)


_MADE: dict = {}


@pytest.fixture
def walked(compiled_library):
    """The runs of walk_keys on a 2-step walk (made once), each run's Run."""
    if not _MADE:
        made: dict = {}
        _MADE["runs"] = bench.speed(STEPS, bench.KEYED, runs=made), made
    return _MADE["runs"]


def test_each_key_is_its_runs_simulated_time_over_its_wall_time(walked):
    runs, made = walked
    assert set(runs) == {*bench.KEYED, "bare_mujoco"}
    for r in runs.values():
        assert r["wall_s"] > 0 and r["sim_s_per_wall_s"] == r["simulated_s"] / r["wall_s"]
        assert r["simulated_s"] == pytest.approx(bench.walk_scenario(STEPS).duration)
    assert runs["stance"]["step"] == "compiled" and runs["stance_python"]["step"] == "python"
    for name in bench.KEYED:
        assert not runs[name]["fell"] and runs[name]["steps_completed"] == STEPS, name
    assert made["mujoco_servo"].summary["servo_goals"]["rate_hz"] > 0  # at the player's rate


def test_the_parity_compares_every_array(walked):
    _, made = walked
    ref, out = made["stance_python"], made["stance"]
    par = bench.parity(ref, out)
    assert par["agree"] and par["events_equal"] and par["max_abs_diff"] <= bench.PARITY_TOL
    for key in ("servo_goal", "wrenches", "q"):  # one changed array is caught, by name
        log = out.log.arrays[key]
        changed = log.copy()
        changed.flat[changed.size // 2] += 1e-6
        out.log.arrays[key] = changed
        try:
            worse = bench.parity(ref, out)
        finally:
            out.log.arrays[key] = log
        assert not worse["agree"] and worse["worst_array"] == key
        assert worse["max_abs_diff"] == pytest.approx(1e-6, rel=1e-3)
    kept = ref.log.arrays["contact_active"], out.log.arrays["contact_active"]
    flags = kept[0].astype(bool)  # an array of flags: equal, or not at all
    try:
        ref.log.arrays["contact_active"] = out.log.arrays["contact_active"] = flags
        assert bench.parity(ref, out)["agree"]
        out.log.arrays["contact_active"] = ~flags
        flipped = bench.parity(ref, out)
    finally:
        ref.log.arrays["contact_active"], out.log.arrays["contact_active"] = kept
    assert not flipped["agree"] and flipped["worst_array"] == "contact_active"
    assert flipped["max_abs_diff"] == float("inf")


def test_bench_walk_reports_the_keys_and_exits_on_the_parity(walked, monkeypatch):
    """The command's JSON holds the issue's keys from walk_keys, its text names them, and a
    parity that fails makes the exit code 1 (the runs are walk_keys' own, reused)."""
    runs, made = walked

    def keys(steps, say=None, fail=False):
        par = bench.parity(made["stance_python"], made["stance"])
        if fail:
            par = dict(par, agree=False)
        out = {f"walk_sim_per_wall_{n}": r["sim_s_per_wall_s"] for n, r in runs.items()}
        return out | {"walk_steps": steps, "walk": runs, "walk_parity": par}

    def bench_run(*args: str) -> tuple[int, str]:
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            code = main(["bench", "--short", "--walk", "--walk-steps", str(STEPS), *args])
        return code, buf.getvalue()

    monkeypatch.setattr(bench, "walk_keys", keys)
    code, text = bench_run("--json")
    r = json.loads(text)
    assert code == 0
    for name in ("stance", "mujoco_servo", "bare_mujoco"):
        assert r[f"walk_sim_per_wall_{name}"] == runs[name]["sim_s_per_wall_s"]
    assert r["walk_parity"]["agree"] and r["walk_steps"] == STEPS
    monkeypatch.setattr(bench, "walk_keys", lambda steps, say=None: keys(steps, say, True))
    code, text = bench_run()
    assert code == 1
    assert "bare mj_step, same scene" in text and "compiled vs Python (the walk)" in text
    assert "DISAGREE" in text


def test_walk_steps_below_two_is_one_line(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["bench", "--walk", "--walk-steps", "1"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'1': a whole number of footsteps, 2 or more" in err


def test_the_bare_peer_steps_the_same_scene_for_the_same_time(monkeypatch):
    """bare_mujoco calls mj_step duration / dt x substeps times (a hand count)."""
    import mujoco

    calls = []
    real = mujoco.mj_step
    monkeypatch.setattr(mujoco, "mj_step", lambda m, d: calls.append(1) or real(m, d))
    s = bench.walk_scenario(STEPS, engine="mujoco").with_overrides(duration=0.01)
    bench.bare_mujoco(s)
    assert len(calls) == int(round(0.01 / s.dt)) * s.mj_substeps == 40  # 10 steps x 4
