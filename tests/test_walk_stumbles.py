"""Stumbles (issue 25): a walk that staggers is not "no fall". Each event kind on logs made
by hand, firing past its bound and not at it; the severity rule; the ZMP's margin per phase
never NaN after a brief flight and measured against the sole corners on the floor (a hand
computed tilted foot); and MuJoCo on the servos: four fast steps stumble, four at the
shipped step time do not."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stance.walk.metrics import MIN_LOAD, phase_margins
from stance.walk.stumbles import (
    FLOOR_TOL,
    LANDING_ERROR,
    LIFT_TIME,
    SEVERE,
    STRIKE_FORCE,
    TILT,
    severe,
    step_at,
    stumbles,
)
from stance.zmp import convex_hull, floor_support_margin, signed_margin

WEIGHT, LEG = 16.0, 0.2  # [N], [m]
DT = 0.001  # [s]
L, W = 0.05, 0.03  # [m] half the sole's length and width
Y = {"right": -0.04, "left": 0.04}  # [m] the feet's centres
STEP = {"foot": "left", "land": [0.05, 0.04, 0.0], "t_lift": 0.3, "t_land": 0.7}


class _Log:
    def __init__(self, arrays, meta):
        self.arrays, self.meta = arrays, meta

    def __getitem__(self, key):
        return self.arrays[key]


def _sole(x: float, y: float) -> np.ndarray:
    """A flat sole's corners (4, 3) on the floor (z = 0) centred at (x, y)."""
    return np.array([[x + L, y + W, 0], [x + L, y - W, 0], [x - L, y - W, 0], [x - L, y + W, 0]])


def _log(n: int = 1001) -> _Log:
    """1 s at 1 kHz: both feet down, the left swinging from 0.3 to 0.7 s to its footprint,
    each foot pressed by half the weight while down (the swing foot: by nothing), the ZMP
    between the feet, the torso upright."""
    t = np.arange(n) * DT
    swing = (t > STEP["t_lift"] + 1e-12) & (t < STEP["t_land"] - 1e-12)
    active = np.ones((n, 2))
    active[swing, 1] = 0.0
    corners = np.empty((n, 2, 4, 3))
    corners[:, 0] = _sole(0.0, Y["right"])
    corners[:, 1] = _sole(0.0, Y["left"])
    corners[t >= STEP["t_land"] - 1e-12, 1] = _sole(0.05, Y["left"])
    height = corners[..., 2].copy()
    height[swing, 1] = 0.02
    corners[swing, 1, :, 2] = 0.02
    wrenches = np.zeros((n, 2, 6))
    wrenches[:, 0, 2] = WEIGHT / 2
    wrenches[:, 1, 2] = np.where(swing, 0.0, WEIGHT / 2)
    wrenches[swing, 0, 2] = WEIGHT
    zmp = np.zeros((n, 2))
    zmp[swing, 1] = Y["right"]
    A = {
        "t": t, "contact_active": active, "wrenches": wrenches, "sole_height": height,
        "sole_corners": corners, "torso_rpy": np.zeros((n, 3)), "zmp": zmp,
    }  # fmt: skip
    return _Log(A, {"feet": ["right", "left"], "dt": DT})


def _events(log, t_ok: float = 1.0, kind: str | None = None):
    got = stumbles(log, [STEP], t_ok, WEIGHT, LEG)
    return [e for e in got if kind is None or e["kind"] == kind]


def test_a_walk_as_planned_has_no_stumble():
    assert _events(_log()) == []


@pytest.mark.parametrize("over", [0.0, 1e-6])
def test_a_swing_foot_striking_the_floor_past_the_bound_is_a_strike(over):
    log = _log()
    bound = STRIKE_FORCE * WEIGHT
    log["wrenches"][500:520, 1, 2] = bound + over  # at t = 0.5 s, 0.2 s before its touch-down
    got = _events(log)
    if not over:
        assert got == []
        return
    (e,) = got
    assert (e["kind"], e["foot"], e["step"]) == ("strike", "left", 0)
    assert e["t"] == pytest.approx(0.5) and e["value"] == pytest.approx(bound + over)
    assert e["bound"] == pytest.approx(0.5 * WEIGHT) and e["severity"] == pytest.approx(1.0)
    assert "strikes the floor at t = 0.500 s, before its touch-down at 0.700 s" in e["detail"]


def test_a_foot_that_has_not_yet_left_the_floor_after_its_lift_off_does_not_strike():
    """Pressed by the whole weight for 20 ms past its lift-off, still down, then lifted:
    a late lift-off, not a strike; pressed again later, after it left: a strike."""
    log = _log()
    log["wrenches"][301:321, 1, 2] = WEIGHT
    log["sole_height"][301:321, 1] = 0.0
    assert _events(log) == []
    log["wrenches"][600, 1, 2] = WEIGHT
    (e,) = _events(log)
    assert e["kind"] == "strike" and e["t"] == pytest.approx(0.6)
    assert e["severity"] == pytest.approx(1.0 / STRIKE_FORCE)


