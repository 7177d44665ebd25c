"""The library's whole-array calls (stance.fast.batch) against their Python references:

* the momenta, CoMs and joint placements of every row (cpp/centroidal.hpp) against
  stance.zmp.centroidal_momenta, Pinocchio's Python binding row by row: the same algorithm
  in another build (this one -O3 -march=native, its vector code and fused multiply-adds;
  a portable build of the same function gives the Python's floats), so equal to rounding,
  TOL_* below (a few ulps of each quantity's size); the recorder takes only the placements
  from it (stance.zmp.momenta);
* the servo goals' rate limiter and the LIPM preview servo's recursion (cpp/sequences.hpp)
  against stance.run.reference.rate_limited and stance.walk.lipm's loop: the same
  operations in the same order with fused multiply-adds off, so the same floats.
"""

from __future__ import annotations

import functools
import operator

import numpy as np
import pytest

from stance.fast import batch
from stance.run.reference import rate_limited
from stance.walk import lipm
from stance.zmp import centroidal_momenta, momenta

# rounding of the same algorithm in two builds, a few ulps of each quantity's size on the
# random states (the largest): momenta up to 17 kg m/s, ulp 3.6e-15 (measured 3.6e-15);
# positions and rotation entries up to ~1, ulp 2.2e-16 (measured 4.4e-16, two ulps)
TOL_H = 1e-14  # [kg m/s | kg m^2/s]
TOL_POS = 1e-15  # [m]
TOL_ROT = 1e-15  # [1]


@pytest.fixture(autouse=True)
def _lib(compiled_library):
    """Skip without the library, fail in CI (conftest.compiled_library)."""


@pytest.fixture(scope="module")
def walk_log():
    from stance import sim
    from stance.walk.bench import walk_scenario

    return sim.simulate(walk_scenario(2, engine="stance").with_overrides(duration=1.6)).log


def _compare(robot, Q, V, joints):
    got = batch.centroidal_momenta(robot, Q, V, joints)
    assert got is not None
    h, c, placed = got
    h0, c0, placed0 = centroidal_momenta(robot, Q, V, joints)
    np.testing.assert_allclose(h, h0, rtol=0, atol=TOL_H)
    np.testing.assert_allclose(c, c0, rtol=0, atol=TOL_POS)
    assert sorted(placed) == sorted(placed0)
    for j, (R, p) in placed.items():
        np.testing.assert_allclose(R, placed0[j][0], rtol=0, atol=TOL_ROT)
        np.testing.assert_allclose(p, placed0[j][1], rtol=0, atol=TOL_POS)
    return h0


def test_a_walks_momenta_are_pinocchios(robot, walk_log):
    Q, V = walk_log["q"], walk_log["v"]
    joints = tuple(sorted({robot.feet[f].joint for f in robot.feet}))
    h = _compare(robot, Q, V, joints)
    assert np.abs(h).max() > 0.1  # it moves: the comparison is not of zeros


def test_random_states_momenta_are_pinocchios(robot):
    """Far from the walk: turned, tilted bases, joints anywhere, fast."""
    import pinocchio as pin

    rng = np.random.default_rng(11)
    n = 200
    Q = np.array([pin.randomConfiguration(robot.model) for _ in range(n)])
    Q[:, :3] = rng.uniform(-1, 1, (n, 3))
    V = rng.normal(0, 3, (n, robot.nv))
    _compare(robot, Q, V, tuple(range(1, robot.model.njoints)))
    _compare(robot, Q[:1], V[:1], ())


