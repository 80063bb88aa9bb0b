"""Alignments: GPS (local ENU) to the camera world, and IMU to camera rotation.

GPS -> world: p_world = R p_enu + t, solved on paired positions by SVD on the centred sets
(Umeyama, the default) or, as in the course, on positions relative to the first pair.
RANSAC keeps GPS outliers out. One rotation for a whole run hides a drifting heading, so
``heading_drift`` fits the yaw per time segment: the spread of those yaws is what a
drifting IMU heading (or a mis-calibrated compass) looks like.

IMU -> camera: relative rotations of the camera and of the IMU between the same two
instants share their axis up to R_CI (axis_C = R_CI axis_I), so R_CI is the rotation
that best maps IMU rotation vectors onto camera ones. With R_CI known, the constant
R_GW follows from every pair, and R_CW = R_CI R_IG R_GW gives the camera orientation from
the IMU alone when vision is gone.
"""
from dataclasses import dataclass, field

import numpy as np

from ar_tracking.fusion import FusionInputError
from ar_tracking.geometry.transforms import invert_transform, matrix_to_rotvec, rotvec_to_matrix


def kabsch(src: np.ndarray, dst: np.ndarray, weights=None, yaw_only: bool = False) -> np.ndarray:
    """The rotation R minimising sum w |dst - R src|^2 over already centred (N, 3) sets."""
    w = np.ones(len(src)) if weights is None else np.asarray(weights, float)
    if yaw_only:
        # Only about z (both frames gravity-aligned): a closed form in the horizontal plane.
        s = np.sum(w * (src[:, 0] * dst[:, 1] - src[:, 1] * dst[:, 0]))
        c = np.sum(w * (src[:, 0] * dst[:, 0] + src[:, 1] * dst[:, 1]))
        yaw = np.arctan2(s, c)
        cy, sy = np.cos(yaw), np.sin(yaw)
        return np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    H = (src * w[:, None]).T @ dst
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    return Vt.T @ D @ U.T


@dataclass
class Alignment:
    """p_world = R p_enu + t, fitted on ``inliers`` of ``n_pairs``."""
    R: np.ndarray
    t: np.ndarray
    n_pairs: int
    inliers: np.ndarray
    rms_m: float

    @property
    def yaw_deg(self) -> float:
        return float(np.degrees(np.arctan2(self.R[1, 0], self.R[0, 0])))

    def apply(self, p_enu: np.ndarray) -> np.ndarray:
        return np.asarray(p_enu) @ self.R.T + self.t

    def to_dict(self) -> dict:
        return {'R': self.R.round(9).tolist(), 't': self.t.round(6).tolist(), 'yaw_deg': round(self.yaw_deg, 4),
                'pairs': int(self.n_pairs), 'inliers': int(np.count_nonzero(self.inliers)),
                'rms_m': round(float(self.rms_m), 4)}


def fit_rigid(src: np.ndarray, dst: np.ndarray, yaw_only=False, first_point_relative=False):
    """(R, t) with dst ~ R src + t: Umeyama on centred sets, or relative to the first pair."""
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    if first_point_relative:
        o_src, o_dst = src[0], dst[0]
    else:
        o_src, o_dst = src.mean(axis=0), dst.mean(axis=0)
    R = kabsch(src - o_src, dst - o_dst, yaw_only=yaw_only)
    return R, o_dst - R @ o_src


