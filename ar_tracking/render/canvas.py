"""The ideal (pinhole) canvas a distorted camera is rendered through.

Straight 3D edges stay straight in a pinhole image, so everything is drawn there and the
result is resampled into the real camera's pixels through the inverse distortion of
every pixel centre (computed once per camera model, to 1e-6 px). With zero distortion the
canvas is the camera image itself and no resampling happens.

A canvas ``supersample`` s times finer than the camera (``canvas_for(camera, s)``) gives a
camera image two ways: ``to_camera`` samples it at each pixel centre (truth maps: owner,
depth, masks), ``integrate`` averages it over each pixel's area as a sensor's pixel does.
Point sampling of an edge whose ramp is not exactly a box of one pixel puts the located edge
off by an amount that depends on its sub-pixel phase; area integration does not.
"""
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from ar_tracking.camera.model import CameraModel, CameraModelError

# The canvas may grow beyond the image by this factor at most (strong barrel distortion
# sends the image corners far out in the ideal image).
_MAX_GROWTH = 2.0


@dataclass(frozen=True, eq=False)
class Canvas:
    """Pinhole intrinsics ``K`` and size of the ideal image, and the maps into the camera image."""
    K: np.ndarray
    width: int
    height: int
    # cv2.remap maps (float32, camera image size) into the canvas; None when no distortion.
    map_x: np.ndarray | None
    map_y: np.ndarray | None
    camera_width: int
    camera_height: int
    supersample: int = 1
    distorted: bool = False

    def project(self, points_camera: np.ndarray):
        """(N, 3) camera-frame points -> (N, 2) canvas pixels and (N,) depths."""
        p = np.asarray(points_camera, dtype=float).reshape(-1, 3)
        z = p[:, 2]
        with np.errstate(divide='ignore', invalid='ignore'):
            uv = (p[:, :2] / z[:, None]) * [self.K[0, 0], self.K[1, 1]] + [self.K[0, 2], self.K[1, 2]]
        return uv, z

    def rays(self) -> np.ndarray:
        """(H, W, 3) viewing rays with z = 1 through every canvas pixel centre."""
        return _rays(self.width, self.height, tuple(self.K.reshape(-1)))

    def to_camera(self, image: np.ndarray, interpolation=cv2.INTER_LINEAR, border_value=0) -> np.ndarray:
        """Resample a canvas-sized image into the camera image at the pixel centres."""
        if self.map_x is None:
            return image
        fixed = _fixed_maps(self)
        return cv2.remap(image, fixed[0], fixed[1], interpolation, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=border_value)

    def integrate(self, image: np.ndarray, border_value=0) -> np.ndarray:
        """A canvas-sized image averaged over each camera pixel's area (``to_camera`` at s = 1).

        Without distortion a pixel is exactly its s x s canvas pixels. With it, the average of the
        s x s canvas box (one ideal pixel) about the pixel centre's canvas position, interpolated
        bilinearly: not the pixel's true footprint, which the lens scales (by 0.93 near the border
        of the simulator's 640x480 lens), so an edge there is off by up to 0.04 px (0.01 px near
        the centre). Averaging s x s undistorted sub-pixel points instead gives 0.013 px at the
        border, but marker corners over a 40-pose sweep come out alike (edge-refined, s = 3:
        0.0060 against 0.0054 px RMS) for 60 % more time per frame and ~2 s per camera for its maps.
        """
        s = self.supersample
        if s == 1:
            return self.to_camera(image, cv2.INTER_LINEAR, border_value)
        if not self.distorted:
            return cv2.resize(image, (self.camera_width, self.camera_height), interpolation=cv2.INTER_AREA)
        map_x, map_y = _area_maps(self)
        return cv2.remap(cv2.blur(image, (s, s)), map_x, map_y, cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=border_value)


@lru_cache(maxsize=16)
def _fixed_maps(canvas: Canvas):
    """The maps in OpenCV's fixed-point form (1/32 px): remap runs several times faster."""
    return cv2.convertMaps(canvas.map_x, canvas.map_y, cv2.CV_16SC2)


