"""stance.walk.sampled against WalkReferences, instant by instant: the same floats (the
compiled walk's tables are made with it, and parity with the Python loop rests on them),
on the shipped walk and on one that turns and steps sideways (rotations that are not the
identity), at instants in every phase (every 7th step: lift-offs, swings, landings and
the double supports), and with a swing that cruises (swing_accel < 0.5)."""

from __future__ import annotations

import numpy as np
import pytest

from stance.run.setup import make_setup
from stance.scenario import load_scenario
from stance.walk import sampled

WALKS = {
    "straight": {},
    "turning": {"walk_turn": 0.15, "walk_lateral": 0.01},
    "cruise": {"walk_swing_accel": 0.25},
}


@pytest.fixture(scope="module", params=sorted(WALKS))
def refs(request, robot):
    s = load_scenario("walk").with_overrides(walk_steps=4, duration=4.48, **WALKS[request.param])
    setup = make_setup(s, robot)
    return setup.plan.references, np.arange(0, 4481, 7) * s.dt


def test_the_same_floats_as_the_scalar_references(refs):
    refs, t = refs
    com, (torso, heading) = sampled.com(refs, t), sampled.torso(refs, t)
    rel = {f: sampled.relative(refs, f, t) for f in refs.start}
    world = {f: sampled.world_foot(refs, f, t) for f in refs.start}
    for r, x in enumerate(t.tolist()):
        np.testing.assert_array_equal(com[r], np.concatenate(refs.com(x)))
        p, yaw = refs.torso(x)
        np.testing.assert_array_equal(torso[r], p)
        assert heading[r] == yaw
        for f in refs.start:
            np.testing.assert_array_equal(rel[f][r], np.concatenate(refs.relative(f, x)))
            p, pd, pdd, *y = refs.world_foot(f, x)
            np.testing.assert_array_equal(world[f][r], np.concatenate([p, pd, pdd, y]))


def test_the_zmp_reference_at_every_sample(refs):
    """The plan's ZMP reference (the LIPM's input, made with zmp_references) is
    zmp_reference's, sample by sample."""
    refs, _ = refs
    want = np.array([refs.zmp_reference(float(x)) for x in refs.times])
    np.testing.assert_array_equal(refs.zmp_ref, want)


def test_the_instants_cover_every_phase(refs):
    refs, t = refs
    for f in refs.start:
        z = sampled.soles(refs, f, t)[0][:, 2]
        assert (z > refs.floor_z + 0.5 * refs.height).any()  # mid-swing
        assert (z == refs.floor_z).sum() > len(t) // 2  # on the floor


def _detour_one_tau_at_a_time(refs, s) -> float:
    """WalkReferences._detour as it was, the reference: tau by tau, scalar gap."""
    from stance.walk.footsteps import gap, sole_polygon

    stance = sole_polygon(refs._rest(s.stance, s.t_lift), refs.sole_size[s.stance])
    for d in np.arange(0.0, 0.1, 1e-3):
        if all(
            gap(sole_polygon(refs._swing_xy(s, tau, d), refs.sole_size[s.foot]), stance)
            >= refs.clearance
            for tau in np.linspace(0.0, 1.0, 21)
        ):
            return float(d)
    return 0.1


def test_the_detours_are_the_scalar_ones(refs):
    """The swing's 21 soles at once (footsteps.gaps) bow out as far as the scalar loop, on
    these walks and on swings that pass the stance sole closer than the clearance (detours
    that are not zero)."""
    refs, _ = refs
    for i, s in enumerate(refs.steps):
        assert refs.detour[i] == _detour_one_tau_at_a_time(refs, s), i
    s = refs.steps[1]
    x, y, yaw = refs._rest(s.stance, s.t_lift)
    side = np.sign(s.land[1] - y)
    found = []
    for w in np.linspace(0.01, 0.08, 15):  # the swing passes the stance sole w [m] apart
        start, land = (x - 0.12, y + side * w, yaw), (x + 0.12, y + side * w, yaw)
        moved = type(s)(s.foot, start, land, s.t_lift, s.t_land, s.stance)
        found.append(refs._detour(moved))
        assert found[-1] == _detour_one_tau_at_a_time(refs, moved), w
    assert any(0.0 < d < 0.1 for d in found) and min(found) == 0.0


def test_the_gaps_of_many_polygons_are_the_scalar_gaps():
    """footsteps.gaps against footsteps.gap on random soles: the same operations but for
    the norm (hypot against sqrt of a dot product) and numpy's sums, so to 1e-15 m (a few
    ulps of gaps of centimetres)."""
    from stance.walk.footsteps import gap, gaps, sole_polygon, sole_polygons

    rng = np.random.default_rng(3)
    x, y, yaw = rng.uniform(-0.1, 0.1, 50), rng.uniform(-0.1, 0.1, 50), rng.uniform(-3, 3, 50)
    size = (0.1, 0.06)
    polys = sole_polygons(x, y, yaw, size)
    other = sole_polygon((0.01, -0.02, 0.3), (0.09, 0.05))
    for k in range(50):
        np.testing.assert_allclose(polys[k], sole_polygon((x[k], y[k], yaw[k]), size), atol=1e-16)
    want = np.array([gap(polys[k], other) for k in range(50)])
    np.testing.assert_allclose(gaps(polys, other), want, rtol=0, atol=1e-15)
    assert (want > 0).any() and (want < 0).any()


def test_the_world_feet_from_the_relative_poses_frames(refs):
    """stance.fast.walk's tables take world_foot from the contact frames relatives made
    (element-wise: a subset of the rows is the subset's own)."""
    refs, t = refs
    frames: dict = {}
    rel = sampled.relatives(refs, tuple(refs.start), t, frames)
    for i, f in enumerate(refs.start):
        np.testing.assert_array_equal(rel[i], sampled.relative(refs, f, t))
        world = sampled.world_of(frames[f])
        np.testing.assert_array_equal(world, sampled.world_foot(refs, f, t))
        np.testing.assert_array_equal(world[1::3], sampled.world_foot(refs, f, t[1::3]))
