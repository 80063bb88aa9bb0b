"""Association, alignment and error statistics, with the conventions evo uses.

evo (GPL) is the reference users know, so its choices are kept: the shorter trajectory is
matched to the nearest stamp of the longer one within ``max_dt`` (10 ms default), Umeyama
aligns the estimate onto the truth, ATE is the translation error after alignment, and the
standard deviation is the population one.
"""
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ar_tracking.evaluation.interpolate import interpolate_at
from ar_tracking.evaluation.trajectory import Trajectory, TrajectoryError

DEFAULT_MAX_DT_NS = 10_000_000
# Second over first singular value of the centred positions' covariance under which the positions lie on
# one line as far as an alignment can tell: sqrt(1e-3) ~ 3%, an RMS distance off the line of 3% of the RMS
# spread along it (9 mm off a straight 1 m pass), which is the size of a tracker's own error there. The
# rotation about the line is then fitted to that error (a straight-in approach: 140 deg median rotation
# error).
COLLINEAR_RATIO = 1e-3


@dataclass
class Association:
    estimate: Trajectory
    truth: Trajectory
    excluded: int          # estimate poses with no truth within max_dt


def associate(estimate: Trajectory, truth: Trajectory, max_dt_ns: int = DEFAULT_MAX_DT_NS,
              offset_ns: int = 0) -> Association:
    """Pair poses by stamp; ``offset_ns`` is added to the estimate's stamps first."""
    if len(estimate) == 0 or len(truth) == 0:
        raise TrajectoryError('nothing to associate: '
                              f'{len(estimate)} estimate poses and {len(truth)} truth poses')
    est_stamps = estimate.stamps_ns + int(offset_ns)
    est_shorter = len(est_stamps) <= len(truth.stamps_ns)
    short, long_ = (est_stamps, truth.stamps_ns) if est_shorter else (truth.stamps_ns, est_stamps)
    pos = np.clip(np.searchsorted(long_, short), 1, len(long_) - 1) if len(long_) > 1 else np.zeros(len(short), int)
    if len(long_) > 1:
        left_closer = np.abs(short - long_[pos - 1]) <= np.abs(long_[pos] - short)
        nearest = np.where(left_closer, pos - 1, pos)
    else:
        nearest = pos
    ok = np.abs(long_[nearest] - short) <= max_dt_ns
    short_idx, long_idx = np.flatnonzero(ok), nearest[ok]
    est_idx, truth_idx = (short_idx, long_idx) if est_shorter else (long_idx, short_idx)
    if len(est_idx) == 0:
        span = lambda s: f'{s[0] * 1e-9:.3f}..{s[-1] * 1e-9:.3f} s'  # noqa: E731
        raise TrajectoryError(f'no stamps overlap within {max_dt_ns * 1e-6:g} ms: estimate spans '
                              f'{span(est_stamps)}, truth spans {span(truth.stamps_ns)}')
    return Association(estimate.subset(est_idx), truth.subset(truth_idx), len(estimate) - len(est_idx))


def umeyama(source: np.ndarray, target: np.ndarray, with_scale: bool):
    """R, t, s minimising sum |target - (s R source + t)|^2 (Umeyama 1991), source/target (N, 3)."""
    source, target = np.asarray(source, float), np.asarray(target, float)
    if len(source) < 3:
        raise TrajectoryError(f'alignment needs at least 3 pose pairs, got {len(source)}')
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    xs, xt = source - mu_s, target - mu_t
    sigma_s = (xs ** 2).sum() / len(source)
    cov = xt.T @ xs / len(source)
    U, d, Vt = np.linalg.svd(cov)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    s = float(np.trace(np.diag(d) @ S) / sigma_s) if with_scale else 1.0
    t = mu_t - s * R @ mu_s
    return R, t, s


def collinear(positions: np.ndarray) -> bool:
    """Whether (N, 3) positions lie near one straight line (or one point), COLLINEAR_RATIO."""
    centred = positions - positions.mean(axis=0)
    singular = np.linalg.svd(centred.T @ centred / len(centred), compute_uv=False)
    return bool(singular[1] <= COLLINEAR_RATIO * singular[0])


def statistics(errors: np.ndarray) -> dict:
    errors = np.asarray(errors, dtype=float)
    return {'rmse': float(np.sqrt(np.mean(errors ** 2))), 'mean': float(np.mean(errors)),
            'median': float(np.median(errors)), 'std': float(np.std(errors)),
            'min': float(np.min(errors)), 'max': float(np.max(errors)), 'pairs': int(len(errors))}


@dataclass
class Evaluation:
    ate: dict
    rpe: dict
    rotation_deg: dict
    alignment: dict
    alignment_degenerate: bool         # an SE(3)/Sim(3) alignment of positions on one line: see collinear
    excluded: int
    stamps_s: np.ndarray
    translation_error: np.ndarray      # (N, 3) estimate - truth after alignment, metres
    rpy_error_deg: np.ndarray          # (N, 3) roll/pitch/yaw of R_truth^T R_estimate
    scores: np.ndarray | None

    def to_json(self) -> dict:
        return {'ate': self.ate, 'rpe': self.rpe, 'rotation_deg': self.rotation_deg,
                'alignment': self.alignment, 'alignment_degenerate': self.alignment_degenerate,
                'excluded_unmatched': self.excluded}


def _invert_all(T: np.ndarray) -> np.ndarray:
    Ti = np.tile(np.eye(4), (len(T), 1, 1))
    Rt = np.transpose(T[:, :3, :3], (0, 2, 1))
    Ti[:, :3, :3] = Rt
    Ti[:, :3, 3] = -np.einsum('nij,nj->ni', Rt, T[:, :3, 3])
    return Ti


