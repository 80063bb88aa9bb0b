"""Both factories, and every adapter's output crossing between rclpy and rosbags through CDR bytes."""
import array

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore

from ar_tracking.camera.model import CameraModel
from ar_tracking.targets import TrackedTarget
from msg_adapters.camera_info import camera_info_to_model, model_to_camera_info
from msg_adapters import MessageError
from msg_adapters.diagnostics import DiagnosticRecord, diagnostics_to_msg, msg_to_diagnostics
from msg_adapters.factory import RCLPY, RosbagsFactory, rclpy_class, typename_of
from msg_adapters.image import array_to_compressed, array_to_image, compressed_to_array, image_to_array
from msg_adapters.imu import ImuSample, imu_to_sample, sample_to_imu
from msg_adapters.markers import marker_array_to_targets, targets_to_marker_array
from msg_adapters.navsat import GnssFix, fix_to_navsat, navsat_to_fix
from msg_adapters.pose import (OdometryState, StampedPose, odometry_to_state, pose_stamped_to_pose,
                               pose_to_pose_stamped, pose_to_pose_with_covariance, pose_to_transform_stamped,
                               pose_with_covariance_to_pose, state_to_odometry, transform_stamped_to_pose)

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
ROSBAGS = RosbagsFactory(TYPESTORE)

