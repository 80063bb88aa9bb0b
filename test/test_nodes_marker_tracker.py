"""marker_tracker over real DDS, fed deterministically with rendered frames of known truth."""
import numpy as np
import pytest
from rclpy.parameter import Parameter

from ar_tracking.camera.model import CameraModel
from ar_tracking.geometry.transforms import invert_transform, make_transform, matrix_from_rpy, rotation_angle_deg
from ar_tracking.markers.dictionaries import get_dictionary
from ar_tracking.render.markers import MarkerRenderer, PlacedMarker
from ar_tracking.testing.replay import Replay
from msg_adapters.camera_info import model_to_camera_info
from msg_adapters.diagnostics import msg_to_diagnostics
from msg_adapters.image import array_to_compressed, array_to_image
from msg_adapters.markers import marker_array_to_targets
from msg_adapters.pose import pose_msg_to_matrix, pose_with_covariance_to_pose

pytestmark = pytest.mark.ros

CAMERA = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5, D=(-0.08, 0.01, 0, 0, 0))
DICTIONARY = get_dictionary('DICT_4X4_50')


@pytest.fixture(scope='module')
def synthetic():
    return MarkerRenderer(CAMERA, supersample=2)


def frontal(x, y, z, yaw=0.0):
    return make_transform(matrix_from_rpy(np.pi + 0.3, 0.2, yaw), [x, y, z])


def frames(synthetic, count=4):
    """Two markers (ids 1 and 2, 0.1 m) moving apart; returns [(stamp_ns, image, {id: T})]."""
    rng = np.random.default_rng(5)
    out = []
    for k in range(count):
        truth = {1: frontal(-0.12 - 0.02 * k, 0.0, 0.8), 2: frontal(0.12, 0.02 * k, 0.9, 0.5)}
        image = synthetic.render(DICTIONARY, [PlacedMarker(i, 0.1, T) for i, T in truth.items()], noise_sigma=1.5,
                                 rng=rng)
        out.append((1_000_000_000 + k * 33_000_000, image, truth))
    return out


def make_node(**params):
    from ar_tracking.nodes.marker_tracker import MarkerTrackerNode
    overrides = [Parameter(k, value=v) for k, v in {'dictionary': 'DICT_4X4_50', 'default_size_m': 0.1,
                                                    'diagnostics_period_s': 0.05, **params}.items()]
    return MarkerTrackerNode(parameter_overrides=overrides)