def align_gps(p_enu, p_world, *, yaw_only=True, first_point_relative=False, inlier_threshold_m=3.0,
              iterations=200, min_span_m=1.0, rng=None) -> Alignment:
    """Robust GPS -> world alignment: RANSAC on minimal sets, then a refit on the inliers."""
    src, dst = np.asarray(p_enu, float).reshape(-1, 3), np.asarray(p_world, float).reshape(-1, 3)
    n = len(src)
    minimal = 2 if yaw_only else 3
    if n < minimal + 1:
        raise FusionInputError(f'gps alignment: {n} pairs, need at least {minimal + 1}')
    span = np.max(np.linalg.norm(dst - dst.mean(axis=0), axis=1))
    if span < min_span_m:
        raise FusionInputError(f'gps alignment: the path spans {span:.2f} m, too little to fix a heading')
    rng = np.random.default_rng(0) if rng is None else rng
    best = np.ones(n, bool)
    best_count = -1
    for _ in range(iterations if n > minimal + 1 else 0):
        idx = rng.choice(n, minimal, replace=False)
        if np.linalg.norm(src[idx[1]] - src[idx[0]]) < inlier_threshold_m:
            continue
        R, t = fit_rigid(src[idx], dst[idx], yaw_only)
        inliers = np.linalg.norm(src @ R.T + t - dst, axis=1) < inlier_threshold_m
        if inliers.sum() > best_count:
            best, best_count = inliers, int(inliers.sum())
    if np.count_nonzero(best) < minimal + 1:
        best = np.ones(n, bool)
    R, t = fit_rigid(src[best], dst[best], yaw_only, first_point_relative and bool(best[0]))
    residual = np.linalg.norm(src[best] @ R.T + t - dst[best], axis=1)
    return Alignment(R, t, n, best, float(np.sqrt(np.mean(residual**2))))


@dataclass
class HeadingDrift:
    segment_start_s: list
    segment_yaw_deg: list
    drift_deg: float          # max - min of the segment yaws
    drift_detected: bool

    def to_dict(self) -> dict:
        return {'segment_start_s': [round(float(x), 3) for x in self.segment_start_s],
                'segment_yaw_deg': [round(float(x), 3) for x in self.segment_yaw_deg],
                'drift_deg': round(self.drift_deg, 3), 'drift_detected': bool(self.drift_detected)}


def heading_drift(stamps_s, p_enu, p_world, segment_s=60.0, min_span_m=10.0, threshold_deg=5.0) -> HeadingDrift:
    """Yaw of the GPS -> world alignment fitted per time segment (segments spanning < min_span_m are skipped)."""
    if not (np.isfinite(segment_s) and segment_s > 0 and np.isfinite(threshold_deg)):
        # A segment of no length never advances through the run.
        raise FusionInputError(f'heading drift: segment_s {segment_s} must be positive and threshold_deg '
                               f'{threshold_deg} finite')
    stamps_s = np.asarray(stamps_s, float)
    src, dst = np.asarray(p_enu, float), np.asarray(p_world, float)
    starts, yaws = [], []
    t0 = stamps_s[0]
    while t0 < stamps_s[-1]:
        sel = (stamps_s >= t0) & (stamps_s < t0 + segment_s)
        if np.count_nonzero(sel) >= 3 and np.max(np.ptp(dst[sel][:, :2], axis=0)) >= min_span_m:
            R, _ = fit_rigid(src[sel], dst[sel], yaw_only=True)
            starts.append(float(t0 - stamps_s[0]))
            yaws.append(float(np.degrees(np.arctan2(R[1, 0], R[0, 0]))))
        t0 += segment_s
    if not yaws:
        return HeadingDrift([], [], 0.0, False)
    # Unwrap so that a heading near +-180 deg does not look like a 360 deg drift.
    yaws = list(np.degrees(np.unwrap(np.radians(yaws))))
    drift = float(max(yaws) - min(yaws))
    return HeadingDrift(starts, yaws, drift, drift > threshold_deg)


