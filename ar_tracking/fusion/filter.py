"""The fusion filter: a 15-state error-state EKF driven by the IMU.

Nominal state: position p and velocity v of the body (IMU) in the world, R_world_body,
gyro bias b_g and accelerometer bias b_a. Error state (15): dp, dv, dtheta (body frame),
db_g, db_a. Unlike robot_localization's constant-velocity model, the biases are states, so
a MEMS gyro does not leak its bias into the heading. Without IMU samples the filter
predicts with a constant-velocity model (zero rate, zero acceleration, same noise).

Every update goes through ``update``: Mahalanobis gating on the innovation, covariance
update (symmetrised), injection of the error into the nominal state.
"""
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2

from ar_tracking.fusion.fastmath import inv_spd
from ar_tracking.geometry import rotvec_to_matrix, skew
from ar_tracking.geometry.transforms import matrix_to_rotvec

I3 = np.eye(3)
P_, V_, TH_, BG_, BA_ = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15)
# Flat indices of the diagonals of the velocity, angle and bias blocks of a 15x15 matrix.
_DIAG = {name: np.array([15 * i + i for i in range(start, start + 3)])
         for name, start in (('v', 3), ('th', 6), ('bg', 9), ('ba', 12))}


@dataclass
class FilterNoise:
    gyro_noise: float = 0.003          # rad/s/sqrt(Hz)
    accel_noise: float = 0.05          # m/s^2/sqrt(Hz)
    gyro_bias_walk: float = 3e-5       # rad/s^2/sqrt(Hz)
    accel_bias_walk: float = 1e-3      # m/s^3/sqrt(Hz)
    initial_gyro_bias_sigma: float = 0.01
    initial_accel_bias_sigma: float = 0.1
    gravity_mps2: float = 9.80665
    gate_probability: float = 0.9999   # chi-square quantile of the Mahalanobis gate; 1.0 disables it


@dataclass
class FilterState:
    """The nominal state and its covariance (what the engine snapshots to re-filter late measurements)."""
    p: np.ndarray
    v: np.ndarray
    R: np.ndarray
    bg: np.ndarray
    ba: np.ndarray
    P: np.ndarray

    def copy(self) -> 'FilterState':
        return FilterState(self.p.copy(), self.v.copy(), self.R.copy(), self.bg.copy(), self.ba.copy(),
                           self.P.copy())

    def shallow(self) -> 'FilterState':
        """A snapshot sharing the arrays: the filter replaces its arrays, it never writes into them."""
        return FilterState(self.p, self.v, self.R, self.bg, self.ba, self.P)


@dataclass
class UpdateResult:
    accepted: bool
    mahalanobis2: float


