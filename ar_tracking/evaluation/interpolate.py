"""Truth at the estimate's own stamps: linear position and SLERP orientation between samples.

Nearest-stamp association against 100 Hz mocap leaves up to 5 ms of motion in the error
(2.5 mm at 0.5 m/s); interpolating removes it. A stamp whose bracketing samples are more
than ``max_gap_ns`` apart (a mocap dropout) is excluded, not guessed.
"""
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ar_tracking.evaluation.trajectory import Trajectory, TrajectoryError


def interpolate_at(truth: Trajectory, stamps_ns, max_gap_ns: int):
    """(Trajectory at the usable stamps, boolean mask of the stamps it covers)."""
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    if len(truth) < 2:
        raise TrajectoryError(f'truth {truth.name!r} needs at least 2 poses to interpolate, has {len(truth)}')
    right = np.searchsorted(truth.stamps_ns, stamps_ns, side='left')
    exact = (right < len(truth)) & (truth.stamps_ns[np.minimum(right, len(truth) - 1)] == stamps_ns)
    inside = (right > 0) & (right < len(truth))
    gap = np.where(inside, truth.stamps_ns[np.minimum(right, len(truth) - 1)] - truth.stamps_ns[np.maximum(right - 1, 0)],
                   np.iinfo(np.int64).max)
    usable = exact | (inside & (gap <= max_gap_ns))
    t = stamps_ns[usable]
    if len(t) == 0:
        return Trajectory(t, np.zeros((0, 3)), np.zeros((0, 4)), name=truth.name), usable
    seconds = (truth.stamps_ns - truth.stamps_ns[0]) * 1e-9
    query = (t - truth.stamps_ns[0]) * 1e-9
    positions = np.column_stack([np.interp(query, seconds, truth.positions[:, k]) for k in range(3)])
    quats = Slerp(seconds, Rotation.from_quat(truth.quats_xyzw))(query).as_quat()
    return Trajectory(t, positions, quats, name=truth.name), usable


def relative_truth(truth_frame: Trajectory, truth_body: Trajectory, stamps_ns, max_gap_ns: int):
    """T_frame_body = T_ref_frame^-1 T_ref_body at ``stamps_ns``, e.g. an object in the camera from mocap."""
    a, mask_a = interpolate_at(truth_frame, stamps_ns, max_gap_ns)
    b, mask_b = interpolate_at(truth_body, stamps_ns, max_gap_ns)
    both = mask_a & mask_b
    keep_a = both[mask_a]
    keep_b = both[mask_b]
    Ta, Tb = a.subset(keep_a).matrices(), b.subset(keep_b).matrices()
    rel = np.linalg.inv(Ta) @ Tb
    stamps = np.asarray(stamps_ns, dtype=np.int64)[both]
    return Trajectory.from_matrices(stamps, rel, name=f'{truth_frame.name}->{truth_body.name}'), both