@dataclass
class OnlineGpsAlignment:
    """Pairs (p_enu, p_world) collected while vision tracks; refitted as they accumulate.

    The RANSAC threshold and the path span needed before a first fit scale with the GPS
    sigma: a heading from a path shorter than ~20 sigma is noise, and is not used. Each refit
    also checks the segment-wise yaw (``drift``), so a drifting heading shows online too.
    """
    yaw_only: bool = True
    min_pairs: int = 10
    refit_every: int = 10
    max_pairs: int = 2000
    first_point_relative: bool = False
    span_per_sigma: float = 20.0
    inlier_sigmas: float = 5.0
    pairs_enu: list = field(default_factory=list)
    pairs_world: list = field(default_factory=list)
    stamps_s: list = field(default_factory=list)
    alignment: Alignment | None = None
    drift: HeadingDrift | None = None
    drift_segment_s: float = 60.0
    sigma_m: float = 0.0
    _since_fit: int = 0

    def add(self, p_enu, p_world, sigma_m: float = 0.0, stamp_s: float | None = None) -> Alignment | None:
        self.pairs_enu.append(np.asarray(p_enu, float))
        self.pairs_world.append(np.asarray(p_world, float))
        self.stamps_s.append(float(len(self.stamps_s)) if stamp_s is None else float(stamp_s))
        self.sigma_m = max(self.sigma_m, float(sigma_m))
        if len(self.pairs_enu) > self.max_pairs:
            # Thin evenly: the long baseline matters more than density.
            self.pairs_enu, self.pairs_world = self.pairs_enu[::2], self.pairs_world[::2]
            self.stamps_s = self.stamps_s[::2]
        self._since_fit += 1
        if len(self.pairs_enu) >= self.min_pairs and (self.alignment is None or self._since_fit >= self.refit_every):
            self._since_fit = 0
            try:
                self.alignment = align_gps(np.array(self.pairs_enu), np.array(self.pairs_world),
                                           yaw_only=self.yaw_only, first_point_relative=self.first_point_relative,
                                           inlier_threshold_m=max(0.1, self.inlier_sigmas * self.sigma_m),
                                           min_span_m=max(0.2, self.span_per_sigma * self.sigma_m), iterations=50)
                self.drift = heading_drift(self.stamps_s, self.pairs_enu, self.pairs_world,
                                           segment_s=self.drift_segment_s,
                                           min_span_m=max(0.2, self.span_per_sigma * self.sigma_m))
            except FusionInputError:
                pass   # not enough spread yet; keep the previous fit
        return self.alignment


@dataclass
class RotationAlignment:
    R_CI: np.ndarray       # IMU -> camera rotation
    R_GW: np.ndarray       # camera world -> IMU gravity world
    rms_deg: float         # residual of the relative-rotation axes, degrees
    n_pairs: int

    def camera_orientation(self, R_G_imu: np.ndarray) -> np.ndarray:
        """R_CW = R_CI R_IG R_GW: the world's orientation in the camera frame from the IMU alone."""
        return self.R_CI @ R_G_imu.T @ self.R_GW

    def to_dict(self) -> dict:
        return {'R_CI': self.R_CI.round(9).tolist(), 'R_GW': self.R_GW.round(9).tolist(),
                'rms_deg': round(self.rms_deg, 4), 'pairs': self.n_pairs}


def chordal_mean(rotations) -> np.ndarray:
    U, _, Vt = np.linalg.svd(np.sum(rotations, axis=0))
    return U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt


def gyro_rotations(imu_stamps_ns, gyro, gyro_bias, frame_stamps_ns) -> np.ndarray:
    """R_imu(t_0)_imu(t_k): the bias-corrected gyro integrated from the first frame stamp to each.

    Relative rotations from the raw gyro carry none of the gravity corrections a filter's
    orientation makes, which the camera does not see and which would bias R_CI.
    """
    stamps = np.asarray(imu_stamps_ns, dtype=np.int64)
    w = np.asarray(gyro, float) - np.asarray(gyro_bias, float)
    frames = np.asarray(frame_stamps_ns, dtype=np.int64)
    if frames[0] < stamps[0] or frames[-1] > stamps[-1]:
        raise FusionInputError('imu-camera alignment: camera frames outside the IMU samples')
    out = np.empty((len(frames), 3, 3))
    R = np.eye(3)
    k = int(np.searchsorted(stamps, frames[0], side='right')) - 1
    t = frames[0]
    for i, t_frame in enumerate(frames):
        while t < t_frame:
            t_next = min(stamps[k + 1] if k + 1 < len(stamps) else t_frame, t_frame)
            R = R @ rotvec_to_matrix(w[k] * (t_next - t) * 1e-9)
            t = t_next
            if k + 1 < len(stamps) and t >= stamps[k + 1]:
                k += 1
        out[i] = R
    return out


