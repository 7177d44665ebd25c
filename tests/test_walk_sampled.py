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
