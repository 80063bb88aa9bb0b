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
noise, as edge-fitted corners have).
"""
from dataclasses import dataclass

import cv2
import numpy as np

from ar_tracking.camera.model import CameraModel
from ar_tracking.geometry.transforms import make_transform, rotvec_to_matrix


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


def _batch_jacobian(rotated: np.ndarray, pc: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(M, 2N, 6) derivative of ideal pixels by (dt, dtheta); rotated = R p, pc = R p + t, (M, N, 3).

    With v the row of d(pixel)/d(pc), the rotation part is v^T (-[Rp]x) = (Rp x v)^T,
    written out: this runs once per Gauss-Newton step of every marker.
    """
    m, n = pc.shape[:2]
    inv_z = 1.0 / pc[..., 2]
    A = K[0, 0] * inv_z
    B = -A * pc[..., 0] * inv_z
    C = K[1, 1] * inv_z
    D = -C * pc[..., 1] * inv_z
    a1, a2, a3 = rotated[..., 0], rotated[..., 1], rotated[..., 2]
    zero = np.zeros_like(A)
    J = np.stack([A, zero, B, a2 * B, a3 * A - a1 * B, -a2 * A,
                  zero, C, D, a2 * D - a3 * C, -a1 * D, a1 * C], axis=-1)
    return J.reshape(m, 2 * n, 6)