def rotation_angles_deg(R: np.ndarray) -> np.ndarray:
    """Angles of (N, 3, 3) rotations, by atan2 (exact near zero, unlike arccos of the trace)."""
    c = (np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0
    v = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    return np.degrees(np.arctan2(0.5 * np.linalg.norm(v, axis=1), c))


def rpe_axis(truth_T: np.ndarray, stamps_ns: np.ndarray, unit: str) -> np.ndarray:
    """Where each pose lies in an RPE ``delta``'s ``unit``: 'frames' (its index), 's' (its stamp) or 'm'
    (the distance travelled along the truth to it)."""
    if unit == 'frames':
        return np.arange(len(truth_T), dtype=float)
    if unit == 's':
        return stamps_ns * 1e-9
    if unit == 'm':
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(truth_T[:, :3, 3], axis=0), axis=1))])
    raise TrajectoryError(f"RPE delta unit {unit!r} is not one of 'frames', 's', 'm'")


def relative_pose_errors(est_T: np.ndarray, truth_T: np.ndarray, stamps_ns: np.ndarray,
                         delta: float, unit: str) -> np.ndarray:
    """Translation part of (T_truth_i^-1 T_truth_j)^-1 (T_est_i^-1 T_est_j) for pairs ``delta`` apart
    (``unit``: see rpe_axis)."""
    n = len(est_T)
    if unit == 'frames':
        step = max(int(delta), 1)
        i = np.arange(max(n - step, 0))
        j = i + step
    else:
        axis = rpe_axis(truth_T, stamps_ns, unit)
        j_all = np.searchsorted(axis, axis + delta)
        i = np.flatnonzero(j_all < n)
        j = j_all[i]
    rel_truth = _invert_all(truth_T[i]) @ truth_T[j]
    rel_est = _invert_all(est_T[i]) @ est_T[j]
    return np.linalg.norm((_invert_all(rel_truth) @ rel_est)[:, :3, 3], axis=1)


def evaluate(estimate: Trajectory, truth: Trajectory, *, align: str = 'se3',
             max_dt_ns: int = DEFAULT_MAX_DT_NS, rpe_delta: float = 1.0, rpe_unit: str = 'frames',
             min_score: float | None = None, interpolate: bool = False) -> Evaluation:
    """ATE/RPE of ``estimate`` against ``truth``; ``align`` is 'none', 'se3' or 'sim3'.

    ``interpolate``: truth is interpolated at the estimate's stamps (where its samples are at
    most ``max_dt_ns`` apart) instead of paired with its nearest stamp, as evo does.
    """
    if align not in ('none', 'se3', 'sim3'):
        raise TrajectoryError(f"alignment {align!r} is not one of 'none', 'se3', 'sim3'")
    if interpolate:
        ref, covered = interpolate_at(truth, estimate.stamps_ns, max_dt_ns)
        if not covered.any():
            raise TrajectoryError(f'no estimate stamp lies inside the truth with samples at most '
                                  f'{max_dt_ns * 1e-6:g} ms apart')
        pairs = Association(estimate.subset(covered), ref, int((~covered).sum()))
    else:
        pairs = associate(estimate, truth, max_dt_ns)
    est, ref = pairs.estimate, pairs.truth
    if min_score is not None:
        if est.scores is None:
            raise TrajectoryError('score filtering asked for, but the estimate has no scores')
        keep = est.scores >= min_score
        est, ref = est.subset(keep), ref.subset(keep)
        if len(est) == 0:
            raise TrajectoryError(f'no pose has a score >= {min_score}')
    if align == 'none':
        R, t, s = np.eye(3), np.zeros(3), 1.0
    else:
        R, t, s = umeyama(est.positions, ref.positions, with_scale=(align == 'sim3'))
    degenerate = align != 'none' and (collinear(est.positions) or collinear(ref.positions))
    est_T = est.matrices()
    aligned = est_T.copy()
    aligned[:, :3, :3] = R @ est_T[:, :3, :3]
    aligned[:, :3, 3] = s * est.positions @ R.T + t
    truth_T = ref.matrices()
    translation_error = aligned[:, :3, 3] - ref.positions
    rel_R = np.einsum('nji,njk->nik', truth_T[:, :3, :3], aligned[:, :3, :3])
    angles = rotation_angles_deg(rel_R)
    rpy = np.degrees(Rotation.from_matrix(rel_R).as_euler('xyz'))   # extrinsic xyz = REP 103 roll, pitch, yaw
    rpe_errors = relative_pose_errors(aligned, truth_T, ref.stamps_ns, rpe_delta, rpe_unit)
    rpe = statistics(rpe_errors) if len(rpe_errors) else {'pairs': 0}
    axis = rpe_axis(truth_T, ref.stamps_ns, rpe_unit)
    # The poses' extent in the delta's unit: what a delta that finds no pair is to be compared with.
    rpe.update({'delta': rpe_delta, 'unit': rpe_unit, 'span': float(axis[-1] - axis[0])})
    return Evaluation(
        ate=statistics(np.linalg.norm(translation_error, axis=1)), rpe=rpe, rotation_deg=statistics(angles),
        alignment={'rotation': R.tolist(), 'translation': t.tolist(), 'scale': s, 'mode': align},
        alignment_degenerate=degenerate,
        excluded=pairs.excluded, stamps_s=ref.stamps_s, translation_error=translation_error,
        rpy_error_deg=rpy, scores=est.scores)
