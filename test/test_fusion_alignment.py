"""GPS -> camera world (Umeyama, RANSAC, heading drift) and IMU -> camera rotation, against simulator truth."""
import numpy as np
import pytest

from ar_tracking.fusion import FusionInputError
from ar_tracking.fusion.alignment import (POSE_CONVENTIONS, OnlineGpsAlignment, align_gps, align_imu_camera,
                                          align_imu_camera_poses, chordal_mean, fit_rigid, gyro_rotations,
                                          heading_drift)
from ar_tracking.fusion.imu_ekf import ImuEkf, ImuEkfConfig
from ar_tracking.fusion.sim_streams import vision_poses, walk_scenario_text
from ar_tracking.geometry.transforms import (invert_transform, matrix_from_rpy, quat_xyzw_to_matrix,
                                             rotation_angle_deg)
from ar_tracking.sim import Scenario
from ar_tracking.sim.sensors import geodetic_to_enu, gps_series, imu_series


def random_path(rng, n=200, extent_m=30.0):
    return np.cumsum(rng.normal(0, extent_m / np.sqrt(n), (n, 3)) * [1, 1, 0.1], axis=0)


CASES = {
    # name: (yaw_only, first_point_relative, rpy of R_world_enu, noise_m, outlier fraction)
    'yaw, centred': (True, False, (0, 0, 0.6), 0.05, 0.0),
    'yaw, first point relative': (True, True, (0, 0, -2.0), 0.0, 0.0),
    'full rotation, centred': (False, False, (0.05, -0.03, 1.2), 0.05, 0.0),
    'yaw, 20% outliers (RANSAC)': (True, False, (0, 0, 2.5), 0.05, 0.2),
    'full, 20% outliers (RANSAC)': (False, False, (0.02, 0.04, -0.7), 0.05, 0.2),
}


@pytest.mark.parametrize('case', CASES)
def test_align_gps_recovers_the_rotation_and_translation(case):
    yaw_only, first_relative, rpy, noise, outliers = CASES[case]
    rng = np.random.default_rng(3)
    p_enu = random_path(rng)
    R, t = matrix_from_rpy(*rpy), np.array([4.0, -9.0, 0.5])
    p_world = p_enu @ R.T + t + rng.normal(0, noise, p_enu.shape)
    bad = rng.random(len(p_enu)) < outliers
    p_world[bad] += rng.normal(0, 20.0, (bad.sum(), 3))
    a = align_gps(p_enu, p_world, yaw_only=yaw_only, first_point_relative=first_relative, inlier_threshold_m=1.0)
    assert rotation_angle_deg(a.R.T @ R) < 0.1
    assert np.linalg.norm(a.t - t) < 0.1
    if outliers:
        assert not np.any(a.inliers[bad & (np.linalg.norm(p_world - (p_enu @ R.T + t), axis=1) > 2)])