T = np.array([[0.0, -1.0, 0.0, 1.0], [1.0, 0.0, 0.0, 2.0], [0.0, 0.0, 1.0, 3.0], [0.0, 0.0, 0.0, 1.0]])
COV6 = np.diag([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
CAMERA = CameraModel.from_intrinsics(640, 480, 500, 501, 320, 240, D=[0.1, 0.0, 0.0, 0.0, 0.01])
IMAGE = np.arange(4 * 6 * 3, dtype=np.uint8).reshape(4, 6, 3)

# name -> (write(factory) -> message, read(message) -> comparable value)
CASES = {
    'Image': (lambda f: array_to_image(IMAGE, 'rgb8', 7, 'cam', f), lambda m: image_to_array(m).tolist()),
    'CompressedImage': (lambda f: array_to_compressed(IMAGE, 'png', stamp_ns=7, factory=f),
                        lambda m: (m.format, compressed_to_array(m).tolist())),
    'CameraInfo': (lambda f: model_to_camera_info(CAMERA, 7, 'cam', f),
                   lambda m: [getattr(camera_info_to_model(m), k).tolist() for k in 'KDRP']),
    'Imu': (lambda f: sample_to_imu(ImuSample(7, 'imu', None, None, np.array([1.0, 2, 3]), np.eye(3),
                                              np.array([0, 0, 9.8]), None), f),
            lambda m: repr(imu_to_sample(m))),
    'NavSatFix': (lambda f: fix_to_navsat(GnssFix(7, 'gps', 42.0, -71.0, 10.0, 1, 3, np.eye(3), 2), f),
                  lambda m: repr(navsat_to_fix(m))),
    'PoseStamped': (lambda f: pose_to_pose_stamped(StampedPose(7, 'world', T), f),
                    lambda m: repr(pose_stamped_to_pose(m))),
    'PoseWithCovarianceStamped': (lambda f: pose_to_pose_with_covariance(StampedPose(7, 'world', T, COV6), f),
                                  lambda m: repr(pose_with_covariance_to_pose(m))),
    'TransformStamped': (lambda f: pose_to_transform_stamped(StampedPose(7, 'world', T, None, 'cam'), f),
                         lambda m: repr(transform_stamped_to_pose(m))),
    'Odometry': (lambda f: state_to_odometry(OdometryState(7, 'odom', 'base', T, COV6, np.ones(3), np.zeros(3)), f),
                 lambda m: repr(odometry_to_state(m))),
    'MarkerArray': (lambda f: targets_to_marker_array([TrackedTarget('m', 7, T, size_m=0.1, target_id=3)], 7, 'cam', f),
                    lambda m: repr(marker_array_to_targets(m))),
    'DiagnosticArray': (lambda f: diagnostics_to_msg([DiagnosticRecord('n', 'h', 'WARN', 'bad', {'a': 1})], 7, f),
                        lambda m: repr(msg_to_diagnostics(m))),
}


@pytest.mark.parametrize('name', CASES)
def test_rclpy_output_reads_the_same_after_rosbags_deserializes_it(name):
    write, read = CASES[name]
    msg = write(RCLPY)
    typename = typename_of(msg)
    assert typename.endswith(f'/msg/{name}')
    crossed = TYPESTORE.deserialize_cdr(serialize_message(msg), typename)
    assert read(crossed) == read(msg)


@pytest.mark.parametrize('name', CASES)
def test_rosbags_output_reads_the_same_after_rclpy_deserializes_it(name):
    write, read = CASES[name]
    msg = write(ROSBAGS)
    typename = typename_of(msg)
    crossed = deserialize_message(bytes(TYPESTORE.serialize_cdr(msg, typename)), rclpy_class(typename))
    assert read(crossed) == read(msg) == read(write(RCLPY))


def test_rosbags_factory_fills_every_field():
    info = ROSBAGS.new('sensor_msgs/msg/CameraInfo', width=640)
    assert info.width == 640 and info.height == 0 and info.distortion_model == ''
    assert info.k.dtype == np.float64 and info.k.shape == (9,) and info.d.shape == (0,)
    assert info.roi.do_rectify is False and info.header.stamp.sec == 0
    marker = ROSBAGS.new('visualization_msgs/msg/Marker')
    assert marker.points == [] and marker.texture.data.dtype == np.uint8


def test_rosbags_factory_names_what_is_wrong():
    with pytest.raises(TypeError, match=r"sensor_msgs/msg/Image has no field\(s\) \['pixels'\]"):
        ROSBAGS.new('sensor_msgs/msg/Image', pixels=b'')
    with pytest.raises(KeyError, match='not in the rosbags typestore'):
        ROSBAGS.new('my_msgs/msg/Nothing')


def test_rclpy_factory_takes_numpy_and_bytes_for_sequences():
    msg = RCLPY.new('sensor_msgs/msg/CameraInfo', d=np.array([0.1, 0.2]))
    assert isinstance(msg.d, array.array) and list(msg.d) == [0.1, 0.2]
    img = RCLPY.new('sensor_msgs/msg/Image', data=b'\x01\x02')
    assert isinstance(img.data, array.array) and list(img.data) == [1, 2]
    status = RCLPY.new('diagnostic_msgs/msg/DiagnosticStatus', level=2)
    assert status.level == b'\x02'


WRONG_KIND = RCLPY.new('std_msgs/msg/String', data='hello')
READERS = {
    'image_to_array': (image_to_array, 'sensor_msgs/msg/Image'),
    'compressed_to_array': (compressed_to_array, 'sensor_msgs/msg/CompressedImage'),
    'camera_info_to_model': (camera_info_to_model, 'sensor_msgs/msg/CameraInfo'),
    'imu_to_sample': (imu_to_sample, 'sensor_msgs/msg/Imu'),
    'navsat_to_fix': (navsat_to_fix, 'sensor_msgs/msg/NavSatFix'),
    'pose_stamped_to_pose': (pose_stamped_to_pose, 'geometry_msgs/msg/PoseStamped'),
    'pose_with_covariance_to_pose': (pose_with_covariance_to_pose, 'geometry_msgs/msg/PoseWithCovarianceStamped'),
    'odometry_to_state': (odometry_to_state, 'nav_msgs/msg/Odometry'),
    'transform_stamped_to_pose': (transform_stamped_to_pose, 'geometry_msgs/msg/TransformStamped'),
    'marker_array_to_targets': (marker_array_to_targets, 'visualization_msgs/msg/MarkerArray'),
    'msg_to_diagnostics': (msg_to_diagnostics, 'diagnostic_msgs/msg/DiagnosticArray'),
}


@pytest.mark.parametrize('name', READERS)
def test_a_message_of_the_wrong_kind_is_a_message_error(name):
    reader, expected = READERS[name]
    with pytest.raises(MessageError, match=f'{name} needs a {expected}, got a std_msgs/msg/String without field'):
        reader(WRONG_KIND)
