"""Homogeneous transforms, quaternions (x, y, z, w) and rotation vectors in plain numpy.

Plain numpy rather than scipy's Rotation because the filters call these at kHz rates
on single rotations, where scipy's object overhead dominates.
"""
import math

import numpy as np


def make_transform(R: np.ndarray, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=float).reshape(3)
    return T


def invert_transform(T: np.ndarray) -> np.ndarray:
    R = T[:3, :3]
    Ti = np.eye(4)
    Ti[:3, :3] = R.T
    Ti[:3, 3] = -R.T @ T[:3, 3]
    return Ti


def compose(*transforms: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    for T in transforms:
        out = out @ T
    return out


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply T to an (N, 3) array of points."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    return points @ T[:3, :3].T + T[:3, 3]


def skew(v) -> np.ndarray:
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def quat_xyzw_to_matrix(q) -> np.ndarray:
    x, y, z, w = np.asarray(q, dtype=float).reshape(4)
    n = x * x + y * y + z * z + w * w
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError(f'quaternion {tuple(np.round([x, y, z, w], 6))} has no rotation (norm {np.sqrt(n):.3g})')
    s = 2.0 / n
    return np.array([
        [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
        [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
        [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
    ])


def matrix_to_quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Unit quaternion with w >= 0 (Shepperd's method, stable for every rotation)."""
    return np.array(rows_to_quat_xyzw(np.asarray(R, dtype=float)[:3, :3].tolist()))


def rows_to_quat_xyzw(rows) -> tuple:
    """``matrix_to_quat_xyzw`` of a rotation given as rows of Python floats (a 4x4's rows do:
    the fourth column and row are not read), as a tuple of floats.

    In Python floats: every pose message of every tracked target passes here, and numpy's
    per-element indexing cost more than the arithmetic.
    """
    (r00, r01, r02, *_), (r10, r11, r12, *_), (r20, r21, r22, *_) = rows[:3]
    tr = r00 + r11 + r22
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = ((r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s, 0.25 * s)
    elif r00 > r11 and r00 > r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        q = (0.25 * s, (r01 + r10) / s, (r02 + r20) / s, (r21 - r12) / s)
    elif r11 > r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        q = ((r01 + r10) / s, 0.25 * s, (r12 + r21) / s, (r02 - r20) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        q = ((r02 + r20) / s, (r12 + r21) / s, 0.25 * s, (r10 - r01) / s)
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[3] < 0:
        norm = -norm
    return q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm


def rotvec_to_matrix(rotvec) -> np.ndarray:
    """Rodrigues' formula from Python floats (the filters call it per IMU sample); series near zero."""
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


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    q = matrix_to_quat_xyzw(R)
    s = np.linalg.norm(q[:3])
    if s < 1e-12:
        return np.zeros(3)
    angle = 2.0 * np.arctan2(s, q[3])
    return q[:3] / s * angle


def rotation_defect(R: np.ndarray) -> tuple:
    """How far a 3x3 is from a rotation: (max |R^T R - I|, det R); (0, 1) for a rotation."""
    R = np.asarray(R, dtype=float)
    return float(np.max(np.abs(R.T @ R - np.eye(3)))), float(np.linalg.det(R))


def rotation_angle_deg(R: np.ndarray) -> float:
    """Angle of a rotation matrix (e.g. R_est.T @ R_true), in degrees, in [0, 180]."""
    # atan2 of sin and cos keeps precision near 0, where arccos loses half the digits.
    c = (np.trace(R) - 1.0) / 2.0
    s = 0.5 * np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return float(np.degrees(np.arctan2(s, c)))


def matrix_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def rpy_from_matrix(R: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) in radians, the inverse of matrix_from_rpy."""
    pitch = np.arcsin(np.clip(-R[2, 0], -1.0, 1.0))
    roll = np.arctan2(R[2, 1], R[2, 2])
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


# The skew matrices [v]x of a batch of vectors (M, 3) are (v @ _SKEW).reshape(M, 3, 3).
_SKEW = np.array([[0, 0, 0, 0, 0, -1, 0, 1, 0], [0, 0, 1, 0, 0, 0, -1, 0, 0], [0, -1, 0, 1, 0, 0, 0, 0, 0]], float)


def rotvecs_to_matrices(rotvecs: np.ndarray) -> np.ndarray:
    """(M, 3) rotation vectors -> (M, 3, 3) rotation matrices, through unit quaternions
    (half-angle terms: exact down to a zero rotation)."""
    theta = np.sqrt(np.einsum('mi,mi->m', rotvecs, rotvecs))
    half = 0.5 * theta
    # The floor keeps 0 / 0 out: a zero rotation vector has its limit there.
    V = (((np.sin(half) / np.maximum(theta, 1e-300))[:, None] * rotvecs) @ _SKEW).reshape(-1, 3, 3)
    return np.eye(3) + 2.0 * (np.cos(half)[:, None, None] * V + V @ V)


def rotvec_to_quat_xyzw(rotvec) -> tuple:
    """A rotation vector (3 floats) -> unit quaternion (x, y, z, w) of Python floats."""
    x, y, z = rotvec
    theta = math.sqrt(x * x + y * y + z * z)
    k = math.sin(0.5 * theta) / theta if theta > 0.0 else 0.5
    return k * x, k * y, k * z, math.cos(0.5 * theta)


def quat_angle_rad(a: tuple, b: tuple) -> float:
    """Angle (rad) between the rotations of two unit quaternions: 2 acos |a . b|."""
    return 2.0 * math.acos(min(abs(a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]), 1.0))


def quat_slerp(a: tuple, b: tuple, fraction: float) -> tuple:
    """The rotation ``fraction`` of the way from a to b along the shorter geodesic, i.e.
    a exp(fraction log(a^-1 b))."""
    (ax, ay, az, aw), (bx, by, bz, bw) = a, b
    dot = ax * bx + ay * by + az * bz + aw * bw
    if dot < 0.0:
        bx, by, bz, bw, dot = -bx, -by, -bz, -bw, -dot
    angle = math.acos(min(dot, 1.0))
    if angle < 1e-6:
        w_a, w_b = 1.0 - fraction, fraction
    else:
        w_a, w_b = math.sin((1.0 - fraction) * angle) / math.sin(angle), math.sin(fraction * angle) / math.sin(angle)
    x, y, z, w = w_a * ax + w_b * bx, w_a * ay + w_b * by, w_a * az + w_b * bz, w_a * aw + w_b * bw
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    return x / norm, y / norm, z / norm, w / norm
