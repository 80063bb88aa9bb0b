"""Pose math and covariance against the exact truth of rendered sequences.

Frames come from ``ar_tracking.markers.synthetic`` (a projective warp of the printed marker
through the CameraModel, distortion included), 640x480, with pixel noise: corners exact by
construction, which the covariance test needs (the simulator's frames, used in
test_markers_tracker.py, bias corners of small markers by up to 0.25 px).
"""
import numpy as np
import pytest
from scipy.stats import chi2

from ar_tracking.camera.model import CameraModel
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy, matrix_to_rotvec, rotvec_to_matrix
from ar_tracking.markers.pose import project, refine_pose, reprojection_jacobian, square_corners
from ar_tracking.markers.synthetic import PlacedMarker, SyntheticCamera
from ar_tracking.markers.tracker import MarkerTracker, TrackerConfig

CAMERA = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5, D=(-0.1, 0.02, 0, 0, 0))
PINHOLE = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)


@pytest.fixture(scope='module')
def synthetic():
    return SyntheticCamera(CAMERA, supersample=2)


def sweep(seed, frames, near=0.3, far=3.0):
    """Random attitudes (up to ~30 deg off frontal) at distances from near to far."""
    rng = np.random.default_rng(seed)
    for k in range(frames):
        distance = near + (far - near) * k / (frames - 1)
        R = matrix_from_rpy(np.pi + rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-3, 3))
        yield k, make_transform(R, [0.05 * distance * np.sin(k), 0.05 * distance * np.cos(k), distance]), rng


def errors(T_est, T_true):
    return np.r_[T_est[:3, 3] - T_true[:3, 3], matrix_to_rotvec(T_est[:3, :3] @ T_true[:3, :3].T)]


def test_rectified_images_use_p(synthetic):
    """The same frames, rectified with the camera's maps, tracked with image_is_rectified."""
    import cv2
    map1, map2 = CAMERA.rectify_maps()
    tracker = MarkerTracker(TrackerConfig(dictionary='DICT_4X4_50', default_size_m=0.15, rectified=True))
    errors_pct = []
    for k, T, rng in sweep(5, 8, near=0.6, far=1.5):
        raw = synthetic.render(tracker.dictionary, [PlacedMarker(3, 0.15, T)], noise_sigma=1.0, rng=rng)
        rectified = cv2.remap(raw, map1, map2, cv2.INTER_LINEAR)
        for target in tracker.process(rectified, CAMERA, k * 33_000_000).targets:
            errors_pct.append(100 * np.linalg.norm(target.T_camera_target[:3, 3] - T[:3, 3]) / T[2, 3])
    assert len(errors_pct) >= 7 and np.median(errors_pct) <= 0.5


def test_nees_inside_chi_square_bounds():
    """Covariance consistency: NEES (6 dof) inside the 95 % bounds for >= 90 % of frames.

    The corner noise is measured first on a separate sequence against the truth (what a user
    does once per detector and camera), then the tracker runs with it on a fresh sequence.
    """
    synthetic = SyntheticCamera(CAMERA, supersample=2)
    probe = MarkerTracker(TrackerConfig(dictionary='DICT_4X4_50', default_size_m=0.15))
    corner_errors = []
    for _, T, rng in sweep(1, 30):
        image = synthetic.render(probe.dictionary, [PlacedMarker(3, 0.15, T)], noise_sigma=2.0, rng=rng)
        _, found = probe.detect(image, probe.pinhole_for(CAMERA))
        if found:
            corner_errors.append(found[0].corners_px - CAMERA.project(square_corners(0.15) @ T[:3, :3].T + T[:3, 3]))
    sigma_px = float(np.sqrt(np.mean(np.square(corner_errors))))
    tracker = MarkerTracker(TrackerConfig(dictionary='DICT_4X4_50', default_size_m=0.15, corner_sigma_px=sigma_px))
    nees = []
    for k, T, rng in sweep(7, 40):
        image = synthetic.render(tracker.dictionary, [PlacedMarker(3, 0.15, T)], noise_sigma=2.0, rng=rng)
        for target in tracker.process(image, CAMERA, k * 1_000_000_000).targets:
            e = errors(target.T_camera_target, T)
            nees.append(e @ np.linalg.solve(target.covariance, e))
    assert len(nees) >= 36
    low, high = chi2.ppf([0.025, 0.975], 6)
    inside = np.mean((np.array(nees) > low) & (np.array(nees) < high))
    print(f'corner sigma {sigma_px:.3f} px; NEES inside [{low:.2f}, {high:.2f}] for {100 * inside:.1f} % of frames')
    assert inside >= 0.9