@pytest.mark.parametrize("factor", [1.0, 1.01])
def test_a_landing_far_from_its_footprint_past_the_bound(factor):
    log = _log()
    off = factor * LANDING_ERROR * LEG
    log["sole_corners"][700:, 1, :, 1] += off  # the sole lands off its footprint sideways
    got = _events(log)
    if factor == 1.0:
        assert got == []
        return
    (e,) = got
    assert (e["kind"], e["foot"], e["step"]) == ("landing", "left", 0)
    assert e["t"] == pytest.approx(0.7) and e["value"] == pytest.approx(off)
    assert e["bound"] == pytest.approx(0.1 * LEG) and e["unit"] == "m"


@pytest.mark.parametrize("axis,kind", [(0, "roll"), (1, "pitch")])
@pytest.mark.parametrize("over", [0.0, 1e-6])
def test_the_torso_rolling_or_pitching_past_the_bound(axis, kind, over):
    log = _log()
    log["torso_rpy"][400:450, axis] = -(TILT + over)  # either way
    log["torso_rpy"][440, axis] = -(TILT + 2 * over)
    got = _events(log)
    if not over:
        assert got == []
        return
    (e,) = got
    assert (e["kind"], e["foot"], e["step"]) == (kind, None, 0)
    assert e["t"] == pytest.approx(0.4) and e["value"] == pytest.approx(TILT + 2 * over)
    assert np.rad2deg(e["bound"]) == pytest.approx(10.0)


@pytest.mark.parametrize("rows", [20, 21])
def test_a_stance_foot_off_the_floor_for_longer_than_the_bound(rows):
    """All its corners above the floor's tolerance for 20 ms (the bound: not an event) and
    21 ms (an event); one corner at the tolerance is on the floor."""
    log = _log()
    log["sole_height"][450 : 450 + rows, 0] = 2 * FLOOR_TOL  # the right foot, in stance
    got = _events(log)
    if rows * DT <= LIFT_TIME:
        assert got == []
        log["sole_height"][450:480, 0] = [2 * FLOOR_TOL] * 3 + [FLOOR_TOL]
        assert _events(log) == []
        return
    (e,) = got
    assert (e["kind"], e["foot"], e["step"]) == ("lift", "right", 0)
    assert e["t"] == pytest.approx(0.45) and e["value"] == pytest.approx(0.021)
    assert e["bound"] == pytest.approx(0.02)


def test_a_foot_still_in_the_air_after_its_touch_down_is_off_the_floor():
    log = _log()
    log["sole_height"][700:760, 1] = 0.005  # lands 60 ms late
    (e,) = _events(log)
    assert (e["kind"], e["foot"], e["t"]) == ("lift", "left", pytest.approx(0.7))
    assert e["value"] == pytest.approx(0.06) and e["severity"] == pytest.approx(3.0)


def test_what_comes_after_a_fall_is_not_a_stumble_and_the_severity_rule():
    log = _log()
    log["torso_rpy"][800:, 0] = 2 * TILT
    (e,) = _events(log)
    assert e["kind"] == "roll" and e["severity"] == pytest.approx(2.0)
    assert severe([e]) == [e] and SEVERE == 2.0  # twice its bound: the walk stumbled
    assert severe([e | {"severity": 1.99}]) == []
    assert _events(log, t_ok=0.79) == []
    assert step_at([STEP], 0.29) is None and step_at([STEP], 0.3) == 0


def test_the_walks_summary_has_the_stumbles_and_fails_on_a_severe_one():
    from stance.model.build import RobotModel
    from stance.walk.metrics import walk_metrics

    robot = RobotModel.load()
    log = _log()
    n = len(log["t"])
    log.arrays |= {
        "torso_pos": np.zeros((n, 3)), "v": np.zeros((n, robot.nv)),
        "sole_slip": np.zeros((n, 2)), "zmp_margin": np.full(n, 0.01),
    }  # fmt: skip
    log.meta["total_mass"] = WEIGHT / 9.81
    m = walk_metrics(log, robot, {"steps": [STEP]}, None, 1.0)
    assert (m["stumbles"], m["stumbled"], m["stumble_severity_max"]) == ([], False, 0.0)
    log["torso_rpy"][500:510, 1] = 1.5 * TILT
    m = walk_metrics(log, robot, {"steps": [STEP]}, None, 1.0)
    assert [e["kind"] for e in m["stumbles"]] == ["pitch"] and not m["stumbled"]
    log["torso_rpy"][500:510, 1] = 2.5 * TILT
    m = walk_metrics(log, robot, {"steps": [STEP]}, None, 1.0)
    assert m["stumbled"] and m["stumble_severity_max"] == pytest.approx(2.5)
    json.dumps(m, allow_nan=False)


# ------------------------------------------------------------------- the ZMP's margins


