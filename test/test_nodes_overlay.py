"""The overlay node over DDS: every overlay carries its source frame's stamp, and a late pose
is drawn on its own frame, at the pixels its pose projects to."""
import numpy as np
import pytest
from rclpy.parameter import Parameter

from ar_tracking.camera import CameraModel
from ar_tracking.geometry import make_transform, matrix_from_rpy
from ar_tracking.nodes.overlay import OverlayNode
from ar_tracking.overlay.compose import marker_corners_camera
from ar_tracking.targets import TrackedTarget
from ar_tracking.testing.replay import Replay
from msg_adapters.camera_info import model_to_camera_info
from msg_adapters.image import array_to_image, compressed_to_bgr, image_to_bgr
from msg_adapters.markers import targets_to_marker_array
from msg_adapters.time import stamp_to_ns

pytestmark = pytest.mark.ros

CAMERA = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 320.0, 240.0, D=[-0.1, 0.01, 0, 0, 0])
MS = 1_000_000


def _frame(k):
    return np.full((480, 640, 3), 30 + k, np.uint8)


def _target(stamp_ns, x):
    T = make_transform(matrix_from_rpy(0.2, -0.1, 0.3), [x, 0.02, 0.9])
    return TrackedTarget('marker_4', stamp_ns, T, target_id=4, size_m=0.12, score=1.0)


def _outline_fit(image, base_value, target):
    """How the drawn outline sits on the projected one: (coverage, worst centring offset in px).

    coverage: share of points along the projected edges with a drawn pixel within 1 px;
    offset: per edge, the mean signed distance of the drawn pixels in a 3 px band around it.
    Text and axes are elsewhere, so they do not enter the band.
    """
    drawn = (image[:, :, 1].astype(int) - base_value) > 100
    ys, xs = np.nonzero(drawn)
    p = np.column_stack([xs, ys]).astype(float)
    corners = CAMERA.project(marker_corners_camera(target.T_camera_target, target.size_m))
    covered, offsets = [], []
    for a, b in zip(corners, np.roll(corners, -1, axis=0)):
        d = b - a
        length = np.linalg.norm(d)
        u, n = d / length, np.array([-d[1], d[0]]) / length
        s = (p - a) @ u / length
        perp = (p - a) @ n
        band = (s > 0.15) & (s < 0.85) & (np.abs(perp) < 3.0)
        offsets.append(abs(perp[band].mean()) if band.any() else np.inf)
        for t in np.linspace(0.15, 0.85, 40):
            q = a + t * d
            covered.append(np.min(np.linalg.norm(p - q, axis=1)) <= 1.0)
    return float(np.mean(covered)), float(max(offsets))


def test_stamps_are_kept_and_a_late_pose_lands_on_its_own_frame(ros_context):
    node = OverlayNode(parameter_overrides=[Parameter('target_topics', value=['/markers/targets']),
                                            Parameter('fused_topic', value=''),
                                            Parameter('max_wait_ms', value=500.0)])
    stamps = [1_000 * MS + k * 33 * MS for k in range(4)]
    with Replay([node], outputs=['/overlay/image', '/overlay/image/compressed']) as replay:
        replay.publish('/camera/camera_info', model_to_camera_info(CAMERA, stamps[0], 'camera_optical_frame'))
        replay.publish('/camera/image_raw', array_to_image(_frame(0), 'bgr8', stamps[0], 'camera_optical_frame'))
        replay.publish('/camera/image_raw', array_to_image(_frame(1), 'bgr8', stamps[1], 'camera_optical_frame'))
        # The tracker answers for frame 0 only now, 33 ms of stream time late, then for frame 1.
        late = _target(stamps[0], -0.05)
        replay.publish('/markers/targets', targets_to_marker_array([late], stamps[0], 'camera_optical_frame'))
        second = _target(stamps[1], 0.08)
        replay.publish('/markers/targets', targets_to_marker_array([second], stamps[1], 'camera_optical_frame'))
        for k in (2, 3):
            replay.publish('/camera/image_raw', array_to_image(_frame(k), 'bgr8', stamps[k], 'camera_optical_frame'))
            replay.publish('/markers/targets', targets_to_marker_array([_target(stamps[k], 0.0)], stamps[k],
                                                                       'camera_optical_frame'))
        images = replay.outputs['/overlay/image']
        compressed = replay.outputs['/overlay/image/compressed']
    assert [stamp_to_ns(m.header.stamp) for m in images] == stamps
    assert [stamp_to_ns(m.header.stamp) for m in compressed] == stamps
    first = image_to_bgr(images[0])
    coverage, offset = _outline_fit(first, 30, late)
    assert coverage >= 0.95 and offset <= 0.5
    coverage_wrong, _ = _outline_fit(first, 30, second)
    assert coverage_wrong < 0.3
    assert compressed_to_bgr(compressed[1]).shape == (480, 640, 3)
    node.destroy_node()


def test_a_size_mismatch_keeps_the_plain_image_and_counts_it(ros_context):
    node = OverlayNode(parameter_overrides=[Parameter('target_topics', value=['/markers/targets']),
                                            Parameter('fused_topic', value='')])
    small = CameraModel.from_intrinsics(320, 240, 300.0, 300.0, 160.0, 120.0)
    with Replay([node], outputs=['/overlay/image']) as replay:
        replay.publish('/camera/camera_info', model_to_camera_info(small, 0, 'camera_optical_frame'))
        replay.publish('/camera/image_raw', array_to_image(_frame(0), 'bgr8', 5, 'camera_optical_frame'))
        replay.publish('/markers/targets', targets_to_marker_array([_target(5, 0.0)], 5, 'camera_optical_frame'))
        out = replay.outputs['/overlay/image']
    assert len(out) == 1 and stamp_to_ns(out[0].header.stamp) == 5
    assert node.counts['rejected_size_mismatch'] == 1
    node.destroy_node()
