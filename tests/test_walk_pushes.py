"""Pushes on a walk (stance.walk.pushes, issue 27 item 2's measurement): the cases sit where
they say in the walk's schedule, the directions point where they say, and the bisection's
answer is a threshold a fresh run confirms on both sides.

The runs are the shipped walk shortened to 3 footsteps in MuJoCo on the servos (the
library's fused loop: about 0.4 s a run); the bisection is coarse (``TOL``) to keep the
test short: what is tested is that it brackets, not the table's numbers (docs/walking.md).
"""

from __future__ import annotations

import numpy as np
import pytest

from stance.run.setup import make_setup
from stance.walk import pushes
from stance.walk.bench import SERVO, walk_scenario
from stance.zmp import sole_corners_world

TOL = 0.05  # [N s] the bisection's, coarse: see the module docstring


@pytest.fixture(autouse=True)
def _lib(compiled_library):
    """MuJoCo on the servos at this speed needs the library (conftest.compiled_library)."""


@pytest.fixture(scope="module")
def walk():
    return walk_scenario(3, **SERVO)


def test_the_cases_are_in_their_phases(walk):
    sched = make_setup(walk).plan.schedule
    cs = pushes.cases(walk, step=1)
    assert [c.phase for c in cs] == ["early", "mid", "late", "double"]
    for c in cs:
        start = sched.phases[sched.index_at(c.time, walk.dt)]
        end = sched.phases[sched.index_at(c.time + pushes.PUSH_DURATION - 1e-9, walk.dt)]
        assert start is end, c  # the push stays inside one phase
        assert len(start.contacts) == (2 if c.phase == "double" else 1), c
        if c.phase != "double":
            assert start.contacts == (c.stance,)
    assert cs[0].time < cs[1].time < cs[2].time < cs[3].time
    with pytest.raises(ValueError, match="valid: 1.."):
        pushes.cases(walk, step=99)


def test_outward_points_to_the_stance_foots_side(walk):
    setup = make_setup(walk)
    corners = sole_corners_world(setup.robot, setup.q0)
    for foot in setup.feet:
        out = pushes.direction(walk, "outward", foot)
        y = corners[foot][:, 1].mean() - setup.q0[1]  # the foot's side of the base at t = 0
        assert np.sign(out[1]) == np.sign(y) != 0
        np.testing.assert_array_equal(pushes.direction(walk, "inward", foot), -out)
    np.testing.assert_array_equal(pushes.direction(walk, "forward", "left"), [1, 0, 0])
    with pytest.raises(ValueError, match="valid: forward"):
        pushes.direction(walk, "up", "left")


def test_the_largest_push_is_a_threshold_fresh_runs_confirm(walk):
    c = pushes.cases(walk, step=1)[1]  # mid single support
    unit = pushes.direction(walk, "forward", c.stance)
    J, how = pushes.largest(walk, c.time, unit, top=0.4, tol=TOL)
    assert how == "=" and 0 < J < 0.4, (J, how)  # the walk survives some, not all
    assert pushes.survives(walk, c.time, J * unit)
    assert not pushes.survives(walk, c.time, (J + TOL) * unit)


@pytest.mark.parametrize(
    "argv, what",
    [(["--top", "-1"], "--top -1: valid"), (["--tol", "1"], "--tol 1: valid"),
     (["--steps", "1"], "--steps 1: valid"), (["--step", "9"], "step 9: the walk has"),
     (["--adapt", "maybe"], "--adapt maybe: valid: off, on, both")],
)  # fmt: skip
def test_bad_arguments_say_so_in_one_line(argv, what, capsys, tmp_path):
    out = tmp_path / "t.json"
    assert pushes.main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("stance: error: ") and what in err[0], err
    assert not out.exists()
