"""CameraInfo <-> CameraModel: round trips for every distortion model, projection truth, rejections."""
import re

import cv2
import numpy as np
import pytest

from ar_tracking.camera.model import CameraModel
from msg_adapters import MessageError
from msg_adapters.camera_info import camera_info_to_model, model_to_camera_info
from msg_adapters.factory import RCLPY, RosbagsFactory
from msg_adapters.time import stamp_to_ns

FACTORIES = {'rclpy': RCLPY, 'rosbags': RosbagsFactory()}

MODELS = {
    'plumb_bob': CameraModel.from_intrinsics(640, 480, 535.9, 536.2, 342.3, 235.6,
                                             D=[-0.26637, -0.038589, 0.0017832, -0.00028122, 0.23839]),
    'rational_polynomial': CameraModel.from_intrinsics(
        1280, 720, 910.0, 905.0, 640.5, 361.2, D=[0.3, -0.1, 0.001, -0.002, 0.01, 0.6, -0.05, 0.02],
        distortion_model='rational_polynomial', binning_x=2, binning_y=2, roi=(10, 20, 300, 400, True)),
    'equidistant': CameraModel.from_intrinsics(800, 800, 280.0, 280.5, 401.0, 399.0, D=[0.05, -0.01, 0.002, -0.0004],
                                               distortion_model='equidistant',
                                               R=cv2.Rodrigues(np.array([0.01, -0.02, 0.005]))[0],
                                               P=np.array([[250.0, 0, 400, -15.0], [0, 250.0, 400, 0], [0, 0, 1, 0]])),
}


@pytest.mark.parametrize('factory', FACTORIES)
@pytest.mark.parametrize('name', MODELS)
def test_round_trip(name, factory):
    model = MODELS[name]
    msg = model_to_camera_info(model, stamp_ns=5_000_000_001, frame_id='camera_optical_frame',
                               factory=FACTORIES[factory])
    assert stamp_to_ns(msg.header.stamp) == 5_000_000_001
    assert msg.distortion_model == name and len(msg.d) == model.D.size
    back = camera_info_to_model(msg)
    assert (back.width, back.height, back.distortion_model) == (model.width, model.height, name)
    for field in ('K', 'D', 'R', 'P'):
        np.testing.assert_array_equal(getattr(back, field), getattr(model, field), err_msg=field)
    assert (back.binning_x, back.binning_y, back.roi) == (model.binning_x, model.binning_y, model.roi)
    assert back.camera_name == 'camera_optical_frame'


@pytest.mark.parametrize('name', MODELS)
def test_model_from_message_projects_like_opencv(name):
    """The model read from the message projects as OpenCV does with the raw K and D."""
    model = camera_info_to_model(model_to_camera_info(MODELS[name]))
    points = np.array([[0.1, -0.2, 1.5], [-0.4, 0.3, 2.0], [0.0, 0.0, 1.0], [0.6, 0.5, 1.2]])
    K, D = MODELS[name].K, MODELS[name].D
    if name == 'equidistant':
        expected, _ = cv2.fisheye.projectPoints(points.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, D)
    else:
        expected, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), K, D)
    np.testing.assert_allclose(model.project(points), expected.reshape(-1, 2), atol=1e-9)


def test_uncalibrated_camera_info_converts_but_says_so():
    msg = RCLPY.new('sensor_msgs/msg/CameraInfo', width=640, height=480)   # K = 0, D = [], model ''
    model = camera_info_to_model(msg)
    assert not model.is_calibrated and model.distortion_model == 'plumb_bob'
    np.testing.assert_array_equal(model.D, np.zeros(5))


def _info(**changes):
    fields = dict(width=640, height=480, distortion_model='plumb_bob', d=np.zeros(5),
                  k=np.array([500.0, 0, 320, 0, 500, 240, 0, 0, 1]), r=np.eye(3).reshape(-1), p=np.zeros(12))
    fields.update(changes)
    return fields


