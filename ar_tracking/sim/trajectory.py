"""C2 trajectories through timed waypoints, with analytic derivatives for the IMU.

Position: a clamped cubic spline per axis (zero velocity at the first and last waypoint,
continuous acceleration in between). Orientation: scipy's RotationSpline (continuous
angular rate and angular acceleration). Before the first and after the last waypoint the
pose is held.

Example::

    traj = Trajectory.from_waypoints([
        {'t_s': 0, 'position': [0, 0, 3], 'look_at': [0, 0, 0]},
        {'t_s': 10, 'position': [0, 0, 0.5], 'look_at': [0, 0, 0]}])
    T_world_camera = traj.pose(2.5)
"""
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, RotationSpline

from ar_tracking.errors import ArTrackingError, nearest_name
from ar_tracking.geometry.transforms import matrix_from_rpy, quat_xyzw_to_matrix


class TrajectoryError(ArTrackingError):
    """A waypoint list that cannot make a trajectory."""


# The keys ``rotation_from_spec`` reads.
ROTATION_KEYS = ('rpy_deg', 'quat_xyzw', 'look_at', 'up')
WAYPOINT_KEYS = ('t_s', 'position') + ROTATION_KEYS


def rotation_from_spec(spec: dict, position) -> np.ndarray:
    """R_world_frame from one of rpy_deg, quat_xyzw or look_at (+ up, default world z)."""
    given = [k for k in ROTATION_KEYS[:3] if k in spec]
    if len(given) > 1:
        raise TrajectoryError(f'give one orientation, not {given}')
    if not given:
        return np.eye(3)
    key = given[0]
    value = _vector(spec[key], 4 if key == 'quat_xyzw' else 3, key)
    if key == 'rpy_deg':
        return matrix_from_rpy(*np.radians(value))
    if key == 'quat_xyzw':
        try:
            return quat_xyzw_to_matrix(value)
        except ValueError as exc:
            raise TrajectoryError(f'quat_xyzw: {exc}') from exc
    return look_at(position, value, _vector(spec.get('up', [0, 0, 1]), 3, 'up'))


def look_at(position, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """R_world_camera of an optical frame (z forward, y down) at ``position`` looking at ``target``."""
    z = np.asarray(target, float) - np.asarray(position, float)
    if np.linalg.norm(z) < 1e-9:
        raise TrajectoryError(f'look_at {list(target)} coincides with the position')
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-9:
        raise TrajectoryError(f'look_at direction {z.round(3).tolist()} is parallel to up {list(up)}')
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _vector(value, n, key):
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise TrajectoryError(f'{key}: expected {n} numbers, got {value!r}') from exc
    if v.size != n or not np.all(np.isfinite(v)):
        raise TrajectoryError(f'{key}: expected {n} finite numbers, got {value!r}')
    return v


@dataclass
class Trajectory:
    times_s: np.ndarray
    _position: CubicSpline
    _rotation: RotationSpline

    @classmethod
    def from_waypoints(cls, waypoints) -> 'Trajectory':
        if not isinstance(waypoints, (list, tuple)) or len(waypoints) < 2:
            count = len(waypoints) if isinstance(waypoints, (list, tuple)) else 0
            raise TrajectoryError(f'a trajectory needs at least two waypoints, got {count}')
        times, positions, rotations = [], [], []
        for k, wp in enumerate(waypoints):
            if not isinstance(wp, dict) or 't_s' not in wp or 'position' not in wp:
                raise TrajectoryError(f'waypoint {k}: needs t_s and position')
            unknown = sorted(set(map(str, wp)) - set(WAYPOINT_KEYS))
            if unknown:
                raise TrajectoryError(f'waypoint {k}: unknown key {unknown[0]!r}; '
                                      f'{nearest_name(unknown[0], WAYPOINT_KEYS, "a waypoint takes")}')
            times.append(float(wp['t_s']))
            positions.append(_vector(wp['position'], 3, f'waypoint {k} position'))
            try:
                rotations.append(rotation_from_spec(wp, positions[-1]))
            except TrajectoryError as exc:
                raise TrajectoryError(f'waypoint {k}: {exc}') from exc
        times = np.asarray(times)
        if np.any(np.diff(times) <= 0):
            raise TrajectoryError(f'waypoint times must increase strictly, got {times.tolist()}')
        return cls.from_arrays(times, np.asarray(positions), np.asarray(rotations))

    @classmethod
    def from_arrays(cls, times_s, positions, rotation_matrices) -> 'Trajectory':
        times_s = np.asarray(times_s, float)
        return cls(times_s, CubicSpline(times_s, positions, bc_type='clamped'),
                   RotationSpline(times_s, Rotation.from_matrix(rotation_matrices)))

    @classmethod
    def static(cls, T_world_frame: np.ndarray) -> 'Trajectory':
        return cls.from_arrays([0.0, 1.0], [T_world_frame[:3, 3]] * 2, [T_world_frame[:3, :3]] * 2)

    def _clamp(self, t_s):
        t = np.clip(np.asarray(t_s, float), self.times_s[0], self.times_s[-1])
        moving = (np.asarray(t_s) >= self.times_s[0]) & (np.asarray(t_s) <= self.times_s[-1])
        return t, moving

    def poses(self, t_s) -> np.ndarray:
        """(N, 4, 4) T_world_frame at the times (seconds)."""
        t, _ = self._clamp(np.atleast_1d(t_s))
        T = np.tile(np.eye(4), (t.size, 1, 1))
        T[:, :3, :3] = self._rotation(t).as_matrix().reshape(-1, 3, 3)
        T[:, :3, 3] = self._position(t)
        return T

    def pose(self, t_s: float) -> np.ndarray:
        return self.poses([t_s])[0]

    def kinematics(self, t_s):
        """World velocity (N, 3), world acceleration (N, 3), body angular rate (N, 3) and body
        angular acceleration (N, 3), zero where the pose is held."""
        t, moving = self._clamp(np.atleast_1d(t_s))
        m = moving[:, None].astype(float)
        return (self._position(t, 1) * m, self._position(t, 2) * m,
                np.asarray(self._rotation(t, 1)).reshape(-1, 3) * m,
                np.asarray(self._rotation(t, 2)).reshape(-1, 3) * m)
