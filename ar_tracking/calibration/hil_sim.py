"""A simulated HIL facility: a collimated screen seen by a camera through a distorting optical path.

Truth for `hil`: screen line of sight s -> camera line of sight c = A (s (1 + k |s|^2)) + b,
a radial distortion plus an affine misalignment, and dot patterns observed with centroid noise.
Also renders what the camera would capture of a screen image, to check the remap compensations.
"""
from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

from ar_tracking.camera.model import CameraModel


@dataclass
class CollimatorDistortion:
    k_radial: float           # 1 / rad^2 on the unit plane
    A: np.ndarray             # 2x2 misalignment (rotation, scale, shear)
    b: np.ndarray             # (2,) boresight offset, rad

    @classmethod
    def typical(cls, edge_radius: float, radial_fraction: float = 0.002, rotation_deg: float = 0.05,
                scale: tuple = (1.0005, 0.9996), shear: float = 3e-4, offset_rad: tuple = (4e-4, -2.5e-4)):
        """radial_fraction of radial distortion at edge_radius (unit plane), plus an affine misalignment."""
        a = np.deg2rad(rotation_deg)
        rotation = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        return cls(k_radial=radial_fraction / edge_radius ** 2,
                   A=rotation @ np.array([[scale[0], shear], [0.0, scale[1]]]), b=np.asarray(offset_rad, float))

    def __call__(self, s: np.ndarray) -> np.ndarray:
        r2 = np.sum(s * s, axis=1, keepdims=True)
        return (s * (1 + self.k_radial * r2)) @ self.A.T + self.b

    def inverse(self, c: np.ndarray, iterations: int = 8) -> np.ndarray:
        radial = (c - self.b) @ np.linalg.inv(self.A).T
        s = radial
        # Fixed point s = radial / (1 + k |s|^2): each step shrinks the error by ~2 k |s|^2 (< 1e-2 here).
        for _ in range(iterations):
            s = radial / (1 + self.k_radial * np.sum(s * s, axis=1, keepdims=True))
        return s


@dataclass
class SimulatedFacility:
    camera: CameraModel
    screen: CameraModel
    distortion: CollimatorDistortion
    centroid_noise_px: float = 0.05

    @classmethod
    def default(cls) -> 'SimulatedFacility':
        """A 1024x1024 camera (IFoV 86") behind a 1920x1080 collimated screen (IFoV 115")."""
        camera = CameraModel.from_intrinsics(1024, 1024, 2400.0, 2400.0, 511.5, 511.5, D=(-0.08, 0.02, 0, 0, 0),
                                             camera_name='facility_camera')
        screen = CameraModel.from_intrinsics(1920, 1080, 1800.0, 1800.0, 959.5, 539.5, camera_name='screen')
        edge = float(np.hypot(512, 512) / 2400.0)
        return cls(camera, screen, CollimatorDistortion.typical(edge))

    def screen_px_to_camera_px(self, screen_px: np.ndarray) -> np.ndarray:
        return self.camera.unit_plane_to_pixels(self.distortion(self.screen.pixels_to_unit_plane(screen_px)))

    def camera_px_to_screen_px(self, camera_px: np.ndarray) -> np.ndarray:
        return self.screen.unit_plane_to_pixels(self.distortion.inverse(self.camera.pixels_to_unit_plane(camera_px)))

    def dot_pattern(self, rng: np.random.Generator, dots: int = 30, margin_px: float = 20.0):
        """Random screen dots that land inside the camera image: (screen_px, observed camera_px)."""
        # Sample in the camera image, map back to the screen: every dot is then visible.
        lo, hi = margin_px, np.array([self.camera.width, self.camera.height]) - 1 - margin_px
        target = rng.uniform(lo, hi, size=(dots, 2))
        screen_px = np.round(self.camera_px_to_screen_px(target) * 4) / 4  # dots drawn on a quarter-pixel grid
        camera_px = self.screen_px_to_camera_px(screen_px)
        return screen_px, camera_px + rng.normal(0.0, self.centroid_noise_px, camera_px.shape)

    def patterns(self, seed: int, count: int, dots: int = 30):
        rng = np.random.default_rng(seed)
        pairs = [self.dot_pattern(rng, dots) for _ in range(count)]
        return np.vstack([p[0] for p in pairs]), np.vstack([p[1] for p in pairs])

    @cached_property
    def capture_maps(self):
        """remap maps (camera size) pulling each camera pixel from the screen pixel it sees."""
        u, v = np.meshgrid(np.arange(self.camera.width, dtype=float), np.arange(self.camera.height, dtype=float))
        src = self.camera_px_to_screen_px(np.column_stack([u.ravel(), v.ravel()]))
        shape = (self.camera.height, self.camera.width)
        return src[:, 0].reshape(shape).astype(np.float32), src[:, 1].reshape(shape).astype(np.float32)

    def capture(self, screen_image: np.ndarray) -> np.ndarray:
        """What the camera records of a displayed screen image (bilinear)."""
        return cv2.remap(screen_image, *self.capture_maps, cv2.INTER_LINEAR)
