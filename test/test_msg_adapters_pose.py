"""Pose messages <-> 4x4 matrices and 6x6 covariances: round trips, quaternion truth, rejections."""
import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from msg_adapters import MessageError
from msg_adapters.factory import RCLPY, RosbagsFactory
from msg_adapters.pose import (OdometryState, StampedPose, matrix_to_pose_msg, odometry_to_state, pose_msg_to_matrix,
                               pose_stamped_to_pose, pose_to_pose_stamped, pose_to_pose_with_covariance,
                               pose_to_transform_stamped, pose_with_covariance_to_pose, state_to_odometry,
                               transform_stamped_to_pose)

FACTORIES = {'rclpy': RCLPY, 'rosbags': RosbagsFactory()}


def transform(rotvec, t):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


POSES = {
    'identity': transform([0, 0, 0], [0, 0, 0]),
    'general': transform([0.3, -1.1, 0.7], [1.5, -2.0, 0.25]),
    'half turn about x': transform([np.pi, 0, 0], [0, 1, 0]),
    'near half turn': transform([0, 3.14159, 0.001], [-4, 0, 9]),
}
COVARIANCE = np.diag([0.01, 0.02, 0.03, 0.001, 0.002, 0.003]) + 1e-4


@pytest.mark.parametrize('factory', FACTORIES)
@pytest.mark.parametrize('name', POSES)
def test_pose_message_quaternion_matches_scipy(name, factory):
    T = POSES[name]
    msg = matrix_to_pose_msg(T, FACTORIES[factory])
    q = [msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w]
    assert q[3] >= 0
    np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), T[:3, :3], atol=1e-12)
    np.testing.assert_allclose(pose_msg_to_matrix(msg), T, atol=1e-12)


ROUND_TRIPS = {
    # name -> (writer, reader, what survives besides T)
    'PoseStamped': (pose_to_pose_stamped, pose_stamped_to_pose, ()),
    'PoseWithCovarianceStamped': (pose_to_pose_with_covariance, pose_with_covariance_to_pose, ('covariance',)),
    'TransformStamped': (pose_to_transform_stamped, transform_stamped_to_pose, ('child_frame_id',)),
}


@pytest.mark.parametrize('factory', FACTORIES)
@pytest.mark.parametrize('kind', ROUND_TRIPS)
@pytest.mark.parametrize('name', POSES)
def test_stamped_pose_round_trip(name, kind, factory):
    writer, reader, kept = ROUND_TRIPS[kind]
    pose = StampedPose(1_700_000_000_123_456_789, 'world', POSES[name], COVARIANCE, 'camera_optical_frame')
    back = reader(writer(pose, FACTORIES[factory]))
    assert (back.stamp_ns, back.frame_id) == (pose.stamp_ns, pose.frame_id)
    np.testing.assert_allclose(back.T, pose.T, atol=1e-12)
    if 'covariance' in kept:
        np.testing.assert_array_equal(back.covariance, COVARIANCE)
    if 'child_frame_id' in kept:
        assert back.child_frame_id == 'camera_optical_frame'


def test_unknown_covariance_is_none_both_ways():
    pose = StampedPose(1, 'world', POSES['general'])
    msg = pose_to_pose_with_covariance(pose)
    assert not np.any(msg.pose.covariance)
    assert pose_with_covariance_to_pose(msg).covariance is None


@pytest.mark.parametrize('factory', FACTORIES)
def test_odometry_round_trip(factory):
    state = OdometryState(5, 'odom', 'base_link', POSES['general'], COVARIANCE, np.array([0.5, 0.0, -0.1]),
                          np.array([0.0, 0.01, 0.2]), COVARIANCE * 2)
    back = odometry_to_state(state_to_odometry(state, FACTORIES[factory]))
    assert (back.stamp_ns, back.frame_id, back.child_frame_id) == (5, 'odom', 'base_link')
    np.testing.assert_allclose(back.T, state.T, atol=1e-12)
    for field in ('pose_covariance', 'linear_velocity', 'angular_velocity', 'twist_covariance'):
        np.testing.assert_array_equal(getattr(back, field), getattr(state, field), err_msg=field)
    assert back.pose.T is back.T and back.pose.child_frame_id == 'base_link'


def _pose_with_cov(q=(0.0, 0.0, 0.0, 1.0), position=(0.0, 0.0, 0.0), covariance=None):
    covariance = np.zeros(36) if covariance is None else covariance
    f = FACTORIES['rosbags']
    pose = f.new('geometry_msgs/msg/Pose', position=f.new('geometry_msgs/msg/Point', **dict(zip('xyz', position))),
                 orientation=f.new('geometry_msgs/msg/Quaternion', **dict(zip('xyzw', q))))
    return f.new('geometry_msgs/msg/PoseWithCovarianceStamped',
                 header=f.new('std_msgs/msg/Header', frame_id='camera_optical_frame'),
                 pose=f.new('geometry_msgs/msg/PoseWithCovariance', pose=pose, covariance=covariance))


