"""A walk written for one leg, walked by another (stance.walk.scale; issue 14: ``walk``'s
gait parameters scale with the robot's leg length from its model): Froude similarity by
hand, the Bioloid's walk left as written, the scaling idempotent, and TALOS (a leg 4.3
times the Bioloid's) walking the shipped walk in our engine."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from stance.legs import leg_length
from stance.model.build import RobotModel
from stance.scenario import load_scenario
from stance.sim import simulate
from stance.walk.plan import gait_of
from stance.walk.scale import SAME_LEG, scaled_walk
from stance.walk_cli import walk_duration

pytestmark = pytest.mark.slow(weight=2)  # minutes of simulation: scheduled first (conftest)

TALOS = Path(__file__).parents[1] / "src" / "stance" / "robots" / "talos.toml"


@pytest.fixture(scope="module")
def talos() -> RobotModel:
    return RobotModel.load(TALOS)


def test_the_bioloid_walks_the_table_as_written(robot):
    s = load_scenario("walk")
    assert abs(leg_length(robot) / s.walk_leg_length - 1) <= SAME_LEG  # 0.18695 vs 0.187
    assert scaled_walk(s, robot) == (s, {})
    assert scaled_walk(s.with_overrides(walk_leg_length=0.0), RobotModel.load(TALOS))[1] == {}


def test_another_leg_walks_the_same_froude_number(talos):
    s = load_scenario("walk").with_overrides(walk_steps=6, walk_stride=0.04, walk_lateral=0.01)
    out, info = scaled_walk(s, talos)
    r = leg_length(talos) / 0.187
    assert info["length_scale"] == pytest.approx(r) and r == pytest.approx(4.34, abs=0.01)
    assert out.walk_stride == pytest.approx((0.04 * r,))
    assert out.walk_lateral == pytest.approx(0.01 * r)
    assert out.walk_swing_height == pytest.approx(s.walk_swing_height * r)
    assert out.walk_step_time == pytest.approx(s.walk_step_time * math.sqrt(r))
    assert out.duration == pytest.approx(s.duration * math.sqrt(r))
    assert (out.walk_dsp_ratio, out.walk_turn, out.walk_zmp_margin) == (
        s.walk_dsp_ratio,
        s.walk_turn,
        s.walk_zmp_margin,
    )
    froude = [
        (x.walk_stride[0] / x.walk_step_time) ** 2 / (9.81 * L)
        for x, L in ((s, 0.187), (out, leg_length(talos)))
    ]
    assert froude[0] == pytest.approx(froude[1])  # dynamically similar
    assert walk_duration(gait_of(out)) == pytest.approx(walk_duration(gait_of(s)) * math.sqrt(r))
    assert scaled_walk(out, talos) == (out, {})  # scaling again changes nothing


def test_talos_walks_the_shipped_walk_scaled(talos):
    """Two steps of the Bioloid's walk on TALOS in our engine, scaled (strides 0.24 m, then
    clipped by its joints' speed to 0.12 m; steps of 1.04 s): no fall, both steps, the
    planned distance covered (measured 4 steps: 0.336 m, ZMP margin 56 mm; the same in
    MuJoCo; G1: 0.496 m, 19.7 mm)."""
    s = load_scenario("walk").with_overrides(robot=str(TALOS), walk_steps=2)
    s = s.with_overrides(duration=walk_duration(gait_of(s)))
    run = simulate(s, talos)
    m = run.summary
    assert m["completed"], m["failure"]
    assert not m["fell"] and m["steps_completed"] == m["steps_planned"] == 2
    assert m["zmp_inside_support"] and m["zmp_min_margin_m"] > 0.02
    assert run.log.meta["plan"]["gait_scaling"]["length_scale"] == pytest.approx(4.34, abs=0.01)
    assert m["distance_m"] > 0.05
