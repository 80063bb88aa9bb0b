"""The HIL facility's distortion models: bivariate polynomials between screen and camera lines of sight.

A dot shown at screen pixel p_s leaves the collimator along the screen line of sight
s = screen.pixels_to_unit_plane(p_s) and is seen by the facility camera along
c = camera.pixels_to_unit_plane(p_c); both are unit-plane directions (x/z, y/z) obtained
through each device's intrinsics. The forward model F maps s -> c, the inverse G maps
c -> s; each is a polynomial of total degree N in x and y, solved by linear least squares.

Compensation with cv2.remap (which pulls every output pixel from a source position):
- upstream (pre-warp before display): the screen pixel p_s shows the rendered pinhole image
  (camera intrinsics K, no lens distortion) at K F(s), so the camera sees the rendered scene
  along the right lines of sight; its own lens then distorts it as it would in the field.
- downstream (unwarp a capture): output pixel p shows the captured image at
  camera.unit_plane_to_pixels(F(camera.pixels_to_unit_plane(p))): the image an undistorted
  facility would have given, in the camera's own (lens-distorted) geometry.
The inverse model turns observed camera points into screen lines of sight (e.g. to check
where a dot was displayed).
"""
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ar_tracking.calibration import CalibrationError
from ar_tracking.camera.model import CameraModel
from ar_tracking.errors import read_yaml

ARCSEC_PER_RAD = 180.0 / np.pi * 3600.0


def monomial_exponents(degree: int) -> list:
    return [(i, total - i) for total in range(degree + 1) for i in range(total, -1, -1)]


@dataclass
class PolynomialMap:
    """(x, y) -> sum_ij c_ij (x/scale)^i (y/scale)^j, one coefficient column per output axis."""
    degree: int
    scale: float
    coeffs: np.ndarray  # (n_monomials, 2)

    def design(self, xy: np.ndarray) -> np.ndarray:
        z = np.asarray(xy, float).reshape(-1, 2) / self.scale
        return np.column_stack([z[:, 0] ** i * z[:, 1] ** j for i, j in monomial_exponents(self.degree)])

    def __call__(self, xy: np.ndarray) -> np.ndarray:
        # Summed term by term from shared powers: no (N, terms) design matrix for whole-image maps.
        z = np.asarray(xy, float).reshape(-1, 2) / self.scale
        x_pow = [np.ones(z.shape[0])]
        y_pow = [np.ones(z.shape[0])]
        for _ in range(self.degree):
            x_pow.append(x_pow[-1] * z[:, 0])
            y_pow.append(y_pow[-1] * z[:, 1])
        out = np.zeros((z.shape[0], 2))
        for (i, j), c in zip(monomial_exponents(self.degree), self.coeffs):
            term = x_pow[i] * y_pow[j]
            out[:, 0] += c[0] * term
            out[:, 1] += c[1] * term
        return out

    @classmethod
    def fit(cls, src: np.ndarray, dst: np.ndarray, degree: int) -> 'PolynomialMap':
        n_terms = len(monomial_exponents(degree))
        if degree < 1:
            raise CalibrationError(f'polynomial degree {degree} < 1 cannot model an affine misalignment')
        if src.shape[0] < n_terms:
            raise CalibrationError(f'degree {degree} needs at least {n_terms} dots, got {src.shape[0]}')
        scale = float(np.abs(src).max()) or 1.0
        model = cls(degree, scale, np.zeros((n_terms, 2)))
        A = model.design(src)
        if np.linalg.matrix_rank(A) < n_terms:
            raise CalibrationError(f'the {src.shape[0]} dots do not determine a degree-{degree} polynomial '
                                   '(too few distinct or too clustered positions)')
        model.coeffs, *_ = np.linalg.lstsq(A, dst, rcond=None)
        return model


def _model_to_dict(model: CameraModel) -> dict:
    return {'width': model.width, 'height': model.height, 'K': model.K.tolist(), 'D': model.D.tolist(),
            'distortion_model': model.distortion_model}


