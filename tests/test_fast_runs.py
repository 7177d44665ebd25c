"""The compiled loop against the Python loop, run by run (issues 11 and 12): the
inverse-dynamics law on the paper's scenario (it drives r_hip_pitch onto its limit at
0.686 s: a stop, and a release), the same with dx = 0.08 m (a joint held for 312 rows), the
lift-foot scenario (a computed standing posture, load shares, the damping feedforward, a
lift-off and a touch-down with its impact) and lift-foot with a 30 mm step, each with the
dynamics' joint limits (the default), and the paper's without them; the QP law (``--law
qp``, its joint reference its own plan) on the paper's scenario and on a quicker lift-foot
(touch-down at 1.2 s, the controller at 500 Hz: the zero-order hold too). Every logged
array to 1e-10 (measured: 5e-12 at most, on the wrenches [N] of the run with dx = 0.08 m;
1.2e-12 on the wrenches of the QP's lift-foot, 4.6e-13 of its paper run), the same events,
summary and metadata; ``step="auto"`` picks the compiled loop for all."""

from __future__ import annotations

import numpy as np
import pytest

from stance import sim
from stance.fast import library as fast
from stance.scenario import load_scenario
from stance.zmp import signed_margin

pytestmark = pytest.mark.slow(weight=1)  # minutes of simulation: scheduled first (conftest)

TOL = 1e-10
CASES = {
    "paper-inverse-dynamics": lambda: load_scenario().with_overrides(law="inverse-dynamics"),
    "paper-held-joint": lambda: load_scenario().with_overrides(law="inverse-dynamics", dx=0.08),
    "paper-no-limits": lambda: load_scenario().with_overrides(
        law="inverse-dynamics", joint_limits=False
    ),
    "paper-pushed": lambda: load_scenario().with_overrides(
        law="inverse-dynamics", push_time=0.3, push_duration=0.05, push_impulse=(0, 0.05, 0)
    ),
    "lift-foot": lambda: load_scenario("lift-foot"),
    "lift-step": lambda: load_scenario("lift-foot").with_overrides(lift_step=(0.03, 0.0)),
    "paper-qp": lambda: load_scenario().with_overrides(law="qp"),
    "lift-qp": lambda: load_scenario("lift-foot").with_overrides(
        law="qp",
        lift_shift_time=0.5,
        lift_rise_time=0.3,
        lift_hold=0.1,
        lift_lower_time=0.3,
        lift_return_time=0.6,
        duration=1.8,
        control_dt=0.002,
    ),
}


@pytest.fixture(autouse=True)
def _lib(compiled_library):
    """Skip without the library, fail in CI (conftest.compiled_library)."""


@pytest.fixture(scope="module", params=sorted(CASES))
def pair(request, robot):
    if not fast.available():  # the autouse fixture skips (or fails in CI) each test
        return request.param, None, None
    s = CASES[request.param]()
    return request.param, sim.simulate(s, robot, step="python"), sim.simulate(s, robot)


def test_auto_picks_the_compiled_loop(pair):
    name, ref, out = pair
    assert ref.summary["step"] == "python" and out.summary["step"] == "compiled", name


def test_every_array_equals_the_python_loop(pair):
    name, ref, out = pair
    assert_same_arrays(ref, out, TOL, name)


def assert_same_arrays(ref, out, tol: float, name: str = "") -> None:
    """Every logged array of ``out`` that of ``ref``: the same keys, rows and shapes, NaN
    where it is NaN, the rest to ``tol``."""
    assert set(out.log.arrays) == set(ref.log.arrays)
    assert len(out.log) == len(ref.log)
    for key, a in ref.log.arrays.items():
        b = out.log[key]
        assert b.shape == a.shape, key
        np.testing.assert_array_equal(np.isnan(b), np.isnan(a), err_msg=key)
        a0, b0 = np.nan_to_num(a), np.nan_to_num(b)
        np.testing.assert_allclose(b0, a0, rtol=0, atol=tol, err_msg=f"{name}: {key}")


