"""The imu_ekf core on simulator IMU streams: bias estimation, gating, magnetometer yaw, vision bound, bad input."""
import numpy as np
import pytest
import yaml

from ar_tracking.fusion import FusionInputError
from ar_tracking.fusion.imu_ekf import ImuEkf, ImuEkfConfig
from ar_tracking.fusion.sim_streams import MEMS_IMU, vision_poses, walk_scenario_text
from ar_tracking.geometry.transforms import matrix_from_rpy, quat_xyzw_to_matrix, rotation_angle_deg, rotvec_to_matrix
from ar_tracking.sim import NS, Scenario
from ar_tracking.sim.sensors import imu_series


def static_scenario(rpy_deg, duration_s=30.0, **imu) -> Scenario:
    doc = {'name': 'static_imu', 'duration_s': duration_s,
           'camera': {'info': 'bags/cameras/sim_640x480.yaml', 'pose': {'position': [0, 0, 1], 'rpy_deg': rpy_deg}},
           'imu': {**MEMS_IMU, **imu}}
    return Scenario.from_text(yaml.safe_dump(doc), base_dir='.')


def config_for(scenario, **kw) -> ImuEkfConfig:
    imu = scenario.imu
    return ImuEkfConfig(rate_hz=imu.rate_hz, gyro_noise=imu.gyro_noise_density, gyro_bias_walk=imu.gyro_random_walk,
                        accel_noise=imu.accel_noise_density, **kw)


def run(ekf, series, until=None):
    out = None
    for k in range(len(series.stamps_ns) if until is None else until):
        out = ekf.add_imu(int(series.stamps_ns[k]), series.gyro[k], series.accel[k])
    return out


def test_static_imu_levels_and_learns_the_tilt_observable_bias():
    scenario = static_scenario([12.0, -7.0, 40.0])
    series = imu_series(scenario, np.random.default_rng(1))
    ekf = ImuEkf(config_for(scenario))
    out = run(ekf, series)
    R_true = series.T_world_imu[-1, :3, :3]
    R_est = quat_xyzw_to_matrix(out.orientation_xyzw)
    # Gravity fixes roll and pitch, up to the tilt the (unmodelled) accelerometer bias implies.
    tilt_error_deg = np.degrees(np.arccos(np.clip(R_est[2] @ R_true[2], -1, 1)))
    b_a = series.accel_bias[-1]
    bias_tilt_deg = np.degrees(np.arctan2(np.linalg.norm(b_a - R_true[2] * (R_true[2] @ b_a)), 9.80665))
    assert tilt_error_deg < bias_tilt_deg + 0.05
    # The bias components perpendicular to gravity are observable from the tilt.
    up_body = R_true[2]
    bias_true = series.gyro_bias[-1]
    horizontal = lambda b: b - up_body * (up_body @ b)  # noqa: E731
    assert np.linalg.norm(horizontal(out.gyro_bias - bias_true)) < 0.15 * np.linalg.norm(horizontal(bias_true))
    assert np.all(np.isfinite(out.orientation_covariance))


def test_magnetometer_fixes_the_yaw():
    # No accelerometer bias here: its tilt error would leak into the heading through the
    # field's inclination, which is not what this test is about.
    scenario = static_scenario([5.0, 3.0, 30.0], duration_s=10.0, accel_bias=[0.0, 0.0, 0.0])
    series = imu_series(scenario, np.random.default_rng(2))
    m_world = np.array([0.0, 22.0, -40.0])   # north and down, microtesla (declination 0)
    ekf = ImuEkf(config_for(scenario, mag_sigma_rad=0.02))
    for k in range(len(series.stamps_ns)):
        ekf.add_imu(int(series.stamps_ns[k]), series.gyro[k], series.accel[k])
        if k % 4 == 0:
            ekf.add_mag(int(series.stamps_ns[k]), series.T_world_imu[k, :3, :3].T @ m_world)
    err = rotation_angle_deg(ekf.orientation.R.T @ series.T_world_imu[-1, :3, :3])
    assert err < 0.5
    assert ekf.counts['mag'] > 400


def test_accelerating_body_gates_the_gravity_correction():
    scenario = static_scenario([0.0, 0.0, 0.0], duration_s=2.0)
    series = imu_series(scenario, None)
    ekf = ImuEkf(config_for(scenario))
    run(ekf, series)
    # Without a gravity correction the orientation only follows the bias-corrected gyro.
    expected = ekf.orientation.R @ rotvec_to_matrix(-ekf.orientation.bias * 0.005)
    gated = ekf.counts['gravity_gated']
    # 5 m/s^2 of forward acceleration: the specific force leans 27 degrees off vertical.
    ekf.add_imu(int(series.stamps_ns[-1]) + 5_000_000, np.zeros(3), np.array([5.0, 0.0, 9.80665]))
    assert ekf.counts['gravity_gated'] == gated + 1
    assert rotation_angle_deg(expected.T @ ekf.orientation.R) < 1e-9