@lru_cache(maxsize=16)
def _area_maps(canvas: Canvas):
    """The maps for the box-filtered canvas, in float: remap then interpolates exactly, where the
    fixed-point maps round the sample position to 1/32 canvas pixel (up to 4 grey levels at a
    marker's edge). cv2.blur's box of even width s at index i covers i - s/2 .. i + s/2 - 1,
    centred half a canvas pixel before i, hence the shift."""
    if canvas.supersample % 2:
        return canvas.map_x, canvas.map_y
    return canvas.map_x + 0.5, canvas.map_y + 0.5


@lru_cache(maxsize=8)
def _rays(width, height, K_flat):
    K = np.asarray(K_flat).reshape(3, 3)
    u, v = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    rays = np.empty((height, width, 3), np.float32)
    rays[..., 0] = (u - K[0, 2]) / K[0, 0]
    rays[..., 1] = (v - K[1, 2]) / K[1, 1]
    rays[..., 2] = 1.0
    rays.flags.writeable = False
    return rays


def canvas_for(camera: CameraModel, supersample: int = 1) -> Canvas:
    """The canvas of a camera model (cached per model content), ``supersample`` times finer."""
    key = (camera.width, camera.height, camera.distortion_model, tuple(camera.K.reshape(-1)), tuple(camera.D))
    return _canvas(key, int(supersample))


@lru_cache(maxsize=16)
def _canvas(key, supersample: int) -> Canvas:
    width, height, model, K_flat, D = key
    K = np.asarray(K_flat).reshape(3, 3)
    D = np.asarray(D, dtype=float)
    s = supersample
    if not np.any(D):
        if s == 1:
            return Canvas(K, width, height, None, None, width, height)
        u, v = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
        return Canvas(_scaled_K(K, s), width * s, height * s, (u + 0.5) * s - 0.5, (v + 0.5) * s - 0.5, width, height,
                      s)
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pixels = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    if model == 'equidistant':
        normalized = cv2.fisheye.undistortPoints(pixels, K, D, criteria=criteria).reshape(-1, 2)
    else:
        normalized = cv2.undistortPoints(pixels, K, D, R=None, P=None, criteria=criteria).reshape(-1, 2)
    _check_inverse(normalized, pixels.reshape(-1, 2), K, D, model)
    ideal = normalized * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    lo = np.floor(ideal.min(axis=0)) - 2
    hi = np.ceil(ideal.max(axis=0)) + 2
    lo = np.maximum(lo, [-(_MAX_GROWTH - 1) / 2 * width, -(_MAX_GROWTH - 1) / 2 * height])
    hi = np.minimum(hi, [width + (_MAX_GROWTH - 1) / 2 * width, height + (_MAX_GROWTH - 1) / 2 * height])
    Kc = K.copy()
    Kc[0, 2] -= lo[0]
    Kc[1, 2] -= lo[1]
    size = (hi - lo + 1).astype(int) * s
    # Pixel centres: canvas pixel i of a supersampled canvas covers [i - 0.5, i + 0.5] / s.
    maps = ((ideal - lo + 0.5) * s - 0.5).astype(np.float32).reshape(height, width, 2)
    return Canvas(_scaled_K(Kc, s), int(size[0]), int(size[1]), np.ascontiguousarray(maps[..., 0]),
                  np.ascontiguousarray(maps[..., 1]), width, height, s, True)


def _scaled_K(K, s):
    Ks = K.copy()
    Ks[:2, :2] *= s
    Ks[:2, 2] = (K[:2, 2] + 0.5) * s - 0.5
    return Ks


def _check_inverse(normalized, pixels, K, D, model):
    points = np.hstack([normalized, np.ones((len(normalized), 1))]).reshape(-1, 1, 3)
    zero = np.zeros(3)
    if model == 'equidistant':
        back, _ = cv2.fisheye.projectPoints(points, zero, zero, K, D)
    else:
        back, _ = cv2.projectPoints(points, zero, zero, K, D)
    err = np.linalg.norm(back.reshape(-1, 2) - pixels, axis=1)
    if np.nanmax(err) > 1e-3:
        raise CameraModelError(f'distortion {D.tolist()} cannot be inverted over the image '
                               f'(residual {np.nanmax(err):.3g} px): the model folds back inside the field of view')
