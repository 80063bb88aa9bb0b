"""Transforms against scipy's independent implementation."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ar_tracking.geometry import (
    invert_transform, make_transform, matrix_from_rpy, matrix_to_quat_xyzw, matrix_to_rotvec,
    quat_xyzw_to_matrix, rotation_angle_deg, rotation_defect, rotvec_to_matrix, rpy_from_matrix, transform_points,
)

ROTATIONS = Rotation.random(50, random_state=3)


@pytest.mark.parametrize('i', range(50))
def test_quaternion_and_rotvec_agree_with_scipy(i):
    r = ROTATIONS[i]
    np.testing.assert_allclose(quat_xyzw_to_matrix(r.as_quat()), r.as_matrix(), atol=1e-12)
    q = matrix_to_quat_xyzw(r.as_matrix())
    expected = r.as_quat() * np.sign(r.as_quat()[3])
    np.testing.assert_allclose(q, expected, atol=1e-12)
    np.testing.assert_allclose(rotvec_to_matrix(r.as_rotvec()), r.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(rotvec_to_matrix(matrix_to_rotvec(r.as_matrix())), r.as_matrix(), atol=1e-10)


@pytest.mark.parametrize('rpy', [(0.1, -0.2, 0.3), (np.pi / 2, 0, -np.pi / 2), (-1.0, 1.2, 3.0)])
def test_rpy_is_rep103_fixed_axis(rpy):
    expected = Rotation.from_euler('xyz', rpy).as_matrix()  # extrinsic x, then y, then z
    np.testing.assert_allclose(matrix_from_rpy(*rpy), expected, atol=1e-12)
    np.testing.assert_allclose(rpy_from_matrix(expected), rpy, atol=1e-12)


def test_inverse_and_angle():
    T = make_transform(ROTATIONS[0].as_matrix(), [1, 2, 3])
    p = np.random.default_rng(0).normal(size=(10, 3))
    np.testing.assert_allclose(transform_points(invert_transform(T), transform_points(T, p)), p, atol=1e-12)
    assert rotation_angle_deg(Rotation.from_rotvec([0, 0, np.radians(33)]).as_matrix()) == pytest.approx(33)


def test_degenerate_quaternion_is_an_error():
    with pytest.raises(ValueError, match='no rotation'):
        quat_xyzw_to_matrix([0, 0, 0, 0])


@pytest.mark.parametrize('rotvec', [[0, 0, 0], [1e-10, -2e-10, 3e-10], [1e-5, 2e-5, -1e-5], [0, 0, np.pi]])
def test_rotvec_near_zero_and_at_pi(rotvec):
    np.testing.assert_allclose(rotvec_to_matrix(rotvec), Rotation.from_rotvec(rotvec).as_matrix(), atol=1e-14)


def test_batched_and_quaternion_rotation_helpers_agree_with_the_single_forms():
    from ar_tracking.geometry.transforms import (
        matrix_to_quat_xyzw, quat_angle_rad, quat_slerp, rotvec_to_matrix, rotvec_to_quat_xyzw, rotvecs_to_matrices,
    )
    rng = np.random.default_rng(3)
    rotvecs = np.vstack([np.zeros(3), rng.normal(size=(20, 3))])
    batched = rotvecs_to_matrices(rotvecs)
    for r, R in zip(rotvecs, batched):
        assert np.allclose(R, rotvec_to_matrix(r), atol=1e-12)
        q = np.array(rotvec_to_quat_xyzw(r))
        assert np.allclose(q * np.sign(q[3]), matrix_to_quat_xyzw(R), atol=1e-12)
    a, b = rotvec_to_quat_xyzw([0.0, 0.0, 0.2]), rotvec_to_quat_xyzw([0.0, 0.0, 1.0])
    assert np.isclose(quat_angle_rad(a, b), 0.8)
    assert np.allclose(quat_slerp(a, b, 0.25), rotvec_to_quat_xyzw([0.0, 0.0, 0.4]))
    assert np.allclose(quat_slerp(a, tuple(-v for v in b), 1.0), b)      # the shorter way round


@pytest.mark.parametrize('R, gram_error, det', [
    (matrix_from_rpy(0.3, -0.2, 1.1), 0.0, 1.0),
    (2.0 * np.eye(3), 3.0, 8.0),               # a scale
    (np.diag([1.0, 1.0, -1.0]), 0.0, -1.0),    # a reflection: orthonormal, but not a rotation
    (np.array([[1.0, 0, 0], [0, 1, 1], [0, 0, 1]]), 1.0, 1.0),   # a shear
])
def test_rotation_defect(R, gram_error, det):
    assert rotation_defect(R) == pytest.approx((gram_error, det), abs=1e-12)