def test_poses_match_truth_and_tools(ros_context, synthetic, tmp_path):
    (tmp_path / 'tools.yaml').write_text(
        'pairs:\n  - {name: ruler, from: marker_1, to: marker_2}\n'
        'tools:\n  - {name: pointer, target: marker_2, hold_frames: 0}\n')
    node = make_node(targets_file=str(tmp_path / 'tools.yaml'), publish_debug_image=True, marker_ids='1,2,5')
    outputs = {'/markers/marker_1/pose': 'geometry_msgs/msg/PoseWithCovarianceStamped',
               '/markers/marker_2/pose': 'geometry_msgs/msg/PoseWithCovarianceStamped',
               '/markers/targets': 'visualization_msgs/msg/MarkerArray',
               '/markers/tools/ruler/distance': 'std_msgs/msg/Float64',
               '/markers/tools/ruler/relative_pose': 'geometry_msgs/msg/PoseStamped',
               '/markers/tools/pointer/active': 'std_msgs/msg/Bool',
               '/markers/debug_image': 'sensor_msgs/msg/Image'}
    sequence = frames(synthetic)
    with Replay([node], outputs) as replay:
        for stamp_ns, image, _ in sequence:
            replay.publish('/camera/camera_info', model_to_camera_info(CAMERA, stamp_ns, 'camera_optical_frame'))
            replay.publish('/camera/image_raw', array_to_image(image, 'mono8', stamp_ns, 'camera_optical_frame'))
        # marker 2 leaves: the pointer tool turns inactive
        stamp_ns = sequence[-1][0] + 33_000_000
        empty = synthetic.render(DICTIONARY, [PlacedMarker(1, 0.1, frontal(-0.1, 0, 0.8))])
        replay.publish('/camera/camera_info', model_to_camera_info(CAMERA, stamp_ns, 'camera_optical_frame'))
        replay.publish('/camera/image_raw', array_to_image(empty, 'mono8', stamp_ns, 'camera_optical_frame'))
        out = replay.outputs
    node.destroy_node()

    for marker_id in (1, 2):
        poses = [pose_with_covariance_to_pose(m) for m in out[f'/markers/marker_{marker_id}/pose']]
        assert len(poses) == len(sequence) + (1 if marker_id == 1 else 0)
        for pose, (stamp_ns, _, truth) in zip(poses, sequence):
            T = truth[marker_id]
            assert pose.stamp_ns == stamp_ns and pose.frame_id == 'camera_optical_frame'
            assert np.linalg.norm(pose.T[:3, 3] - T[:3, 3]) < 0.01 * T[2, 3]
            assert rotation_angle_deg(pose.T[:3, :3].T @ T[:3, :3]) < 1.5
            assert np.all(np.linalg.eigvalsh(pose.covariance) > 0)
    distances = [m.data for m in out['/markers/tools/ruler/distance']]
    truth_d = [np.linalg.norm(t[1][:3, 3] - t[2][:3, 3]) for _, _, t in sequence]
    np.testing.assert_allclose(distances, truth_d, atol=0.01)
    T_rel = pose_msg_to_matrix(out['/markers/tools/ruler/relative_pose'][0].pose)
    truth_rel = invert_transform(sequence[0][2][1]) @ sequence[0][2][2]
    assert np.linalg.norm(T_rel[:3, 3] - truth_rel[:3, 3]) < 0.01
    assert [m.data for m in out['/markers/tools/pointer/active']] == [True] * len(sequence) + [False]
    # One complete MarkerArray per frame: every configured target, with its state.
    arrays = out['/markers/targets']
    assert len(arrays) == len(sequence) + 1
    states = [{t.name: (t.state, t.T_camera_target is None) for t in marker_array_to_targets(a)} for a in arrays]
    assert states[0] == {'marker_1': ('tracking', False), 'marker_2': ('tracking', False),
                         'marker_5': ('searching', True)}
    assert states[-1] == {'marker_1': ('tracking', False), 'marker_2': ('lost', True), 'marker_5': ('searching', True)}
    shown = {t.name: t for t in marker_array_to_targets(arrays[0])}
    assert shown['marker_2'].target_id == 2
    assert shown['marker_1'].size_m == pytest.approx(0.1)
    assert np.linalg.norm(shown['marker_1'].T_camera_target[:3, 3] - sequence[0][2][1][:3, 3]) < 0.01
    debug = out['/markers/debug_image'][0]
    assert (debug.width, debug.height, debug.encoding) == (640, 480, 'bgr8')


def test_bad_camera_info_is_refused_and_node_keeps_running(ros_context, synthetic):
    node = make_node(image_transport='compressed', unknown_ids='report', marker_ids='1')
    stamp_ns, image, truth = frames(synthetic, 1)[0]
    zero_k = CameraModel(width=640, height=480, K=np.zeros((3, 3)))
    small = CameraModel.from_intrinsics(320, 240, 300, 300, 159.5, 119.5)
    outputs = {'/markers/marker_1/pose': 'geometry_msgs/msg/PoseWithCovarianceStamped',
               '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray'}
    with Replay([node], outputs) as replay:
        for k, model in enumerate([zero_k, 'nan_d', small, None, CAMERA]):
            stamp = stamp_ns + k * 10_000_000
            if model == 'nan_d':
                # The adapter refuses to write NaN, as a broken driver would: spoil a good message.
                info = model_to_camera_info(CAMERA, stamp, 'cam')
                info.d[0] = float('nan')
                replay.publish('/camera/camera_info', info)
            elif model is not None:
                replay.publish('/camera/camera_info', model_to_camera_info(model, stamp, 'cam'))
            replay.publish('/camera/image_raw/compressed', array_to_compressed(image, 'png', stamp_ns=stamp,
                                                                               frame_id='cam'))
        # the frame without camera_info is given up once a later frame is past its wait
        late = stamp_ns + 1_000_000_000
        replay.publish('/camera/camera_info', model_to_camera_info(CAMERA, late, 'cam'))
        replay.publish('/camera/image_raw/compressed', array_to_compressed(image, 'png', stamp_ns=late, frame_id='cam'))
        node.publish_diagnostics()
        replay.settle()
        out = replay.outputs
    counts = dict(node.counts)
    node.destroy_node()
    # only the two good frames give a pose, and it is right
    poses = [pose_with_covariance_to_pose(m) for m in out['/markers/marker_1/pose']]
    assert [p.stamp_ns for p in poses] == [stamp_ns + 40_000_000, late]
    assert np.linalg.norm(poses[0].T[:3, 3] - truth[1][:3, 3]) < 0.01
    assert counts['rejected_camera_info'] == 2  # zero K, NaN D
    assert counts['rejected_image'] >= 2  # size mismatch, no camera_info
    assert counts['rejected_unknown_id'] == 2  # marker 2 is not in marker_ids
    record = msg_to_diagnostics(out['/diagnostics'][-1])[0]
    assert record.level == 'WARN'
    assert int(record.values['frames']) == 2 and 'latency_ms' in record.values


