"""Pose of square markers and marker maps from their corners, with an honest covariance.

Marker frame (OpenCV's SOLVEPNP_IPPE_SQUARE): origin at the marker centre, x to the right
and y up as printed, z out of the printed face; corners in OpenCV order are
(-s/2, s/2), (s/2, s/2), (s/2, -s/2), (-s/2, -s/2).

All solvers work on *ideal* pixels: corners of an undistorted pinhole camera with matrix K
(the raw image's corners undistorted with D, or the rectified image's corners with P).

Covariance: the pose is perturbed as R' = exp([dtheta]x) R, t' = t + dt, with dt and dtheta
about the camera axes, the ROS order (x, y, z, rot_x, rot_y, rot_z); with independent
corner noise sigma (px) per coordinate the covariance is sigma^2 (J^T J)^-1, J the
reprojection Jacobian at the refined pose (``pose_covariances`` also takes correlated corner
noise, as edge-fitted corners have: ``EdgeLineNoise``, fitted per camera with the
``CornerFloor`` by ``fit_corner_noise``).
"""
import math
from dataclasses import dataclass

import cv2
import numpy as np

from ar_tracking.camera.model import CameraModel
from ar_tracking.geometry.transforms import (
    make_transform, quat_angle_rad, quat_slerp, rotvec_to_quat_xyzw, rotvecs_to_matrices,
)


def square_corners(size_m: float) -> np.ndarray:
    h = 0.5 * float(size_m)
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


