"""Extrinsic calibration against a known camera pose and board offset (pure, synthetic corners)."""
import numpy as np
import pytest

from ar_tracking.camera import CameraModel
from ar_tracking.evaluation.extrinsic import BoardView, ExtrinsicError, calibrate_mocap_extrinsic
from ar_tracking.geometry import (
    invert_transform, make_transform, matrix_from_rpy, rotation_angle_deg, transform_points,
)

CAMERA = CameraModel.from_intrinsics(640, 480, 520.0, 521.0, 322.0, 241.0, D=[-0.2, 0.05, 0.001, -0.0005, 0.0])
BOARD = np.array([[0.03 * c, 0.03 * r, 0.0] for r in range(6) for c in range(9)])
X_TRUE = make_transform(matrix_from_rpy(-1.9, 0.05, 0.3), [0.2, 0.4, 2.1])        # T_camera_mocap
Y_TRUE = make_transform(matrix_from_rpy(0.1, -0.2, 0.6), [0.05, -0.03, 0.12])     # T_body_board


def _views(n, noise_px, seed=0):
    rng = np.random.default_rng(seed)
    views = []
    T_mocap_camera = invert_transform(X_TRUE)
    while len(views) < n:
        # Board about 1.2 m in front of the camera, tilted up to 35 degrees.
        T_camera_board = make_transform(matrix_from_rpy(*rng.uniform(-0.6, 0.6, 3)),
                                        [rng.uniform(-0.3, 0.1), rng.uniform(-0.2, 0.05), rng.uniform(0.9, 1.5)])
        M = T_mocap_camera @ T_camera_board @ invert_transform(Y_TRUE)
        pts = transform_points(T_camera_board, BOARD)
        uv = CAMERA.project(pts)
        if np.any(uv < 0) or np.any(uv[:, 0] > 639) or np.any(uv[:, 1] > 479):
            continue
        views.append(BoardView(len(views), uv + rng.normal(scale=noise_px, size=uv.shape), M))
    return views


@pytest.mark.parametrize('noise_px', [0.0, 0.3])
def test_recovers_camera_pose_within_2mm_and_0p1deg(noise_px):
    result = calibrate_mocap_extrinsic(CAMERA, BOARD, _views(40, noise_px))
    assert np.linalg.norm(result.T_camera_mocap[:3, 3] - X_TRUE[:3, 3]) < 0.002
    assert rotation_angle_deg(result.T_camera_mocap[:3, :3].T @ X_TRUE[:3, :3]) < 0.1
    assert np.linalg.norm(result.T_body_board[:3, 3] - Y_TRUE[:3, 3]) < 0.002
    assert result.mean_error_after_px < max(2 * noise_px, 1e-6)


def test_a_bad_initial_guess_is_repaired_and_reported():
    views = _views(30, 0.3, seed=2)
    guess = (make_transform(matrix_from_rpy(-1.7, 0.0, 0.2), [0.3, 0.3, 2.0]), np.eye(4))
    result = calibrate_mocap_extrinsic(CAMERA, BOARD, views, initial=guess)
    assert result.mean_error_before_px > 20 * result.mean_error_after_px
    assert np.linalg.norm(result.T_camera_mocap[:3, 3] - X_TRUE[:3, 3]) < 0.002


def _static_body(views):
    return [BoardView(v.stamp_ns, v.corners_px, views[0].M) for v in views]


def _board_rolling_in_the_images(views):
    """The body's motion kept, the corners of a board that only rolls (0.6 degrees a view): not rigid with it."""
    rolled = [make_transform(matrix_from_rpy(0.01 * k, 0.0, 0.0), [-0.1, -0.1, 1.2]) for k in range(len(views))]
    return [BoardView(v.stamp_ns, CAMERA.project(transform_points(T, BOARD)), v.M) for v, T in zip(views, rolled)]


@pytest.mark.parametrize('views, reason', [
    (_views(2, 0.0), 'at least 3 views'),
    (_static_body(_views(20, 0.0)), 'the mocap body does not rotate between views'),
    (_board_rolling_in_the_images(_views(20, 0.0)), 'the board in the images rotates about one axis only'),
    # 5 px of corner noise, 50 times the detector's: no pose explains such corners.
    (_views(20, 5.0), 'the fit does not explain the corners'),
])
def test_bad_views_are_an_error(views, reason):
    with pytest.raises(ExtrinsicError, match=reason):
        calibrate_mocap_extrinsic(CAMERA, BOARD, views)