def test_the_margins_per_phase_are_never_nan_after_a_brief_flight():
    """10 ms with no floor force (the ZMP undefined) and 5 ms with a trace of it (a ZMP
    metres away) in single support: left out, the margins those of the other rows (before
    the touch-down: the ZMP on the right foot's centre line, its half width; between the
    feet, half the soles' length)."""
    log = _log()
    log["wrenches"][500:510, :, 2] = 0.0
    log["zmp"][500:510] = np.nan
    log["wrenches"][510:515, 0, 2] = 0.5 * MIN_LOAD * WEIGHT
    log["zmp"][510:515] = [3.0, 2.0]
    got = phase_margins(log, 0.69, WEIGHT)
    assert got["single"] == pytest.approx(W) and got["double"] == pytest.approx(L)
    assert all(np.isfinite(v) for v in got.values())
    log["wrenches"][300:700, :, 2] = 0.0  # no single support row is loaded: None, not NaN
    log["zmp"][300:700] = np.nan
    assert phase_margins(log, 1.0, WEIGHT)["single"] is None


def test_a_foot_tilted_onto_its_edge_supports_on_that_edge_alone():
    """The right foot in single support rolled onto its outer edge (y = -0.07 m): two
    corners on the floor, two 10 mm up. The ZMP 20 mm inside that edge is 20 mm off the
    support (the full sole would say 20 mm inside); 30 mm beyond the edge's end: 30 mm off;
    on the edge: 0; on one corner alone: the distance to it."""
    corners = _sole(0.0, Y["right"])[None, None]
    height = np.array([[[0.01, 0.0, 0.0, 0.01]]])  # the corners at y = -0.07 are down
    corners[..., 2] = height
    zmps = np.array([[0.0, -0.05], [0.08, -0.07], [0.02, -0.07]])
    k = len(zmps)
    got = floor_support_margin(
        zmps, np.repeat(corners, k, 0), np.repeat(height <= FLOOR_TOL, k, 0), np.ones((k, 1), bool)
    )
    np.testing.assert_allclose(got, [-0.02, -0.03, 0.0], atol=1e-15)
    full = np.array([[L, W], [-L, W], [-L, -W], [L, -W]]) + [0.0, Y["right"]]
    assert signed_margin(zmps[0], convex_hull(full)) == pytest.approx(0.02)  # the whole sole
    one = floor_support_margin(
        zmps[:1], corners, np.array([[[False, True, False, False]]]), np.ones((1, 1), bool)
    )  # only the corner (0.05, -0.07)
    assert one[0] == pytest.approx(-np.hypot(0.05, 0.02))
    none = floor_support_margin(zmps[:1], corners, np.zeros((1, 1, 4), bool), np.ones((1, 1), bool))
    assert none[0] == pytest.approx(-0.02)  # no corner within the tolerance: its lowest ones


def test_the_margin_in_single_support_is_the_stance_foots_when_the_swing_foot_strikes():
    log = _log()
    log["wrenches"][500, 1, 2] = WEIGHT  # the swing foot (scheduled off) takes the load
    log["zmp"][500] = [0.0, 0.0]  # between the feet: 10 mm off the stance foot's sole
    assert phase_margins(log, 1.0, WEIGHT)["single"] == pytest.approx(-(Y["left"] - W))


# ------------------------------------------------------------------------------ MuJoCo


def test_four_fast_steps_on_the_servos_in_mujoco_stumble_and_four_at_the_shipped_pace_do_not(
    tmp_path, capsys
):
    """MuJoCo with the servos' goals at robot play's rate: four steps of 0.055 m every 0.3 s
    with a 20 mm swing (the shipped 0.049 m every 0.6 s with 10 mm made twice as fast)
    stumble (a stance foot off the floor) and the walk exits 1 saying so; four of the
    shipped gait have no stumble at all and exit 0."""
    from stance.cli import main

    argv = ["walk", "--engine", "mujoco", "--actuation", "servo", "--control-dt", "0.005"]
    argv += ["--steps", "4", "--no-figures", "--quiet"]
    fast = ["--step-time", "0.3", "--stride", "0.055", "--swing-height", "0.02"]
    assert main([*argv, *fast, "--out", str(tmp_path / "fast")]) == 1
    printed = capsys.readouterr().out
    m = json.loads((tmp_path / "fast" / "summary.json").read_text())
    assert m["completed"] and not m["fell"] and m["stumbled"]
    kinds = {e["kind"] for e in severe(m["stumbles"])}
    assert kinds, m["stumbles"]
    assert "no fall, but NOT a walk this robot can do" in printed and "it stumbles: " in printed
    assert "    stumble (" in printed
    assert main([*argv, "--out", str(tmp_path / "shipped")]) == 0
    printed = capsys.readouterr().out
    m = json.loads((tmp_path / "shipped" / "summary.json").read_text())
    assert not m["fell"] and m["stumbles"] == [] and not m["stumbled"]
    assert "walk: 4 of 4 steps, no fall\n" in printed
    assert all(v is not None and np.isfinite(v) for v in m["zmp_min_margin_m_per_phase"].values())
