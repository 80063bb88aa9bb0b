"""sensor_msgs/CameraInfo <-> ar_tracking.camera.CameraModel.

An uncalibrated driver publishes K = 0 and an empty D; that converts (the model's
``is_calibrated`` is False) rather than failing, since it is a well-formed message.
"""
import numpy as np

from ar_tracking.camera.model import DISTORTION_MODELS, DISTORTION_SIZES, CameraModel
from msg_adapters.errors import MessageError, reads
from msg_adapters.factory import RCLPY
from msg_adapters.time import make_header


def _matrix(values, size: int, field: str, what: str) -> np.ndarray:
    array = np.asarray(values, dtype=float).reshape(-1)
    if array.size != size:
        raise MessageError(f'{what}: {field} needs {size} values, got {array.size}')
    if not np.all(np.isfinite(array)):
        raise MessageError(f'{what}: {field} holds NaN or Inf: {np.round(array, 6).tolist()}')
    return array


@reads('sensor_msgs/msg/CameraInfo')
def camera_info_to_model(msg) -> CameraModel:
    width, height = int(msg.width), int(msg.height)
    model_name = str(msg.distortion_model)
    what = f'CameraInfo {width}x{height} {model_name!r}'
    if width <= 0 or height <= 0:
        raise MessageError(f'{what}: width and height must be positive')
    D = np.asarray(msg.d, dtype=float).reshape(-1)
    if model_name == '' and D.size == 0:
        model_name = 'plumb_bob'  # what uncalibrated drivers leave: no distortion
    if model_name not in DISTORTION_MODELS:
        raise MessageError(f'{what}: distortion_model must be one of {", ".join(DISTORTION_MODELS)}')
    if D.size == 0:
        D = np.zeros(DISTORTION_SIZES[model_name][0])
    D = _matrix(D, D.size, 'd', what)
    if D.size not in DISTORTION_SIZES[model_name]:
        raise MessageError(f'{what}: d needs {" or ".join(map(str, DISTORTION_SIZES[model_name]))} coefficients '
                           f'for {model_name}, got {D.size}')
    K = _matrix(msg.k, 9, 'k', what).reshape(3, 3)
    R = _matrix(msg.r, 9, 'r', what).reshape(3, 3)
    P = _matrix(msg.p, 12, 'p', what).reshape(3, 4)
    if not P.any():
        P = None  # unset P: the model derives it from K
    roi = msg.roi
    roi_tuple = (int(roi.x_offset), int(roi.y_offset), int(roi.height), int(roi.width), bool(roi.do_rectify))
    if roi_tuple[0] + roi_tuple[3] > width or roi_tuple[1] + roi_tuple[2] > height:
        raise MessageError(f'{what}: roi {roi_tuple[3]}x{roi_tuple[2]} at ({roi_tuple[0]}, {roi_tuple[1]}) '
                           'lies outside the image')
    return CameraModel(width=width, height=height, K=K, D=D, distortion_model=model_name, R=R, P=P,
                       camera_name=str(msg.header.frame_id) or 'camera',
                       binning_x=int(msg.binning_x), binning_y=int(msg.binning_y), roi=roi_tuple)


class CameraInfoReader:
    """``camera_info_to_model`` for a stream of CameraInfo messages: the same CameraModel object
    again while the calibration does not change. Drivers repeat their CameraInfo with every
    frame, and comparing its fields costs a fraction of converting and validating them."""

    def __init__(self):
        self._key = None
        self._model = None

    def __call__(self, msg) -> CameraModel:
        try:
            roi = msg.roi
            key = (str(msg.header.frame_id), int(msg.width), int(msg.height), str(msg.distortion_model),
                   bytes(msg.d), bytes(msg.k), bytes(msg.r), bytes(msg.p), int(msg.binning_x), int(msg.binning_y),
                   int(roi.x_offset), int(roi.y_offset), int(roi.height), int(roi.width), bool(roi.do_rectify))
        except (AttributeError, TypeError, ValueError):
            return camera_info_to_model(msg)  # not comparable as bytes: convert (and report) it as it is
        if key != self._key:
            self._model = camera_info_to_model(msg)
            self._key = key
        return self._model


def model_to_camera_info(model: CameraModel, stamp_ns: int = 0, frame_id: str = '', factory=RCLPY):
    what = f'cannot write CameraInfo for camera {model.camera_name!r}'
    if model.distortion_model not in DISTORTION_MODELS:
        raise MessageError(f'{what}: distortion model {model.distortion_model!r} is not one of {DISTORTION_MODELS}')
    x, y, h, w, rectify = model.roi
    roi = factory.new('sensor_msgs/msg/RegionOfInterest', x_offset=int(x), y_offset=int(y), height=int(h),
                      width=int(w), do_rectify=bool(rectify))
    return factory.new(
        'sensor_msgs/msg/CameraInfo', header=make_header(stamp_ns, frame_id, factory),
        height=int(model.height), width=int(model.width), distortion_model=model.distortion_model,
        d=_matrix(model.D, model.D.size, 'D', what), k=_matrix(model.K, 9, 'K', what),
        r=_matrix(model.R, 9, 'R', what), p=_matrix(model.P, 12, 'P', what),
        binning_x=int(model.binning_x), binning_y=int(model.binning_y), roi=roi)


def fill_set_camera_info_response(response, success: bool, status_message: str):
    """The answer of a sensor_msgs/srv/SetCameraInfo call."""
    response.success = bool(success)
    response.status_message = str(status_message)
    return response
