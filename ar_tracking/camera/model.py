"""Pinhole camera with OpenCV distortion, as sensor_msgs/CameraInfo describes it.

Pixel convention everywhere in ar_tracking: OpenCV's, the centre of the top-left pixel
is (0, 0), u to the right, v down. The camera frame is the optical frame of REP 103:
x right, y down, z forward.
"""
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np
import yaml

from ar_tracking.errors import ArTrackingError, read_yaml

DISTORTION_MODELS = ('plumb_bob', 'rational_polynomial', 'equidistant')
# Coefficient counts each model accepts (ROS's; OpenCV reads 4, 5, 8, 12 or 14 for the pinhole models and fails
# inside undistortPoints or initUndistortRectifyMap on any other).
DISTORTION_SIZES = {'plumb_bob': (5,), 'rational_polynomial': (8, 12, 14), 'equidistant': (4,)}


class CameraModelError(ArTrackingError):
    """A camera model or calibration file that cannot be used, with the reason."""


def distort_plumb_bob(xy: np.ndarray, D) -> np.ndarray:
    """OpenCV's plumb_bob (k1, k2, p1, p2[, k3]) on (N, 2) unit-plane points, in numpy.

    Unlike cv2.projectPoints it computes no Jacobian, which matters for whole-image maps.
    """
    k1, k2, p1, p2, k3 = np.concatenate([np.asarray(D, float).reshape(-1), np.zeros(5)])[:5]
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    return np.column_stack([x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
                            y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y])


@dataclass
class CameraModel:
    width: int
    height: int
    K: np.ndarray
    D: np.ndarray = field(default_factory=lambda: np.zeros(5))
    distortion_model: str = 'plumb_bob'
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    P: np.ndarray | None = None
    camera_name: str = 'camera'
    binning_x: int = 0
    binning_y: int = 0
    # (x_offset, y_offset, height, width, do_rectify), as in CameraInfo.roi
    roi: tuple = (0, 0, 0, 0, False)

    def __post_init__(self):
        self.K = np.asarray(self.K, dtype=float).reshape(3, 3)
        self.D = np.asarray(self.D, dtype=float).reshape(-1)
        self.R = np.asarray(self.R, dtype=float).reshape(3, 3)
        if self.P is None:
            self.P = np.hstack([self.K, np.zeros((3, 1))])
        self.P = np.asarray(self.P, dtype=float).reshape(3, 4)

    @classmethod
    def from_intrinsics(cls, width, height, fx, fy, cx, cy, D=(0, 0, 0, 0, 0), **kwargs):
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        return cls(width=int(width), height=int(height), K=K, D=np.asarray(D, float), **kwargs)

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @property
    def is_calibrated(self) -> bool:
        """False for the all-zero K an uncalibrated driver publishes."""
        return bool(np.all(np.isfinite(self.K)) and self.K[0, 0] > 0 and self.K[1, 1] > 0)

    def validate(self) -> 'CameraModel':
        """Raise CameraModelError saying what is wrong; return self when usable."""
        if self.width <= 0 or self.height <= 0:
            raise CameraModelError(f'camera {self.camera_name!r}: image size {self.width}x{self.height} is not positive')
        if not (np.all(np.isfinite(self.K)) and np.all(np.isfinite(self.D))):
            raise CameraModelError(f'camera {self.camera_name!r}: K or D holds NaN or Inf')
        if self.K[0, 0] <= 0 or self.K[1, 1] <= 0:
            raise CameraModelError(
                f'camera {self.camera_name!r}: focal length fx={self.K[0, 0]:g}, fy={self.K[1, 1]:g} is not positive '
                '(an uncalibrated camera_info has K = 0)')
        if self.distortion_model not in DISTORTION_MODELS:
            raise CameraModelError(
                f'camera {self.camera_name!r}: distortion model {self.distortion_model!r} is not one of {DISTORTION_MODELS}')
        sizes = DISTORTION_SIZES[self.distortion_model]
        if self.D.size not in sizes:
            raise CameraModelError(f'camera {self.camera_name!r}: {self.distortion_model} needs '
                                   f'{" or ".join(map(str, sizes))} coefficients, got {self.D.size}')
        return self

    def project(self, points_camera: np.ndarray) -> np.ndarray:
        """Project (N, 3) points in the optical frame to (N, 2) distorted pixels."""
        pts = np.asarray(points_camera, dtype=np.float64).reshape(-1, 1, 3)
        if pts.shape[0] == 0:
            return np.zeros((0, 2))
        zero = np.zeros(3)
        if self.distortion_model == 'equidistant':
            uv, _ = cv2.fisheye.projectPoints(pts, zero, zero, self.K, self.D)
        else:
            uv, _ = cv2.projectPoints(pts, zero, zero, self.K, self.D)
        return uv.reshape(-1, 2)

    def project_ideal(self, points_camera: np.ndarray) -> np.ndarray:
        """Project (N, 3) optical-frame points to (N, 2) ideal (undistorted) pixels of K: the
        plain pinhole, in numpy, for the z-buffers and edge models that work in the ideal image."""
        points_camera = np.asarray(points_camera, dtype=np.float64)
        return points_camera[:, :2] / points_camera[:, 2:3] * [self.fx, self.fy] + [self.cx, self.cy]

    def undistort_pixels(self, pixels: np.ndarray) -> np.ndarray:
        """Distorted pixels to ideal (undistorted) pixels of the same K."""
        pts = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
        if self.distortion_model == 'equidistant':
            out = cv2.fisheye.undistortPoints(pts, self.K, self.D, P=self.K)
        else:
            out = cv2.undistortPoints(pts, self.K, self.D, P=self.K)
        return out.reshape(-1, 2)

    def pixels_to_unit_plane(self, pixels: np.ndarray) -> np.ndarray:
        """Distorted pixels to (N, 2) line-of-sight directions (x/z, y/z) in the optical frame."""
        pts = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
        if self.distortion_model == 'equidistant':
            return cv2.fisheye.undistortPoints(pts, self.K, self.D).reshape(-1, 2)
        return cv2.undistortPoints(pts, self.K, self.D).reshape(-1, 2)

    def unit_plane_to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) directions (x/z, y/z) to distorted pixels."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if self.distortion_model != 'plumb_bob' or self.D.size > 5:
            return self.project(np.column_stack([xy, np.ones(xy.shape[0])]))
        d = distort_plumb_bob(xy, self.D)
        K = self.K
        return np.column_stack([K[0, 0] * d[:, 0] + K[0, 1] * d[:, 1] + K[0, 2], K[1, 1] * d[:, 1] + K[1, 2]])

    @property
    def ifov_rad(self) -> float:
        """Instantaneous field of view: the angle one pixel subtends at the image centre (the larger axis)."""
        return 1.0 / min(self.fx, self.fy)

    def rectify_maps(self):
        """cv2.remap maps from the raw image to the rectified one (R and P of the model)."""
        size = (self.width, self.height)
        if self.distortion_model == 'equidistant':
            return cv2.fisheye.initUndistortRectifyMap(self.K, self.D, self.R, self.P[:, :3], size, cv2.CV_16SC2)
        return cv2.initUndistortRectifyMap(self.K, self.D, self.R, self.P[:, :3], size, cv2.CV_16SC2)

    def rectified(self) -> 'CameraModel':
        """The model of the rectified image: P's intrinsics, no distortion."""
        return replace(self, K=self.P[:, :3].copy(), D=np.zeros(5 if self.distortion_model != 'equidistant' else 4),
                       distortion_model='plumb_bob', R=np.eye(3))