def apply_increment(T, delta):
    """The perturbation the covariance is expressed in: R' = exp(dtheta) R, t' = t + dt."""
    return make_transform(rotvec_to_matrix(delta[3:]) @ T[:3, :3], T[:3, 3] + delta[:3])


def test_jacobian_matches_finite_differences():
    T = make_transform(matrix_from_rpy(2.8, 0.3, -0.4), [0.1, -0.05, 0.7])
    points = square_corners(0.1)
    J = reprojection_jacobian(T, points, PINHOLE.K)
    step = 1e-6
    numeric = np.stack([(project(apply_increment(T, step * e), points, PINHOLE.K)
                         - project(apply_increment(T, -step * e), points, PINHOLE.K)).reshape(-1) / (2 * step)
                        for e in np.eye(6)], axis=1)
    np.testing.assert_allclose(J, numeric, rtol=1e-5, atol=1e-3)


def test_refinement_recovers_the_pose_from_a_perturbed_start():
    T = make_transform(matrix_from_rpy(2.9, 0.2, 0.1), [0.0, 0.02, 0.5])
    pixels = project(T, square_corners(0.1), PINHOLE.K)
    start = apply_increment(T, np.array([0.01, -0.01, 0.02, 0.03, -0.02, 0.05]))
    refined, residuals, _ = refine_pose(start, square_corners(0.1), pixels, PINHOLE.K, iterations=50,
                                        tolerance=1e-14)
    assert np.abs(residuals).max() < 1e-6
    np.testing.assert_allclose(refined, T, atol=1e-8)


def test_ippe_branches_follow_the_evidence_not_the_frame():
    """Two solutions 20 deg apart whose order by reprojection is a coin toss frame by frame, the
    true one reprojecting better on average (the wrong one is better in 30 % of frames): the
    branch tracker settles on the true one."""
    from ar_tracking.markers.pose import IppeBranches, PoseSolution
    rng = np.random.default_rng(2)
    R_true = matrix_from_rpy(np.pi + 0.1, 0.05, 0.3)
    R_wrong = matrix_from_rpy(np.pi - 0.25, -0.1, 0.3)
    branches = IppeBranches(memory_frames=10)
    chosen_true = plain_true = 0
    for k in range(60):
        wobble = rotvec_to_matrix(rng.normal(0, 0.01, 3))
        rms_true, rms_wrong = abs(rng.normal(0, 0.10)), abs(rng.normal(0, 0.20))
        pair = sorted([PoseSolution(make_transform(wobble @ R_true, [0, 0, 1]), rms_true),
                       PoseSolution(make_transform(wobble @ R_wrong, [0, 0, 1]), rms_wrong)], key=lambda s: s.rms_px)
        chosen, _ = branches.choose(pair, sigma_px=0.1)
        if k >= 10:
            chosen_true += chosen.rms_px == rms_true
            plain_true += pair[0].rms_px == rms_true
    print(f"true branch kept in {chosen_true}/50 frames, plain IPPE {plain_true}/50")
    assert chosen_true >= 48 and plain_true <= 42  # 49-50 and 27-41 over seeds 0-11
    # A turn no frame-to-frame motion explains starts afresh: the better reprojection wins.
    far = [PoseSolution(make_transform(matrix_from_rpy(0.5, 1.0, 2.0), [0, 0, 1]), 0.01),
           PoseSolution(make_transform(matrix_from_rpy(0.9, 1.3, 2.0), [0, 0, 1]), 0.5)]
    assert branches.choose(far, sigma_px=0.1)[0] is far[0]
