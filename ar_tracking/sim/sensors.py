"""Synthetic IMU, GPS and motion capture from a scenario's trajectories (numpy, no ROS).

IMU: T_world_imu = T_world_camera @ T_camera_imu (``R_CI``, ``T_CI``: the IMU's pose in the
camera frame). Gyro = body rate in imu_link; accelerometer = specific force
R_world_imu^T (a_world - g_world), g_world = (0, 0, -g) in the ENU world. Both come from the
splines' analytic derivatives. Noise follows the Kalibr convention: white noise densities
(rad/s/sqrt(Hz), m/s^2/sqrt(Hz)) and bias random walks (rad/s^2/sqrt(Hz), m/s^3/sqrt(Hz)).
A time offset shifts the stamps: stamp = true sample time + time_offset_s.

GPS: the antenna (lever arm in imu_link, or in the camera frame without an IMU) in ENU
through T_enu_world, converted with pymap3d about the datum; noise from sigma_h/sigma_v,
outliers (a horizontal jump of outlier_m), dropouts (windows and random).

Mocap: T_mocap_body = T_mocap_world @ T_world_body at 100 Hz, stamp = true time + offset.
"""
from dataclasses import dataclass

import numpy as np

from ar_tracking.sim.scenario import NS, Scenario


@dataclass
class ImuSeries:
    stamps_ns: np.ndarray     # (N,) header stamps (true time + offset)
    times_s: np.ndarray       # (N,) true sample times
    gyro: np.ndarray          # (N, 3) rad/s, imu_link
    accel: np.ndarray         # (N, 3) m/s^2, imu_link
    gyro_bias: np.ndarray     # (N, 3) the bias included in gyro
    accel_bias: np.ndarray    # (N, 3)
    T_world_imu: np.ndarray   # (N, 4, 4) truth at times_s


@dataclass
class GpsSeries:
    stamps_ns: np.ndarray     # (N,) kept fixes only
    lla: np.ndarray           # (N, 3) lat_deg, lon_deg, alt_m
    enu_true: np.ndarray      # (N, 3) antenna truth in ENU
    enu_measured: np.ndarray  # (N, 3)
    outlier: np.ndarray       # (N,) bool
    covariance: np.ndarray    # (3, 3) ENU m^2


def sample_times(duration_s: float, rate_hz: float) -> np.ndarray:
    n = int(np.floor(duration_s * rate_hz + 1e-9))
    return np.arange(n) / rate_hz


def imu_truth(scenario: Scenario, times_s: np.ndarray):
    """Noise-free (gyro (N, 3), specific force (N, 3), T_world_imu (N, 4, 4)) at the times."""
    cfg = scenario.imu
    traj = scenario.camera_trajectory
    T_wc = traj.poses(times_s)
    _, a_c, w_c, dw_c = traj.kinematics(times_s)
    R_ci = cfg.T_camera_imu[:3, :3]
    r = cfg.T_camera_imu[:3, 3]
    # Lever-arm acceleration of the IMU origin in the camera frame: alpha x r + w x (w x r).
    lever = np.cross(dw_c, r) + np.cross(w_c, np.cross(w_c, r))
    a_imu_world = a_c + np.einsum('nij,nj->ni', T_wc[:, :3, :3], lever)
    g_world = np.array([0.0, 0.0, -cfg.gravity_mps2])
    T_wi = T_wc @ cfg.T_camera_imu
    R_wi = T_wi[:, :3, :3]
    force = np.einsum('nji,nj->ni', R_wi, a_imu_world - g_world)
    gyro = w_c @ R_ci
    return gyro, force, T_wi


def imu_series(scenario: Scenario, rng: np.random.Generator | None) -> ImuSeries:
    cfg = scenario.imu
    times = sample_times(scenario.duration_s, cfg.rate_hz)
    gyro, force, T_wi = imu_truth(scenario, times)
    n = len(times)
    dt = 1.0 / cfg.rate_hz
    gyro_bias = np.tile(cfg.gyro_bias, (n, 1))
    accel_bias = np.tile(cfg.accel_bias, (n, 1))
    if rng is not None:
        gyro_bias = gyro_bias + _random_walk(rng, n, cfg.gyro_random_walk * np.sqrt(dt))
        accel_bias = accel_bias + _random_walk(rng, n, cfg.accel_random_walk * np.sqrt(dt))
        gyro = gyro + rng.normal(0.0, cfg.gyro_noise_density / np.sqrt(dt), (n, 3))
        force = force + rng.normal(0.0, cfg.accel_noise_density / np.sqrt(dt), (n, 3))
    stamps = np.round((times + cfg.time_offset_s) * NS).astype(np.int64)
    return ImuSeries(stamps, times, gyro + gyro_bias, force + accel_bias, gyro_bias, accel_bias, T_wi)


