"""The synthetic IMU, GPS and mocap agree with the trajectory truth."""
import numpy as np
import pytest

from ar_tracking.geometry.transforms import invert_transform, rotation_angle_deg, rotvec_to_matrix
from ar_tracking.sim import Scenario
from ar_tracking.sim.sensors import geodetic_to_enu, gps_series, imu_series, mocap_series

CAMERA_YAML = 'bags/cameras/sim_640x480.yaml'

SCENARIO = """
name: sensors
duration_s: 10
camera:
  info: {camera}
  rate_hz: 5
  trajectory:
    waypoints:
      - {{t_s: 0, position: [0.0, 0.0, 3.0], look_at: [0, 0, 0], up: [0, 1, 0]}}
      - {{t_s: 2.5, position: [1.0, 0.4, 2.2], rpy_deg: [170, 20, 40]}}
      - {{t_s: 5, position: [-0.8, 1.0, 1.5], rpy_deg: [200, -15, 120]}}
      - {{t_s: 7.5, position: [0.5, -0.6, 1.0], rpy_deg: [160, 10, 250]}}
      - {{t_s: 10, position: [0.0, 0.0, 0.6], look_at: [0, 0, 0], up: [0, 1, 0]}}
imu: {{rate_hz: {imu_rate}, T_CI_m: [0.05, -0.03, 0.02], R_CI_rpy_deg: [90, 0, 90], time_offset_s: 0.004}}
gps:
  rate_hz: 5
  datum: [46.2044, 6.1432, 375.0]
  world_in_enu: {{position: [12.0, -4.0, 1.5], rpy_deg: [0, 0, 35]}}
  lever_arm_m: [0.1, 0.0, 0.3]
  sigma_h_m: {sigma_h}
  sigma_v_m: {sigma_v}
  outlier_probability: {outlier_p}
  outlier_m: 8.0
  dropouts: [{{start_s: 3.0, end_s: 4.0}}]
mocap: {{rate_hz: 100, world_in_mocap: {{position: [1, 2, 0], rpy_deg: [0, 0, 90]}}, time_offset_s: -0.02}}
"""


def scenario(repo, imu_rate=1000, sigma_h=0.0, sigma_v=0.0, outlier_p=0.0):
    text = SCENARIO.format(camera=repo / CAMERA_YAML, imu_rate=imu_rate, sigma_h=sigma_h, sigma_v=sigma_v,
                           outlier_p=outlier_p)
    return Scenario.from_text(text, base_dir=repo, source='sensors.yaml')


@pytest.fixture(scope='module')
def repo():
    from pathlib import Path
    return Path(__file__).resolve().parents[1]


def test_zero_noise_imu_integrates_to_the_truth_trajectory(repo):
    s = scenario(repo)
    imu = imu_series(s, rng=None)
    assert np.allclose(imu.stamps_ns - np.round(imu.times_s * 1e9), 4_000_000)
    dt = imu.times_s[1] - imu.times_s[0]
    g = np.array([0.0, 0.0, -9.80665])
    T0 = imu.T_world_imu[0]
    R, p = T0[:3, :3].copy(), T0[:3, 3].copy()
    # Initial IMU velocity: the camera is at rest at t=0 but turning, so the lever arm moves.
    v_c, _, w_c, _ = s.camera_trajectory.kinematics([0.0])
    T_wc = s.camera_trajectory.pose(0.0)
    v = v_c[0] + T_wc[:3, :3] @ np.cross(w_c[0], s.imu.T_camera_imu[:3, 3])
    a_prev = R @ imu.accel[0] + g
    for k in range(len(imu.times_s) - 1):
        R_next = R @ rotvec_to_matrix(0.5 * (imu.gyro[k] + imu.gyro[k + 1]) * dt)
        a_next = R_next @ imu.accel[k + 1] + g
        p = p + v * dt + (2 * a_prev + a_next) / 6 * dt ** 2
        v = v + 0.5 * (a_prev + a_next) * dt
        R, a_prev = R_next, a_next
    T_end = imu.T_world_imu[-1]
    assert imu.times_s[-1] > 9.99
    assert np.linalg.norm(p - T_end[:3, 3]) < 1e-3
    assert rotation_angle_deg(R.T @ T_end[:3, :3]) < 0.01


def test_imu_noise_and_bias_follow_the_configured_densities(repo):
    text = SCENARIO.format(camera=repo / CAMERA_YAML, imu_rate=200, sigma_h=0, sigma_v=0, outlier_p=0)
    text = text.replace('time_offset_s: 0.004}',
                        'time_offset_s: 0.0, gyro_noise_density: 0.01, accel_noise_density: 0.1}')
    noisy = imu_series(Scenario.from_text(text, base_dir=repo), np.random.default_rng(3))
    clean = imu_series(Scenario.from_text(text, base_dir=repo), None)
    gyro_std = np.std(noisy.gyro - clean.gyro)
    accel_std = np.std(noisy.accel - clean.accel)
    assert gyro_std == pytest.approx(0.01 * np.sqrt(200), rel=0.05)
    assert accel_std == pytest.approx(0.1 * np.sqrt(200), rel=0.05)


def test_zero_noise_gps_converts_back_to_the_antenna_truth(repo):
    s = scenario(repo)
    gps = gps_series(s, rng=None)
    enu = geodetic_to_enu(s, gps.lla)
    assert np.max(np.abs(enu - gps.enu_true)) < 1e-6
    # The dropout window leaves no fix.
    t = gps.stamps_ns / 1e9
    assert not np.any((t >= 3.0) & (t < 4.0)) and len(t) == 45
    # Truth is the antenna: lever arm in imu_link, world rotated 35 deg and offset into ENU.
    T_world_imu = s.camera_trajectory.pose(t[0]) @ s.imu.T_camera_imu
    antenna_world = T_world_imu[:3, :3] @ [0.1, 0.0, 0.3] + T_world_imu[:3, 3]
    yaw = np.radians(35)
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    assert np.allclose(R @ antenna_world + [12.0, -4.0, 1.5], enu[0], atol=1e-6)


def test_gps_noise_matches_sigma_and_outliers_jump(repo):
    s = scenario(repo, sigma_h=0.02, sigma_v=0.04, outlier_p=0.1)
    gps = gps_series(s, np.random.default_rng(1))
    err = geodetic_to_enu(s, gps.lla) - gps.enu_true
    inliers = err[~gps.outlier]
    assert np.all(np.abs(inliers[:, :2]) < 0.02 * 5) and np.all(np.abs(inliers[:, 2]) < 0.04 * 5)
    assert gps.outlier.any()
    assert np.allclose(np.linalg.norm(err[gps.outlier, :2], axis=1), 8.0, atol=0.1)


def test_mocap_is_truth_in_the_mocap_frame_with_its_time_offset(repo):
    s = scenario(repo)
    stamps, T = mocap_series(s, 'camera')
    assert len(stamps) == 1000
    k = 500
    t_true = k / 100.0
    assert stamps[k] == round((t_true - 0.02) * 1e9)
    T_mocap_world = np.eye(4)
    T_mocap_world[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    T_mocap_world[:3, 3] = [1, 2, 0]
    expected = T_mocap_world @ s.camera_trajectory.pose(t_true)
    assert np.allclose(T[k], expected, atol=1e-9)
    assert np.allclose(invert_transform(T[k]) @ expected, np.eye(4), atol=1e-9)
