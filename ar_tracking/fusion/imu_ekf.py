"""The imu_ekf core: orientation EKF with gyro-bias states and a linear KF for position/velocity.

Orientation is an error-state EKF on R_world_imu (body-frame small-angle error), with the
gyro bias as three more states. The accelerometer corrects roll and pitch as a gravity
measurement, but only while the specific force is close to g (a moving camera's
acceleration would otherwise tilt the estimate). A magnetometer, when given, corrects yaw
only. Position and velocity follow from world-frame accelerations in a separate linear KF,
and vision poses (when a tracker sees its target) bound the drift of both.
World is ENU with z up (REP 103), so a resting accelerometer reads +g on its up axis.
"""
from dataclasses import dataclass

import numpy as np

from ar_tracking.fusion import FusionInputError
from ar_tracking.fusion.checks import checked_covariance, finite_vector, rotation_matrix
from ar_tracking.fusion.fastmath import inv_spd, norm3
from ar_tracking.geometry import rotvec_to_matrix, skew
from ar_tracking.geometry.transforms import matrix_to_quat_xyzw, matrix_to_rotvec, rotvec_to_matrix

GRAVITY_MPS2 = 9.80665
I3 = np.eye(3)


@dataclass
class ImuEkfConfig:
    rate_hz: float = 200.0                  # configured IMU rate; other rates are handled but counted
    gyro_noise: float = 0.003               # rad/s/sqrt(Hz), gyro white noise density
    gyro_bias_walk: float = 3e-5            # rad/s^2/sqrt(Hz), gyro bias random walk
    accel_noise: float = 0.05               # m/s^2/sqrt(Hz), drives the position/velocity KF
    accel_gravity_sigma_mps2: float = 0.5   # accelerometer as a gravity measurement
    accel_gate_mps2: float = 0.8            # skip the gravity correction when | |f| - g | exceeds this
    mag_sigma_rad: float = 0.05
    declination_rad: float = 0.0            # magnetic north measured from true north, towards east positive
    initial_bias_sigma: float = 0.01        # rad/s
    max_gap_s: float = 0.5                  # a longer silence, or a jump back, re-initialises from the next samples
    gravity_mps2: float = GRAVITY_MPS2

    def validate(self):
        for name in ('rate_hz', 'gyro_noise', 'gyro_bias_walk', 'accel_noise', 'accel_gravity_sigma_mps2',
                     'accel_gate_mps2', 'mag_sigma_rad', 'initial_bias_sigma', 'max_gap_s', 'gravity_mps2'):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise FusionInputError(f'imu_ekf config: {name} must be > 0, got {value}')
        return self


def kalman_update(P: np.ndarray, y: np.ndarray, H: np.ndarray, R_meas: np.ndarray):
    """(dx, P_new, mahalanobis^2) of one linear update, P_new symmetrised."""
    PHt = P @ H.T
    S_inv = inv_spd(H @ PHt + R_meas)
    K = PHt @ S_inv
    P_new = P - K @ PHt.T
    return K @ y, 0.5 * (P_new + P_new.T), float(y @ S_inv @ y)


# Flat indices of the diagonals of the two 3x3 blocks of a 6x6 matrix.
DIAG_A = np.array([0, 7, 14])
DIAG_B = np.array([21, 28, 35])


def gravity_orientation(accel) -> np.ndarray:
    """R_world_imu with roll and pitch from a resting accelerometer (which reads +g up) and yaw 0."""
    up = np.asarray(accel, dtype=float) / np.linalg.norm(accel)
    axis = np.cross(up, [0.0, 0.0, 1.0])
    s = np.linalg.norm(axis)
    if s < 1e-9:
        return I3.copy() if up[2] > 0 else rotvec_to_matrix([np.pi, 0.0, 0.0])
    return rotvec_to_matrix(axis / s * np.arctan2(s, up[2]))