def _model_from_dict(d: dict, where: str) -> CameraModel:
    try:
        return CameraModel(width=int(d['width']), height=int(d['height']), K=d['K'], D=d['D'],
                           distortion_model=d.get('distortion_model', 'plumb_bob')).validate()
    except (KeyError, TypeError, ValueError) as exc:
        raise CalibrationError(f'{where}: not a camera description ({exc})') from exc


@dataclass
class HilModel:
    camera: CameraModel
    screen: CameraModel
    forward: PolynomialMap   # screen line of sight -> camera line of sight
    inverse: PolynomialMap   # camera line of sight -> screen line of sight

    def screen_to_camera_px(self, screen_px: np.ndarray) -> np.ndarray:
        return self.camera.unit_plane_to_pixels(self.forward(self.screen.pixels_to_unit_plane(screen_px)))

    def camera_to_screen_los(self, camera_px: np.ndarray) -> np.ndarray:
        return self.inverse(self.camera.pixels_to_unit_plane(camera_px))

    def _grid(self, model: CameraModel) -> np.ndarray:
        u, v = np.meshgrid(np.arange(model.width, dtype=float), np.arange(model.height, dtype=float))
        return np.column_stack([u.ravel(), v.ravel()])

    def upstream_maps(self):
        """remap maps (screen size) that pre-warp a rendered pinhole camera image for display."""
        c = self.forward(self.screen.pixels_to_unit_plane(self._grid(self.screen)))
        K = self.camera.K
        map_x = (K[0, 0] * c[:, 0] + K[0, 1] * c[:, 1] + K[0, 2]).reshape(self.screen.height, self.screen.width)
        map_y = (K[1, 1] * c[:, 1] + K[1, 2]).reshape(self.screen.height, self.screen.width)
        return map_x.astype(np.float32), map_y.astype(np.float32)

    def downstream_maps(self):
        """remap maps (camera size) that remove the facility distortion from a captured image."""
        src = self.camera.unit_plane_to_pixels(self.forward(self.camera.pixels_to_unit_plane(self._grid(self.camera))))
        shape = (self.camera.height, self.camera.width)
        return src[:, 0].reshape(shape).astype(np.float32), src[:, 1].reshape(shape).astype(np.float32)

    def save(self, path) -> None:
        data = {'degree': self.forward.degree,
                'camera': _model_to_dict(self.camera), 'screen': _model_to_dict(self.screen),
                'forward': {'scale': self.forward.scale, 'coeffs': self.forward.coeffs.tolist()},
                'inverse': {'scale': self.inverse.scale, 'coeffs': self.inverse.coeffs.tolist()}}
        Path(path).write_text(yaml.safe_dump(data, sort_keys=False))

    @classmethod
    def load(cls, path) -> 'HilModel':
        path = Path(path)
        data = read_yaml(path, CalibrationError, 'HIL model')
        try:
            degree = int(data['degree'])
            maps = {}
            for key in ('forward', 'inverse'):
                coeffs = np.asarray(data[key]['coeffs'], float)
                if coeffs.shape != (len(monomial_exponents(degree)), 2):
                    raise CalibrationError(f'{path}: {key} has {coeffs.shape} coefficients for degree {degree}')
                maps[key] = PolynomialMap(degree, float(data[key]['scale']), coeffs)
            return cls(_model_from_dict(data['camera'], f'{path}: camera'),
                       _model_from_dict(data['screen'], f'{path}: screen'), maps['forward'], maps['inverse'])
        except (KeyError, TypeError, ValueError) as exc:
            raise CalibrationError(f'{path}: not a HIL model written by `calibrate hil` ({exc!r})') from exc


