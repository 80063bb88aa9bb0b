"""The filters' hot-path helpers agree with the general geometry functions they stand in for."""
import numpy as np
import pytest

from ar_tracking.fusion.fastmath import inv_spd, norm3, skew3, so3_exp
from ar_tracking.geometry.transforms import rotvec_to_matrix, skew

RNG = np.random.default_rng(0)
ROTVECS = [np.zeros(3), np.array([1e-10, -2e-10, 3e-10]), np.array([0.0, 0.0, np.pi])] + \
    [RNG.normal(0, s, 3) for s in (1e-5, 1e-2, 1.0, 3.0)]


@pytest.mark.parametrize('k', range(len(ROTVECS)))
def test_so3_exp_matches_rodrigues(k):
    np.testing.assert_allclose(so3_exp(ROTVECS[k]), rotvec_to_matrix(ROTVECS[k]), atol=1e-14)


def test_skew_and_norm_match():
    v = RNG.normal(size=3)
    np.testing.assert_array_equal(skew3(v), skew(v))
    assert norm3(v) == pytest.approx(np.linalg.norm(v), rel=1e-15)


@pytest.mark.parametrize('size', [3, 6])
def test_inv_spd_matches_numpy(size):
    A = RNG.normal(size=(size, size))
    S = A @ A.T + np.eye(size) * 0.1
    np.testing.assert_allclose(inv_spd(S) @ S, np.eye(size), atol=1e-10)


def test_inv_spd_of_a_singular_matrix_raises():
    with pytest.raises(np.linalg.LinAlgError):
        inv_spd(np.zeros((3, 3)))