def test_align_gps_refuses_too_little_data():
    with pytest.raises(FusionInputError, match='pairs'):
        align_gps(np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(FusionInputError, match='spans'):
        align_gps(np.zeros((10, 3)), np.zeros((10, 3)) + 0.01)


def drifting_run(rng, drift_deg=27.0):
    """(t, p_enu, p_world): a 400 s loop whose world heading drifts by drift_deg, as a drifting IMU yaw does."""
    t = np.arange(0, 400.0, 0.4)
    p_enu = np.column_stack([20 * np.sin(t / 40), 30 * np.sin(t / 70), np.zeros_like(t)])
    yaw = np.radians(drift_deg) * t / t[-1]
    step = np.diff(p_enu, axis=0, prepend=p_enu[:1])
    p_world = np.cumsum([matrix_from_rpy(0, 0, yaw[k]) @ step[k] for k in range(len(t))], axis=0)
    return t, p_enu, p_world + rng.normal(0, 0.5, p_world.shape)


def test_heading_drift_is_exposed_not_averaged():
    rng = np.random.default_rng(4)
    t, p_enu, p_world = drifting_run(rng)
    drift = heading_drift(t, p_enu, p_world, segment_s=60.0)
    assert drift.drift_detected
    assert 18.0 < drift.drift_deg < 30.0
    straight = heading_drift(t, p_enu, p_enu @ matrix_from_rpy(0, 0, 1.0).T + rng.normal(0, 0.5, p_enu.shape))
    assert not straight.drift_detected and straight.drift_deg < 2.0


def test_online_alignment_flags_the_drift_too():
    t, p_enu, p_world = drifting_run(np.random.default_rng(5))
    online = OnlineGpsAlignment()
    for k in range(len(t)):
        online.add(p_enu[k], p_world[k], sigma_m=0.5, stamp_s=t[k])
    assert online.drift.drift_detected and online.drift.drift_deg > 18.0


def test_gps_alignment_on_simulated_rtk_fixes():
    """Acceptance: yaw within 0.5 deg; translation error at the sigma_gps / sqrt(n) level."""
    gps = {'rate_hz': 5.0, 'sigma_h_m': 0.02, 'sigma_v_m': 0.02,
           'world_in_enu': {'position': [12.0, -7.0, 1.0], 'rpy_deg': [0.0, 0.0, 35.0]}}
    scenario = Scenario.from_text(walk_scenario_text(40.0, seed=5, gps=gps), base_dir='.')
    T_world_enu = invert_transform(scenario.gps.T_enu_world)
    yaw_errors, centroid_errors = [], []
    for seed in range(20):
        series = gps_series(scenario, np.random.default_rng(100 + seed))
        p_enu = geodetic_to_enu(scenario, series.lla)
        # The antenna (at the IMU, no lever arm) in the camera world at each fix stamp.
        p_world = scenario.camera_trajectory.poses(series.stamps_ns / 1e9)
        p_world = (p_world @ scenario.imu.T_camera_imu)[:, :3, 3]
        a = align_gps(p_enu, p_world, inlier_threshold_m=0.1)
        yaw_errors.append(rotation_angle_deg(a.R.T @ T_world_enu[:3, :3]))
        centroid = p_enu.mean(axis=0)
        centroid_errors.append(a.apply(centroid) - (T_world_enu[:3, :3] @ centroid + T_world_enu[:3, 3]))
    n = len(p_enu)
    assert max(yaw_errors) < 0.5
    # Per-axis RMS over the trials: what "within sigma / sqrt(n)" means for an estimator.
    rms = np.sqrt(np.mean(np.square(centroid_errors), axis=0))
    assert np.all(rms[:2] <= 1.3 * 0.02 / np.sqrt(n)), (rms, 0.02 / np.sqrt(n))


def test_online_alignment_refits_as_pairs_accumulate():
    rng = np.random.default_rng(6)
    p_enu = random_path(rng, n=100)
    R = matrix_from_rpy(0, 0, 0.9)
    online = OnlineGpsAlignment(min_pairs=10, refit_every=10)
    fits = []
    for k in range(len(p_enu)):
        a = online.add(p_enu[k], R @ p_enu[k] + rng.normal(0, 0.05, 3), sigma_m=0.05)
        if a is not None and (not fits or a is not fits[-1]):
            fits.append(a)
    assert len(fits) >= 9
    assert fits[-1].n_pairs == 100 and rotation_angle_deg(fits[-1].R.T @ R) < 0.1


def _walk_with_ekf():
    """The 30 s walk with R_CI (88, 3, 91): its scenario, IMU series, vision poses, the imu_ekf's orientation per
    IMU stamp and its gyro bias estimate."""
    scenario = Scenario.from_text(walk_scenario_text(30.0, seed=6, R_CI_rpy_deg=(88.0, 3.0, 91.0)), base_dir='.')
    series = imu_series(scenario, np.random.default_rng(6))
    vision = vision_poses(scenario, rng=np.random.default_rng(7))
    imu = scenario.imu
    ekf = ImuEkf(ImuEkfConfig(rate_hz=imu.rate_hz, gyro_noise=imu.gyro_noise_density,
                              gyro_bias_walk=imu.gyro_random_walk, accel_noise=imu.accel_noise_density))
    R_G_imu = {}
    for k, stamp in enumerate(series.stamps_ns):
        out = ekf.add_imu(int(stamp), series.gyro[k], series.accel[k])
        R_G_imu[int(stamp)] = quat_xyzw_to_matrix(out.orientation_xyzw)
    return scenario, series, vision, R_G_imu, ekf.orientation.bias


def test_imu_camera_rotation_from_paired_rotations():
    """Acceptance: R_CI within 0.2 deg from imu_ekf orientations and vision camera poses."""
    scenario, series, vision, R_G_imu, bias = _walk_with_ekf()
    imu = scenario.imu
    # Each frame pairs with the nearest IMU sample's orientation; relative rotations come from
    # the gyro with the filter's bias estimate.
    imu_stamps = np.array(sorted(R_G_imu))
    nearest = imu_stamps[np.abs(imu_stamps[None, :] - vision.stamps_ns[:, None]).argmin(axis=1)]
    chain = gyro_rotations(series.stamps_ns, series.gyro, bias, vision.stamps_ns)
    result = align_imu_camera(vision.T_world_camera[:, :3, :3], [R_G_imu[s] for s in nearest], step=5,
                              R_imu_relative=chain)
    R_CI_true = imu.T_camera_imu[:3, :3]
    assert rotation_angle_deg(result.R_CI.T @ R_CI_true) <= 0.2
    # R_CW = R_CI R_IG R_GW then gives the camera orientation from the IMU alone, as well as
    # the unaided IMU orientation holds (its yaw drifts): compare with that drift, measured
    # against truth after removing the best constant world rotation.
    R_true_wc = scenario.camera_trajectory.poses(nearest / 1e9)[:, :3, :3]
    cw_errors = [rotation_angle_deg(result.camera_orientation(R_G_imu[s]) @ R_true_wc[k])
                 for k, s in enumerate(nearest)]
    R_true_wi = series.T_world_imu[np.searchsorted(series.stamps_ns, nearest), :3, :3]
    R_G_W = chordal_mean([R_G_imu[s] @ R_true_wi[k].T for k, s in enumerate(nearest)])
    imu_errors = [rotation_angle_deg(R_G_imu[s].T @ R_G_W @ R_true_wi[k]) for k, s in enumerate(nearest)]
    rms = lambda e: float(np.sqrt(np.mean(np.square(e))))  # noqa: E731
    assert rms(cw_errors) <= rms(imu_errors) + 0.2, (rms(cw_errors), rms(imu_errors))


@pytest.mark.parametrize('convention', POSE_CONVENTIONS)
def test_imu_camera_rotation_from_poses_in_either_convention(convention):
    """The same camera poses given as the camera in the world or as the world (a fixed target) in the camera."""
    scenario, series, vision, R_G_imu, bias = _walk_with_ekf()
    stamps = np.array(sorted(R_G_imu))
    poses = (vision.T_world_camera if convention == 'camera-in-world'
             else np.array([invert_transform(T) for T in vision.T_world_camera]))
    result = align_imu_camera_poses(stamps, series.gyro, np.array([R_G_imu[s] for s in stamps]), bias,
                                    vision.stamps_ns, poses, convention, step_s=0.3)
    assert rotation_angle_deg(result.R_CI.T @ scenario.imu.T_camera_imu[:3, :3]) <= 0.2
    other = next(c for c in POSE_CONVENTIONS if c != convention)
    wrong = align_imu_camera_poses(stamps, series.gyro, np.array([R_G_imu[s] for s in stamps]), bias,
                                   vision.stamps_ns, poses, other, step_s=0.3)
    assert wrong.rms_deg > 5 * result.rms_deg


def test_imu_camera_alignment_needs_rotation_about_two_axes():
    R = [matrix_from_rpy(0, 0, a) for a in np.linspace(0, 1, 20)]
    with pytest.raises(FusionInputError, match='two or more axes'):
        align_imu_camera(R, R)


def test_fit_rigid_is_exact_on_noise_free_points():
    rng = np.random.default_rng(8)
    src = rng.normal(size=(10, 3))
    R, t = matrix_from_rpy(0.3, -0.2, 1.1), np.array([1.0, 2.0, 3.0])
    R_est, t_est = fit_rigid(src, src @ R.T + t)
    np.testing.assert_allclose(R_est, R, atol=1e-12)
    np.testing.assert_allclose(t_est, t, atol=1e-12)


def test_the_course_chain_gives_the_imu_in_the_camera():
    """R_CI = R_CW R_WT R_TI, T_CI = R_CW (R_WT T_TI + T_WT) + T_CW, checked on a known rig."""
    from ar_tracking.fusion.alignment import imu_camera_from_target
    from ar_tracking.geometry import invert_transform, make_transform, matrix_from_rpy, transform_points
    T_WC = make_transform(matrix_from_rpy(-1.7, 0.1, 0.4), [1.0, -2.0, 1.5])       # camera in the world
    T_WT = make_transform(matrix_from_rpy(0.0, 0.2, -0.9), [0.3, 0.4, 0.0])        # target in the world
    T_TI = make_transform(matrix_from_rpy(0.5, 0.0, 1.2), [0.02, -0.05, 0.1])      # IMU on the target
    T_CI = imu_camera_from_target(invert_transform(T_WC), T_WT, T_TI)
    p_imu = np.array([[0.1, 0.2, 0.3], [-1.0, 0.0, 2.0]])
    # A point of the IMU frame seen from the camera, the long way round through the world.
    expected = transform_points(invert_transform(T_WC), transform_points(T_WT, transform_points(T_TI, p_imu)))
    np.testing.assert_allclose(transform_points(T_CI, p_imu), expected, atol=1e-12)


@pytest.mark.parametrize('segment_s, threshold_deg', [(0.0, 5.0), (-5.0, 5.0), (float('nan'), 5.0), (60.0, float('nan'))])
def test_heading_drift_refuses_a_segment_that_never_advances(segment_s, threshold_deg):
    """A segment of 0 s or less looped for ever; NaN gave no segments and no drift."""
    t = np.arange(0.0, 120.0, 1.0)
    p = np.column_stack([t, np.zeros_like(t), np.zeros_like(t)])
    with pytest.raises(FusionInputError, match='segment_s .* must be positive and threshold_deg .* finite'):
        heading_drift(t, p, p, segment_s=segment_s, threshold_deg=threshold_deg)
