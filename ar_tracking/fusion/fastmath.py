"""Hot-path small-matrix helpers for the filters (kHz, one sample at a time).

At these sizes numpy's per-call overhead dominates: a Rodrigues rotation built from Python
floats costs a tenth of the general ``ar_tracking.geometry.transforms.rotvec_to_matrix``
(which stays the reference; the tests check the two agree), and a 3x3 inverse by
cofactors a fifth of ``np.linalg.inv``.
"""
import math

import numpy as np


def so3_exp(rotvec) -> np.ndarray:
    """Rotation matrix of a rotation vector (Rodrigues; series near zero)."""
    x, y, z = float(rotvec[0]), float(rotvec[1]), float(rotvec[2])
    t2 = x * x + y * y + z * z
    if t2 < 1e-16:
        a, b = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    return np.array([
        [1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y],
        [b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x],
        [b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)]])


def skew3(v) -> np.ndarray:
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def inv_spd(S: np.ndarray) -> np.ndarray:
    """Inverse of a small symmetric positive-definite matrix (cofactors for 3x3)."""
    if S.shape != (3, 3):
        return np.linalg.inv(S)
    (a, b, c), (d, e, f), (g, h, i) = S.tolist()
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * A + b * B + c * C
    if not det > 0.0:
        return np.linalg.inv(S)   # raises LinAlgError when singular
    return np.array([[A, c * h - b * i, b * f - c * e],
                     [B, a * i - c * g, c * d - a * f],
                     [C, b * g - a * h, a * e - b * d]]) / det


def norm3(v) -> float:
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    return math.sqrt(x * x + y * y + z * z)