@pytest.mark.parametrize('msg, text', [
    (_pose_with_cov(q=(0.0, 0.0, 0.0, 0.0)),
     "PoseWithCovarianceStamped in 'camera_optical_frame': orientation quaternion [0.0, 0.0, 0.0, 0.0] has norm 0, "
     'expected 1'),
    (_pose_with_cov(q=(0.0, 0.0, 0.0, 1.2)), 'has norm 1.2, expected 1'),
    (_pose_with_cov(q=(np.nan, 0.0, 0.0, 1.0)), 'has norm nan'),
    (_pose_with_cov(position=(0.0, np.inf, 0.0)), 'position holds NaN or Inf'),
    (_pose_with_cov(covariance=np.zeros(35)), 'pose.covariance needs 36 values (6x6), got 35'),
    (_pose_with_cov(covariance=np.full(36, np.nan)), 'pose.covariance holds NaN or Inf'),
])
def test_malformed_pose_messages_are_rejected(msg, text):
    with pytest.raises(MessageError, match=re.escape(text)):
        pose_with_covariance_to_pose(msg)


def test_slightly_unnormalised_quaternion_is_accepted_and_normalised():
    q = Rotation.from_rotvec([0.2, 0.1, -0.3]).as_quat() * 1.004
    T = pose_with_covariance_to_pose(_pose_with_cov(q=tuple(q))).T
    np.testing.assert_allclose(T[:3, :3], Rotation.from_quat(q).as_matrix(), atol=1e-12)


@pytest.mark.parametrize('T, text', [
    (np.eye(3), 'T needs a finite 4x4 matrix, got shape (3, 3)'),
    (np.diag([2.0, 1.0, 1.0, 1.0]), 'T is not a rigid transform'),
    (np.diag([-1.0, 1.0, 1.0, 1.0]), 'T is not a rigid transform'),
    (np.full((4, 4), np.nan), 'T needs a finite 4x4 matrix'),
])
def test_writers_reject_non_rigid_matrices(T, text):
    with pytest.raises(MessageError, match=re.escape(text)):
        pose_to_pose_stamped(StampedPose(0, 'world', T))
    with pytest.raises(MessageError, match='covariance needs 6x6'):
        pose_to_pose_with_covariance(StampedPose(0, 'world', np.eye(4), np.eye(3)))


@pytest.mark.parametrize('frame_id', ['', 'cam', 'camera_optical_frame', 'abcdefg'])  # every padding of the doubles
@pytest.mark.parametrize('name', POSES)
def test_pose_with_covariance_cdr_is_what_a_subscriber_reads(name, frame_id):
    """The serialized form a tracker publishes, read by rclpy's own deserializer: the same
    message as the one built field by field (the bytes differ only in padding rclpy leaves unset)."""
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from rclpy.serialization import deserialize_message

    from msg_adapters.pose import pose_with_covariance_to_cdr
    for covariance in (COVARIANCE, None):
        pose = StampedPose(1_700_000_123_456_789_012, frame_id, POSES[name], covariance)
        read = pose_with_covariance_to_pose(deserialize_message(pose_with_covariance_to_cdr(pose),
                                                                PoseWithCovarianceStamped))
        built = pose_with_covariance_to_pose(pose_to_pose_with_covariance(pose))
        assert (read.stamp_ns, read.frame_id) == (pose.stamp_ns, frame_id)
        np.testing.assert_array_equal(read.T, built.T)
        np.testing.assert_allclose(read.T, POSES[name], atol=1e-12)
        if covariance is None:
            assert read.covariance is None
        else:
            np.testing.assert_array_equal(read.covariance, covariance)
    with pytest.raises(MessageError, match='T is not a rigid transform'):
        pose_with_covariance_to_cdr(StampedPose(0, 'cam', np.diag([2.0, 1.0, 1.0, 1.0])))
    with pytest.raises(MessageError, match='covariance needs 6x6'):
        pose_with_covariance_to_cdr(StampedPose(0, 'cam', np.eye(4), np.full((6, 6), np.inf)))
    with pytest.raises(MessageError, match='outside builtin_interfaces/Time'):
        pose_with_covariance_to_cdr(StampedPose(2**31 * 10**9, 'cam', np.eye(4)))