class IdealPinhole:
    """Maps detected corners to ideal pixels of the pinhole matrix K the solvers use."""

    def __init__(self, camera: CameraModel, rectified: bool = False):
        camera.validate()
        self.camera = camera
        self.rectified = rectified
        self.K = camera.P[:, :3].copy() if rectified else camera.K.copy()
        self._distorted = not rectified and bool(np.any(camera.D != 0))

    def ideal(self, pixels: np.ndarray) -> np.ndarray:
        pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        return self.camera.undistort_pixels(pixels) if self._distorted else pixels

    def image_from_ideal(self, ideal: np.ndarray) -> np.ndarray:
        """Ideal pixels back to pixels of the image as received."""
        ideal = np.asarray(ideal, dtype=np.float64).reshape(-1, 2)
        if not self._distorted:
            return ideal
        rays = np.column_stack([(ideal - self.K[:2, 2]) / np.diag(self.K)[:2], np.ones(len(ideal))])
        return self.camera.project(rays)

    def project_image(self, T_camera_target: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Points of the target to pixels of the image as received (for drawing and flow)."""
        points_camera = np.asarray(points, float) @ T_camera_target[:3, :3].T + T_camera_target[:3, 3]
        if self._distorted:
            return self.camera.project(points_camera)
        return project_camera_points(points_camera, self.K)


@dataclass
class PoseSolution:
    T_camera_target: np.ndarray
    rms_px: float


def project_camera_points(points_camera: np.ndarray, K: np.ndarray) -> np.ndarray:
    z = points_camera[:, 2:3]
    return (points_camera[:, :2] / z) * np.array([K[0, 0], K[1, 1]]) + np.array([K[0, 2], K[1, 2]])


def project(T_camera_target: np.ndarray, points: np.ndarray, K: np.ndarray) -> np.ndarray:
    points_camera = points @ T_camera_target[:3, :3].T + T_camera_target[:3, 3]
    return project_camera_points(points_camera, K)


_EYE6 = np.eye(6)
# From this many poses the array forms (~150 us a Gauss-Newton step for any count up to twenty
# on this machine: numpy's cost per call does not grow with M) beat OpenCV pose by pose.
VECTORISED_FROM_POSES = 5


def _rvec_to_left_perturbation(rotvec) -> np.ndarray:
    """(6, 6) B with J B = the Jacobian by (dt, dtheta) for J by OpenCV's (rvec, tvec): a left
    perturbation dtheta of exp(r) is r + J_l(r)^-1 dtheta, J_l the left Jacobian of SO(3)."""
    x, y, z = rotvec
    t2 = x * x + y * y + z * z
    if t2 < 1e-8:
        b = 1.0 / 12.0 + t2 / 720.0
    else:
        theta = math.sqrt(t2)
        b = 1.0 / t2 - (1.0 + math.cos(theta)) / (2.0 * theta * math.sin(theta))
    # J_l^-1 = I - [r]x / 2 + b [r]x^2, with [r]x^2 = r r^T - |r|^2 I.
    d = 1.0 - b * t2
    # A flat list: numpy reads it faster than nested ones.
    return np.array([0.0, 0.0, 0.0, d + b * x * x, 0.5 * z + b * x * y, -0.5 * y + b * x * z,
                     0.0, 0.0, 0.0, -0.5 * z + b * x * y, d + b * y * y, 0.5 * x + b * y * z,
                     0.0, 0.0, 0.0, 0.5 * y + b * x * z, -0.5 * x + b * y * z, d + b * z * z,
                     1.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                     0.0, 1.0, 0.0, 0.0, 0.0, 0.0,
                     0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).reshape(6, 6)


# The reprojection Jacobian by (dt, dtheta) of a point at pc = a + t (a = R p), scaled row by
# row by f / z, is E + a L_base + (x / z, y / z) (S + a L_slope) (see ``_project``): the rows
# d(u)/.. = [1, 0, -x', -x' a2, a3 + x' a1, -a2] and d(v)/.. = [0, 1, -y', -a3 - y' a2, y' a1, a1].
_JACOBIAN_CONSTANT = np.array([[1.0, 0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0, 0]])
_JACOBIAN_SLOPE = np.array([0, 0, -1.0, 0, 0, 0])
# L_base for u (columns 0-5) and v (6-11), then L_slope (12-17); rows: a1, a2, a3.
_JACOBIAN_LINEAR = np.array([[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0],
                             [0, 0, 0, 0, 0, -1, 0, 0, 0, 0, 0, 0, 0, 0, 0, -1, 0, 0],
                             [0, 0, 0, 0, 1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 0, 0, 0, 0]], float)


def _project(R: np.ndarray, t: np.ndarray, points: np.ndarray, f: np.ndarray, c: np.ndarray):
    """M poses R (M, 3, 3), t (M, 3) of the points (M, N, 3) through focal lengths f and
    principal point c: ideal pixels (M, N, 2), their Jacobian (M, 2N, 6) by (dt, dtheta),
    and 1 / depth (M, N, 1). Few array operations: they run once per Gauss-Newton step."""
    m, n = points.shape[:2]
    rotated = points @ R.mT
    pc = rotated + t[:, None]
    inv_z = 1.0 / pc[..., 2:3]
    xy = pc[..., :2] * inv_z
    linear = rotated @ _JACOBIAN_LINEAR
    J = (_JACOBIAN_CONSTANT + linear[..., :12].reshape(m, n, 2, 6)
         + xy[..., None] * (linear[..., None, 12:] + _JACOBIAN_SLOPE)) * (inv_z * f)[..., None]
    return xy * f + c, J.reshape(m, 2 * n, 6), inv_z


def reprojection_jacobian(T_camera_target: np.ndarray, points: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(2N, 6) derivative of the ideal pixels by (dt, dtheta) about the camera axes."""
    return _project(T_camera_target[None, :3, :3], T_camera_target[None, :3, 3], np.asarray(points, float)[None],
                    K[[0, 1], [0, 1]], K[:2, 2])[1][0]


def refine_poses(rvecs: np.ndarray, tvecs: np.ndarray, points: np.ndarray, pixels: np.ndarray, K: np.ndarray,
                 iterations: int = 10, tolerance_px: float = 1e-3):
    """Minimise the reprojection error of M poses, each from its closed-form start.

    Poses as OpenCV's rotation vectors and translations, (M, 3) or M vectors (3,) or (3, 1),
    points (M, N, 3) and pixels (M, N, 2), or sequences of M (N, 3) and (N, 2). Returns (T (M, 4, 4), residuals (M, N, 2), J (M, 2N, 6), their sums of
    squares (M,)) at the result, J by (dt, dtheta) as the covariance needs it.
    Levenberg-Marquardt: a step is kept only where it lowers the cost, else it is retried
    damped (``FIRST_DAMPING``); a pose stops where its step would move its corners by less than
    ``tolerance_px`` rms (1e-3 px is under 1 % of their standard deviation at 0.2 px corner
    noise). From IPPE's start that is one to four undamped (Gauss-Newton) steps. Few poses go
    one by one (``_refine_one``: OpenCV's projectPoints gives residuals and Jacobian in one
    call, where solvePnPRefineLM spends ~30 us per iteration), many all at once
    (``_refine_batch``).
    """
    m = len(points)
    if m >= VECTORISED_FROM_POSES:
        R, t, residuals, J, cost = _refine_batch(rotvecs_to_matrices(np.asarray(rvecs, float).reshape(m, 3)),
                                                 np.array(tvecs, dtype=float).reshape(m, 3),
                                                 np.asarray(points, float), np.asarray(pixels, float), K,
                                                 iterations, tolerance_px)
    else:
        parts = [_refine_one(r, t_k, P, X, K, iterations, tolerance_px)
                 for r, t_k, P, X in zip(rvecs, tvecs, points, pixels)]
        # One pose's arrays as a batch of one by a view: np.array's copy costs more than the view.
        R, t, residuals, J, cost = ((part[None] for part in parts[0]) if m == 1
                                    else (np.array(part) for part in zip(*parts)))
    T = np.zeros((m, 4, 4))
    T[:, :3, :3], T[:, :3, 3], T[:, 3, 3] = R, t, 1.0
    return T, residuals, J, cost


# Levenberg-Marquardt damping: where a step would raise the cost it is retried with
# H + damping diag(H), the damping from FIRST_DAMPING up tenfold a refusal, down tenfold a kept
# step; past LAST_DAMPING the pose stops. From IPPE's start no step is refused: Gauss-Newton.
FIRST_DAMPING, LAST_DAMPING = 1e-3, 1e3


def _refine_one(rvec: np.ndarray, tvec: np.ndarray, points: np.ndarray, pixels: np.ndarray, K: np.ndarray,
                iterations: int, tolerance_px: float):
    """One pose in OpenCV's (rvec, tvec) with QR steps: (R, t, residuals, J by (dt, dtheta),
    cost). A result with a point behind the camera keeps the start."""
    # The pose as one column (rvec; tvec) and the residuals as one column: a step is one
    # subtraction and a solve, no reshaping.
    pose = start = np.concatenate((rvec, tvec)).reshape(6, 1)
    target = pixels.reshape(-1, 1)
    projected, jacobian = cv2.projectPoints(points, pose[:3], pose[3:], K, None)
    residuals = projected.reshape(-1, 1) - target
    cost = np.vdot(residuals, residuals)
    start_fit = jacobian, residuals, cost
    limit = tolerance_px**2 * len(points)
    damping = 0.0
    for k in range(iterations):
        J = jacobian[:, :6]  # by (rvec, tvec)
        # The least-squares step of the linearised residuals; J delta is how the corners would
        # move (the first step, from a closed-form start, is always tried). Damped: the least
        # squares of [J; sqrt(damping) diag(|J columns|)] delta = [r; 0].
        if damping:
            solved, delta = cv2.solve(np.vstack([J, np.diag(np.sqrt(damping) * np.linalg.norm(J, axis=0))]),
                                      np.vstack([residuals, np.zeros((6, 1))]), flags=cv2.DECOMP_QR)
        else:
            solved, delta = cv2.solve(J, residuals, flags=cv2.DECOMP_QR)
        if not solved:
            break
        if k:
            moved = J @ delta
            if np.vdot(moved, moved) <= limit:
                break
        candidate = pose - delta
        c_projected, c_jacobian = cv2.projectPoints(points, candidate[:3], candidate[3:], K, None)
        c_residuals = c_projected.reshape(-1, 1) - target
        c_cost = np.vdot(c_residuals, c_residuals)
        if c_cost > cost:
            damping = damping * 10.0 if damping else FIRST_DAMPING
            if damping > LAST_DAMPING:
                break
            continue
        damping = damping / 10.0 if damping > FIRST_DAMPING else 0.0
        pose, jacobian, residuals, cost = candidate, c_jacobian, c_residuals, c_cost
    # d(u)/d(tvec x) = fx / z: every point in front of the camera where it is positive.
    if pose is not start and min(jacobian[::2, 3].tolist()) <= 0:
        pose, (jacobian, residuals, cost) = start, start_fit
    return (cv2.Rodrigues(pose[:3])[0], pose[3:, 0], residuals.reshape(-1, 2),
            jacobian[:, :6] @ _rvec_to_left_perturbation(pose[:3, 0].tolist()), cost)


def _refine_batch(R: np.ndarray, t: np.ndarray, points: np.ndarray, pixels: np.ndarray, K: np.ndarray,
                  iterations: int, tolerance_px: float):
    """M poses R (M, 3, 3), t (M, 3) in one set of array operations: (R, t, residuals, J, cost).
    The Jacobian each step needs is the one the covariance needs at the end. A candidate
    with a point behind the camera is refused."""
    m, n = points.shape[:2]
    f, c = K[[0, 1], [0, 1]], K[:2, 2]
    projected, J, _ = _project(R, t, points, f, c)
    residuals = projected - pixels
    cost = np.einsum('mnk,mnk->m', residuals, residuals)
    active = np.ones(m, dtype=bool)
    damping = np.zeros(m)
    for _ in range(iterations):
        Jt = J.mT
        H = Jt @ J
        g = Jt @ residuals.reshape(m, -1, 1)
        # A tiny ridge keeps a degenerate view (all points on a line) solvable.
        scale = damping[:, None] * H.diagonal(axis1=1, axis2=2) + 1e-12 * H.trace(axis1=1, axis2=2)[:, None]
        delta = np.linalg.solve(H + scale[..., None] * _EYE6, g)[..., 0]
        # |J delta|^2 <= g . delta: how far the step would move the corners, squared and summed.
        active &= np.einsum('mi,mi->m', g[..., 0], delta) > tolerance_px**2 * n
        if not active.any():
            break
        c_R = rotvecs_to_matrices(-delta[:, 3:]) @ R
        c_t = t - delta[:, :3]
        c_projected, c_J, c_inv_z = _project(c_R, c_t, points, f, c)
        c_residuals = c_projected - pixels
        c_cost = np.einsum('mnk,mnk->m', c_residuals, c_residuals)
        kept = active & (c_cost <= cost) & (c_inv_z.min(axis=(1, 2)) > 0)
        refused = active & ~kept
        damping = np.where(refused, np.where(damping > 0, 10.0 * damping, FIRST_DAMPING),
                           np.where(damping > FIRST_DAMPING, 0.1 * damping, 0.0))
        active &= damping <= LAST_DAMPING
        if kept.all():
            R, t, J, residuals, cost = c_R, c_t, c_J, c_residuals, c_cost
        elif kept.any():
            R[kept], t[kept], J[kept], residuals[kept], cost[kept] = \
                c_R[kept], c_t[kept], c_J[kept], c_residuals[kept], c_cost[kept]
        elif not active.any():
            break
    return R, t, residuals, J, cost


def refine_pose(T_camera_target: np.ndarray, points: np.ndarray, pixels: np.ndarray, K: np.ndarray,
                iterations: int = 10, tolerance_px: float = 1e-3):
    """One pose from a 4x4 start: see ``refine_poses``; returns (T, residuals (N, 2), J (2N, 6))."""
    T, residuals, J, _ = refine_poses(cv2.Rodrigues(np.ascontiguousarray(T_camera_target[:3, :3]))[0].reshape(1, 3),
                                      T_camera_target[None, :3, 3], np.asarray(points, float)[None],
                                      np.asarray(pixels, float)[None], K, iterations, tolerance_px)
    return T[0], residuals[0], J[0]


def pose_covariances(J: np.ndarray, corner_covariance: np.ndarray) -> np.ndarray:
    """Pose covariance in ROS order of least-squares poses: (M, 2N, 6) Jacobians and the
    covariance of the corners they were fitted to, (M, 2N, 2N), or (M,) variances of
    independent corner noise.

    The fit is unweighted, so its covariance is the sandwich H^-1 J^T C J H^-1 (H = J^T J),
    which is sigma^2 H^-1 for independent corner noise C = sigma^2 I. A pseudo-inverse keeps
    a degenerate view finite.
    """
    if len(J) < VECTORISED_FROM_POSES:
        # OpenCV, pose by pose: numpy's cost per call is most of the time for a few poses.
        H_inv = [_invert_6x6(cv2.mulTransposed(j, True)) for j in J]
        if corner_covariance.ndim == 1:
            return np.array([h * v for h, v in zip(H_inv, corner_covariance.tolist())])
        H_inv = np.array(H_inv)
    else:
        try:
            H_inv = np.linalg.inv(J.mT @ J)
        except np.linalg.LinAlgError:
            H_inv = np.linalg.pinv(J.mT @ J)
        if corner_covariance.ndim == 1:
            return (0.5 * corner_covariance)[:, None, None] * (H_inv + H_inv.mT)
    cov = H_inv @ (J.mT @ corner_covariance @ J) @ H_inv
    return 0.5 * (cov + cov.mT)


def _invert_6x6(H: np.ndarray) -> np.ndarray:
    """Symmetric inverse of a positive definite H, pseudo-inverse of a degenerate one."""
    ok, H_inv = cv2.invert(H, flags=cv2.DECOMP_CHOLESKY)
    return cv2.completeSymm(H_inv) if ok else cv2.invert(H, flags=cv2.DECOMP_SVD)[1]


def _ippe(points: np.ndarray, pixels: np.ndarray, K: np.ndarray, flags: int) -> list[PoseSolution]:
    """IPPE's two solutions of a planar point set (N, 3) seen at (N, 2) ideal pixels, best first."""
    _, rvecs, tvecs, errors = cv2.solvePnPGeneric(points, pixels, K, None, flags=flags)
    out = []
    for rvec, tvec, error in zip(rvecs, tvecs, errors.ravel().tolist()):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = cv2.Rodrigues(rvec)[0], tvec.ravel()
        out.append(PoseSolution(T, error))
    return sorted(out, key=lambda s: s.rms_px)


def ippe_square(pixels: np.ndarray, size_m: float, K: np.ndarray) -> list[PoseSolution]:
    """Both IPPE solutions of one square marker, best reprojection first."""
    return _ippe(square_corners(size_m), np.asarray(pixels, np.float64), K, cv2.SOLVEPNP_IPPE_SQUARE)


def ippe_planar(points: np.ndarray, pixels: np.ndarray, K: np.ndarray) -> list[PoseSolution]:
    """Both IPPE solutions of any coplanar point set (a marker of a map), best first."""
    return _ippe(np.asarray(points, np.float64), np.asarray(pixels, np.float64), K, cv2.SOLVEPNP_IPPE)


def lone_marker_poses(points, pixels, K: np.ndarray, branches: list, sigma_px: list, squares: list):
    """Poses of M lone markers from their corners (4, 3) and ideal pixels (4, 2) (sequences
    of M), IPPE's two solutions of each told apart by its target's ``branches`` with its
    corner noise ``sigma_px``: rotation vectors and translations (M vectors (3, 1), as
    ``refine_poses`` takes them), whether each is still ambiguous, and whether it is finite
    (IPPE finds no pose on degenerate corners).
    ``squares[k]``: marker k's corners are ``square_corners`` (IPPE's square solver applies)."""
    found = [f if len(f[0]) == 2 else _NO_SOLUTIONS
             for f in (cv2.solvePnPGeneric(P, X, K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE if square
                                           else cv2.SOLVEPNP_IPPE)[1:]
                       for P, X, square in zip(points, pixels, squares))]
    # Python floats from here, 14 a marker (two rvecs, two tvecs, two errors): a few numbers
    # per marker, where numpy's cost per call would dominate. The chosen pose stays OpenCV's arrays.
    values = np.concatenate([v for rvecs, tvecs, errors in found for v in (*rvecs, *tvecs, errors)]).ravel().tolist()
    rvecs, tvecs, ambiguous, finite = [], [], [], []
    for k, (b, sigma, P, (r, t, _)) in enumerate(zip(branches, sigma_px, points, found)):
        v = values[14 * k:14 * k + 14]
        ok = math.isfinite(sum(v))
        finite.append(ok)
        if ok:
            scale = len(P) / (2.0 * sigma**2)
            chosen, a = b.choose([rotvec_to_quat_xyzw(v[0:3]), rotvec_to_quat_xyzw(v[3:6])],
                                 [scale * v[12] ** 2, scale * v[13] ** 2])
        else:
            b.reset()  # nothing to follow: the branches start afresh on the next good frame
            chosen, a = 0, False
        rvecs.append(r[chosen])
        tvecs.append(t[chosen])
        ambiguous.append(a)
    return rvecs, tvecs, ambiguous, finite


# What stands for IPPE's two solutions where it finds none (degenerate corners).
_NO_SOLUTIONS = ((np.full((3, 1), np.nan),) * 2, (np.full((3, 1), np.nan),) * 2, np.full((2, 1), np.nan))


class IppeBranches:
    """Which of IPPE's two solutions of one target is the true one, from the evidence of many frames.

    The two solutions of each frame are attached to two tracks by continuity (the pairing
    with the smaller rotation jumps); each track accumulates its reprojection cost, the
    negative log-likelihood sum-of-squares / (2 sigma^2), fading over ``memory_frames``, and
    the track with the smaller sum wins. One frame's reprojection ratio is noise on a small
    frontal marker; summed over frames the true branch stands out. Where the two solutions
    nearly coincide (closer than ``merge_deg``), or where the target turned more than
    ``max_jump_deg`` since the last frame, the past tells nothing: the sums restart from zero.
    Rotations are unit quaternions of Python floats here: a handful of them per frame,
    where numpy's cost per call would be most of the time.
    """

    def __init__(self, memory_frames: float = 10.0, merge_deg: float = 4.0, decision_margin: float = 2.0,
                 smoothing: float = 0.3, max_jump_deg: float = 45.0):
        self.max_jump = math.radians(max_jump_deg)
        self.decay = 1.0 - 1.0 / max(float(memory_frames), 1.0)
        self.smoothing = float(smoothing)
        self.merge = math.radians(merge_deg)
        self.decision_margin = float(decision_margin)
        self.reset()

    def reset(self) -> None:
        self._tracks = None
        self._scores = (0.0, 0.0)

    def choose(self, pair: list, costs: list) -> tuple[int, bool]:
        """Which of the two solutions to keep (0 or 1), from their rotations as unit quaternions
        (x, y, z, w) and their costs (points * rms^2 / (2 sigma^2)), and whether the evidence
        so far leaves it ambiguous."""
        order = (0, 1)
        reset = self._tracks is None or quat_angle_rad(*pair) < self.merge
        if not reset:
            (t0, t1), (q0, q1) = self._tracks, pair
            a00, a01, a10, a11 = (quat_angle_rad(t0, q0), quat_angle_rad(t0, q1), quat_angle_rad(t1, q0),
                                  quat_angle_rad(t1, q1))
            order = (0, 1) if a00 + a11 <= a01 + a10 else (1, 0)
            # A jump no motion between two frames explains: the past says nothing about this pose.
            reset = min(max(a00, a11), max(a01, a10)) > self.max_jump
        if reset:
            self._scores = (0.0, 0.0)
            self._tracks = (pair[order[0]], pair[order[1]])
        else:
            # Smoothed on SO(3): one frame's rotation of a small marker is too noisy to pair by.
            self._tracks = (quat_slerp(self._tracks[0], pair[order[0]], self.smoothing),
                            quat_slerp(self._tracks[1], pair[order[1]], self.smoothing))
        first, second = self._scores
        self._scores = (self.decay * first + costs[order[0]], self.decay * second + costs[order[1]])
        winner = 0 if self._scores[0] <= self._scores[1] else 1
        return order[winner], abs(self._scores[0] - self._scores[1]) < self.decision_margin


class CornerNoise:
    """Corner noise (px, per coordinate): fixed, or pooled from least-squares residuals.

    Pooling is exact for independent corner noise; detectors whose corner errors are
    correlated (AprilTag's straight-edge fit on a distorted image) fool it, hence the
    fixed default for the covariance. The pooled value always weighs IPPE's two solutions.

    A prior of ``prior_dof`` degrees of freedom at ``prior_sigma_px`` keeps the first frames
    sensible; old frames fade with ``forgetting`` per degree of freedom (a memory of about
    50), so the estimate follows the marker's scale as it moves.
    """

    def __init__(self, prior_sigma_px: float = 0.2, pooled: bool = True, prior_dof: float = 8.0,
                 forgetting: float = 0.98, floor_px: float = 0.02):
        self.pooled = pooled
        self.prior_sigma_px = float(prior_sigma_px)
        self.prior_dof = float(prior_dof)
        self.forgetting = float(forgetting)
        self.floor_px = float(floor_px)
        self._sum_sq = 0.0
        self._dof = 0.0

    def update(self, sum_sq: float, values: int, parameters: int = 6) -> None:
        """Add one fit's residuals: their sum of squares and how many coordinates they are."""
        dof = values - parameters
        if dof <= 0:
            return
        keep = self.forgetting ** dof
        self._sum_sq = keep * self._sum_sq + float(sum_sq)
        self._dof = keep * self._dof + dof

    @property
    def pooled_sigma_px(self) -> float:
        variance = (self.prior_dof * self.prior_sigma_px**2 + self._sum_sq) / (self.prior_dof + self._dof)
        return max(float(np.sqrt(variance)), self.floor_px)

    @property
    def sigma_px(self) -> float:
        """What the covariance uses: the pooled estimate, or the prior when not pooling."""
        return self.pooled_sigma_px if self.pooled else self.prior_sigma_px


@dataclass
class CornerShrink:
    """The inward pull of cv2's subpixel corners on a marker's L-corners, and what is left of it.

    cornerSubPix is made for chessboard X-corners: on the corners of a black square it
    settles inside the square, by ``bias_px(side) = offset_px + inverse_px2 / side`` along the
    direction from the marker centre (0.12-0.44 px on the simulator's frames, larger for
    small markers). A bias the noise covariance cannot describe: it shrinks the square and
    moves the pose away in depth, the same way in every frame. ``correct`` moves the corners
    back out by the fitted bias; ``covariance`` adds what the fit leaves, ``sigma_px`` of a
    radial error common to the four corners (a scale error), to the independent corner noise.
    ``fit`` estimates the three numbers from detected and true corners of a calibration sequence.
    """
    offset_px: float = 0.0
    inverse_px2: float = 0.0
    sigma_px: float = 0.0

    @property
    def active(self) -> bool:
        return bool(self.offset_px or self.inverse_px2 or self.sigma_px)

    @staticmethod
    def geometry(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit directions (..., 4, 2) from the centre to each corner, and the mean side (...,) in
        px, of one marker's corners (4, 2) or of a stack of them (..., 4, 2)."""
        centred = corners - corners.mean(axis=-2, keepdims=True)
        directions = centred / np.linalg.norm(centred, axis=-1, keepdims=True)
        side_px = np.mean(np.linalg.norm(corners - np.roll(corners, 1, axis=-2), axis=-1), axis=-1)
        return directions, side_px

    def bias_px(self, side_px):
        return self.offset_px + self.inverse_px2 / np.maximum(side_px, 1.0)

    def correct(self, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Corners (..., 4, 2) moved out by the bias, and the (..., 8, 8) covariance of the radial residual."""
        directions, side_px = self.geometry(corners)
        u = directions.reshape(*directions.shape[:-2], 8)
        return (corners + np.asarray(self.bias_px(side_px))[..., None, None] * directions,
                self.sigma_px**2 * (u[..., :, None] * u[..., None, :]))

    @classmethod
    def fit(cls, detected: list, truth: list) -> 'CornerShrink':
        """From (4, 2) detected and true corners of many markers (image pixels)."""
        sides, radial = [], []
        for found, true in zip(detected, truth):
            directions, side_px = cls.geometry(np.asarray(true, float))
            # Inward is positive: the bias the correction undoes.
            radial.append(-float(np.mean(np.sum((np.asarray(found, float) - true) * directions, axis=1))))
            sides.append(float(side_px))
        A = np.column_stack([np.ones(len(sides)), 1.0 / np.asarray(sides)])
        (offset, inverse), *_ = np.linalg.lstsq(A, np.asarray(radial), rcond=None)
        left = np.asarray(radial) - A @ [offset, inverse]
        return cls(float(offset), float(inverse), float(np.sqrt(np.mean(left**2))))


@dataclass
class CornerFloor:
    """What a corner refinement's own covariance leaves out, added to every marker's corners.

    The edge fits measure their lines' noise, not the bias of the fitted edge on a blurred,
    compressed image: on the simulator's frames their covariance claims ~0.01 px where the
    corners are off by 0.03-0.06 px each, plus a radial error common to the four corners (a
    scale, i.e. depth, error) that grows as the marker gets small (0.085 px at 17 px, 0.02 px
    past 30 px). Hence ``floor_px^2 I`` plus ``(scale_px + scale_inverse_px2 / side)^2 u u^T``
    (u: the eight radial unit components, as in ``CornerShrink``).
    """
    floor_px: float = 0.0
    scale_px: float = 0.0
    scale_inverse_px2: float = 0.0

    @property
    def active(self) -> bool:
        return bool(self.floor_px or self.scale_px or self.scale_inverse_px2)

    def covariance(self, corners: np.ndarray) -> np.ndarray:
        """(..., 8, 8) for one marker's corners (4, 2) or a stack of them (..., 4, 2)."""
        directions, side_px = CornerShrink.geometry(corners)
        u = directions.reshape(*directions.shape[:-2], 8)
        scale = (self.scale_px + self.scale_inverse_px2 / np.maximum(side_px, 1.0))[..., None, None]
        return self.floor_px**2 * np.eye(8) + scale**2 * (u[..., :, None] * u[..., None, :])


def line_corner_motions(corners: np.ndarray, normals: np.ndarray, pivots: np.ndarray, directions: np.ndarray):
    """How a quad's corners (M, 4, 2), corner i where line i - 1 meets line i, move when its lines
    move: (M, 8, 4) per px of each line's offset along its unit normal (``normals`` (M, 4, 2)), and
    (M, 8, 4) per radian of its turn about a point ``pivots`` (M, 4, 2) of it, ``directions``
    (M, 4, 2) its unit direction. Corners sharing a line share its motion."""
    # Corner i moves by A^-1 (motion of each of its two lines across itself).
    A_inv = np.linalg.inv(np.stack([np.roll(normals, 1, axis=1), normals], axis=2) + 1e-12 * np.eye(2))
    m = len(corners)
    offset, turn = np.zeros((m, 4, 2, 4)), np.zeros((m, 4, 2, 4))
    for i in range(4):
        for row, j in enumerate(((i - 1) % 4, i)):
            along = np.einsum('mk,mk->m', corners[:, i] - pivots[:, j], directions[:, j])
            offset[:, i, :, j] += A_inv[:, i, :, row]
            turn[:, i, :, j] += A_inv[:, i, :, row] * along[:, None]
    return offset.reshape(m, 8, 4), turn.reshape(m, 8, 4)


def _edge_lines(ideal: np.ndarray):
    """For markers' corners (M, 4, 2), edge i running from corner i to i + 1: how the corners
    move (M, 8, 4) per px of each edge's offset (across it) and per px of its end difference
    (the line turned about its middle so that its ends move apart by 1 px)."""
    d = np.roll(ideal, -1, axis=1) - ideal
    length = np.linalg.norm(d, axis=2)
    t = d / length[..., None]
    offset, turn = line_corner_motions(ideal, np.stack([t[..., 1], -t[..., 0]], axis=-1), ideal + 0.5 * d, t)
    return offset, turn / length[:, None, :]


def grid_phase_spans(image_corners: np.ndarray) -> np.ndarray:
    """(M, 4): how many px of sub-pixel phase each edge runs through where it crosses the pixel
    grid, its length times the sine of its angle to the nearest image axis (corners in the
    image as received, where the grid is)."""
    d = np.roll(image_corners, -1, axis=1) - image_corners
    return np.minimum(np.abs(d[..., 0]), np.abs(d[..., 1]))


@dataclass
class EdgeLineNoise:
    """Corner covariance from the errors of a marker's four edge lines, fitted per camera.

    A marker's corners are where its edge lines meet, so their errors are the lines' errors:
    each line's offset across itself and its end difference (its turn times its length), px,
    independent between lines; corners sharing a line share its error. On a sampled image an
    edge's located position is off by an amount that depends on where it crosses the pixel
    grid (its sub-pixel phase; the simulator's bilinear rendering, a real camera's aliasing).
    Along an oblique edge the phase runs through many cycles and that averages out, along an
    edge within a pixel of a grid line it does not: hence the ``*_aligned_px`` parts weighted
    by 1 / (1 + s^2), s the edge's phase span (``grid_phase_spans``). On the simulator's frames
    such edges are off by 0.03-0.1 px where oblique ones are off by 0.01 px.

    Where it is set it replaces the edge fits' own covariance, which does not see that bias: on
    the simulator's point-sampled frames the fits' own covariance puts 82.5 % of a held-out
    sequence's NEES inside the 95 % bounds, this model 88.8 % (test_markers_pose.py); on
    area-integrated frames the fits' own covariance is consistent by itself. ``fit_corner_noise``
    estimates it, with the CornerFloor, from markers seen with known poses.
    """
    offset_px: float = 0.0
    offset_aligned_px: float = 0.0
    end_px: float = 0.0
    end_aligned_px: float = 0.0

    @property
    def active(self) -> bool:
        return bool(self.offset_px or self.offset_aligned_px or self.end_px or self.end_aligned_px)

    def covariance(self, ideal: np.ndarray, image_corners: np.ndarray) -> np.ndarray:
        """(M, 8, 8) for markers' ideal corners (M, 4, 2), seen at ``image_corners`` (M, 4, 2)."""
        return self._covariance(np.array(self.parameters), *_edge_lines(ideal), grid_phase_spans(image_corners))

    @property
    def parameters(self) -> tuple:
        return self.offset_px, self.offset_aligned_px, self.end_px, self.end_aligned_px

    @staticmethod
    def _covariance(parameters: np.ndarray, offset: np.ndarray, end: np.ndarray, spans: np.ndarray) -> np.ndarray:
        o, o_aligned, e, e_aligned = parameters**2
        aligned = 1.0 / (1.0 + spans**2)
        return ((offset * (o + o_aligned * aligned)[:, None, :]) @ offset.mT
                + (end * (e + e_aligned * aligned)[:, None, :]) @ end.mT)


def fit_corner_noise(image_corners: np.ndarray, true_poses: np.ndarray, points: np.ndarray, K: np.ndarray,
                     ideal: np.ndarray | None = None,
                     own_covariance: np.ndarray | None = None) -> tuple[EdgeLineNoise, 'CornerFloor']:
    """The EdgeLineNoise and CornerFloor under which the pose errors of markers seen with known
    poses (a calibration sequence with truth, views of varied distance and orientation) are
    most likely. Detected corners (M, 4, 2) in the image, their true poses (M, 4, 4), the
    markers' corners (M, 4, 3) in their frames, the pinhole K of ``ideal`` (the corners
    undistorted; default: the image corners, for an undistorted camera).

    Maximum likelihood in the six dimensions of a pose, not the eight of its corners: the two
    corner combinations no pose change produces (the quad's projective skew) say nothing about
    the covariance a pose needs, and weighing them pulls the fit off.

    With ``own_covariance`` (M, 8, 8), the refinement's own corner covariances (the edge fits'),
    only the CornerFloor on top of them is fitted and the EdgeLineNoise comes back zero."""
    from scipy.optimize import minimize
    image_corners = np.asarray(image_corners, float)
    ideal = image_corners if ideal is None else np.asarray(ideal, float)
    true_poses, points = np.asarray(true_poses, float), np.asarray(points, float)
    truth, J, _ = _project(true_poses[:, :3, :3], true_poses[:, :3, 3], points, K[[0, 1], [0, 1]], K[:2, 2])
    G = np.linalg.solve(J.mT @ J, J.mT)                      # pose error per corner error, to first order
    errors = (G @ (ideal - truth).reshape(len(ideal), 8, 1))[..., 0]
    lines = (*_edge_lines(ideal), grid_phase_spans(image_corners))
    start = np.array([0.01, 0.03, 0.03, 0.07, 0.01, 0.01, 0.5])
    free = slice(0, 7) if own_covariance is None else slice(4, 7)

    def negative_log_likelihood(free_parameters):
        parameters = np.zeros(7)
        parameters[free] = np.abs(free_parameters)
        base = EdgeLineNoise._covariance(parameters[:4], *lines) if own_covariance is None else own_covariance
        S = G @ (base + CornerFloor(*parameters[4:]).covariance(ideal)) @ G.mT
        return 0.5 * float(np.sum(np.linalg.slogdet(S)[1])
                           + np.einsum('mi,mi->', errors, np.linalg.solve(S, errors[..., None])[..., 0]))
    best = np.zeros(7)
    best[free] = np.abs(minimize(negative_log_likelihood, start[free], method='Nelder-Mead',
                                 options={'maxiter': 20000, 'xatol': 1e-7, 'fatol': 1e-7}).x)
    return EdgeLineNoise(*best[:4].tolist()), CornerFloor(*best[4:].tolist())
