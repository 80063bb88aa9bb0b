"""HALCON's division model (area-scan camera, as the remote-handling thesis reports it) to OpenCV plumb_bob.

HALCON maps a distorted image-plane point (u~, v~), in metres from the principal point, to the
undistorted one by u = u~ / (1 + kappa r~^2), v = v~ / (1 + kappa r~^2), r~^2 = u~^2 + v~^2, with
u~ = Sx (column - Cx), v~ = Sy (row - Cy), and the pinhole u = Focus x, v = Focus y on the unit plane.
HALCON's pixel centres are integers from the top-left pixel, as OpenCV's.
"""
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ar_tracking.calibration import CalibrationError
from ar_tracking.camera.model import CameraModel, distort_plumb_bob

# Fit samples: a grid this many px apart, plus every border pixel row/column end; the step grows on an image so
# large that the grid would pass MAX_SAMPLES (a 2000 x 2000 px image at 4 px), which the fit's Jacobian
# (18 numbers a sample) must hold in memory.
GRID_STEP_PX = 4
MAX_SAMPLES = 250_000
# The plumb_bob fit has 9 unknowns; an image this small (px a side) already gives it 16 samples.
MIN_SIZE_PX = 8
# What real cameras span, in HALCON's unit, metres: a value in mm or um taken as metres lands 1000x or more
# outside. Focus: 0.1 mm (wafer-level camera modules) to 2 m (the longest telephoto lenses). Sx, Sy: 0.5 um (the
# smallest phone-sensor pixels, at the diffraction limit) to 100 um (microbolometer pixels are 12-50 um).
PLAUSIBLE_M = {'focus_m': ('focus', 'focal length', 1e-4, 2.0),
               'sx_m': ('sx', 'pixel width', 5e-7, 1e-4),
               'sy_m': ('sy', 'pixel height', 5e-7, 1e-4)}
# Focus / pixel size, the focal length in pixels: from 10 px (a 95 deg lens on an 80 px wide thermal sensor has
# 36) to 1e5 px (an 800 mm telephoto on 8 um pixels). It catches what the ranges above let through: a 1-2 mm
# lens given in mm, 1-2 "m", is over 1e5 px on any pixel under 10 um.
FOCAL_PX = (10.0, 1e5)
MISTAKEN_UNITS = (('mm', 1e-3), ('um', 1e-6))


