"""The markerless_tracker node over real DDS: poses, distance, objects, and 'lost' without a made-up pose."""
import time

import numpy as np
import pytest
import rclpy
import trimesh
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Float64
from visualization_msgs.msg import MarkerArray

from ar_tracking.camera.model import CameraModel
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy
from ar_tracking.markerless.scenes import SceneObject, box_mesh, render_frame, textured_background
from msg_adapters.camera_info import model_to_camera_info
from msg_adapters.image import array_to_image
from msg_adapters.markers import marker_array_to_targets
from msg_adapters.pose import pose_with_covariance_to_pose

CAMERA = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)


@pytest.mark.ros
def test_node_tracks_a_box_then_reports_lost(tmp_path):
    from ar_tracking.nodes.markerless_tracker import MarkerlessTrackerNode

    path = tmp_path / 'box.stl'
    # The file's frame is off the box's centre, so its pose differs from the centre-of-gravity pose.
    offset = np.array([0.05, -0.02, 0.01])
    trimesh.Trimesh(*box_mesh([0.2, 0.15, 0.1])).apply_translation(offset).export(path)
    T = make_transform(matrix_from_rpy(0.5, 0.5, 0.2), [0.02, 0.01, 1.0])
    background = textured_background(CAMERA)
    # Frame 0: the detection (not yet believed); 1: its confirmation; 2, 3: tracked; 4: nothing to see.
    seen = render_frame(CAMERA, [SceneObject(*box_mesh([0.2, 0.15, 0.1]), T)], background)
    frames = [seen] * 4 + [background.astype(np.uint8)]
    rclpy.init()
    try:
        tracker = MarkerlessTrackerNode(parameter_overrides=[
            Parameter('model_files', value=[str(path)]), Parameter('model_names', value=['box']),
            Parameter('units', value='m'),
            Parameter('distance_m', value=[0.9, 1.1]), Parameter('longitude_deg', value=[-10.0, 10.0]),
            Parameter('latitude_deg', value=[-10.0, 10.0]), Parameter('reference_rpy_deg', value=[28.6, 28.6, 11.5]),
            Parameter('view_step_deg', value=10.0)])
        probe = Node('probe')
        poses, distances, objects = [], [], []
        probe.create_subscription(PoseWithCovarianceStamped, '/markerless/box/pose', poses.append, 10)
        probe.create_subscription(Float64, '/markerless/box/distance', distances.append, 10)
        probe.create_subscription(MarkerArray, '/markerless/objects', objects.append, 10)
        image_pub = probe.create_publisher(Image, '/camera/image_raw', 10)
        info_pub = probe.create_publisher(CameraInfo, '/camera/camera_info', 10)
        executor = rclpy.executors.SingleThreadedExecutor()
        executor.add_node(tracker)
        executor.add_node(probe)
        deadline = time.monotonic() + 10
        while image_pub.get_subscription_count() == 0 or len(objects) == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            if image_pub.get_subscription_count() and probe.count_subscribers('/markerless/objects'):
                break
        for k, frame in enumerate(frames):
            stamp = 1_000_000_000 + k * 33_000_000
            info_pub.publish(model_to_camera_info(CAMERA, stamp, 'camera_optical_frame'))
            image_pub.publish(array_to_image(frame, 'mono8', stamp, 'camera_optical_frame'))
            deadline = time.monotonic() + 20
            while len(objects) <= k and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
        assert len(objects) == len(frames)
        # Three frames tracked; the detection frame and the empty one publish no pose.
        assert len(poses) == 3 and len(distances) == 3
        pose = pose_with_covariance_to_pose(poses[-1])
        assert np.linalg.norm(pose.T[:3, 3] - T[:3, 3]) < 0.005
        assert abs(distances[-1].data - np.linalg.norm(T[:3, 3])) < 0.005
        assert tracker.states[0].state == 'lost'
        # Every frame's MarkerArray names the box: a DELETE while not tracked, the pose and the mesh while tracked.
        per_frame = [marker_array_to_targets(msg) for msg in objects]
        assert [[t.name for t in targets] for targets in per_frame] == [['box']] * len(frames)
        assert [targets[0].T_camera_target is None for targets in per_frame] == [True, False, False, False, True]
        tracked = per_frame[2][0]
        assert tracked.extra['mesh_resource'] == path.resolve().as_uri() and tracked.extra['mesh_scale'] == 1.0
        # The mesh marker sits at the model file's frame: the pose at the centre of gravity moved back by it.
        T_camera_model = tracked.T_camera_target @ tracked.extra['T_target_model']
        assert np.linalg.norm(T_camera_model[:3, 3] - (T @ make_transform(np.eye(3), -offset))[:3, 3]) < 0.005
        tracker.destroy_node()
        probe.destroy_node()
    finally:
        rclpy.try_shutdown()


@pytest.fixture
def box_stl(tmp_path):
    path = tmp_path / 'box.stl'
    trimesh.Trimesh(*box_mesh([0.2, 0.15, 0.1])).export(path)
    return path


@pytest.mark.ros
@pytest.mark.parametrize('overrides, message', [
    ({}, r"box.stl: the unit of the model is not given"),
    ({'units': 'furlong'}, r"box.stl: unknown unit 'furlong'"),
    ({'units': 'm', 'detect_effort': 'slow'}, r"parameter detect_effort 'slow' is not one of \['fast', 'thorough'\]"),
    ({'units': 'm', 'distance_m': [2.5, 0.8]}, r'distance_m \[2.5, 0.8\] must be two finite numbers, low <= high'),
    ({'units': 'm', 'longitude_deg': [10.0, -10.0]}, r'longitude_deg \[10.0, -10.0\]'),
])
def test_a_bad_configuration_stops_the_node_at_start_up(box_stl, overrides, message):
    from ar_tracking.errors import ArTrackingError
    from ar_tracking.nodes.markerless_tracker import MarkerlessTrackerNode

    parameters = [Parameter('model_files', value=[str(box_stl)])]
    parameters += [Parameter(name, value=value) for name, value in overrides.items()]
    rclpy.init()
    try:
        with pytest.raises(ArTrackingError, match=message):
            MarkerlessTrackerNode(parameter_overrides=parameters)
    finally:
        rclpy.try_shutdown()


@pytest.mark.ros
def test_a_range_the_camera_cannot_serve_is_trained_once_and_every_frame_rejected(box_stl, monkeypatch):
    """At 100-200 m the box is under a pixel: no view shows it. That is known only once camera_info arrives;
    the node then rejects each frame with the reason instead of training again on every one."""
    from ar_tracking.nodes import markerless_tracker

    trainings, real_train = [], markerless_tracker.train

    def counted_train(model, camera, *args, **kwargs):
        trainings.append(camera)
        return real_train(model, camera, *args, **kwargs)

    monkeypatch.setattr(markerless_tracker, 'train', counted_train)
    rclpy.init()
    try:
        node = markerless_tracker.MarkerlessTrackerNode(parameter_overrides=[
            Parameter('model_files', value=[str(box_stl)]), Parameter('units', value='m'),
            Parameter('distance_m', value=[100.0, 200.0])])
        background = textured_background(CAMERA).astype(np.uint8)
        for k in range(3):
            stamp = 1_000_000_000 + k * 33_000_000
            node._on_camera_info(model_to_camera_info(CAMERA, stamp, 'camera_optical_frame'))
            node._on_image(stamp, 'camera_optical_frame', background)
        assert len(trainings) == 1
        assert node.counts['rejected_configuration'] == 3 and node.counts['frames'] == 0
        assert 'box.stl: no view of the pose range shows the model' in node.last_error
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
