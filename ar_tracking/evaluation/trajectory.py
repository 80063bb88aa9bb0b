"""A stamped pose sequence, and the TUM and EuRoC file formats.

Batch conversions go through scipy's Rotation: evaluation handles 1e5 poses at once.
"""
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ar_tracking.errors import ArTrackingError


class TrajectoryError(ArTrackingError):
    pass


@dataclass
class Trajectory:
    """Poses T_frame_body at increasing stamps; ``scores`` is the tracker's score where it has one."""
    stamps_ns: np.ndarray
    positions: np.ndarray          # (N, 3) metres
    quats_xyzw: np.ndarray         # (N, 4)
    scores: np.ndarray | None = None
    name: str = ''

    def __post_init__(self):
        self.stamps_ns = np.asarray(self.stamps_ns, dtype=np.int64).reshape(-1)
        self.positions = np.asarray(self.positions, dtype=float).reshape(-1, 3)
        self.quats_xyzw = np.asarray(self.quats_xyzw, dtype=float).reshape(-1, 4)
        n = len(self.stamps_ns)
        if len(self.positions) != n or len(self.quats_xyzw) != n:
            raise TrajectoryError(f'trajectory {self.name!r}: {n} stamps but {len(self.positions)} positions '
                                  f'and {len(self.quats_xyzw)} orientations')
        finite = np.isfinite(self.positions).all(axis=1) & np.isfinite(self.quats_xyzw).all(axis=1)
        finite &= np.linalg.norm(self.quats_xyzw, axis=1) > 1e-9
        self.excluded_nonfinite = int(n - finite.sum())
        keep = finite
        if self.scores is not None:
            self.scores = np.asarray(self.scores, dtype=float).reshape(-1)[keep]
        self.stamps_ns, self.positions = self.stamps_ns[keep], self.positions[keep]
        self.quats_xyzw = self.quats_xyzw[keep] / np.linalg.norm(self.quats_xyzw[keep], axis=1, keepdims=True)
        order = np.argsort(self.stamps_ns, kind='stable')
        if np.any(order != np.arange(len(order))):
            self.stamps_ns, self.positions, self.quats_xyzw = (
                self.stamps_ns[order], self.positions[order], self.quats_xyzw[order])
            if self.scores is not None:
                self.scores = self.scores[order]

    def __len__(self) -> int:
        return len(self.stamps_ns)

    @property
    def stamps_s(self) -> np.ndarray:
        return self.stamps_ns * 1e-9

    def rotations(self) -> np.ndarray:
        if len(self) == 0:
            return np.zeros((0, 3, 3))
        return Rotation.from_quat(self.quats_xyzw).as_matrix()

    def matrices(self) -> np.ndarray:
        T = np.tile(np.eye(4), (len(self), 1, 1))
        T[:, :3, :3] = self.rotations()
        T[:, :3, 3] = self.positions
        return T

    def subset(self, index) -> 'Trajectory':
        return Trajectory(self.stamps_ns[index], self.positions[index], self.quats_xyzw[index],
                          None if self.scores is None else self.scores[index], self.name)

    @classmethod
    def from_matrices(cls, stamps_ns, matrices, scores=None, name='') -> 'Trajectory':
        matrices = np.asarray(matrices, dtype=float).reshape(-1, 4, 4)
        quats = Rotation.from_matrix(matrices[:, :3, :3]).as_quat() if len(matrices) else np.zeros((0, 4))
        return cls(stamps_ns, matrices[:, :3, 3], quats, scores, name)


def _load_rows(path: Path, delimiter, min_cols: int) -> np.ndarray:
    try:
        rows = np.loadtxt(path, comments='#', delimiter=delimiter, ndmin=2)
    except ValueError:
        raise TrajectoryError(f'{path}: not a numeric table with the same number of columns on every row') from None
    if rows.size == 0:
        raise TrajectoryError(f'{path}: holds no poses')
    if rows.shape[1] < min_cols:
        raise TrajectoryError(f'{path}: {rows.shape[1]} columns, the format needs at least {min_cols}')
    return rows


def _with_poses(trajectory: Trajectory, path: Path) -> Trajectory:
    if len(trajectory) == 0:
        raise TrajectoryError(f'{path}: all {trajectory.excluded_nonfinite} rows dropped as non-finite '
                              f'(NaN or Inf, or a zero quaternion): no pose is left')
    return trajectory


def read_tum(path) -> Trajectory:
    """TUM: ``t x y z qx qy qz qw`` per line, t in seconds; an optional 9th column is taken as the score."""
    path = Path(path)
    rows = _load_rows(path, None, 8)
    # Trajectory drops (and counts) the rows whose pose is not finite; one whose stamp is not is one of them.
    bad_stamp = ~np.isfinite(rows[:, 0])
    rows[bad_stamp] = np.nan
    stamps_ns = np.round(np.where(bad_stamp, 0.0, rows[:, 0]) * 1e9).astype(np.int64)
    scores = rows[:, 8] if rows.shape[1] > 8 else None
    return _with_poses(Trajectory(stamps_ns, rows[:, 1:4], rows[:, 4:8], scores, path.stem), path)


def write_tum(trajectory: Trajectory, path) -> None:
    cols = [trajectory.stamps_ns * 1e-9, trajectory.positions, trajectory.quats_xyzw]
    if trajectory.scores is not None:
        cols.append(trajectory.scores)
    np.savetxt(path, np.column_stack(cols), fmt='%.9f', header='t x y z qx qy qz qw' +
               (' score' if trajectory.scores is not None else ''))


def read_euroc(path) -> Trajectory:
    """EuRoC ground truth CSV: ``#timestamp[ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z, ...``.

    The stamp column is parsed as an integer: 1.4e18 ns does not survive a float64.
    """
    path = Path(path)
    rows = _load_rows(path, ',', 8)
    stamps_ns = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if line and not line.startswith('#'):
            text = line.split(',')[0].strip()
            try:
                stamps_ns.append(int(text))
            except ValueError:
                # _load_rows read it as a number: a non-finite one drops its row, as read_tum does.
                if np.isfinite(float(text)):
                    raise TrajectoryError(f'{path}: stamp {text!r} is not an integer number of nanoseconds') from None
                rows[len(stamps_ns)] = np.nan
                stamps_ns.append(0)
    quats_xyzw = rows[:, [5, 6, 7, 4]]
    return _with_poses(Trajectory(np.array(stamps_ns, dtype=np.int64), rows[:, 1:4], quats_xyzw, None, path.stem),
                       path)