def _random_walk(rng, n, step_sigma):
    if step_sigma == 0:
        return np.zeros((n, 3))
    steps = rng.normal(0.0, step_sigma, (n, 3))
    steps[0] = 0.0
    return np.cumsum(steps, axis=0)


def imu_covariances(scenario: Scenario):
    """Per-sample 3x3 covariances of gyro and accelerometer white noise (diagonal)."""
    cfg = scenario.imu
    dt = 1.0 / cfg.rate_hz
    return (np.eye(3) * (cfg.gyro_noise_density ** 2 / dt), np.eye(3) * (cfg.accel_noise_density ** 2 / dt))


def antenna_enu(scenario: Scenario, times_s: np.ndarray) -> np.ndarray:
    """(N, 3) true antenna position in the GPS ENU frame."""
    cfg = scenario.gps
    T = scenario.camera_trajectory.poses(times_s)
    if scenario.imu is not None:
        T = T @ scenario.imu.T_camera_imu
    p_world = T[:, :3, 3] + np.einsum('nij,j->ni', T[:, :3, :3], cfg.lever_arm_m)
    return p_world @ cfg.T_enu_world[:3, :3].T + cfg.T_enu_world[:3, 3]


def gps_series(scenario: Scenario, rng: np.random.Generator | None) -> GpsSeries:
    import pymap3d
    cfg = scenario.gps
    times = sample_times(scenario.duration_s, cfg.rate_hz)
    keep = np.ones(len(times), bool)
    for start, end in cfg.dropouts:
        keep &= ~((times >= start) & (times < end))
    enu = antenna_enu(scenario, times)
    measured = enu.copy()
    outlier = np.zeros(len(times), bool)
    if rng is not None:
        measured += rng.normal(0.0, 1.0, enu.shape) * [cfg.sigma_h_m, cfg.sigma_h_m, cfg.sigma_v_m]
        outlier = rng.random(len(times)) < cfg.outlier_probability
        heading = rng.uniform(0, 2 * np.pi, len(times))
        measured[outlier, 0] += cfg.outlier_m * np.cos(heading[outlier])
        measured[outlier, 1] += cfg.outlier_m * np.sin(heading[outlier])
        keep &= rng.random(len(times)) >= cfg.dropout_probability
    lat, lon, alt = pymap3d.enu2geodetic(measured[keep, 0], measured[keep, 1], measured[keep, 2],
                                         cfg.datum[0], cfg.datum[1], cfg.datum[2])
    cov = np.diag([cfg.sigma_h_m ** 2, cfg.sigma_h_m ** 2, cfg.sigma_v_m ** 2])
    stamps = np.round(times[keep] * NS).astype(np.int64)
    return GpsSeries(stamps, np.column_stack([lat, lon, alt]), enu[keep], measured[keep], outlier[keep], cov)


def geodetic_to_enu(scenario: Scenario, lla: np.ndarray) -> np.ndarray:
    """Fixes back to the scenario's ENU (the inverse the alignment code needs)."""
    import pymap3d
    d = scenario.gps.datum
    e, n, u = pymap3d.geodetic2enu(lla[:, 0], lla[:, 1], lla[:, 2], d[0], d[1], d[2])
    return np.column_stack([e, n, u])


def mocap_series(scenario: Scenario, body: str):
    """(stamps_ns (N,), T_mocap_body (N, 4, 4)) of one body ('camera' or an object name)."""
    cfg = scenario.mocap
    times = sample_times(scenario.duration_s, cfg.rate_hz)
    traj = scenario.camera_trajectory if body == 'camera' else scenario.object(body).trajectory
    T = cfg.T_mocap_world @ traj.poses(times)
    return np.round((times + cfg.time_offset_s) * NS).astype(np.int64), T


__all__ = ['ImuSeries', 'GpsSeries', 'imu_truth', 'imu_series', 'imu_covariances', 'gps_series', 'geodetic_to_enu',
           'antenna_enu', 'mocap_series', 'sample_times']