def test_the_runs_are_not_trivial(pair):
    name, ref, out = pair
    log = out.log
    assert out.summary["completed"], out.summary["failure"]
    assert np.ptp(log["com"][:, :2], axis=0).max() > 0.01  # the CoM moved over a foot
    if name in ("paper-inverse-dynamics", "paper-held-joint"):
        stops = np.flatnonzero(np.abs(log["impulse"]).max(axis=(1, 2)) > 0)
        assert len(stops) >= 1 and log["limit_active"][stops[0]].any()  # a joint stopped
    if name == "paper-pushed":  # 1 N on the base for 0.05 s: the floor takes it
        t, fy = log["t"], log["wrenches"][:, :, 1].sum(axis=1)
        during, before = fy[(t >= 0.3) & (t < 0.35)], fy[(t >= 0.25) & (t < 0.3)]
        assert abs(during.mean() - before.mean()) > 0.5  # [N]
    if name == "paper-held-joint":
        assert log["limit_active"].any(axis=1).sum() > 100  # and held (measured 312 rows)
    if name.startswith("lift"):
        s = CASES[name]()
        down = s.lift_shift_time + s.lift_rise_time + s.lift_hold + s.lift_lower_time
        assert set(log["phase"]) == {0, 1, 2}
        assert (log["contact_active"] == 0).any()  # a foot in the air
        hit = np.flatnonzero(np.abs(log["impulse"]).max(axis=(1, 2)) > 0)
        assert len(hit) == 1 and log["t"][hit[0]] == pytest.approx(down)  # the touch-down
        assert np.abs(log["impulse"]).max() > 1e-5  # measured 3.0e-5 N s: it lands slowly
        left = log.meta["feet"].index("left")
        assert log["sole_height"][:, left].min(axis=1).max() > 0.015  # it rose
    if name.endswith("qp"):  # the QP solved every tick; around lift-off, bounds bind
        assert log["law_status"].max() == 0
        assert (log["law_active"].max() > 0) == name.startswith("lift"), name


def _same_polygon(a, b) -> None:
    """Two convex polygons that are the same set (a vertex may be kept or dropped as
    collinear within rounding): every vertex of each on the other's boundary."""
    a, b = np.asarray(a), np.asarray(b)
    for p, poly in [(p, b) for p in a] + [(p, a) for p in b]:
        assert abs(signed_margin(p, poly)) < TOL


def test_events_summary_and_meta_equal_the_python_loop(pair):
    name, ref, out = pair
    assert_same_records(ref, out, _compare)


def assert_same_records(ref, out, compare, phase_polygons: bool = True) -> None:
    """The compiled run ``out`` against the Python run ``ref``: the same events, the same
    meta (polygons as sets of vertices), the same phases, and every summary entry but how
    long and which implementation ran equal by ``compare(got, want, key)``."""
    assert [e.as_dict() for e in out.events] == [e.as_dict() for e in ref.events]
    meta_a, meta_b = dict(ref.log.meta), dict(out.log.meta)
    phases_a, phases_b = meta_a.pop("phases"), meta_b.pop("phases")
    _same_polygon(meta_a.pop("support_polygon"), meta_b.pop("support_polygon"))
    assert meta_b == meta_a
    assert len(phases_b) == len(phases_a)
    for pa, pb in zip(phases_a, phases_b, strict=True):
        assert (pb["t_start"], pb["contacts"]) == (pa["t_start"], pa["contacts"])
        if phase_polygons:
            _same_polygon(pa["support_polygon"], pb["support_polygon"])
    for key, val in ref.summary.items():
        if key in ("wall_time_s", "step", "law_step", "phases"):
            continue
        compare(out.summary[key], val, key)


def _compare(got, want, key) -> None:
    if isinstance(want, dict):
        assert got.keys() == want.keys(), key
        for k, x in want.items():
            _compare(got[k], x, f"{key}.{k}")
    elif isinstance(want, list) and want and not isinstance(want[0], dict):
        assert len(got) == len(want), key
        for x, y in zip(got, want, strict=True):
            _compare(x, y, key)
    elif isinstance(want, float) and not isinstance(want, bool):
        assert got == pytest.approx(want, rel=0, abs=TOL, nan_ok=True), key
    else:
        assert got == want, key
