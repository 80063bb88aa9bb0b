"""fusion node over real DDS: IMU + vision (both conventions) + GPS in, fused pose at the IMU rate out."""
import numpy as np
import pytest
import yaml

from ar_tracking.fusion.sim_streams import vision_poses, walk_scenario_text
from ar_tracking.geometry.transforms import (invert_transform, make_transform, matrix_from_rpy, matrix_to_quat_xyzw,
                                             rotvec_to_matrix, rpy_from_matrix)
from ar_tracking.nodes.fusion import FusionNode
from ar_tracking.nodes.imu_ekf import ImuEkfNode
from ar_tracking.sim import NS, Scenario
from ar_tracking.sim.sensors import gps_series, imu_series
from ar_tracking.testing.replay import Replay
from msg_adapters.diagnostics import msg_to_diagnostics
from msg_adapters.imu import ImuSample, sample_to_imu
from msg_adapters.navsat import GnssFix, fix_to_navsat
from msg_adapters.pose import (StampedPose, odometry_to_state, pose_to_pose_with_covariance,
                               pose_with_covariance_to_pose)

pytestmark = pytest.mark.ros
RTK = {'rate_hz': 5.0, 'sigma_h_m': 0.02, 'sigma_v_m': 0.02}
T_WORLD_BOARD = make_transform(matrix_from_rpy(np.pi / 2, 0.0, 0.3), [0.5, 3.0, 1.0])


@pytest.fixture(scope='module')
def streams():
    scenario = Scenario.from_text(walk_scenario_text(5.0, seed=11, gps=RTK), base_dir='.')
    rng = np.random.default_rng(11)
    return (scenario, imu_series(scenario, rng), gps_series(scenario, rng),
            vision_poses(scenario, outages_s=[(3.0, 4.0)], rng=rng))


def node_with(tmp_path, **params) -> FusionNode:
    imu = params.pop('scenario').imu
    base = {'world_frame': 'world', 'imu_topic': '/imu/data_raw', 'use_imu_orientation': False,
            'imu_rate_hz': imu.rate_hz, 'gps_topic': '/gps/fix', 'output_frame': 'camera',
            'T_body_camera': [0.0] * 6, 'gyro_noise': imu.gyro_noise_density, 'accel_noise': imu.accel_noise_density,
            'gyro_bias_walk': imu.gyro_random_walk, 'accel_bias_walk': imu.accel_random_walk}
    base.update(params)
    path = tmp_path / 'fusion.yaml'
    path.write_text(yaml.safe_dump({'fusion': {'ros__parameters': base}}))
    return FusionNode(cli_args=['--ros-args', '--params-file', str(path)])


def body_camera_xyzrpy(scenario):
    T = invert_transform(scenario.imu.T_camera_imu)
    return [*map(float, T[:3, 3]), *map(float, rpy_from_matrix(T[:3, :3]))]


def messages(imu, gps, vision, vision_msg):
    events = [(int(s), 0, k, 'imu') for k, s in enumerate(imu.stamps_ns)]
    events += [] if gps is None else [(int(s), 1, k, 'gps') for k, s in enumerate(gps.stamps_ns)]
    events += [(int(s), 2, k, 'vision') for k, s in enumerate(vision.stamps_ns)]
    for stamp, _, k, kind in sorted(events):
        if kind == 'imu':
            yield '/imu/data_raw', sample_to_imu(ImuSample(stamp, 'imu_link', None, None, imu.gyro[k], np.eye(3) * 1e-6,
                                                           imu.accel[k], np.eye(3) * 1e-4))
        elif kind == 'gps':
            lat, lon, alt = gps.lla[k]
            yield '/gps/fix', fix_to_navsat(GnssFix(stamp, 'gps_link', lat, lon, alt, status=2,
                                                    covariance=gps.covariance, covariance_type=2))
        else:
            yield vision_msg(stamp, vision.T_world_camera[k], vision.covariance)


def camera_in_world(scenario):
    def make(stamp, T_world_camera, cov):
        return '/vision/camera', pose_to_pose_with_covariance(StampedPose(stamp, 'world', T_world_camera, cov))
    return make


