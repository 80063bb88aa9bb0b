"""Hot-path small-matrix helpers for the filters (kHz, one sample at a time).

At these sizes numpy's per-call overhead dominates: a 3x3 inverse by cofactors costs a fifth
of ``np.linalg.inv``. (Rotations come from ``ar_tracking.geometry``, written the same way.)
"""
import math

import numpy as np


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
