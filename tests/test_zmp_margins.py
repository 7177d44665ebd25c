"""The support margins written for speed (the walk's post-pass and its plan, issue 26)
against their plain numpy forms: :func:`stance.zmp.floor_support_margin` row by row with
numpy (as it was) and :func:`stance.zmp.signed_margins` point by point with
:func:`stance.zmp.signed_margin`: the same floats, on random soles (tilted, partly off the
floor, unloaded, NaN ZMPs) and points inside and outside."""

from __future__ import annotations

import numpy as np

from stance.zmp import convex_hull, floor_support_margin, signed_margin, signed_margins


def _row_by_row(zmp, corners, on_floor, loaded):
    """floor_support_margin as numpy row by row (its former code)."""
    out = np.full(len(zmp), np.nan)
    for r in np.flatnonzero(np.isfinite(zmp).all(axis=1) & loaded.any(axis=1)):
        pts = []
        for k in np.flatnonzero(loaded[r]):
            down = on_floor[r, k]
            if not down.any():
                down = corners[r, k, :, 2] <= corners[r, k, :, 2].min()
            pts.append(corners[r, k, down, :2])
        out[r] = signed_margin(zmp[r], convex_hull(np.vstack(pts)))
    return out


def test_floor_support_margin_is_the_row_by_row_one(rng):
    n = 3000
    corners = rng.normal(size=(n, 2, 4, 3)) * 0.05
    on_floor = rng.random((n, 2, 4)) < 0.6  # some feet on an edge, a corner or none
    loaded = rng.random((n, 2)) < 0.8
    zmp = rng.normal(size=(n, 2)) * 0.05
    zmp[::37] = np.nan
    got = floor_support_margin(zmp, corners, on_floor, loaded)
    want = _row_by_row(zmp, corners, on_floor, loaded)
    np.testing.assert_array_equal(got, want)
    assert (got > 0).sum() > 100 and (got < 0).sum() > 100  # inside and outside
    hulls = on_floor.sum(axis=2)[loaded].min()
    assert hulls == 0  # a loaded foot with no corner down: its lowest


def test_signed_margins_are_signed_margin_point_by_point(rng):
    for m in (1, 2, 5, 8):
        poly = convex_hull(rng.normal(size=(m, 2)))
        pts = rng.normal(size=(500, 2))
        pts[7] = np.nan
        want = np.array([signed_margin(p, poly) for p in pts])
        np.testing.assert_array_equal(signed_margins(pts, poly), want)
