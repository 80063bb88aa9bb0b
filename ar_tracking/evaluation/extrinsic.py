"""Camera pose in the motion-capture frame from views of a board carried by a tracked body.

Each view t gives pixels of board points p_k and the mocap pose M_t of the body carrying the
board. The model is  pixel = project(X @ M_t @ Y @ p_k)  with the 12 unknowns
X = T_camera_mocap (a static camera) and Y = T_body_board (where the board sits on its body).
For a camera that is itself tracked, pass M_t = T_cambody_mocap(t) @ T_mocap_body(t) and X
becomes T_camera_cambody.

Start: per-view PnP gives C_t = X M_t Y; relative motions then satisfy the hand-eye
equation Y (C_s^-1 C_t) = (M_s^-1 M_t) Y, solved for rotation by aligning rotation axes
(Park and Martin) and for translation by linear least squares; X follows by averaging.
Refinement: Levenberg-Marquardt on all corner residuals.
"""
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares

from ar_tracking.camera import CameraModel
from ar_tracking.errors import ArTrackingError
from ar_tracking.geometry import (
    invert_transform, make_transform, matrix_to_rotvec, rotation_angle_deg, rotvec_to_matrix,
)


MIN_ROTATION_DEG = 5.0
# cornerSubPix corners are good to ~0.1 px on a sharp board (0.04 px after the fit on the simulator's
# noise); blur, a few ms of mocap latency or a flexing board add up to ~1 px. A mean error several
# times that is a model that does not fit, whatever the optimiser converged to.
MAX_MEAN_CORNER_ERROR_PX = 3.0


class ExtrinsicError(ArTrackingError):
    pass


@dataclass
class BoardView:
    stamp_ns: int
    corners_px: np.ndarray      # (N, 2), in the order of board_points
    M: np.ndarray               # 4x4 T_mocap_body (or T_cambody_mocap @ T_mocap_body)


@dataclass
class ExtrinsicResult:
    T_camera_mocap: np.ndarray
    T_body_board: np.ndarray
    mean_error_before_px: float
    mean_error_after_px: float
    per_view_error_px: np.ndarray
    views: int

    def to_json(self) -> dict:
        return {'T_camera_mocap': self.T_camera_mocap.tolist(), 'T_body_board': self.T_body_board.tolist(),
                'mean_corner_error_before_px': self.mean_error_before_px,
                'mean_corner_error_after_px': self.mean_error_after_px, 'views': self.views}


def _params_to_transforms(x):
    X = make_transform(rotvec_to_matrix(x[0:3]), x[3:6])
    Y = make_transform(rotvec_to_matrix(x[6:9]), x[9:12])
    return X, Y


def _transforms_to_params(X, Y):
    return np.concatenate([matrix_to_rotvec(X[:3, :3]), X[:3, 3], matrix_to_rotvec(Y[:3, :3]), Y[:3, 3]])


def corner_errors(camera: CameraModel, board_points, views, X, Y) -> np.ndarray:
    """Mean pixel error per view for the chain X M_t Y."""
    out = []
    for v in views:
        T = X @ v.M @ Y
        uv = camera.project(board_points @ T[:3, :3].T + T[:3, 3])
        out.append(np.linalg.norm(uv - v.corners_px, axis=1).mean())
    return np.array(out)


