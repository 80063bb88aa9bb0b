"""The 11-parameter DLT (m34 = 1) from >= 6 non-coplanar 3D-2D points, its decomposition and refinement."""
from dataclasses import dataclass

import numpy as np
from scipy.linalg import rq
from scipy.optimize import least_squares

from ar_tracking.calibration import CalibrationError
from ar_tracking.camera.model import distort_plumb_bob
from ar_tracking.geometry.transforms import matrix_to_rotvec, rotvec_to_matrix

MIN_POINTS = 6
# Smallest over largest singular value of the centred points below which they are taken as coplanar.
COPLANAR_RATIO = 1e-6


@dataclass
class DltResult:
    M: np.ndarray              # 3x4 projection matrix scaled so m34 = 1
    K: np.ndarray              # 3x3, K[2, 2] = 1, skew in K[0, 1]
    R: np.ndarray              # world -> camera rotation
    t: np.ndarray              # world origin in the camera frame, in world units
    D: np.ndarray              # plumb_bob (k1, k2, p1, p2, k3); radial only after refinement
    residual_rms_px: float
    residual_max_px: float

    @property
    def intrinsics(self) -> dict:
        return {'alpha_u': float(self.K[0, 0]), 'alpha_v': float(self.K[1, 1]),
                'u0': float(self.K[0, 2]), 'v0': float(self.K[1, 2]), 'skew': float(self.K[0, 1])}


def check_points(points_world: np.ndarray, pixels: np.ndarray) -> None:
    if points_world.ndim != 2 or points_world.shape[1] != 3 or pixels.shape != (points_world.shape[0], 2):
        raise CalibrationError(f'DLT needs (N, 3) world points and (N, 2) pixels, got {points_world.shape} '
                               f'and {pixels.shape}')
    if not (np.all(np.isfinite(points_world)) and np.all(np.isfinite(pixels))):
        raise CalibrationError('DLT points hold NaN or Inf')
    n = points_world.shape[0]
    if n < MIN_POINTS:
        raise CalibrationError(f'DLT needs at least {MIN_POINTS} points, got {n}')
    s = np.linalg.svd(points_world - points_world.mean(axis=0), compute_uv=False)
    if s[0] == 0 or s[2] / s[0] < COPLANAR_RATIO:
        raise CalibrationError(
            f'the {n} DLT points are coplanar (or collinear): a planar target leaves the 11 DLT parameters '
            'undetermined; use points spanning three dimensions, or `calibrate camera` for planar boards')


def solve_linear(points_world: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """Least-squares M (3x4, m34 = 1) from u = (m1.X + m14) / (m3.X + 1), v likewise."""
    X = np.asarray(points_world, float)
    uv = np.asarray(pixels, float)
    check_points(X, uv)
    n = X.shape[0]
    Xh = np.hstack([X, np.ones((n, 1))])
    A = np.zeros((2 * n, 11))
    A[0::2, 0:4] = Xh
    A[1::2, 4:8] = Xh
    A[0::2, 8:11] = -uv[:, :1] * X
    A[1::2, 8:11] = -uv[:, 1:] * X
    b = uv.reshape(-1)
    # Equilibrated columns: metres and hundreds of pixels otherwise differ by 1e5 in scale.
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    m, *_ = np.linalg.lstsq(A / scale, b, rcond=None)
    return np.append(m / scale, 1.0).reshape(3, 4)


def decompose(M: np.ndarray):
    """M = lambda K [R | t]: K upper triangular with positive diagonal, R a rotation."""
    A = M[:, :3]
    # The scale's sign makes det(R) = +1 (and the points' depth positive for a real camera).
    sign = np.sign(np.linalg.det(A))
    K, R = rq(sign * A)
    flip = np.diag(np.sign(np.diag(K)))
    K, R = K @ flip, flip @ R
    t = np.linalg.solve(K, sign * M[:, 3])
    K /= K[2, 2]
    return K, R, t


def project(K, R, t, D, points_world):
    """Pinhole with skew and plumb_bob distortion (refinement fits k1, k2)."""
    p = points_world @ R.T + t
    xd = distort_plumb_bob(p[:, :2] / p[:, 2:], D)
    return np.column_stack([K[0, 0] * xd[:, 0] + K[0, 1] * xd[:, 1] + K[0, 2], K[1, 1] * xd[:, 1] + K[1, 2]])


def _residuals(K, R, t, D, X, uv):
    err = np.linalg.norm(project(K, R, t, D, X) - uv, axis=1)
    return float(np.sqrt(np.mean(err ** 2))), float(err.max())


def calibrate_dlt(points_world, pixels, refine: bool = False) -> DltResult:
    X = np.asarray(points_world, float)
    uv = np.asarray(pixels, float)
    M = solve_linear(X, uv)
    K, R, t = decompose(M)
    if np.any((X @ R.T + t)[:, 2] <= 0):
        raise CalibrationError('the DLT solution puts some points behind the camera: check the point pairs')
    D = np.zeros(5)
    if refine:
        K, R, t, D = _refine(K, R, t, X, uv)
    rms, worst = _residuals(K, R, t, D, X, uv)
    return DltResult(M=M, K=K, R=R, t=t, D=D, residual_rms_px=rms, residual_max_px=worst)


def _refine(K, R, t, X, uv):
    """Levenberg-Marquardt on (alpha_u, alpha_v, u0, v0, skew, rotvec, t, k1, k2) from the linear solution."""
    def unpack(p):
        K = np.array([[p[0], p[4], p[2]], [0, p[1], p[3]], [0, 0, 1.0]])
        return K, rotvec_to_matrix(p[5:8]), p[8:11], np.array([p[11], p[12], 0, 0, 0])

    def residual(p):
        return (project(*unpack(p), X) - uv).reshape(-1)

    p0 = np.concatenate([[K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]], matrix_to_rotvec(R), t, [0.0, 0.0]])
    if X.shape[0] * 2 < p0.size:
        raise CalibrationError(
            f'refinement with distortion needs at least {(p0.size + 1) // 2} points, got {X.shape[0]}')
    fit = least_squares(residual, p0, method='lm', x_scale='jac')
    return unpack(fit.x)