def load_camera_yaml(path) -> CameraModel:
    """Read the ROS calibration YAML (camera_calibration / camera_info_manager format)."""
    path = Path(path)
    data = read_yaml(path, CameraModelError, 'camera calibration')
    if not isinstance(data, dict):
        raise CameraModelError(f'{path}: expected a mapping with image_width, camera_matrix, ...')

    def matrix(key, shape, required=True):
        entry = data.get(key)
        if entry is None:
            if required:
                raise CameraModelError(f'{path}: missing key {key!r}')
            return None
        try:
            values = np.asarray(entry['data'], dtype=float)
        except (TypeError, KeyError, ValueError) as exc:
            raise CameraModelError(f'{path}: {key!r} needs a numeric "data" list') from exc
        if shape is not None and values.size != int(np.prod(shape)):
            raise CameraModelError(f'{path}: {key!r} has {values.size} values, expected {int(np.prod(shape))}')
        return values.reshape(shape) if shape is not None else values

    for key in ('image_width', 'image_height'):
        if not isinstance(data.get(key), int):
            raise CameraModelError(f'{path}: missing or non-integer {key!r}')
    model = CameraModel(
        width=data['image_width'], height=data['image_height'],
        K=matrix('camera_matrix', (3, 3)),
        D=matrix('distortion_coefficients', None, required=False) if data.get('distortion_coefficients') else np.zeros(5),
        distortion_model=data.get('distortion_model', 'plumb_bob'),
        R=matrix('rectification_matrix', (3, 3), required=False) if data.get('rectification_matrix') else np.eye(3),
        P=matrix('projection_matrix', (3, 4), required=False),
        camera_name=str(data.get('camera_name', 'camera')),
    )
    return model.validate()


def save_camera_yaml(model: CameraModel, path) -> None:
    def entry(a, rows, cols):
        return {'rows': rows, 'cols': cols, 'data': [float(x) for x in np.asarray(a).reshape(-1)]}

    data = {
        'image_width': int(model.width),
        'image_height': int(model.height),
        'camera_name': model.camera_name,
        'camera_matrix': entry(model.K, 3, 3),
        'distortion_model': model.distortion_model,
        'distortion_coefficients': entry(model.D, 1, model.D.size),
        'rectification_matrix': entry(model.R, 3, 3),
        'projection_matrix': entry(model.P, 3, 4),
    }
    Path(path).write_text(yaml.safe_dump(data, sort_keys=False, default_flow_style=None))
