"""Validation of what enters the filters, so that no NaN ever reaches a state."""
import numpy as np

from ar_tracking.fusion import FusionInputError
from ar_tracking.geometry.transforms import rotation_defect


def finite_vector(name: str, value, size: int) -> np.ndarray:
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.size != size:
        raise FusionInputError(f'{name}: expected {size} values, got {v.size}')
    if not np.all(np.isfinite(v)):
        raise FusionInputError(f'{name}: non-finite value in {np.round(v, 6).tolist()}')
    return v


def checked_covariance(name: str, cov, size: int, floor_variance: float) -> tuple[np.ndarray, bool]:
    """A symmetric positive-definite covariance, or FusionInputError.

    Returns (covariance, floored): a singular or nearly singular but otherwise valid
    covariance (zeros from a driver that does not know) gets its eigenvalues raised to
    ``floor_variance`` rather than being trusted as infinitely precise.
    """
    C = np.asarray(cov, dtype=float)
    if C.size != size * size:
        raise FusionInputError(f'{name}: covariance needs {size}x{size} values, got {C.size}')
    C = C.reshape(size, size)
    if not np.all(np.isfinite(C)):
        raise FusionInputError(f'{name}: non-finite covariance')
    if C[0, 0] == -1.0:
        raise FusionInputError(f'{name}: covariance[0] == -1 marks the field as absent (REP 145)')
    C = 0.5 * (C + C.T)
    eigenvalues, vectors = np.linalg.eigh(C)
    scale = max(float(np.max(np.abs(eigenvalues))), 1.0)
    if eigenvalues[0] < -1e-9 * scale:
        raise FusionInputError(f'{name}: covariance not positive semi-definite (eigenvalue {eigenvalues[0]:.3g})')
    if eigenvalues[0] >= floor_variance:
        return C, False
    eigenvalues = np.maximum(eigenvalues, floor_variance)
    return (vectors * eigenvalues) @ vectors.T, True


def rotation_matrix(name: str, R) -> np.ndarray:
    R = np.asarray(R, dtype=float).reshape(3, 3)
    if not np.all(np.isfinite(R)):
        raise FusionInputError(f'{name}: non-finite rotation')
    gram_error, det = rotation_defect(R)
    if gram_error > 1e-3 or abs(det - 1.0) > 1e-3:
        raise FusionInputError(f'{name}: not a rotation matrix')
    return R
