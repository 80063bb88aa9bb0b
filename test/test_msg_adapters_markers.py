"""Tracked targets <-> MarkerArray: what RViz gets, and reading it back."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ar_tracking.targets import TrackedTarget
from msg_adapters import MessageError
from msg_adapters.factory import RCLPY, RosbagsFactory
from msg_adapters.markers import (
    CUBE, DELETE, DELETEALL, TEXT_VIEW_FACING, marker_array_stamp_ns, marker_array_to_targets, targets_to_marker_array,
)

FACTORIES = {'rclpy': RCLPY, 'rosbags': RosbagsFactory()}


def pose(rotvec, t):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


TARGETS = [
    TrackedTarget('marker_7', 100, pose([0.1, 0.2, 0.3], [0.05, -0.02, 0.8]), target_id=7, size_m=0.08, score=0.973),
    TrackedTarget('board', 100, pose([2.0, 0.0, 0.1], [0.3, 0.1, 1.9]), target_id=0, size_m=0.3, score=0.5,
                  state='searching'),
    TrackedTarget('gripper', 100, None, target_id=-1, state='lost', score=0.0),
]


@pytest.mark.parametrize('factory', FACTORIES)
def test_marker_array_layout(factory):
    msg = targets_to_marker_array(TARGETS, 123, 'camera_optical_frame', FACTORIES[factory], lifetime_ns=500_000_000)
    layout = [(m.ns, m.id, m.type, m.action) for m in msg.markers]
    assert layout == [('', 0, CUBE, DELETEALL), ('marker_7', 7, CUBE, 0), ('marker_7/label', 7, TEXT_VIEW_FACING, 0),
                      ('board', 0, CUBE, 0), ('board/label', 0, TEXT_VIEW_FACING, 0),
                      ('gripper', -1, CUBE, DELETE), ('gripper/label', -1, TEXT_VIEW_FACING, DELETE)]
    cube, label = msg.markers[1], msg.markers[2]
    assert (cube.scale.x, cube.scale.y) == (0.08, 0.08) and 0 < cube.scale.z < 0.01
    assert label.text == 'marker_7 0.973' and label.header.frame_id == 'camera_optical_frame'
    assert (cube.lifetime.sec, cube.lifetime.nanosec) == (0, 500_000_000)
    np.testing.assert_allclose([label.pose.position.x, label.pose.position.y, label.pose.position.z],
                               [0.05, -0.02, 0.8])


@pytest.mark.parametrize('factory', FACTORIES)
def test_round_trip(factory):
    back = marker_array_to_targets(targets_to_marker_array(TARGETS, 123, 'camera_optical_frame', FACTORIES[factory]))
    assert [t.name for t in back] == ['marker_7', 'board', 'gripper']
    for want, got in zip(TARGETS, back):
        assert (got.target_id, got.state, got.stamp_ns) == (want.target_id, want.state, 123)
        assert got.score == pytest.approx(want.score, abs=5e-4)
        if want.T_camera_target is None:
            assert got.T_camera_target is None
        else:
            np.testing.assert_allclose(got.T_camera_target, want.T_camera_target, atol=1e-12)
            assert got.size_m == want.size_m


def test_writer_rejects_a_bad_pose():
    bad = TrackedTarget('m', 0, np.diag([1.0, 1.0, 3.0, 1.0]), size_m=0.1)
    with pytest.raises(MessageError, match="target 'm': T is not a rigid transform"):
        targets_to_marker_array([bad], 0, 'camera_optical_frame')


def test_reader_rejects_a_label_without_score():
    msg = targets_to_marker_array(TARGETS[:1], 0, 'camera_optical_frame')
    msg.markers[2].text = 'marker_7 high'
    with pytest.raises(MessageError, match="label 'marker_7/label' id 7 text 'marker_7 high' does not end in a score"):
        marker_array_to_targets(msg)


@pytest.mark.parametrize('factory', FACTORIES)
def test_mesh_resource_travels_with_its_model_offset(factory):
    T_target_model = pose([0.0, 0.0, 0.4], [-0.01, 0.02, -0.03])
    target = TrackedTarget('tool', 5, pose([0.1, 0.0, 0.2], [0.0, 0.1, 1.2]), target_id=3, size_m=0.1, score=0.9,
                           extra={'mesh_resource': 'file:///tmp/tool.stl', 'T_target_model': T_target_model,
                                  'mesh_scale': 0.001})
    msg = targets_to_marker_array([target], 5, 'camera_optical_frame', FACTORIES[factory])
    mesh = [m for m in msg.markers if m.ns == 'tool/mesh'][0]
    assert mesh.mesh_resource == 'file:///tmp/tool.stl'
    np.testing.assert_allclose([mesh.pose.position.x, mesh.pose.position.y, mesh.pose.position.z],
                               (target.T_camera_target @ T_target_model)[:3, 3])
    back, = marker_array_to_targets(msg)
    np.testing.assert_allclose(back.extra['T_target_model'], T_target_model, atol=1e-12)
    assert back.extra['mesh_scale'] == 0.001


def test_an_empty_frame_still_carries_its_stamp():
    msg = targets_to_marker_array([], 777, 'camera_optical_frame')
    assert marker_array_to_targets(msg) == [] and marker_array_stamp_ns(msg) == 777
