"""A walk written for one leg, walked by another: Froude scaling (issue 14: on any robot,
``walk``'s gait parameters scale with the robot's leg length, read from its model).

A walk scenario may say which leg its ``[walk]`` table is written for: ``leg_length``
[m], the hip-to-sole length of the straight leg (:func:`stance.legs.leg_length`; the
shipped ``walk`` scenario is the Bioloid's, 0.187 m). A robot whose leg is L walks the
same gait dynamically similar (the same Froude number v^2 / (g L)): with r = L /
leg_length, every length of the gait times r (strides, lateral steps, swing height, the
soles' clearance) and every time times sqrt(r) (the step time, the double supports at the
start and the end, the preview horizon, and the run's duration), so that a step takes the
same fraction of the legs' pendulum period sqrt(L / g). Ratios (the double-support
fraction, the first step's fraction), turns, gains, a push and the planned ZMP's margin
inside the soles (a property of the feet, not of the legs) are kept as written. A leg within :data:`SAME_LEG` of ``leg_length``, or
``leg_length = 0`` (the table is for this robot, whatever it is), walks the table as
written. The scaled scenario records the robot's own leg, so scaling it again changes
nothing.
"""

from __future__ import annotations

import math
from typing import Any

from stance.legs import leg_length
from stance.model.build import RobotModel
from stance.scenario import Scenario

LENGTHS = ("walk_lateral", "walk_swing_height", "walk_clearance")
TIMES = ("walk_step_time", "walk_start_time", "walk_end_time", "walk_preview", "duration")
SAME_LEG = 5e-3  # a leg within 0.5 % of the table's walks it as written


def scaled_walk(s: Scenario, robot: RobotModel) -> tuple[Scenario, dict[str, Any]]:
    """``s`` with its walk scaled to ``robot``'s leg (see the module docstring), and what
    was done ({} when nothing)."""
    if s.motion != "walk" or s.walk_leg_length <= 0.0:
        return s, {}
    L = leg_length(robot)
    r = L / s.walk_leg_length
    if abs(r - 1.0) <= SAME_LEG:
        return s, {}
    k = math.sqrt(r)
    over: dict[str, Any] = {name: getattr(s, name) * r for name in LENGTHS}
    over |= {name: getattr(s, name) * k for name in TIMES}
    over["walk_stride"] = tuple(x * r for x in s.walk_stride)
    over["walk_leg_length"] = L
    info = {
        "written_for_leg_m": s.walk_leg_length,
        "leg_length_m": L,
        "length_scale": r,
        "time_scale": k,
    }
    return s.with_overrides(**over), info