def test_vision_updates_bound_the_orientation_through_dropouts():
    """Acceptance: orientation RMS <= 0.5 deg over 60 s, 15 Hz vision dropping out for up to 2 s."""
    scenario = Scenario.from_text(walk_scenario_text(60.0, seed=4), base_dir='.')
    series = imu_series(scenario, np.random.default_rng(4))
    outages = [(8.0, 10.0), (21.0, 22.5), (37.0, 39.0), (50.0, 52.0)]
    vision = vision_poses(scenario, outages_s=outages, rng=np.random.default_rng(5))
    T_camera_imu = scenario.imu.T_camera_imu
    ekf = ImuEkf(config_for(scenario))
    v = 0
    errors, times = [], []
    for k in range(len(series.stamps_ns)):
        stamp = int(series.stamps_ns[k])
        out = ekf.add_imu(stamp, series.gyro[k], series.accel[k])
        while v < len(vision.stamps_ns) and vision.stamps_ns[v] <= stamp:
            ekf.add_vision(int(vision.stamps_ns[v]), vision.T_world_camera[v] @ T_camera_imu, vision.covariance)
            v += 1
        errors.append(rotation_angle_deg(quat_xyzw_to_matrix(out.orientation_xyzw).T @ series.T_world_imu[k, :3, :3]))
        times.append(stamp / NS)
    errors, times = np.array(errors), np.array(times)
    settled = times > 1.0
    rms = float(np.sqrt(np.mean(errors[settled] ** 2)))
    assert rms <= 0.5, rms
    in_outage = np.zeros(len(times), bool)
    for a, b in outages:
        in_outage |= (times >= a) & (times < b)
    assert errors[in_outage].max() < 1.0
    assert ekf.counts['vision'] == len(vision.stamps_ns)


GOOD = dict(stamp_ns=1_000_000_000, gyro=[0.0, 0.0, 0.01], accel=[0.0, 0.0, 9.81])
BAD_IMU = {
    'nan gyro': dict(gyro=[np.nan, 0.0, 0.0]),
    'inf accel': dict(accel=[0.0, np.inf, 9.8]),
    'zero accel': dict(accel=[0.0, 0.0, 0.0]),
    'too few values': dict(gyro=[0.0, 0.0]),
    'duplicated stamp': dict(stamp_ns=GOOD['stamp_ns'] + 5_000_000),
    'stamp backwards': dict(stamp_ns=GOOD['stamp_ns']),
}


@pytest.mark.parametrize('case', BAD_IMU)
def test_bad_imu_samples_are_refused_and_leave_the_state_finite(case):
    ekf = ImuEkf()
    ekf.add_imu(GOOD['stamp_ns'], GOOD['gyro'], GOOD['accel'])
    ekf.add_imu(GOOD['stamp_ns'] + 5_000_000, GOOD['gyro'], GOOD['accel'])
    sample = {**GOOD, 'stamp_ns': GOOD['stamp_ns'] + 10_000_000, **BAD_IMU[case]}
    with pytest.raises(FusionInputError):
        ekf.add_imu(sample['stamp_ns'], sample['gyro'], sample['accel'])
    out = ekf.add_imu(GOOD['stamp_ns'] + 15_000_000, GOOD['gyro'], GOOD['accel'])
    assert np.all(np.isfinite(out.orientation_xyzw)) and np.all(np.isfinite(out.orientation_covariance))


def test_a_jump_back_beyond_max_gap_reinitialises_as_a_bag_played_again():
    """A second play of a bag: every sample was refused as going backwards, for good."""
    ekf = ImuEkf()
    for k in range(200):
        ekf.add_imu(GOOD['stamp_ns'] + k * 5_000_000, GOOD['gyro'], GOOD['accel'])
    with pytest.raises(FusionInputError, match='going backwards'):
        ekf.add_imu(GOOD['stamp_ns'] + 199 * 5_000_000 - int(ekf.config.max_gap_s * 1e9), GOOD['gyro'], GOOD['accel'])
    for k in range(20):
        out = ekf.add_imu(GOOD['stamp_ns'] + k * 5_000_000, GOOD['gyro'], GOOD['accel'])
    assert ekf.counts['reinitialized'] == 1 and ekf.counts['imu'] == 220
    assert out.stamp_ns == GOOD['stamp_ns'] + 19 * 5_000_000
    assert np.all(np.isfinite(out.orientation_xyzw)) and np.all(np.isfinite(out.orientation_covariance))


BAD_VISION = {
    'nan position': (np.array([[1, 0, 0, np.nan], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]), np.eye(6) * 1e-4),
    'not a rotation': (np.diag([2.0, 1.0, 1.0, 1.0]), np.eye(6) * 1e-4),
    'covariance -1': (np.eye(4), np.diag([-1.0] + [0.0] * 5)),
    'negative covariance': (np.eye(4), -np.eye(6)),
}


@pytest.mark.parametrize('case', BAD_VISION)
def test_bad_vision_poses_are_refused(case):
    ekf = ImuEkf()
    ekf.add_imu(1, [0.0, 0.0, 0.0], [0.0, 0.0, 9.81])
    T, cov = BAD_VISION[case]
    with pytest.raises(FusionInputError):
        ekf.add_vision(2, T, cov)


def test_imu_at_another_rate_is_handled_and_counted():
    ekf = ImuEkf(ImuEkfConfig(rate_hz=200.0))
    R = matrix_from_rpy(0.1, -0.05, 0.0)
    for k in range(300):   # 100 Hz, not the configured 200 Hz
        out = ekf.add_imu(k * 10_000_000, np.zeros(3), R.T @ [0.0, 0.0, 9.80665])
    assert ekf.counts['rate_mismatch'] > 0
    assert abs(ekf.measured_rate_hz - 100.0) < 1.0
    assert rotation_angle_deg(quat_xyzw_to_matrix(out.orientation_xyzw).T @ R) < 0.5
