"""The refinement's compiled Levenberg-Marquardt and its pieces, against numpy and against a known pose."""
import numpy as np
import pytest

from ar_tracking.geometry.transforms import make_transform, matrix_to_rotvec, rotvec_to_matrix
from ar_tracking.markerless import gauss_newton as gn

FX, FY, CX, CY = 600.0, 610.0, 319.5, 239.5


@pytest.mark.parametrize('angle', [0.0, 1e-9, 1e-4, 0.3, 1.5, 3.0, np.pi - 1e-3, np.pi])
def test_pose_offset_matches_the_quaternion_rotation_vector(angle):
    rng = np.random.default_rng(int(angle * 1000))
    axis = rng.normal(size=3)
    w = axis / np.linalg.norm(axis) * angle
    R_from, t_from = rotvec_to_matrix(rng.normal(size=3)), rng.normal(size=3)
    dR = rotvec_to_matrix(w)
    t = rng.normal(size=3)
    T = make_transform(dR @ R_from, t)
    offset = gn.pose_offset(T[:3, :3], T[:3, 3], R_from, t_from)
    np.testing.assert_allclose(offset[:3], t - dR @ t_from, atol=1e-12)
    expected = matrix_to_rotvec(dR)
    # A half turn is the same rotation either way round.
    if angle > 3.1:
        assert np.allclose(offset[3:], expected, atol=1e-6) or np.allclose(offset[3:], -expected, atol=1e-6)
    else:
        np.testing.assert_allclose(offset[3:], expected, atol=1e-9)


@pytest.mark.parametrize('n', [1, 2, 5, 6, 51, 200])
def test_median_of_absolute_values_equals_numpys(n):
    rng = np.random.default_rng(n)
    r = rng.normal(size=n)
    r[: n // 3] = r[0]   # ties
    assert gn._median_abs(r) == np.median(np.abs(r))


@pytest.mark.parametrize('n', [3, 4, 6])
def test_solve_equals_numpys(n):
    rng = np.random.default_rng(n)
    A = rng.normal(size=(n, n)) + n * np.eye(n)
    b = rng.normal(size=n)
    np.testing.assert_allclose(gn._solve(A.copy(), b.copy()), np.linalg.solve(A, b), rtol=1e-10)


def test_normal_jacobian_matches_finite_differences():
    rng = np.random.default_rng(0)
    P = rng.normal(size=(5, 3)) * 0.1 + [0, 0, 1.0]
    n = rng.normal(size=(5, 2))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    J = gn.normal_jacobian(FX, FY, P, n)

    def along_normal(delta):
        Q = P @ rotvec_to_matrix(delta[3:]).T + delta[:3]
        return np.einsum('ij,ij->i', n, np.column_stack([FX * Q[:, 0] / Q[:, 2], FY * Q[:, 1] / Q[:, 2]]))

    eps = 1e-7
    numeric = np.column_stack([(along_normal(eps * e) - along_normal(-eps * e)) / (2 * eps) for e in np.eye(6)])
    np.testing.assert_allclose(J, numeric, rtol=1e-5, atol=1e-6)


def _scene(rng, n=120):
    """Model points, the true pose, and each point's image normal and true ideal pixel."""
    points = rng.uniform(-0.1, 0.1, (n, 3))
    T_true = make_transform(rotvec_to_matrix([0.3, -0.2, 0.5]), [0.02, -0.01, 1.0])
    P = points @ T_true[:3, :3].T + T_true[:3, 3]
    pixels = np.column_stack([FX * P[:, 0] / P[:, 2] + CX, FY * P[:, 1] / P[:, 2] + CY])
    normals = rng.normal(size=(n, 2))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return points, T_true, normals, pixels


def _refine(points, T, normals, targets, valid, free=np.arange(6), T_prior=None, information=np.zeros((0, 0))):
    return gn.gauss_newton(FX, FY, CX, CY, T, points, targets, normals, valid, 0.05, 30, free,
                           T if T_prior is None else T_prior, information, 1.0, 1.0)


def test_recovers_the_true_pose_from_point_to_line_distances_with_outliers():
    rng = np.random.default_rng(1)
    points, T_true, normals, pixels = _scene(rng)
    # Each sample has its true edge and a wrong hypothesis 2-4 px away; a fifth of them only a wrong one,
    # 10-30 px off (an occluder's edge).
    targets = np.stack([pixels, pixels + rng.uniform(2, 4, (len(points), 1)) * normals], axis=1)
    outliers = rng.random(len(points)) < 0.2
    targets[outliers, 0] += rng.uniform(10, 30, (outliers.sum(), 1)) * normals[outliers]
    valid = np.ones(targets.shape[:2], bool)
    start = make_transform(rotvec_to_matrix([0.01, -0.01, 0.02]), [0.003, 0.002, -0.01]) @ T_true
    T = _refine(points, start, normals, targets, valid)
    np.testing.assert_allclose(T[:3, 3], T_true[:3, 3], atol=1e-6)
    assert np.degrees(np.linalg.norm(matrix_to_rotvec(T[:3, :3] @ T_true[:3, :3].T))) < 1e-4


def test_four_dof_passes_move_only_in_plane_and_in_depth():
    rng = np.random.default_rng(2)
    points, T_true, normals, pixels = _scene(rng)
    start = make_transform(rotvec_to_matrix([0.02, 0.03, 0.04]), [0.004, 0.0, 0.02]) @ T_true
    T = _refine(points, start, normals, pixels[:, None, :], np.ones((len(points), 1), bool),
                free=np.array([0, 1, 2, 5]))
    step = gn.pose_offset(T[:3, :3], T[:3, 3], start[:3, :3], start[:3, 3])
    assert abs(step[3]) < 1e-12 and abs(step[4]) < 1e-12
    assert abs(step[5]) > 1e-3


def test_a_prior_sets_a_direction_the_edges_do_not_see():
    rng = np.random.default_rng(3)
    points, T_true, normals, pixels = _scene(rng)
    # Every normal along x: the edges fix nothing in y.
    normals[:] = [1.0, 0.0]
    start = make_transform(np.eye(3), [0.0, 0.01, 0.0]) @ T_true
    valid = np.ones((len(points), 1), bool)
    without = _refine(points, start, normals, pixels[:, None, :], valid)
    with_prior = _refine(points, start, normals, pixels[:, None, :], valid, T_prior=T_true,
                         information=np.diag([1.0, 1e6, 1.0, 1.0, 1.0, 1.0]))
    # x and z, which the edges see, go to the truth either way; y stays at the start without the prior and
    # goes to the prior's with it.
    for T in (without, with_prior):
        np.testing.assert_allclose(T[[0, 2], 3], T_true[[0, 2], 3], atol=2e-4)
    assert abs(without[1, 3] - start[1, 3]) < 1e-4
    assert abs(with_prior[1, 3] - T_true[1, 3]) < 1e-4