def reprojection_jacobian(T_camera_target: np.ndarray, points: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(2N, 6) derivative of the ideal pixels by (dt, dtheta) about the camera axes."""
    rotated = points @ T_camera_target[:3, :3].T
    return _batch_jacobian(rotated[None], (rotated + T_camera_target[:3, 3])[None], K)[0]


def _residuals(T: np.ndarray, points: np.ndarray, pixels: np.ndarray, K: np.ndarray):
    """(rotated (M, N, 3), camera points (M, N, 3), residuals (M, N, 2)) of M poses."""
    rotated = points @ T[:, :3, :3].transpose(0, 2, 1)
    pc = rotated + T[:, None, :3, 3]
    residuals = pc[..., :2] / pc[..., 2:3] * np.array([K[0, 0], K[1, 1]]) + np.array([K[0, 2], K[1, 2]]) - pixels
    return rotated, pc, residuals


# Below this many poses OpenCV's LM (C++, ~80 us per pose) beats the vectorised Gauss-Newton
# (~240 us for one pose, ~900 us for twenty: numpy's per-call cost does not grow with M).
VECTORISED_FROM_POSES = 3


def refine_poses(T: np.ndarray, points: np.ndarray, pixels: np.ndarray, K: np.ndarray, iterations: int = 10,
                 tolerance_px: float = 1e-3):
    """Minimise the reprojection error of M poses, each from its closed-form start.

    T (M, 4, 4), points (M, N, 3), pixels (M, N, 2). Returns (T, residuals (M, N, 2),
    J (M, 2N, 6)) at the result: the covariance needs them. Few poses go one by one through
    OpenCV's LM (solvePnPRefineLM); many go through ``_gauss_newton`` all at once. A pose stops
    when its step moves its corners by less than ``tolerance_px`` (1e-3 px is under 1 % of
    its standard deviation at 0.2 px corner noise).
    """
    if len(T) >= VECTORISED_FROM_POSES:
        return _gauss_newton(np.array(T, dtype=float), points, pixels, K, iterations, tolerance_px)
    # OpenCV's EPS criterion is on the parameter step: the tolerance over the pixel scale.
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, iterations, tolerance_px / K[0, 0])
    out = np.array(T, dtype=float)
    for k in range(len(out)):
        rvec = cv2.Rodrigues(out[k, :3, :3])[0]
        tvec = out[k, :3, 3].reshape(3, 1).copy()
        rvec, tvec = cv2.solvePnPRefineLM(points[k], pixels[k], K, None, rvec, tvec, criteria=criteria)
        R = cv2.Rodrigues(rvec)[0]
        if np.all(points[k] @ R[2] + tvec[2, 0] > 0):  # a refinement behind the camera keeps the start
            out[k, :3, :3], out[k, :3, 3] = R, tvec.reshape(3)
    rotated, pc, residuals = _residuals(out, points, pixels, K)
    return out, residuals, _batch_jacobian(rotated, pc, K)


def _gauss_newton(out: np.ndarray, points: np.ndarray, pixels: np.ndarray, K: np.ndarray, iterations: int,
                  tolerance_px: float):
    """Gauss-Newton on M poses at once. The Jacobian each step needs is the one the covariance
    needs at the end. A step is kept only where it lowers the cost and keeps every point in
    front of the camera. GN converges only linearly on noisy corners: the stop is on the
    corners' motion (rms of J delta), a fixed step in m and rad cost ten iterations."""
    rotated, pc, residuals = _residuals(out, points, pixels, K)
    cost = np.einsum('mnk,mnk->m', residuals, residuals)
    J = _batch_jacobian(rotated, pc, K)
    for _ in range(iterations):
        H = J.transpose(0, 2, 1) @ J
        g = J.transpose(0, 2, 1) @ residuals.reshape(len(out), -1, 1)
        # A tiny ridge keeps a degenerate view (all points on a line) solvable.
        delta = -np.linalg.solve(H + 1e-12 * np.trace(H, axis1=1, axis2=2)[:, None, None] * np.eye(6), g)[..., 0]
        moved_px_sq = np.einsum('mi,mij,mj->m', delta, H, delta) / points.shape[1]
        moving = moved_px_sq > tolerance_px**2
        if not moving.any():
            break
        candidate = out.copy()
        for k in np.flatnonzero(moving):
            candidate[k, :3, :3] = rotvec_to_matrix(delta[k, 3:]) @ out[k, :3, :3]
            candidate[k, :3, 3] += delta[k, :3]
        c_rotated, c_pc, c_residuals = _residuals(candidate, points, pixels, K)
        c_cost = np.einsum('mnk,mnk->m', c_residuals, c_residuals)
        better = moving & (c_cost <= cost) & np.all(c_pc[..., 2] > 0, axis=1)
        if not better.any():
            break
        out[better], rotated[better], pc[better] = candidate[better], c_rotated[better], c_pc[better]
        residuals[better], cost[better] = c_residuals[better], c_cost[better]
        J[better] = _batch_jacobian(rotated[better], pc[better], K)
    return out, residuals, J


def refine_pose(T_camera_target: np.ndarray, points: np.ndarray, pixels: np.ndarray, K: np.ndarray,
                iterations: int = 10, tolerance_px: float = 1e-3):
    """One pose: see ``refine_poses``; returns (T, residuals (N, 2), J (2N, 6))."""
    T, residuals, J = refine_poses(T_camera_target[None], np.asarray(points, float)[None],
                                   np.asarray(pixels, float)[None], K, iterations, tolerance_px)
    return T[0], residuals[0], J[0]


def pose_covariances(J: np.ndarray, corner_covariance: np.ndarray) -> np.ndarray:
    """Pose covariance in ROS order of least-squares poses: (M, 2N, 6) Jacobians and the
    (M, 2N, 2N) covariance of the corners they were fitted to.

    The fit is unweighted, so its covariance is the sandwich H^-1 J^T C J H^-1 (H = J^T J),
    which is sigma^2 H^-1 for independent corner noise C = sigma^2 I. A pseudo-inverse keeps
    a degenerate view finite.
    """
    H = np.einsum('mki,mkj->mij', J, J)
    try:
        H_inv = np.linalg.inv(H)
    except np.linalg.LinAlgError:
        H_inv = np.linalg.pinv(H)
    cov = H_inv @ (J.transpose(0, 2, 1) @ corner_covariance @ J) @ H_inv
    return 0.5 * (cov + cov.transpose(0, 2, 1))


def _solutions(rvecs, tvecs, errors) -> list[PoseSolution]:
    out = [PoseSolution(make_transform(cv2.Rodrigues(r)[0], t.reshape(3)), float(e))
           for r, t, e in zip(rvecs, tvecs, np.asarray(errors).reshape(-1))]
    return sorted(out, key=lambda s: s.rms_px)


def ippe_square(pixels: np.ndarray, size_m: float, K: np.ndarray) -> list[PoseSolution]:
    """Both IPPE solutions of one square marker, best reprojection first."""
    _, rvecs, tvecs, errors = cv2.solvePnPGeneric(square_corners(size_m), np.asarray(pixels, np.float64), K, None,
                                                  flags=cv2.SOLVEPNP_IPPE_SQUARE)
    return _solutions(rvecs, tvecs, errors)


def ippe_planar(points: np.ndarray, pixels: np.ndarray, K: np.ndarray) -> list[PoseSolution]:
    """Both IPPE solutions of any coplanar point set (a marker of a map), best first."""
    _, rvecs, tvecs, errors = cv2.solvePnPGeneric(np.asarray(points, np.float64), np.asarray(pixels, np.float64), K,
                                                  None, flags=cv2.SOLVEPNP_IPPE)
    return _solutions(rvecs, tvecs, errors)


class IppeBranches:
    """Which of IPPE's two solutions of one target is the true one, from the evidence of many frames.

    The two solutions of each frame are attached to two tracks by continuity (the pairing
    with the smaller rotation jumps); each track accumulates its reprojection cost, the
    negative log-likelihood sum-of-squares / (2 sigma^2), fading over ``memory_frames``, and
    the track with the smaller sum wins. One frame's reprojection ratio is noise on a small
    frontal marker; summed over frames the true branch stands out. Where the two solutions
    nearly coincide (closer than ``merge_deg``), or where the target turned more than
    ``max_jump_deg`` since the last frame, the past tells nothing: the sums restart from zero.
    """

    def __init__(self, memory_frames: float = 10.0, merge_deg: float = 4.0, decision_margin: float = 2.0,
                 smoothing: float = 0.3, max_jump_deg: float = 45.0):
        self.max_jump_deg = float(max_jump_deg)
        self.decay = 1.0 - 1.0 / max(float(memory_frames), 1.0)
        self.smoothing = float(smoothing)
        self.merge_deg = float(merge_deg)
        self.decision_margin = float(decision_margin)
        self.reset()

    def reset(self) -> None:
        self._tracks = None
        self._scores = np.zeros(2)

    def choose(self, solutions: list[PoseSolution], sigma_px: float, points: int = 4):
        """The solution to keep, and whether the evidence so far leaves it ambiguous."""
        if len(solutions) < 2:
            self.reset()
            return solutions[0], False
        pair = solutions[:2]
        rotations = np.stack([s.T_camera_target[:3, :3] for s in pair])
        costs = np.array([points * s.rms_px**2 / (2.0 * sigma_px**2) for s in pair])
        order = (0, 1)
        reset = self._tracks is None or _angles_deg(rotations[:1], rotations[1:])[0, 0] < self.merge_deg
        if not reset:
            jumps = _angles_deg(self._tracks, rotations)  # [track, solution]
            straight, swapped = (jumps[0, 0], jumps[1, 1]), (jumps[0, 1], jumps[1, 0])
            order = (0, 1) if sum(straight) <= sum(swapped) else (1, 0)
            # A jump no motion between two frames explains: the past says nothing about this pose.
            reset = min(max(straight), max(swapped)) > self.max_jump_deg
        if reset:
            self._scores = np.zeros(2)
            self._tracks = rotations[list(order)]
        else:
            # Smoothed on SO(3): one frame's rotation of a small marker is too noisy to pair by.
            self._tracks = np.stack([track @ cv2.Rodrigues(self.smoothing * cv2.Rodrigues(track.T @ rotations[k])[0])[0]
                                     for track, k in zip(self._tracks, order)])
        self._scores = self.decay * self._scores + costs[list(order)]
        winner = int(np.argmin(self._scores))
        return pair[order[winner]], abs(self._scores[0] - self._scores[1]) < self.decision_margin


def _angles_deg(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Rotation angles between every A[i] and B[j] (from the trace: precise enough for thresholds)."""
    cos = (np.einsum('iab,jab->ij', A, B) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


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

    def update(self, residuals: np.ndarray, parameters: int = 6) -> None:
        dof = residuals.size - parameters
        if dof <= 0:
            return
        keep = self.forgetting ** dof
        self._sum_sq = keep * self._sum_sq + float(np.sum(residuals**2))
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
    def geometry(corners: np.ndarray) -> tuple[np.ndarray, float]:
        """Unit directions (4, 2) from the centre to each corner, and the mean side (px)."""
        centred = corners - corners.mean(axis=0)
        directions = centred / np.linalg.norm(centred, axis=1)[:, None]
        side_px = float(np.mean(np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1)))
        return directions, side_px

    def bias_px(self, side_px: float) -> float:
        return self.offset_px + self.inverse_px2 / max(side_px, 1.0)

    def correct(self, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Corners (4, 2) moved out by the bias, and the 8x8 covariance of the radial residual."""
        directions, side_px = self.geometry(corners)
        u = directions.reshape(-1)
        return corners + self.bias_px(side_px) * directions, self.sigma_px**2 * np.outer(u, u)

    @classmethod
    def fit(cls, detected: list, truth: list) -> 'CornerShrink':
        """From (4, 2) detected and true corners of many markers (image pixels)."""
        sides, radial = [], []
        for found, true in zip(detected, truth):
            directions, side_px = cls.geometry(np.asarray(true, float))
            # Inward is positive: the bias the correction undoes.
            radial.append(-float(np.mean(np.sum((np.asarray(found, float) - true) * directions, axis=1))))
            sides.append(side_px)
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
        """(8, 8) for one marker's corners (4, 2)."""
        directions, side_px = CornerShrink.geometry(corners)
        u = directions.reshape(-1)
        scale = self.scale_px + self.scale_inverse_px2 / max(side_px, 1.0)
        return self.floor_px**2 * np.eye(8) + scale**2 * np.outer(u, u)