def fit_hil(camera: CameraModel, screen: CameraModel, screen_px: np.ndarray, camera_px: np.ndarray,
            degree: int = 3) -> HilModel:
    screen_px = np.asarray(screen_px, float).reshape(-1, 2)
    camera_px = np.asarray(camera_px, float).reshape(-1, 2)
    if screen_px.shape != camera_px.shape:
        raise CalibrationError(f'{screen_px.shape[0]} screen dots but {camera_px.shape[0]} camera dots')
    s = screen.pixels_to_unit_plane(screen_px)
    c = camera.pixels_to_unit_plane(camera_px)
    return HilModel(camera, screen, PolynomialMap.fit(s, c, degree), PolynomialMap.fit(c, s, degree))


@dataclass
class HilReport:
    dots: int
    pixel_error_mean_px: np.ndarray   # (2,) forward model prediction minus observed camera pixel
    pixel_error_cov_px2: np.ndarray   # (2, 2)
    angular_error_arcsec: np.ndarray  # (N,) inverse model screen line of sight vs displayed one
    camera_ifov_arcsec: float
    screen_ifov_arcsec: float

    def fraction_below(self, arcsec: float) -> float:
        return float(np.mean(self.angular_error_arcsec < arcsec))

    def to_json(self) -> dict:
        a = self.angular_error_arcsec
        return {'dots': self.dots, 'pixel_error_mean_px': self.pixel_error_mean_px.tolist(),
                'pixel_error_cov_px2': self.pixel_error_cov_px2.tolist(),
                'angular_error_arcsec': {'mean': float(a.mean()), 'p50': float(np.percentile(a, 50)),
                                         'p99': float(np.percentile(a, 99)), 'max': float(a.max())},
                'camera_ifov_arcsec': self.camera_ifov_arcsec, 'screen_ifov_arcsec': self.screen_ifov_arcsec,
                'below_camera_ifov': self.fraction_below(self.camera_ifov_arcsec),
                'below_screen_ifov': self.fraction_below(self.screen_ifov_arcsec)}


def angle_between_arcsec(xy_a: np.ndarray, xy_b: np.ndarray) -> np.ndarray:
    """Angle between unit-plane directions, arcseconds."""
    a = np.column_stack([xy_a, np.ones(len(xy_a))])
    b = np.column_stack([xy_b, np.ones(len(xy_b))])
    cross = np.linalg.norm(np.cross(a, b), axis=1)
    return np.arctan2(cross, np.sum(a * b, axis=1)) * ARCSEC_PER_RAD


def evaluate(model: HilModel, screen_px: np.ndarray, camera_px: np.ndarray) -> HilReport:
    screen_px = np.asarray(screen_px, float).reshape(-1, 2)
    camera_px = np.asarray(camera_px, float).reshape(-1, 2)
    err = model.screen_to_camera_px(screen_px) - camera_px
    angles = angle_between_arcsec(model.camera_to_screen_los(camera_px), model.screen.pixels_to_unit_plane(screen_px))
    return HilReport(dots=int(screen_px.shape[0]), pixel_error_mean_px=err.mean(axis=0),
                     pixel_error_cov_px2=np.cov(err.T), angular_error_arcsec=angles,
                     camera_ifov_arcsec=model.camera.ifov_rad * ARCSEC_PER_RAD,
                     screen_ifov_arcsec=model.screen.ifov_rad * ARCSEC_PER_RAD)


def plot_cdf(reports: dict, path) -> None:
    """CDF of the angular error of each report (label -> HilReport) against both IFoVs, as a PNG."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    first = next(iter(reports.values()))
    for label, report in reports.items():
        a = np.sort(report.angular_error_arcsec)
        ax.plot(a, np.arange(1, a.size + 1) / a.size, label=f'{label} ({report.dots} dots)')
    ax.axvline(first.camera_ifov_arcsec, color='k', ls='--', label=f'camera IFoV {first.camera_ifov_arcsec:.1f}"')
    ax.axvline(first.screen_ifov_arcsec, color='r', ls=':', label=f'screen IFoV {first.screen_ifov_arcsec:.1f}"')
    ax.set_xlabel('angular error (arcsec)')
    ax.set_ylabel('fraction of dots')
    ax.set_ylim(0, 1.01)
    ax.grid(alpha=0.3)
    ax.legend(loc='lower right')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
