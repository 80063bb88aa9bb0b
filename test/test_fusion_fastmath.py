"""The filters' hot-path helpers agree with numpy."""
import numpy as np
import pytest

from ar_tracking.fusion.fastmath import inv_spd, norm3

RNG = np.random.default_rng(0)


def test_norm_matches():
    v = RNG.normal(size=3)
    assert norm3(v) == pytest.approx(np.linalg.norm(v), rel=1e-15)


@pytest.mark.parametrize('size', [3, 6])
def test_inv_spd_matches_numpy(size):
    A = RNG.normal(size=(size, size))
    S = A @ A.T + np.eye(size) * 0.1
    np.testing.assert_allclose(inv_spd(S) @ S, np.eye(size), atol=1e-10)


def test_inv_spd_of_a_singular_matrix_raises():
    with pytest.raises(np.linalg.LinAlgError):
        inv_spd(np.zeros((3, 3)))