BAD_INFOS = [
    (_info(k=np.array([500.0, 0, 320, 0, np.nan, 240, 0, 0, 1])), "CameraInfo 640x480 'plumb_bob': k holds NaN"),
    (_info(k=np.ones(8)), 'k needs 9 values, got 8'),
    (_info(p=np.ones(9)), 'p needs 12 values, got 9'),
    (_info(r=np.ones(10)), 'r needs 9 values, got 10'),
    (_info(d=np.zeros(4)), 'd needs 5 coefficients for plumb_bob, got 4'),
    (_info(distortion_model='equidistant', d=np.zeros(5)), 'd needs 4 coefficients for equidistant, got 5'),
    (_info(distortion_model='rational_polynomial', d=np.zeros(6)), 'd needs 8 or 12 or 14 coefficients'),
    (_info(distortion_model='fov'), 'distortion_model must be one of plumb_bob, rational_polynomial, equidistant'),
    (_info(d=np.array([0.1, np.inf, 0, 0, 0])), 'd holds NaN or Inf'),
    (_info(width=0), 'width and height must be positive'),
]


@pytest.mark.parametrize('fields, text', BAD_INFOS)
def test_malformed_camera_info_is_rejected(fields, text):
    # rclpy fixes k/r/p at their lengths, so wrong lengths can only come from rosbags objects.
    msg = FACTORIES['rosbags'].new('sensor_msgs/msg/CameraInfo', **fields)
    with pytest.raises(MessageError, match=re.escape(text)):
        camera_info_to_model(msg)


def test_roi_outside_the_image_is_rejected():
    msg = model_to_camera_info(CameraModel.from_intrinsics(640, 480, 500, 500, 320, 240, roi=(600, 0, 100, 100, True)))
    with pytest.raises(MessageError, match='roi 100x100 at \\(600, 0\\) lies outside the image'):
        camera_info_to_model(msg)


@pytest.mark.shared_data
def test_opencv_published_calibration_survives_cdr_bit_for_bit(shared_data):
    """OpenCV's calibration of its left*.jpg views, published as CameraInfo and read back by rosbags."""
    from rclpy.serialization import serialize_message
    from rosbags.typesys import Stores, get_typestore

    folder = shared_data / 'opencv_chessboard'
    storage = cv2.FileStorage(str(folder / 'left_intrinsics.yml'), cv2.FILE_STORAGE_READ)
    K, D = storage.getNode('camera_matrix').mat(), storage.getNode('distortion_coefficients').mat().reshape(-1)
    width, height = int(storage.getNode('image_width').real()), int(storage.getNode('image_height').real())
    storage.release()
    assert K[0, 0] == pytest.approx(535.9157, abs=1e-4)   # the figure the data README quotes
    msg = model_to_camera_info(CameraModel(width, height, K, D), 1, 'camera_optical_frame')
    typestore = get_typestore(Stores.ROS2_JAZZY)
    model = camera_info_to_model(typestore.deserialize_cdr(serialize_message(msg), 'sensor_msgs/msg/CameraInfo'))
    np.testing.assert_array_equal(model.K, K)
    np.testing.assert_array_equal(model.D, D)
    # Real chessboard corners undistort through the message's model exactly as through OpenCV's own numbers.
    gray = cv2.imread(str(folder / 'left01.jpg'), cv2.IMREAD_GRAYSCALE)
    found, corners = cv2.findChessboardCorners(gray, (9, 6))
    assert found and gray.shape == (height, width)
    expected = cv2.undistortPoints(corners, K, D, P=K).reshape(-1, 2)
    np.testing.assert_allclose(model.undistort_pixels(corners.reshape(-1, 2)), expected, atol=1e-9)


def test_camera_info_reader_hands_the_same_model_while_the_calibration_is_unchanged():
    from msg_adapters.camera_info import CameraInfoReader
    model = CameraModel.from_intrinsics(640, 480, 600.0, 601.0, 319.5, 239.5, D=(-0.1, 0.02, 0.0, 0.0, 0.0))
    read = CameraInfoReader()
    first = read(model_to_camera_info(model, 1, 'cam'))
    assert read(model_to_camera_info(model, 2, 'cam')) is first  # only the stamp differs
    changed = read(model_to_camera_info(CameraModel.from_intrinsics(640, 480, 600.0, 601.0, 320.5, 239.5), 3, 'cam'))
    assert changed is not first and changed.K[0, 2] == 320.5
    assert read(model_to_camera_info(model, 4, 'other')).camera_name == 'other'
    broken = model_to_camera_info(model, 5, 'cam')
    broken.k = np.zeros(9)
    broken.width = 0
    for _ in range(2):  # refused every time, not remembered
        with pytest.raises(MessageError, match='width and height must be positive'):
            read(broken)
