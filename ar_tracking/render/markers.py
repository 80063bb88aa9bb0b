"""Frames of printed markers with exact truth, drawn by the simulator's planar renderer.

For tests and benchmarks that need a marker image of a CameraModel without a scenario: the
markers are ``render_planar`` quads on the camera's ideal canvas (``canvas_for``),
composited by coverage and depth as ``ar_tracking.sim.scene`` does, resampled through the
lens distortion. With ``supersample`` s > 1 the canvas is s times finer and each image pixel
integrates its area (``Canvas.integrate``). The truth of a frame is its T_camera_marker.
"""
from dataclasses import dataclass

import cv2
import numpy as np

from ar_tracking.camera.model import CameraModel
from ar_tracking.markers.dictionaries import MarkerDictionary
from ar_tracking.render.canvas import canvas_for
from ar_tracking.render.planar import render_planar
from ar_tracking.render.textures import PlanarTexture

# Texels per marker bit: mip-mapped down by render_planar to what the marker's size in the image needs.
TEXTURE_PX_PER_BIT = 32
OCCLUDER_LEVEL = 170.0


@dataclass
class PlacedMarker:
    marker_id: int
    size_m: float
    T_camera_marker: np.ndarray
    quiet_zone_bits: float = 1.0  # white margin printed around the black border


def marker_print(dictionary: MarkerDictionary, marker: PlacedMarker) -> PlanarTexture:
    """The printed marker with its quiet zone, in the marker frame (x right, y up, centred)."""
    bits = dictionary.marker_size_bits + 2 * dictionary.border_bits
    pad = int(round(marker.quiet_zone_bits * TEXTURE_PX_PER_BIT))
    image = cv2.copyMakeBorder(dictionary.marker_image(marker.marker_id, bits * TEXTURE_PX_PER_BIT),
                               pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
    half = 0.5 * marker.size_m * (1.0 + 2.0 * pad / (bits * TEXTURE_PX_PER_BIT))
    return PlanarTexture(image.astype(np.float32) / 255.0, (2 * half, 2 * half), np.array([-half, half, 0.0]))


class MarkerRenderer:
    """Mono uint8 frames of placed markers for one camera (its canvas and maps computed once)."""

    def __init__(self, camera: CameraModel, supersample: int = 1):
        self.camera = camera
        self.supersample = int(supersample)
        self._canvas = canvas_for(camera, self.supersample)

    def render(self, dictionary: MarkerDictionary, markers: list[PlacedMarker], background: int = 110,
               noise_sigma: float = 0.0, blur_sigma_px: float = 0.0, occluders=(), rng=None) -> np.ndarray:
        """Occluders are (u0, v0, u1, v1) boxes in image pixel coordinates, painted grey over
        everything with their exact pixel coverage."""
        canvas = self._canvas
        image = np.full((canvas.height, canvas.width), float(background), np.float32)
        depth = np.full((canvas.height, canvas.width), np.inf, np.float32)
        for marker in markers:
            layer = render_planar(canvas, marker.T_camera_marker, marker_print(dictionary, marker))
            if layer is None:
                continue
            x0, y0, x1, y1 = layer.roi
            a = np.where(layer.depth < depth[y0:y1, x0:x1], layer.alpha, 0.0)
            region = image[y0:y1, x0:x1]
            region[:] = region * (1.0 - a) + 255.0 * layer.color * a
            solid = a >= 0.5
            depth[y0:y1, x0:x1][solid] = layer.depth[solid]
        out = self._canvas.integrate(image, float(background))
        for box in occluders:
            coverage = self._coverage(box)
            out = out * (1.0 - coverage) + OCCLUDER_LEVEL * coverage
        if blur_sigma_px > 0:
            out = cv2.GaussianBlur(out, (0, 0), blur_sigma_px)
        if noise_sigma > 0:
            rng = np.random.default_rng() if rng is None else rng
            out = out + rng.normal(0.0, noise_sigma, out.shape).astype(np.float32)
        return np.clip(np.round(out), 0, 255).astype(np.uint8)

    def _coverage(self, box) -> np.ndarray:
        """(H, W) share of each pixel (a unit square about its centre) inside the box."""
        u0, v0, u1, v1 = box

        def along(n, lo, hi):
            k = np.arange(n, dtype=np.float32)
            return np.clip(np.minimum(k + 0.5, hi) - np.maximum(k - 0.5, lo), 0.0, 1.0)
        return along(self.camera.height, v0, v1)[:, None] * along(self.camera.width, u0, u1)[None, :]