def _board_in_camera(camera, board_points, views):
    """Per-view PnP: C_t = T_camera_board(t) = X M_t Y."""
    C = []
    for v in views:
        ok, rvec, tvec = cv2.solvePnP(board_points.astype(np.float64), v.corners_px.astype(np.float64),
                                      camera.K, camera.D, flags=cv2.SOLVEPNP_IPPE if
                                      np.ptp(board_points[:, 2]) < 1e-9 else cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            raise ExtrinsicError(f'view at {v.stamp_ns} ns: PnP failed on its {len(board_points)} corners')
        C.append(make_transform(cv2.Rodrigues(rvec)[0], tvec.ravel()))
    return C


def _require_two_axis_rotation(poses, what, if_still=''):
    """Rotation about one axis only leaves X and Y free along it (hand-eye and the fit alike), so the
    relative rotations between views must exceed MIN_ROTATION_DEG about a main axis and about another."""
    R = np.array([T[:3, :3] for T in poses])
    s, t = np.triu_indices(len(R), 1)
    relative = np.degrees([matrix_to_rotvec(R[i].T @ R[j]) for i, j in zip(s, t)])
    main_axis = np.linalg.svd(relative, full_matrices=False)[2][0]
    about_main = np.abs(relative @ main_axis).max()
    about_other = np.linalg.norm(relative - np.outer(relative @ main_axis, main_axis), axis=1).max()
    need = f'it must rotate > {MIN_ROTATION_DEG:g} degrees about two axes'
    if about_main <= MIN_ROTATION_DEG:
        raise ExtrinsicError(f'{what} does not rotate between views (at most {about_main:.1f} degrees; '
                             f'{need}){if_still}')
    if about_other <= MIN_ROTATION_DEG:
        raise ExtrinsicError(f'{what} rotates about one axis only ({about_main:.1f} degrees about it, at most '
                             f'{about_other:.1f} about any other; {need})')


def _hand_eye_start(C, views):
    axes_A, axes_B, pairs = [], [], []
    n = len(views)
    for s in range(n):
        for t in range(s + 1, n):
            A = invert_transform(C[s]) @ C[t]
            B = invert_transform(views[s].M) @ views[t].M
            if rotation_angle_deg(A[:3, :3]) > MIN_ROTATION_DEG:   # small relative rotations carry no axis
                axes_A.append(matrix_to_rotvec(A[:3, :3]))
                axes_B.append(matrix_to_rotvec(B[:3, :3]))
                pairs.append((A, B))
    # Y A = B Y  =>  axis(B) = R_Y axis(A): Kabsch on the axes.
    H = np.array(axes_A).T @ np.array(axes_B)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R_Y = Vt.T @ D @ U.T
    # Translation: R_B t_Y + t_B = R_Y t_A + t_Y  =>  (R_B - I) t_Y = R_Y t_A - t_B
    lhs = np.vstack([B[:3, :3] - np.eye(3) for _, B in pairs])
    rhs = np.concatenate([R_Y @ A[:3, 3] - B[:3, 3] for A, B in pairs])
    t_Y = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    Y_inv = invert_transform(make_transform(R_Y, t_Y))
    Xs = [C[t] @ Y_inv @ invert_transform(views[t].M) for t in range(n)]
    U, _, Vt = np.linalg.svd(sum(X[:3, :3] for X in Xs))
    R_X = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    X = make_transform(R_X, np.mean([X[:3, 3] for X in Xs], axis=0))
    return X, make_transform(R_Y, t_Y)


def calibrate_mocap_extrinsic(camera: CameraModel, board_points, views, initial=None,
                              body='the mocap body') -> ExtrinsicResult:
    """Solve X = T_camera_mocap and Y = T_body_board; ``initial`` (X, Y) replaces the closed-form start.

    ``body`` names the board's mocap body in errors. A fit whose mean corner error stays above
    MAX_MEAN_CORNER_ERROR_PX is an error: no X and Y explain the corners.
    """
    board_points = np.asarray(board_points, dtype=float).reshape(-1, 3)
    views = [v for v in views if v.corners_px is not None and len(v.corners_px) == len(board_points)]
    if len(views) < 3:
        raise ExtrinsicError(f'need at least 3 views with all {len(board_points)} board corners, got {len(views)}')
    _require_two_axis_rotation([v.M for v in views], body, if_still=f': is {body} the board\'s?')
    C = _board_in_camera(camera, board_points, views)
    _require_two_axis_rotation(C, 'the board in the images')
    X0, Y0 = initial if initial is not None else _hand_eye_start(C, views)
    before = corner_errors(camera, board_points, views, X0, Y0)

    observed = np.concatenate([v.corners_px for v in views])

    def residuals(x):
        X, Y = _params_to_transforms(x)
        uv = [camera.project(board_points @ (X @ v.M @ Y)[:3, :3].T + (X @ v.M @ Y)[:3, 3]) for v in views]
        return (np.concatenate(uv) - observed).ravel()

    solution = least_squares(residuals, _transforms_to_params(X0, Y0), method='lm', x_scale='jac')
    X, Y = _params_to_transforms(solution.x)
    after = corner_errors(camera, board_points, views, X, Y)
    if after.mean() > MAX_MEAN_CORNER_ERROR_PX:
        raise ExtrinsicError(f'the fit does not explain the corners: mean corner error {after.mean():.2f} px '
                             f'after it (> {MAX_MEAN_CORNER_ERROR_PX:g} px; the detector gives ~0.1 px); likely '
                             f'a wrong board (square side, in metres, or corner counts), the wrong mocap body for the '
                             f'board, or a board not rigid with {body}')
    return ExtrinsicResult(T_camera_mocap=X, T_body_board=Y, mean_error_before_px=float(before.mean()),
                           mean_error_after_px=float(after.mean()), per_view_error_px=after, views=len(views))