@dataclass
class FusionFilter:
    noise: FilterNoise = field(default_factory=FilterNoise)

    def __post_init__(self):
        n = self.noise
        self.g_world = np.array([0.0, 0.0, -n.gravity_mps2])
        self._gates = {m: float(chi2.ppf(n.gate_probability, m)) if n.gate_probability < 1 else np.inf
                       for m in range(1, 7)}
        self.state = FilterState(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3), np.zeros((15, 15)))
        self.reset()

    def reset(self, p=None, R=None, position_sigma=1e3, velocity_sigma=10.0, angle_sigma=np.pi):
        n = self.noise
        self.state = FilterState(
            np.zeros(3) if p is None else np.asarray(p, float).copy(), np.zeros(3),
            np.eye(3) if R is None else np.asarray(R, float).copy(), np.zeros(3), np.zeros(3),
            np.diag([position_sigma**2] * 3 + [velocity_sigma**2] * 3 + [angle_sigma**2] * 3
                    + [n.initial_gyro_bias_sigma**2] * 3 + [n.initial_accel_bias_sigma**2] * 3))

    # --- prediction -------------------------------------------------------------------------
    def predict(self, dt: float, gyro=None, accel=None):
        """Propagate by dt seconds with one IMU sample (zero-order hold), or constant velocity."""
        if dt <= 0:
            return
        s, n = self.state, self.noise
        if gyro is None:
            w, a_body, a_world = np.zeros(3), None, np.zeros(3)
        else:
            w = gyro - s.bg
            a_body = accel - s.ba
            a_world = s.R @ a_body + self.g_world
        dR = rotvec_to_matrix(w * dt)
        s.p = s.p + s.v * dt + 0.5 * a_world * dt * dt
        s.v = s.v + a_world * dt
        R_old = s.R
        s.R = s.R @ dR
        F = np.eye(15)
        F[P_, V_] = I3 * dt
        F[TH_, TH_] = dR.T
        if a_body is not None:
            F[V_, TH_] = R_old @ skew(a_body) * -dt
            F[V_, BA_] = R_old * -dt
            F[TH_, BG_] = I3 * -dt
        P = F @ s.P @ F.T
        P.flat[_DIAG['v']] += n.accel_noise**2 * dt
        P.flat[_DIAG['th']] += n.gyro_noise**2 * dt
        P.flat[_DIAG['bg']] += n.gyro_bias_walk**2 * dt
        P.flat[_DIAG['ba']] += n.accel_bias_walk**2 * dt
        s.P = P

    # --- updates ----------------------------------------------------------------------------
    def update(self, y: np.ndarray, H: np.ndarray, R_meas: np.ndarray, gate: bool = True) -> UpdateResult:
        s = self.state
        PHt = s.P @ H.T
        S_inv = inv_spd(H @ PHt + R_meas)
        d2 = float(y @ S_inv @ y)
        if gate and d2 > self._gates[len(y)]:
            return UpdateResult(False, d2)
        K = PHt @ S_inv
        dx = K @ y
        P = s.P - K @ PHt.T
        s.P = 0.5 * (P + P.T)
        s.p = s.p + dx[P_]
        s.v = s.v + dx[V_]
        s.R = s.R @ rotvec_to_matrix(dx[TH_])
        s.bg = s.bg + dx[BG_]
        s.ba = s.ba + dx[BA_]
        return UpdateResult(True, d2)

    def update_position(self, p_world, cov, lever_arm_body=None, gate=True) -> UpdateResult:
        """A point fixed on the body (lever arm from the body origin, body frame) seen in the world."""
        s = self.state
        H = np.zeros((3, 15))
        H[:, P_] = I3
        h = s.p
        if lever_arm_body is not None:
            h = s.p + s.R @ lever_arm_body
            H[:, TH_] = s.R @ skew(lever_arm_body) * -1.0
        return self.update(p_world - h, H, cov, gate)

    def update_orientation(self, R_world_body, cov_world, gate=True) -> UpdateResult:
        """A measured orientation; cov_world is 3x3 about the world axes."""
        s = self.state
        H = np.zeros((3, 15))
        H[:, TH_] = I3
        return self.update(matrix_to_rotvec(s.R.T @ R_world_body), H, s.R.T @ cov_world @ s.R, gate)

    def update_pose(self, T_world_body, cov6_world, gate=True) -> UpdateResult:
        """Position and orientation together; cov6 in ROS order about the world axes."""
        s = self.state
        H = np.zeros((6, 15))
        H[:3, P_] = I3
        H[3:, TH_] = I3
        y = np.concatenate([T_world_body[:3, 3] - s.p, matrix_to_rotvec(s.R.T @ T_world_body[:3, :3])])
        M = np.eye(6)
        M[3:, 3:] = s.R.T
        return self.update(y, H, M @ cov6_world @ M.T, gate)

    def update_body_velocity(self, v_body, cov_body, gate=True) -> UpdateResult:
        """Velocity in the body frame (wheel odometry's twist)."""
        s = self.state
        h = s.R.T @ s.v
        H = np.zeros((3, 15))
        H[:, V_] = s.R.T
        H[:, TH_] = skew(h)
        return self.update(v_body - h, H, cov_body, gate)