def align_imu_camera(R_world_camera, R_G_imu, step: int = 1, min_angle_deg: float = 1.0,
                     R_imu_relative=None) -> RotationAlignment:
    """R_CI and R_GW from time-paired camera poses (rotation part) and IMU orientations.

    The IMU's relative rotations come from ``R_imu_relative`` (e.g. ``gyro_rotations``: any
    consistent chain R_I0_Ik) when given, else from the orientations R_G_imu. Pairs
    (i, i + step) whose relative rotation is below ``min_angle_deg`` carry no axis and are
    skipped; the axes must span at least two directions.
    """
    R_WC = np.asarray(R_world_camera, float)
    R_GI = np.asarray(R_G_imu, float)
    chain = R_GI if R_imu_relative is None else np.asarray(R_imu_relative, float)
    if not (len(R_WC) == len(R_GI) == len(chain)):
        raise FusionInputError(f'imu-camera alignment: {len(R_WC)} camera vs {len(R_GI)} IMU rotations')
    axes_c, axes_i = [], []
    for i in range(len(R_WC) - step):
        rv_c = matrix_to_rotvec(R_WC[i].T @ R_WC[i + step])
        rv_i = matrix_to_rotvec(chain[i].T @ chain[i + step])
        if np.degrees(np.linalg.norm(rv_i)) >= min_angle_deg:
            axes_c.append(rv_c)
            axes_i.append(rv_i)
    axes_c, axes_i = np.array(axes_c).reshape(-1, 3), np.array(axes_i).reshape(-1, 3)
    if len(axes_c) < 3 or np.linalg.matrix_rank(axes_i, tol=np.radians(min_angle_deg) / 2) < 2:
        raise FusionInputError('imu-camera alignment: the motion does not rotate about two or more axes')
    R_CI = kabsch(axes_i, axes_c)
    residual = np.linalg.norm(axes_i @ R_CI.T - axes_c, axis=1)
    R_WG = chordal_mean([R_WC[k] @ R_CI @ R_GI[k].T for k in range(len(R_WC))])
    return RotationAlignment(R_CI, R_WG.T, float(np.degrees(np.sqrt(np.mean(residual**2)))), len(axes_c))


# What a pose topic gives: a target seen by the camera (T_camera_target, as the trackers publish), or the
# camera in a fixed frame (T_world_camera, as motion capture does).
POSE_CONVENTIONS = ('target-in-camera', 'camera-in-world')


def align_imu_camera_poses(imu_stamps_ns, gyro, R_G_imu, gyro_bias, pose_stamps_ns, poses, convention: str,
                           step_s: float) -> RotationAlignment:
    """``align_imu_camera`` on 4x4 poses read in ``convention``, each paired with the IMU orientation nearest in
    time and the gyro chain between; IMU arrays sorted by stamp, pose stamps within them, relative rotations
    ``step_s`` apart."""
    # The world of target-in-camera poses is the (fixed) target frame: T_target_camera.
    T_world_camera = np.array([invert_transform(T) for T in poses]) if convention == 'target-in-camera' else poses
    nearest = np.clip(np.searchsorted(imu_stamps_ns, pose_stamps_ns), 1, len(imu_stamps_ns) - 1)
    nearest -= (pose_stamps_ns - imu_stamps_ns[nearest - 1]) < (imu_stamps_ns[nearest] - pose_stamps_ns)
    chain = gyro_rotations(imu_stamps_ns, gyro, gyro_bias, pose_stamps_ns)
    pose_period_s = float(np.median(np.diff(pose_stamps_ns))) * 1e-9
    step = max(1, int(round(step_s / pose_period_s)))
    return align_imu_camera(np.asarray(T_world_camera)[:, :3, :3], np.asarray(R_G_imu)[nearest], step=step,
                            R_imu_relative=chain)


def imu_camera_from_target(T_CW: np.ndarray, T_WT: np.ndarray, T_TI: np.ndarray) -> np.ndarray:
    """T_CI when the IMU's pose on a target is known (the course's chain), as a 4x4 pose of the IMU in the camera.

    R_CI = R_CW R_WT R_TI;  T_WI = R_WT T_TI + T_WT;  T_CI = R_CW T_WI + T_CW: the composition
    T_CW T_WT T_TI, with the camera's view of the world from vision and the target's world pose.
    """
    R_CI = T_CW[:3, :3] @ T_WT[:3, :3] @ T_TI[:3, :3]
    t_WI = T_WT[:3, :3] @ T_TI[:3, 3] + T_WT[:3, 3]
    t_CI = T_CW[:3, :3] @ t_WI + T_CW[:3, 3]
    T_CI = np.eye(4)
    T_CI[:3, :3], T_CI[:3, 3] = R_CI, t_CI
    return T_CI