@dataclass(frozen=True)
class HalconDivision:
    focus_m: float
    kappa_per_m2: float
    sx_m: float
    sy_m: float
    cx_px: float
    cy_px: float
    width: int
    height: int

    def __post_init__(self):
        for name in ('focus_m', 'sx_m', 'sy_m'):
            if not getattr(self, name) > 0:
                raise CalibrationError(f'HALCON {name} = {getattr(self, name)} is not positive')
        if not np.all(np.isfinite([self.focus_m, self.sx_m, self.sy_m])):
            raise CalibrationError('HALCON focus, sx and sy must be finite')
        for field, (name, what, low, high) in PLAUSIBLE_M.items():
            value = getattr(self, field)
            if not low <= value <= high:
                hint = next((f'; {value:g} {unit} is {value * scale:g}' for unit, scale in MISTAKEN_UNITS
                             if low <= value * scale <= high), '')
                raise CalibrationError(f'HALCON {name} {value:g} m is no {what} ({low:g} to {high:g} m): '
                                       f'HALCON gives {name} in metres{hint}')
        for name, size in (('sx', self.sx_m), ('sy', self.sy_m)):
            focal_px = self.focus_m / size
            if not FOCAL_PX[0] <= focal_px <= FOCAL_PX[1]:
                raise CalibrationError(
                    f'HALCON focus / {name} = {self.focus_m:g} / {size:g} = {focal_px:.3g} px is no focal length '
                    f'({FOCAL_PX[0]:g} to {FOCAL_PX[1]:g} px): HALCON gives focus and {name} in metres'
                    + (f'; a focus of {self.focus_m:g} mm is {self.focus_m * 1e-3:g}'
                       if FOCAL_PX[0] <= focal_px * 1e-3 <= FOCAL_PX[1] else ''))
        if self.width < MIN_SIZE_PX or self.height < MIN_SIZE_PX:
            raise CalibrationError(f'HALCON image size {self.width}x{self.height} is smaller than '
                                   f'{MIN_SIZE_PX}x{MIN_SIZE_PX} px')
        if not np.isfinite(self.kappa_per_m2):
            raise CalibrationError('HALCON kappa is not finite')
        if not (np.isfinite(self.cx_px) and np.isfinite(self.cy_px)):
            raise CalibrationError(f'HALCON principal point ({self.cx_px}, {self.cy_px}) is not finite')

    def pixels_to_unit_plane(self, pixels: np.ndarray) -> np.ndarray:
        """Distorted pixels (column, row) to undistorted unit-plane (x, y)."""
        u = (pixels[:, 0] - self.cx_px) * self.sx_m
        v = (pixels[:, 1] - self.cy_px) * self.sy_m
        kr2 = self.kappa_per_m2 * (u * u + v * v)
        denom = 1.0 + kr2
        # The undistorted radius r~ / (1 + kappa r~^2) must grow with r~ over the image (no fold-over).
        if np.any(denom <= 0) or np.any(kr2 >= 1):
            raise CalibrationError(f'kappa {self.kappa_per_m2:g} 1/m^2 folds the image over inside {self.width}x'
                                   f'{self.height}: not a valid division model')
        return np.column_stack([u / denom, v / denom]) / self.focus_m


def image_samples(width: int, height: int, step: int = GRID_STEP_PX, max_samples: int = MAX_SAMPLES) -> np.ndarray:
    """Pixels covering the whole image, corners and borders included, at most about ``max_samples``."""
    step = max(step, int(np.ceil(np.sqrt(width * height / max_samples))))
    us = np.unique(np.append(np.arange(0, width, step), width - 1))
    vs = np.unique(np.append(np.arange(0, height, step), height - 1))
    grid = np.stack(np.meshgrid(us, vs), axis=-1).reshape(-1, 2)
    return grid.astype(float)


def _plumb_bob(params, xy):
    fx, fy, cx, cy, k1, k2, p1, p2, k3 = params
    d = distort_plumb_bob(xy, (k1, k2, p1, p2, k3))
    return np.column_stack([fx * d[:, 0] + cx, fy * d[:, 1] + cy])


@dataclass
class HalconFit:
    model: CameraModel
    max_residual_px: float
    rms_residual_px: float
    samples: int


def fit_plumb_bob(division: HalconDivision, camera_name: str = 'camera') -> HalconFit:
    """The plumb_bob camera whose projection best matches the division model over every image pixel.

    Residual: |plumb_bob(x, y) - pixel| for the unit-plane (x, y) the division model gives each pixel.
    """
    pixels = image_samples(division.width, division.height)
    xy = division.pixels_to_unit_plane(pixels)
    p0 = np.array([division.focus_m / division.sx_m, division.focus_m / division.sy_m,
                   division.cx_px, division.cy_px, 0, 0, 0, 0, 0], float)
    fit = least_squares(lambda p: (_plumb_bob(p, xy) - pixels).reshape(-1), p0, method='lm', x_scale='jac')
    err = np.linalg.norm(_plumb_bob(fit.x, xy) - pixels, axis=1)
    fx, fy, cx, cy, k1, k2, p1, p2, k3 = fit.x
    model = CameraModel.from_intrinsics(division.width, division.height, fx, fy, cx, cy,
                                        D=(k1, k2, p1, p2, k3), camera_name=camera_name)
    return HalconFit(model=model, max_residual_px=float(err.max()), rms_residual_px=float(np.sqrt(np.mean(err ** 2))),
                     samples=int(pixels.shape[0]))