def board_in_camera(scenario, rng=None):
    """What a marker tracker publishes: the board in the camera, noisy about the camera axes
    (as its covariance says), built from the true camera pose at the frame's stamp."""
    rng = np.random.default_rng(12) if rng is None else rng

    def make(stamp, T_world_camera, cov):
        T_camera_board = invert_transform(scenario.camera_trajectory.pose(stamp / NS)) @ T_WORLD_BOARD
        sigma_t, sigma_phi = np.sqrt(cov[0, 0]), np.sqrt(cov[3, 3])
        T_camera_board[:3, 3] += rng.normal(0, sigma_t, 3)
        T_camera_board[:3, :3] = rotvec_to_matrix(rng.normal(0, sigma_phi, 3)) @ T_camera_board[:3, :3]
        return '/markers/board/pose', pose_to_pose_with_covariance(
            StampedPose(stamp, 'camera_optical_frame', T_camera_board, cov))
    return make


CONVENTIONS = {
    'camera in world': (camera_in_world, {'vision_topics': ['/vision/camera'], 'vision_target_poses': [0.0]}),
    'board in camera': (board_in_camera, {'vision_topics': ['/markers/board/pose'], 'vision_target_poses': [
        *map(float, T_WORLD_BOARD[:3, 3]), *map(float, matrix_to_quat_xyzw(T_WORLD_BOARD[:3, :3]))]}),
}


@pytest.mark.parametrize('convention', CONVENTIONS)
def test_fused_camera_pose_at_the_imu_rate(ros_context, tmp_path, streams, convention):
    scenario, imu, gps, vision = streams
    make_factory, params = CONVENTIONS[convention]
    make = make_factory(scenario)
    node = node_with(tmp_path, scenario=scenario, T_body_camera=body_camera_xyzrpy(scenario), **params)
    with Replay([node], ['/fusion/odom', '/fusion/pose', '/diagnostics']) as replay:
        for topic, msg in messages(imu, gps, vision, make):
            replay.publish(topic, msg)
        node.publish_diagnostics()
        replay.settle()
        out = replay.outputs
    poses = [pose_with_covariance_to_pose(m) for m in out['/fusion/pose']]
    # One output per IMU sample from the first vision fix on; none before it (no made-up pose).
    first_fix = int(vision.stamps_ns[0])
    assert len(out['/fusion/odom']) == len(poses)
    assert [p.stamp_ns for p in poses] == [int(s) for s in imu.stamps_ns if s > first_fix]   # IMU before vision at equal stamps
    assert poses[-1].frame_id == 'world'
    odom = odometry_to_state(out['/fusion/odom'][-1])
    assert (odom.frame_id, odom.child_frame_id, odom.stamp_ns) == ('world', 'camera_optical_frame', poses[-1].stamp_ns)
    stamps = np.array([p.stamp_ns for p in poses])
    truth = scenario.camera_trajectory.poses(stamps / NS)
    errors = np.array([np.linalg.norm(p.T[:3, 3] - t[:3, 3]) for p, t in zip(poses, truth)])
    # Per-frame sigma of the camera position vision gives: its own, plus the rotation noise
    # levered over the distance to the target (for the board convention).
    lever_m = np.linalg.norm(truth[:, :3, 3] - T_WORLD_BOARD[:3, 3], axis=1).max() if 'board' in convention else 0
    sigma_m = np.hypot(np.sqrt(vision.covariance[0, 0]), lever_m * np.sqrt(vision.covariance[3, 3]))
    tracking = (stamps > 0.5 * NS) & ((stamps < 3.0 * NS) | (stamps > 4.2 * NS))
    assert errors[tracking].max() < 3 * sigma_m, (errors[tracking].max(), sigma_m)
    assert errors[(stamps >= 3.0 * NS) & (stamps <= 4.0 * NS)].max() < 0.05
    assert all(np.all(np.isfinite(p.covariance)) for p in poses)
    (record,) = msg_to_diagnostics(out['/diagnostics'][-1])
    assert record.values['source'] == 'hybrid'
    assert int(record.values['engine_applied_vision']) >= len(vision.stamps_ns) - 1
    assert int(record.values['source_gps_imu']) > 100   # the 1 s vision outage
    node.destroy_node()


def bad_pose(stamp, T, cov, frame='world'):
    return '/vision/camera', pose_to_pose_with_covariance(StampedPose(stamp, frame, T, cov))