def test_overlapping_board_yaml_is_reported_and_single_markers_still_tracked(ros_context, synthetic, tmp_path):
    (tmp_path / 'map.yaml').write_text(
        'maps: [{name: m, markers: [{id: 1, size_m: 0.1, xyz: [0, 0, 0]}, {id: 2, size_m: 0.1, xyz: [0.05, 0, 0]}]}]\n')
    node = make_node(targets_file=str(tmp_path / 'map.yaml'))
    stamp_ns, image, truth = frames(synthetic, 1)[0]
    outputs = {'/markers/marker_1/pose': 'geometry_msgs/msg/PoseWithCovarianceStamped',
               '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray'}
    with Replay([node], outputs) as replay:
        replay.publish('/camera/camera_info', model_to_camera_info(CAMERA, stamp_ns, 'cam'))
        replay.publish('/camera/image_raw', array_to_image(image, 'mono8', stamp_ns, 'cam'))
        node.publish_diagnostics()
        replay.settle()
        out = replay.outputs
    node.destroy_node()
    (pose_msg,) = out['/markers/marker_1/pose']
    assert np.linalg.norm(pose_with_covariance_to_pose(pose_msg).T[:3, 3] - truth[1][:3, 3]) < 0.01
    record = msg_to_diagnostics(out['/diagnostics'][-1])[0]
    assert record.level == 'WARN' and 'markers 1 and 2 overlap' in record.message
    assert int(record.values['rejected_targets_file']) == 1


def test_simulated_bag_through_the_node(ros_context, tmp_path):
    """bags/scenarios/two_objects.yaml simulated into a real rosbag2 bag (JPEG frames), replayed
    through the node with edge-fitted corners; marker 1 against the scenario truth (marker 2 is
    partly hidden by the slot in this scenario)."""
    from ar_tracking.bag import open_bag
    from ar_tracking.sim import Scenario
    from ar_tracking.sim.bag_output import scenario_from_bag, write_bag
    from ar_tracking.testing.replay import replay_bag
    from conftest import BAGS
    write_bag(Scenario.from_yaml(BAGS / 'scenarios' / 'two_objects.yaml'), tmp_path / 'bag', compressed=True,
              progress=False)
    node = make_node(image_transport='compressed', default_size_m=0.06, corner_refinement='edges')
    reader = open_bag(tmp_path / 'bag')
    truth = scenario_from_bag(reader)
    out = replay_bag([node], reader.messages(['/camera/image_raw/compressed', '/camera/camera_info'],
                                             stop_ns=4_000_000_000),
                     {'/markers/marker_1/pose': 'geometry_msgs/msg/PoseWithCovarianceStamped'})
    node.destroy_node()
    poses = [pose_with_covariance_to_pose(m) for m in out['/markers/marker_1/pose']]
    assert len(poses) >= 55  # 60 frames in the first 4 s
    errors_pct = [100 * np.linalg.norm(p.T[:3, 3] - truth.T_camera_object('marker1', p.stamp_ns)[:3, 3])
                  / np.linalg.norm(p.T[:3, 3]) for p in poses]
    print(f'marker_1 (6 cm, ~28 px): median position error {np.median(errors_pct):.3f} % of distance')
    assert np.median(errors_pct) < 0.5
