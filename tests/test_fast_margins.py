"""The walk metrics' margin to the floor's support in the library (stance.fast.margins,
cpp/support.hpp floor_margins) against stance.zmp.floor_support_margin, the reference: the
same hulls and the same operations, to TOL (the compiler fuses multiply-adds, -O3
-march=native: measured 5.6e-17 m, one ulp of margins of centimetres), on rows of every kind (two feet
pressed, one, a foot tilted onto an edge or a corner, a pressed foot with no corner on the
floor, the ZMP inside, outside, on an edge, undefined, no foot pressed) and on a walk's log.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stance.fast import margins
from stance.zmp import floor_support_margin

TOL = 1e-15  # [m] a few ulps of a 0.1 m margin (see the module docstring)


@pytest.fixture(autouse=True)
def _lib(compiled_library):
    """Skip without the library, fail in CI (conftest.compiled_library)."""


def _both(zmp, corners, on_floor, loaded):
    ref = floor_support_margin(zmp, corners, on_floor, loaded)
    got = margins.floor_support_margin(zmp, corners, on_floor, loaded)
    assert got is not None
    np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
    np.testing.assert_allclose(got[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=0, atol=TOL)
    return ref


def _soles(rng, n: int, k: int = 2) -> np.ndarray:
    """Soles (n, k, 4, 3): rectangles 0.06 x 0.1 m at random places and yaws, tilted a little."""
    half = np.array([[0.05, 0.03], [0.05, -0.03], [-0.05, -0.03], [-0.05, 0.03]])
    out = np.empty((n, k, 4, 3))
    for i in range(n):
        for f in range(k):
            yaw = rng.uniform(-0.6, 0.6)
            R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
            out[i, f, :, :2] = half @ R.T + [rng.uniform(-0.05, 0.05), 0.07 * (1 - 2 * f)]
            out[i, f, :, 2] = rng.uniform(0, 1e-3, 4) * (rng.uniform() < 0.5)
    return out


def test_rows_of_every_kind_give_the_same_floats():
    rng = np.random.default_rng(7)
    n = 4000
    corners = _soles(rng, n)
    on_floor = rng.uniform(size=(n, 2, 4)) < 0.6  # some feet with none down: the lowest
    loaded = rng.uniform(size=(n, 2)) < 0.7
    zmp = rng.uniform(-0.12, 0.12, size=(n, 2))
    zmp[::97] = np.nan
    # the ZMP exactly on a corner and on an edge's midpoint of the first sole
    zmp[1::50] = corners[1::50, 0, 0, :2]
    zmp[2::50] = corners[2::50, 0, :2, :2].mean(axis=1)
    ref = _both(zmp, corners, on_floor, loaded)
    assert np.isnan(ref).sum() >= n // 97  # undefined ZMP, or no foot pressed
    assert (ref > 0).any() and (ref < 0).any() and (np.abs(ref) < TOL).any()
    # hulls of one point and of two (segments): one foot pressed with one or two corners down
    one = np.zeros((n, 2, 4), dtype=bool)
    one[:, 0, 0] = True
    one[::2, 0, 1] = True
    only = np.zeros((n, 2), dtype=bool)
    only[:, 0] = True
    flat = corners.copy()
    flat[..., 2] = 0.0
    _both(zmp, flat, one, only)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 30),
    k=st.integers(1, 3),
    p_down=st.floats(0.0, 1.0),
)
def test_random_rows_give_the_same_floats(seed, n, k, p_down):
    rng = np.random.default_rng(seed)
    corners = _soles(rng, n, k)
    on_floor = rng.uniform(size=(n, k, 4)) < p_down
    loaded = rng.uniform(size=(n, k)) < 0.8
    zmp = rng.uniform(-0.15, 0.15, size=(n, 2))
    _both(zmp, corners, on_floor, loaded)


def test_a_walks_log_gives_the_same_floats():
    """The servo walk in MuJoCo, through double and single support (its feet stay flat:
    the tilted rows are the random cases')."""
    from stance import sim
    from stance.walk.bench import SERVO, walk_scenario
    from stance.walk.stumbles import on_floor

    run = sim.simulate(walk_scenario(2, **SERVO).with_overrides(duration=1.6))
    log = run.log
    loaded = (log["wrenches"][:, :, 2] > 1e-3) & (log["contact_active"] > 0)
    down = on_floor(log["sole_height"])
    ref = _both(log["zmp"], log["sole_corners"], down, loaded)
    assert np.isfinite(ref).sum() > 1000
    assert (loaded.sum(axis=1) == 1).any() and (loaded.sum(axis=1) == 2).any()
