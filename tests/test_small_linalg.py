"""stance.small_linalg gives numpy.linalg's floats, bit for bit, and its errors."""

from __future__ import annotations

import numpy as np
import pytest

from stance import small_linalg


def _matrices():
    rng = np.random.default_rng(7)
    for shape in ((6, 6), (6, 12), (12, 6), (3, 3), (2, 5)):
        for _ in range(20):
            a = rng.standard_normal(shape) * 10.0 ** rng.uniform(-3, 3, shape)
            yield a
            yield np.asfortranarray(a)
            yield a.T  # a transposed view, as Jb.T in the QP
    a = rng.standard_normal((6, 12))
    a[5] = a[4]  # rank deficient
    yield a


@pytest.mark.parametrize("full", [True, False])
def test_svd_is_numpys(full):
    for a in _matrices():
        got, want = small_linalg.svd(a, full_matrices=full), np.linalg.svd(a, full_matrices=full)
        for x, y in zip(got, want, strict=True):
            assert x.shape == y.shape and np.array_equal(x, y)


def test_inv_is_numpys():
    for a in _matrices():
        if a.shape[0] == a.shape[1]:
            assert np.array_equal(small_linalg.inv(a), np.linalg.inv(a))


def test_errors_are_numpys():
    with pytest.raises(np.linalg.LinAlgError):
        small_linalg.inv(np.array([[1.0, 2.0], [2.0, 4.0]]))  # singular
    with pytest.raises(np.linalg.LinAlgError):
        small_linalg.svd(np.array([[np.nan, 1.0], [0.0, 1.0]]))
    with pytest.raises(np.linalg.LinAlgError):
        small_linalg.inv(np.ones((2, 3)))  # not square
    # not float64 or not 2-D: numpy.linalg itself
    assert np.array_equal(small_linalg.inv(np.eye(2, dtype=int)), np.eye(2))
