"""Exact synthetic marker images: printed markers warped through a CameraModel.

Each image pixel is the area average of ``supersample``^2 rays; a ray is cast through the
camera model (distortion included), intersected with the marker plane and looked up in the
printed marker, so the truth of every frame (T_camera_marker) is exact by construction.
Tests and the benchmark use it where a frame with known truth is needed.
"""
from dataclasses import dataclass, field

import cv2
import numpy as np

from ar_tracking.camera.model import CameraModel
from ar_tracking.markers.dictionaries import MarkerDictionary
from ar_tracking.markers.pose import square_corners

TEXTURE_PX_PER_BIT = 24


@dataclass
class PlacedMarker:
    marker_id: int
    size_m: float
    T_camera_marker: np.ndarray
    quiet_zone_bits: float = 1.0  # white margin printed around the black border


@dataclass
class SyntheticCamera:
    """A camera and the rays of its supersampled pixels (computed once)."""
    camera: CameraModel
    supersample: int = 3
    _rays: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        ss = self.supersample
        w, h = self.camera.width * ss, self.camera.height * ss
        u = (np.arange(w) + 0.5) / ss - 0.5
        v = (np.arange(h) + 0.5) / ss - 0.5
        uu, vv = np.meshgrid(u, v)
        pixels = np.stack([uu.ravel(), vv.ravel()], axis=1)
        ideal = self.camera.undistort_pixels(pixels) if np.any(self.camera.D != 0) else pixels
        K = self.camera.K
        rays = np.empty((h, w, 3), np.float32)
        rays[..., 0] = ((ideal[:, 0] - K[0, 2]) / K[0, 0]).reshape(h, w)
        rays[..., 1] = ((ideal[:, 1] - K[1, 2]) / K[1, 1]).reshape(h, w)
        rays[..., 2] = 1.0
        self._rays = rays

    def render(self, dictionary: MarkerDictionary, markers: list[PlacedMarker], background: int = 110,
               noise_sigma: float = 0.0, blur_sigma_px: float = 0.0, occluders=(), rng=None) -> np.ndarray:
        """uint8 mono image; occluders are (u0, v0, u1, v1) pixel boxes painted grey over everything."""
        ss = self.supersample
        h, w = self._rays.shape[:2]
        image = np.full((h, w), float(background), np.float32)
        depth = np.full((h, w), np.inf, np.float32)
        for marker in markers:
            self._draw_marker(image, depth, dictionary, marker)
        for u0, v0, u1, v1 in occluders:
            image[int(round((v0 + 0.5) * ss)):int(round((v1 + 0.5) * ss)),
                  int(round((u0 + 0.5) * ss)):int(round((u1 + 0.5) * ss))] = 170.0
        out = cv2.resize(image, (self.camera.width, self.camera.height), interpolation=cv2.INTER_AREA)
        if blur_sigma_px > 0:
            out = cv2.GaussianBlur(out, (0, 0), blur_sigma_px)
        if noise_sigma > 0:
            rng = np.random.default_rng() if rng is None else rng
            out = out + rng.normal(0.0, noise_sigma, out.shape).astype(np.float32)
        return np.clip(np.round(out), 0, 255).astype(np.uint8)

    def _draw_marker(self, image, depth, dictionary, marker: PlacedMarker) -> None:
        ss = self.supersample
        bits = dictionary.marker_size_bits + 2 * dictionary.border_bits
        quiet_m = marker.size_m / bits * marker.quiet_zone_bits
        half = 0.5 * marker.size_m + quiet_m
        R, t = marker.T_camera_marker[:3, :3], marker.T_camera_marker[:3, 3]
        outline = square_corners(2 * half) @ R.T + t
        if np.any(outline[:, 2] <= 1e-3):
            return
        box = self.camera.project(outline)
        h, w = image.shape
        u0, v0 = np.floor((box.min(0) + 0.5) * ss).astype(int) - 2 * ss
        u1, v1 = np.ceil((box.max(0) + 0.5) * ss).astype(int) + 2 * ss
        u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, w), min(v1, h)
        if u0 >= u1 or v0 >= v1:
            return
        rays = self._rays[v0:v1, u0:u1]
        normal = R[:, 2]
        lam = (normal @ t) / (rays @ normal.astype(np.float32))
        points = rays * lam[..., None] - t.astype(np.float32)
        X = points @ R[:, 0].astype(np.float32)
        Y = points @ R[:, 1].astype(np.float32)
        marker_px = bits * TEXTURE_PX_PER_BIT
        texture = cv2.copyMakeBorder(dictionary.marker_image(marker.marker_id, marker_px),
                                     *([int(round(marker.quiet_zone_bits * TEXTURE_PX_PER_BIT))] * 4),
                                     cv2.BORDER_CONSTANT, value=255)
        n_tex = texture.shape[0]
        map_x = ((X + half) / (2 * half) * n_tex - 0.5).astype(np.float32)
        map_y = ((half - Y) / (2 * half) * n_tex - 0.5).astype(np.float32)
        inside = (lam > 0) & (np.abs(X) <= half) & (np.abs(Y) <= half)
        z = lam * rays[..., 2]
        visible = inside & (z < depth[v0:v1, u0:u1])
        sampled = cv2.remap(texture.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_REPLICATE)
        image[v0:v1, u0:u1][visible] = sampled[visible]
        depth[v0:v1, u0:u1][visible] = z[visible]