class OrientationEkf:
    """R_world_imu and gyro bias; P is 6x6 over (body-frame angle error, bias error)."""

    def __init__(self, config: ImuEkfConfig):
        self.config = config
        self.R = np.eye(3)
        self.bias = np.zeros(3)
        self.P = np.zeros((6, 6))
        self.initialized = False
        self._steps = 0
        self._F = np.eye(6)

    def initialize(self, accel, mag=None, yaw_sigma_rad: float = np.pi):
        """Roll and pitch from gravity, yaw from the magnetometer (else 0, with a wide sigma)."""
        self.R = gravity_orientation(accel)
        self.bias = np.zeros(3)
        self.P = np.diag([0.05**2, 0.05**2, yaw_sigma_rad**2] + [self.config.initial_bias_sigma**2] * 3)
        self.initialized = True
        if mag is not None:
            psi = self._heading_error(mag)
            if psi is not None:
                self.R = rotvec_to_matrix([0.0, 0.0, self.config.declination_rad - psi]) @ self.R

    def predict(self, gyro: np.ndarray, dt: float):
        c = self.config
        dR = rotvec_to_matrix((gyro - self.bias) * dt)
        self.R = self.R @ dR
        self._steps += 1
        if self._steps % 1000 == 0:
            # Products of exact rotations still drift from orthonormal in floating point.
            u, _, vt = np.linalg.svd(self.R)
            self.R = u @ vt
        F = self._F
        F[:3, :3] = dR.T
        F[:3, 3:] = I3 * -dt
        P = F @ self.P @ F.T
        P.flat[DIAG_A] += c.gyro_noise**2 * dt
        P.flat[DIAG_B] += c.gyro_bias_walk**2 * dt
        self.P = P

    def _apply(self, y, H, R_meas):
        dx, self.P, d2 = kalman_update(self.P, y, H, R_meas)
        self.R = self.R @ rotvec_to_matrix(dx[:3])
        self.bias = self.bias + dx[3:]
        return d2

    def update_gravity(self, accel: np.ndarray) -> bool:
        """Gravity correction; False when gated out because the body is accelerating."""
        c = self.config
        if abs(norm3(accel) - c.gravity_mps2) > c.accel_gate_mps2:
            return False
        h = self.R[2, :] * c.gravity_mps2          # R^T (0, 0, g)
        H = np.zeros((3, 6))
        H[:, :3] = skew(h)
        self._apply(accel - h, H, c.accel_gravity_sigma_mps2**2 * I3)
        return True

    def _heading_error(self, mag):
        m_world = self.R @ np.asarray(mag, dtype=float)
        if np.hypot(m_world[0], m_world[1]) < 1e-9:
            return None
        return float(np.arctan2(-m_world[0], m_world[1]))

    def update_mag_yaw(self, mag: np.ndarray) -> bool:
        psi = self._heading_error(mag)
        if psi is None:
            return False
        y = np.array([np.angle(np.exp(1j * (self.config.declination_rad - psi)))])
        H = np.zeros((1, 6))
        H[0, :3] = self.R[2, :]
        self._apply(y, H, np.array([[self.config.mag_sigma_rad**2]]))
        return True

    def update_orientation(self, R_world_imu: np.ndarray, cov_world: np.ndarray):
        """A measured orientation with its 3x3 covariance about the world axes."""
        y = matrix_to_rotvec(self.R.T @ R_world_imu)
        H = np.zeros((3, 6))
        H[:, :3] = I3
        return self._apply(y, H, self.R.T @ cov_world @ self.R)

    def orientation_covariance_world(self) -> np.ndarray:
        return self.R @ self.P[:3, :3] @ self.R.T


class PositionKf:
    """Position and velocity in the world from world-frame accelerations (a linear KF)."""

    def __init__(self, accel_noise: float):
        self.accel_noise = accel_noise
        self.x = np.zeros(6)
        self.P = np.diag([1e6] * 3 + [1.0] * 3)
        self._dt = None

    def _model(self, dt: float):
        """F and Q for this dt, cached: at a fixed IMU rate they never change."""
        if dt != self._dt:
            F = np.eye(6)
            F[:3, 3:] = I3 * dt
            q = self.accel_noise**2
            Q = np.zeros((6, 6))
            Q[:3, :3] = I3 * q * dt**3 / 3
            Q[:3, 3:] = Q[3:, :3] = I3 * q * dt**2 / 2
            Q[3:, 3:] = I3 * q * dt
            self._dt, self._F, self._Q = dt, F, Q
        return self._F, self._Q

    def predict(self, accel_world: np.ndarray, dt: float):
        F, Q = self._model(dt)
        x = self.x
        self.x = F @ x
        self.x[:3] += 0.5 * accel_world * dt * dt
        self.x[3:] += accel_world * dt
        self.P = F @ self.P @ F.T + Q

    def update_position(self, p_world: np.ndarray, cov: np.ndarray) -> float:
        H = np.zeros((3, 6))
        H[:, :3] = I3
        dx, self.P, d2 = kalman_update(self.P, p_world - self.x[:3], H, cov)
        self.x = self.x + dx
        return d2


@dataclass
class ImuEkfOutput:
    stamp_ns: int
    orientation_xyzw: np.ndarray
    orientation_covariance: np.ndarray   # 3x3, world axes
    angular_velocity: np.ndarray         # bias-corrected, body frame
    linear_acceleration: np.ndarray      # specific force as measured, body frame
    position: np.ndarray
    velocity: np.ndarray
    position_covariance: np.ndarray      # 6x6 (position, velocity)
    gyro_bias: np.ndarray


