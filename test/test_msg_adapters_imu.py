"""Imu <-> ImuSample with the REP 145 rules, round trips, rejections, and the real Husky bag."""
import re

import numpy as np
import pytest

from msg_adapters import MessageError
from msg_adapters.factory import RCLPY, RosbagsFactory
from msg_adapters.imu import ImuSample, imu_to_sample, sample_to_imu

FACTORIES = {'rclpy': RCLPY, 'rosbags': RosbagsFactory()}
Q = np.array([0.4441650138815254, -0.544871234893404, -0.5507411489153416, 0.45001884929497193])
Q = Q / np.linalg.norm(Q)

SAMPLES = {
    'full': ImuSample(10, 'imu_link', Q, np.eye(3) * 1e-3, np.array([0.1, -0.2, 0.3]), np.eye(3) * 4e-4,
                      np.array([0.5, 9.6, 0.2]), np.diag([0.01, 0.02, 0.03])),
    'raw imu, no orientation': ImuSample(11, 'imu_link', None, None, np.array([0.0, 0.0, 1.0]), np.eye(3) * 1e-4,
                                         np.array([0.0, 0.0, 9.81]), np.eye(3) * 1e-2),
    'gyro only': ImuSample(12, 'imu_link', None, None, np.array([1.0, 2.0, 3.0]), None, None, None),
    'unknown covariances': ImuSample(13, 'imu', Q, None, np.zeros(3), None, np.zeros(3), None),
}


@pytest.mark.parametrize('factory', FACTORIES)
@pytest.mark.parametrize('name', SAMPLES)
def test_round_trip(name, factory):
    sample = SAMPLES[name]
    back = imu_to_sample(sample_to_imu(sample, FACTORIES[factory]))
    assert (back.stamp_ns, back.frame_id) == (sample.stamp_ns, sample.frame_id)
    for field in ('orientation_xyzw', 'orientation_covariance', 'angular_velocity', 'angular_velocity_covariance',
                  'linear_acceleration', 'linear_acceleration_covariance'):
        want, got = getattr(sample, field), getattr(back, field)
        if want is None:
            assert got is None, field
        else:
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-15, err_msg=field)


def test_absent_field_is_written_as_rep145_says():
    msg = sample_to_imu(SAMPLES['gyro only'])
    assert msg.orientation_covariance[0] == -1 and msg.linear_acceleration_covariance[0] == -1
    assert msg.angular_velocity_covariance[0] == 0  # present, covariance unknown: all zero


def _imu(**changes):
    fields = dict(orientation=dict(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=np.zeros(9),
                  angular_velocity=dict(x=0.0, y=0.0, z=0.0), angular_velocity_covariance=np.zeros(9),
                  linear_acceleration=dict(x=0.0, y=0.0, z=9.8), linear_acceleration_covariance=np.zeros(9))
    fields.update(changes)
    return fields


def _build(factory, fields):
    sub = {'orientation': 'geometry_msgs/msg/Quaternion', 'angular_velocity': 'geometry_msgs/msg/Vector3',
           'linear_acceleration': 'geometry_msgs/msg/Vector3'}
    built = {k: factory.new(sub[k], **v) if k in sub else v for k, v in fields.items()}
    built['header'] = factory.new('std_msgs/msg/Header', frame_id='imu_link')
    return factory.new('sensor_msgs/msg/Imu', **built)


BAD_IMUS = [
    (_imu(orientation=dict(x=0.0, y=0.0, z=0.0, w=0.0)),
     "Imu from 'imu_link': orientation quaternion [0.0, 0.0, 0.0, 0.0] has norm 0, expected 1 "
     '(an absent orientation has orientation_covariance[0] = -1)'),
    (_imu(orientation=dict(x=0.0, y=0.0, z=0.0, w=0.5)), 'has norm 0.5, expected 1'),
    (_imu(angular_velocity=dict(x=float('nan'), y=0.0, z=0.0)), 'angular_velocity holds NaN or Inf'),
    (_imu(linear_acceleration_covariance=np.full(9, np.nan)), 'linear_acceleration_covariance holds NaN or Inf'),
    (_imu(orientation_covariance=np.zeros(6)), 'orientation_covariance needs 9 values, got 6'),
]


@pytest.mark.parametrize('fields, text', BAD_IMUS)
def test_malformed_imu_is_rejected(fields, text):
    # rosbags objects: what a bag yields, and they take a covariance of any length.
    with pytest.raises(MessageError, match=re.escape(text)):
        imu_to_sample(_build(FACTORIES['rosbags'], fields))


def test_absent_orientation_is_not_checked():
    """A raw IMU leaves orientation at zero with covariance[0] = -1: that is not an error."""
    fields = _imu(orientation=dict(x=0.0, y=0.0, z=0.0, w=0.0), orientation_covariance=np.array([-1.0] + [0.0] * 8))
    sample = imu_to_sample(_build(RCLPY, fields))
    assert sample.orientation_xyzw is None and sample.orientation_covariance is None
    np.testing.assert_array_equal(sample.linear_acceleration, [0.0, 0.0, 9.8])


@pytest.mark.shared_data
def test_reads_every_imu_message_of_the_husky_bag(shared_data):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([shared_data / 'robot_localization' / 'test1.bag'],
                   default_typestore=get_typestore(Stores.ROS1_NOETIC)) as reader:
        connections = [c for c in reader.connections if c.topic == '/imu/data']
        samples = [imu_to_sample(reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages(connections)]
    assert len(samples) == sum(c.msgcount for c in connections) == 11865
    assert all(s.frame_id == 'imu_link' and s.orientation_xyzw is not None for s in samples)
    rate_hz = (len(samples) - 1) / ((samples[-1].stamp_ns - samples[0].stamp_ns) * 1e-9)
    assert 28 < rate_hz < 32
    # Gravity: the accelerometer magnitude averages close to 9.8 m/s^2 over the drive.
    mean_g = np.mean([np.linalg.norm(s.linear_acceleration) for s in samples])
    assert 9.6 < mean_g < 10.0
    for s in samples[:50]:
        back = imu_to_sample(sample_to_imu(s))
        np.testing.assert_allclose(back.orientation_xyzw, s.orientation_xyzw, atol=1e-15)