def test_momenta_are_pinocchios_floats_and_the_placements_the_librarys(robot, walk_log):
    """stance.zmp.momenta (the recorder's): the momenta and CoMs of the Python reference
    bit for bit (the ZMP from their rates must not move), the placements the library's."""
    Q, V = walk_log["q"], walk_log["v"]
    joints = tuple(sorted({robot.feet[f].joint for f in robot.feet}))
    h, c, placed = momenta(robot, Q, V, joints)
    h0, c0, _ = centroidal_momenta(robot, Q, V, joints)
    np.testing.assert_array_equal(h, h0)
    np.testing.assert_array_equal(c, c0)
    lib = batch.centroidal_momenta(robot, Q, V, joints)
    assert lib is not None
    for j in joints:
        np.testing.assert_array_equal(placed[j][0], lib[2][j][0])
        np.testing.assert_array_equal(placed[j][1], lib[2][j][1])
    assert momenta(robot, Q[:3], V[:3])[2] == {}


def test_the_rate_limiter_gives_the_same_floats():
    rng = np.random.default_rng(5)
    goals = np.cumsum(rng.normal(0, 2e-3, (3000, 12)), axis=0)
    goals[::37, 3] += 0.05  # jumps that the limit holds back
    goals[100, 2] = np.nan  # a NaN goes through as np.clip lets it
    speed = rng.uniform(0.5, 3.0, 12)
    want = rate_limited(goals, speed, 1e-3)
    got = batch.rate_limited(goals, speed, 1e-3)
    assert got is not None
    np.testing.assert_array_equal(got, want)
    held = np.abs(np.diff(want, axis=0)) >= speed * 1e-3 * (1 - 1e-12)
    assert held.any() and not held.all()  # both branches of the clip
    one = batch.rate_limited(goals[:1], speed, 1e-3)
    assert one is not None
    np.testing.assert_array_equal(one, goals[:1])


def test_the_preview_servo_gives_the_same_floats(robot):
    """The recursion of com_from_zmp on a walk's ZMP reference, both axes, library and
    Python loop."""
    from stance.run.setup import make_setup
    from stance.walk.bench import walk_scenario

    refs = make_setup(walk_scenario(4, engine="stance"), robot).plan.references
    gains = lipm.preview_gains(refs.T, refs.c0[2] - refs.floor_z)
    for axis in (0, 1):
        p = refs.zmp_ref[:, axis]
        x0 = np.array([refs.c0[axis], 0.0, 0.0])
        rows, zmp = lipm.com_from_zmp(gains, p, x0)
        N = len(gains.Gp)
        ref = np.concatenate([p, np.full(N, p[-1])])
        sums = lipm.sliding_window_view(ref[1:], N)[: len(p)] @ gains.Gp
        want_rows, want_zmp = lipm._servo_loop(gains, x0, ref, sums)
        np.testing.assert_array_equal(rows, want_rows)
        np.testing.assert_array_equal(zmp, want_zmp)
        coef = np.concatenate([np.ravel(m) for m in (gains.A, gains.B, gains.C, gains.Gx)])
        done = batch.preview_servo(np.append(coef, gains.Gi), x0, ref, gains.Gp, len(p))
        assert done is not None
        np.testing.assert_array_equal(done[0], sums)  # numpy's matmul, term after term
        for k in (0, 7, 8, len(p) - 1):  # the blocks of eight and the rest
            terms = (ref[1 + k : 1 + k + N] * gains.Gp).tolist()
            assert done[0][k] == functools.reduce(operator.add, terms, 0.0)  # in order
        assert np.ptp(rows[:, 0]) > 0.01  # the CoM moves


def test_the_mass_of_the_momentum_zmp_is_pinocchios_bit_for_bit(robot, walk_log):
    """zmp_from_momentum_rates reads the mass from the model (the library leaves no
    ``data.mass[0]`` behind, the Python loop did): the same float Pinocchio sums."""
    import pinocchio as pin

    from stance.model.build import RobotModel
    from stance.zmp import subtree_mass

    fresh = RobotModel.load()  # its data untouched by any algorithm
    m = subtree_mass(fresh.model)
    pin.computeCentroidalMomentum(robot.model, robot.data, walk_log["q"][5], walk_log["v"][5])
    assert m == robot.data.mass[0]
    assert m == pytest.approx(robot.total_mass, rel=1e-14)