class ImuEkf:
    """What the imu_ekf node runs: feed IMU (and optionally magnetometer/vision) samples in stamp order.

    Raises FusionInputError for samples it refuses (non-finite, stamps not increasing);
    the node counts and drops those. ``counts`` says what was applied or skipped.
    """

    def __init__(self, config: ImuEkfConfig | None = None):
        self.config = (config or ImuEkfConfig()).validate()
        self.orientation = OrientationEkf(self.config)
        self.position = PositionKf(self.config.accel_noise)
        self.stamp_ns = None
        self._pending_mag = None
        self._dt_mean = None
        self.counts = {'imu': 0, 'gravity_corrections': 0, 'gravity_gated': 0, 'mag': 0, 'vision': 0,
                       'reinitialized': 0, 'rate_mismatch': 0}

    @property
    def measured_rate_hz(self) -> float | None:
        return None if not self._dt_mean else 1.0 / self._dt_mean

    def add_imu(self, stamp_ns: int, gyro, accel) -> ImuEkfOutput:
        gyro = finite_vector('imu angular_velocity', gyro, 3)
        accel = finite_vector('imu linear_acceleration', accel, 3)
        if norm3(accel) < 1e-6:
            raise FusionInputError('imu linear_acceleration: zero vector (no gravity: not a raw IMU?)')
        c = self.config
        dt = None if self.stamp_ns is None else (stamp_ns - self.stamp_ns) * 1e-9
        if dt is not None and -c.max_gap_s <= dt <= 0:
            # A sample out of order: the filter does not go back.
            kind = 'duplicated' if dt == 0 else 'going backwards'
            raise FusionInputError(f'imu stamp {kind}: {stamp_ns} after {self.stamp_ns}')
        # A silence longer than max_gap_s re-initialises; so does time going back further than that, a bag played
        # again or looped (every sample after it was refused as going backwards, for good).
        if dt is None or abs(dt) > c.max_gap_s or not self.orientation.initialized:
            if dt is not None:
                self.counts['reinitialized'] += 1
            self.orientation.initialize(accel, self._pending_mag)
            self.position = PositionKf(c.accel_noise)
        else:
            self._track_rate(dt)
            self.orientation.predict(gyro, dt)
            accel_world = self.orientation.R @ accel - np.array([0.0, 0.0, c.gravity_mps2])
            self.position.predict(accel_world, dt)
            if self.orientation.update_gravity(accel):
                self.counts['gravity_corrections'] += 1
            else:
                self.counts['gravity_gated'] += 1
        self.stamp_ns = stamp_ns
        self.counts['imu'] += 1
        self._last = (gyro, accel)
        return self.output()

    def _track_rate(self, dt: float):
        self._dt_mean = dt if self._dt_mean is None else 0.98 * self._dt_mean + 0.02 * dt
        if self.counts['imu'] > 50 and abs(self._dt_mean * self.config.rate_hz - 1.0) > 0.3:
            # Handled (the filter integrates the real dt) but worth a diagnostics warning.
            self.counts['rate_mismatch'] += 1

    def add_mag(self, stamp_ns: int, mag):
        mag = finite_vector('magnetic_field', mag, 3)
        if np.linalg.norm(mag) == 0:
            raise FusionInputError('magnetic_field: zero vector')
        if not self.orientation.initialized:
            self._pending_mag = mag
            return
        if self.orientation.update_mag_yaw(mag):
            self.counts['mag'] += 1

    def add_vision(self, stamp_ns: int, T_world_imu, covariance6):
        """A pose of the IMU in the world from vision; covariance in ROS order (x, y, z, rx, ry, rz).

        Applied at the newest IMU time: frames lag the IMU by a few ms here, and the fusion
        engine is the place that re-filters late measurements properly.
        """
        T = np.asarray(T_world_imu, dtype=float).reshape(4, 4)
        R = rotation_matrix('vision pose', T[:3, :3])
        p = finite_vector('vision position', T[:3, 3], 3)
        cov, _ = checked_covariance('vision pose', covariance6, 6, 1e-10)
        if not self.orientation.initialized:
            raise FusionInputError('vision pose before the first IMU sample')
        self.orientation.update_orientation(R, cov[3:, 3:])
        self.position.update_position(p, cov[:3, :3])
        self.counts['vision'] += 1

    def output(self) -> ImuEkfOutput:
        o, k = self.orientation, self.position
        gyro, accel = self._last
        return ImuEkfOutput(
            stamp_ns=self.stamp_ns, orientation_xyzw=matrix_to_quat_xyzw(o.R),
            orientation_covariance=o.orientation_covariance_world(), angular_velocity=gyro - o.bias,
            linear_acceleration=accel, position=k.x[:3].copy(), velocity=k.x[3:].copy(),
            position_covariance=k.P.copy(), gyro_bias=o.bias.copy())
