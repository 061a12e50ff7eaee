"""The hand-written NNLS of the tangent finish agrees with scipy's."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize

from hdc_pin.search.nnls import nnls


@pytest.mark.parametrize("shape", [(3, 1), (3, 2), (3, 6), (3, 20), (3, 70), (5, 4), (8, 3)])
def test_nnls_matches_scipy(shape):
    rng = np.random.default_rng(sum(shape))
    for _ in range(50):
        A = rng.normal(size=shape)
        b = rng.normal(size=shape[0])
        x, r = nnls(A, b)
        x_ref, r_ref = scipy.optimize.nnls(A, b)
        assert np.all(x >= 0)
        assert r == pytest.approx(r_ref, rel=1e-9, abs=1e-12)
        assert np.linalg.norm(A @ x - b) == pytest.approx(r, rel=1e-12, abs=1e-14)
        if shape[1] <= shape[0]:  # full column rank: the solution is unique
            assert np.allclose(x, x_ref, atol=1e-9)


def test_nnls_of_opposite_tangents_picks_the_right_sign():
    """The finish's columns come in opposite pairs (+i, -i): NNLS uses the one pointing to the goal."""
    a = np.array([[1.0], [0.5], [0.0]])
    A = np.hstack([a, -a, np.array([[0.0], [0.0], [1.0]])])
    x, r = nnls(A, np.array([-2.0, -1.0, 3.0]))
    assert x == pytest.approx([0.0, 2.0, 3.0]) and r == pytest.approx(0.0, abs=1e-12)


def test_nnls_zero_matrix_gives_zero():
    x, r = nnls(np.zeros((3, 4)), np.array([1.0, 2.0, 2.0]))
    assert np.all(x == 0) and r == pytest.approx(3.0)