def nan_pose(stamp):
    topic, msg = bad_pose(stamp, np.eye(4), np.eye(6) * 1e-4)
    msg.pose.pose.position.x = float('nan')
    return topic, msg


def imu_msg(stamp, imu, k):
    return '/imu/data_raw', sample_to_imu(ImuSample(stamp, 'imu_link', None, None, imu.gyro[k], None, imu.accel[k],
                                                    None))


BAD = {
    'vision nan': (lambda s, imu, v: nan_pose(s), 'rejected_vision'),
    'vision covariance indefinite': (lambda s, imu, v: bad_pose(s, v.T_world_camera[0], -np.eye(6)),
                                     'rejected_vision'),
    'vision in an unknown frame': (lambda s, imu, v: bad_pose(s, v.T_world_camera[0], v.covariance, 'elsewhere'),
                                   'rejected_vision'),
    'gps no fix': (lambda s, imu, v: ('/gps/fix', fix_to_navsat(GnssFix(s, 'gps_link', 46.0, 6.0, 400.0, status=-1,
                                                                        covariance=np.eye(3), covariance_type=2))),
                   'rejected_gps'),
    'gps unknown covariance': (lambda s, imu, v: ('/gps/fix', fix_to_navsat(GnssFix(s, 'gps_link', 46.0, 6.0, 400.0))),
                               'rejected_gps'),
    'imu duplicated stamp': (lambda s, imu, v: imu_msg(int(imu.stamps_ns[0]), imu, 0), 'rejected_imu'),
}


def test_bad_input_is_counted_and_the_output_stays_finite(ros_context, tmp_path, streams):
    scenario, imu, gps, vision = streams
    node = node_with(tmp_path, scenario=scenario, vision_topics=['/vision/camera'])
    with Replay([node], ['/fusion/pose']) as replay:
        for k in range(300):
            stamp = int(imu.stamps_ns[k])
            replay.publish(*imu_msg(stamp, imu, k))
            if k % 15 == 0:
                replay.publish(*camera_in_world(scenario)(stamp + 1, vision.T_world_camera[k // 13], vision.covariance))
            if k % 40 == 20:
                make, _ = list(BAD.values())[(k // 40) % len(BAD)]
                replay.publish(*make(stamp + 2, imu, vision))
        poses = [pose_with_covariance_to_pose(m) for m in replay.outputs['/fusion/pose']]
    assert [p.stamp_ns for p in poses] == [int(s) for s in imu.stamps_ns[1:300]]   # first fix after sample 0
    assert all(np.all(np.isfinite(p.T)) and np.all(np.isfinite(p.covariance)) for p in poses)
    expected = {}
    for k in range(300):
        if k % 40 == 20:
            key = list(BAD.values())[(k // 40) % len(BAD)][1]
            expected[key] = expected.get(key, 0) + 1
    assert {k: v for k, v in node.counts.items() if k.startswith('rejected_')} == expected
    node.destroy_node()


def test_imu_ekf_feeds_fusion_in_one_graph(ros_context, tmp_path, streams):
    """Raw IMU -> imu_ekf -> /imu/data -> fusion (+ vision): the chain the launch files wire."""
    scenario, imu, gps, vision = streams
    imu_ekf = ImuEkfNode()
    fusion = node_with(tmp_path, scenario=scenario, imu_topic='/imu/data', gps_topic='',
                       T_body_camera=body_camera_xyzrpy(scenario), vision_topics=['/vision/camera'])
    with Replay([imu_ekf, fusion], ['/fusion/pose']) as replay:
        for topic, msg in messages(imu, None, vision, camera_in_world(scenario)):
            replay.publish(topic, msg)
        poses = [pose_with_covariance_to_pose(m) for m in replay.outputs['/fusion/pose']]
    assert [p.stamp_ns for p in poses] == [int(s) for s in imu.stamps_ns if s > vision.stamps_ns[0]]
    stamps = np.array([p.stamp_ns for p in poses])
    truth = scenario.camera_trajectory.poses(stamps / NS)
    tracking = (stamps > 0.5 * NS) & (stamps < 3.0 * NS)
    errors = np.array([np.linalg.norm(p.T[:3, 3] - t[:3, 3]) for p, t in zip(poses, truth)])
    assert errors[tracking].max() < 3 * np.sqrt(vision.covariance[0, 0])
    imu_ekf.destroy_node()
    fusion.destroy_node()
