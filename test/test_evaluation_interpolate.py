import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ar_tracking.evaluation.interpolate import interpolate_at, relative_truth
from ar_tracking.evaluation.trajectory import Trajectory

MS = 1_000_000


def _circle(stamps_ns):
    t = stamps_ns * 1e-9
    rot = Rotation.from_rotvec(np.column_stack([0 * t, 0 * t, 0.5 * t]))
    return Trajectory(stamps_ns, np.column_stack([np.cos(0.5 * t), np.sin(0.5 * t), 0.1 * t]), rot.as_quat())


def test_interpolated_100hz_truth_matches_the_analytic_motion_at_other_stamps():
    truth = _circle(np.arange(0, 10_000, 10) * MS)
    stamps = np.arange(3, 9_000, 67) * MS                       # 15 Hz, off the mocap grid
    got, mask = interpolate_at(truth, stamps, max_gap_ns=20 * MS)
    assert mask.all()
    exact = _circle(stamps)
    assert np.max(np.linalg.norm(got.positions - exact.positions, axis=1)) < 2e-5
    assert np.max(np.abs(np.abs(np.sum(got.quats_xyzw * exact.quats_xyzw, axis=1)) - 1)) < 1e-9


@pytest.mark.parametrize('stamp_ms,usable', [(-5, False), (0, True), (4_985, True), (4_995, False), (5_505, False),
                                             (9_990, True), (10_000, False)])
def test_stamps_outside_or_in_a_gap_are_excluded(stamp_ms, usable):
    stamps = np.arange(0, 10_000, 10)
    stamps = stamps[(stamps < 5_000) | (stamps >= 6_000)] * MS   # a 1 s dropout
    _, mask = interpolate_at(_circle(stamps), np.array([stamp_ms * MS]), max_gap_ns=20 * MS)
    assert bool(mask[0]) is usable


def test_relative_truth_is_the_object_in_the_camera():
    stamps = np.arange(0, 2_000, 10) * MS
    camera = _circle(stamps)
    obj = Trajectory(stamps, np.tile([0.3, 0.0, 0.0], (len(stamps), 1)), np.tile([0, 0, 0, 1.0], (len(stamps), 1)))
    rel, mask = relative_truth(camera, obj, np.array([500 * MS, 1_500 * MS]), 20 * MS)
    assert mask.all()
    T_cam = camera.subset(np.array([50])).matrices()[0]
    expected = np.linalg.inv(T_cam)[:3, :3] @ (np.array([0.3, 0, 0]) - T_cam[:3, 3])
    np.testing.assert_allclose(rel.positions[0], expected, atol=1e-12)


def test_evaluate_with_interpolation_sees_only_the_estimate_error():
    from ar_tracking.evaluation.metrics import evaluate
    truth = _circle(np.arange(0, 10_000, 10) * MS)
    stamps = np.arange(3, 9_000, 67) * MS
    exact = _circle(stamps)
    estimate = Trajectory(stamps, exact.positions + [0.0, 0.0, 0.002], exact.quats_xyzw)
    nearest = evaluate(estimate, truth, align='none')
    interpolated = evaluate(estimate, truth, align='none', interpolate=True)
    assert interpolated.ate['rmse'] == pytest.approx(0.002, abs=2e-5)
    assert nearest.ate['rmse'] > interpolated.ate['rmse'] + 1e-4      # nearest-stamp pairing adds motion error
