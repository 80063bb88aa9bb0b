"""Fusion speed and vision-outage figures, on simulator streams (MEMS IMU at 200 Hz).

Prints, in one process:
- imu_ekf core: IMU updates/s (target >= 5000 on one core), and a naive filterpy EKF of the
  same orientation model (error state + gyro bias, gravity update) as the baseline, with the ratio;
- fusion engine: updates/s over IMU + 15 Hz vision + 5 Hz GPS (target >= 2000), and a naive
  filterpy EKF of the same 15-state model (no buffering, no gating) as the baseline, with the ratio;
- the 5 s total vision outage: position error (max and RMS over the outage) with an RTK GPS
  (2 cm, 5 Hz), a standard GPS (1.5 m, 1 Hz) and no GPS, with and without the Gaussian-process
  offset correction, side by side; and the same for a 15 s outage.

Rates are per CPU-second of this (single-threaded) process, i.e. on one core, so that other
jobs sharing the machine do not distort them; the baseline is timed the same way.

Run: .venv/bin/python bench/bench_fusion.py [--quick]
"""
import argparse
import sys
import time

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from ar_tracking.fusion.engine import FusionEngine
from ar_tracking.fusion.gps import Datum
from ar_tracking.fusion.imu_ekf import GRAVITY_MPS2, ImuEkf, ImuEkfConfig
from ar_tracking.fusion.sim_streams import engine_config_for, run_sim, vision_poses, walk_scenario_text
from ar_tracking.geometry.transforms import matrix_to_rotvec, rotvec_to_matrix, skew
from ar_tracking.sim import Scenario
from ar_tracking.sim.sensors import gps_series, imu_series

I3 = np.eye(3)
GPS = {'RTK (2 cm, 5 Hz)': {'rate_hz': 5.0, 'sigma_h_m': 0.02, 'sigma_v_m': 0.02},
       'standard (1.5 m, 1 Hz)': {'rate_hz': 1.0, 'sigma_h_m': 1.5, 'sigma_v_m': 1.5},
       'no GPS': None}
WORLD_IN_ENU = {'position': [12.0, -7.0, 1.0], 'rpy_deg': [0.0, 0.0, 35.0]}


def naive_orientation_ekf(series, config: ImuEkfConfig) -> float:
    """The same error-state orientation model through filterpy's generic EKF; returns updates/s."""
    ekf = ExtendedKalmanFilter(dim_x=6, dim_z=3)
    ekf.P = np.diag([0.05**2] * 2 + [np.pi**2] + [config.initial_bias_sigma**2] * 3)
    R, bias = np.eye(3), np.zeros(3)
    g = np.array([0.0, 0.0, GRAVITY_MPS2])
    start = time.process_time()
    n = len(series.stamps_ns)
    for k in range(1, n):
        dt = (series.stamps_ns[k] - series.stamps_ns[k - 1]) * 1e-9
        w = series.gyro[k] - bias
        dR = rotvec_to_matrix(w * dt)
        R = R @ dR
        F = np.eye(6)
        F[:3, :3] = dR.T
        F[:3, 3:] = -I3 * dt
        ekf.F = F
        ekf.Q = np.diag([config.gyro_noise**2 * dt] * 3 + [config.gyro_bias_walk**2 * dt] * 3)
        ekf.x = np.zeros((6, 1))
        ekf.predict()
        f = series.accel[k]
        if abs(np.linalg.norm(f) - GRAVITY_MPS2) <= config.accel_gate_mps2:
            h = R.T @ g
            H = np.zeros((3, 6))
            H[:, :3] = skew(h)
            ekf.R = I3 * config.accel_gravity_sigma_mps2**2
            ekf.update(f.reshape(3, 1), lambda x, H=H: H, lambda x, h=h: h.reshape(3, 1))
            dx = ekf.x.ravel()
            R = R @ rotvec_to_matrix(dx[:3])
            bias = bias + dx[3:]
    return (n - 1) / (time.process_time() - start)


def bench_imu_ekf(scenario, series):
    imu = scenario.imu
    config = ImuEkfConfig(rate_hz=imu.rate_hz, gyro_noise=imu.gyro_noise_density, gyro_bias_walk=imu.gyro_random_walk,
                          accel_noise=imu.accel_noise_density)
    ekf = ImuEkf(config)
    start = time.process_time()
    for k in range(len(series.stamps_ns)):
        ekf.add_imu(int(series.stamps_ns[k]), series.gyro[k], series.accel[k])
    ours = len(series.stamps_ns) / (time.process_time() - start)
    baseline = naive_orientation_ekf(series, config)
    print(f'imu_ekf: {ours:8.0f} IMU updates/s (target >= 5000; {ours / 1000:.1f}x a 1 kHz IMU)   '
          f'naive filterpy EKF, same model: {baseline:8.0f}/s   ratio {ours / baseline:.2f}x')
    return ours


def naive_fusion_ekf(events, imu, gps_enu, vision, config) -> float:
    """The 15-state model through filterpy (no re-filtering, no gating, no alignment); updates/s."""
    n = config.noise
    ekf = ExtendedKalmanFilter(dim_x=15, dim_z=3)
    ekf.P = np.diag([1e3] * 3 + [10.0] * 3 + [np.pi**2] * 3 + [n.initial_gyro_bias_sigma**2] * 3
                    + [n.initial_accel_bias_sigma**2] * 3)
    p, v, R, bg, ba = np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3)
    g_world = np.array([0.0, 0.0, -n.gravity_mps2])
    last, t_prev = None, None
    start = time.process_time()
    for stamp, _, kind, k in events:
        if t_prev is not None and last is not None and stamp > t_prev:
            dt = (stamp - t_prev) * 1e-9
            w, a_b = last[0] - bg, last[1] - ba
            a_w = R @ a_b + g_world
            dR = rotvec_to_matrix(w * dt)
            F = np.eye(15)
            F[0:3, 3:6] = I3 * dt
            F[3:6, 6:9] = -R @ skew(a_b) * dt
            F[3:6, 12:15] = -R * dt
            F[6:9, 6:9] = dR.T
            F[6:9, 9:12] = -I3 * dt
            p, v, R = p + v * dt + 0.5 * a_w * dt * dt, v + a_w * dt, R @ dR
            ekf.F = F
            ekf.Q = np.diag([0.0] * 3 + [n.accel_noise**2 * dt] * 3 + [n.gyro_noise**2 * dt] * 3
                            + [n.gyro_bias_walk**2 * dt] * 3 + [n.accel_bias_walk**2 * dt] * 3)
            ekf.x = np.zeros((15, 1))
            ekf.predict()
        t_prev = stamp if t_prev is None else max(t_prev, stamp)
        if kind == 'imu':
            last = (imu.gyro[k], imu.accel[k])
            continue
        if kind == 'vision':
            T = vision.T_world_camera[k]
            H = np.zeros((6, 15))
            H[:3, 0:3] = I3
            H[3:, 6:9] = I3
            y = np.concatenate([T[:3, 3] - p, matrix_to_rotvec(R.T @ T[:3, :3])])
            ekf.R = vision.covariance
        else:
            H = np.zeros((3, 15))
            H[:, 0:3] = I3
            y = gps_enu[k] - p
            ekf.R = I3 * 4e-4
        ekf.x = np.zeros((15, 1))
        ekf.update(y.reshape(-1, 1), lambda x, H=H: H, lambda x, m=len(y): np.zeros((m, 1)))
        dx = ekf.x.ravel()
        p, v, R = p + dx[0:3], v + dx[3:6], R @ rotvec_to_matrix(dx[6:9])
        bg, ba = bg + dx[9:12], ba + dx[12:15]
    return len(events) / (time.process_time() - start)


def bench_fusion(duration_s: float):
    gps = {**GPS['RTK (2 cm, 5 Hz)'], 'world_in_enu': WORLD_IN_ENU}
    scenario = Scenario.from_text(walk_scenario_text(duration_s, seed=21, gps=gps), base_dir='.')
    rng = np.random.default_rng(21)
    imu, fixes = imu_series(scenario, rng), gps_series(scenario, rng)
    vision = vision_poses(scenario, outages_s=[(duration_s * 0.6, duration_s * 0.6 + 2.0)], rng=rng)
    events = [(int(s), 0, 'imu', k) for k, s in enumerate(imu.stamps_ns)]
    events += [(int(s), 1, 'gps', k) for k, s in enumerate(fixes.stamps_ns)]
    events += [(int(s), 2, 'vision', k) for k, s in enumerate(vision.stamps_ns)]
    events.sort()
    config = engine_config_for(scenario)
    engine = FusionEngine(config)
    start = time.process_time()
    for stamp, _, kind, k in events:
        if kind == 'imu':
            engine.add_imu(stamp, imu.gyro[k], imu.accel[k])
        elif kind == 'gps':
            engine.add_gps(stamp, 2, *fixes.lla[k], fixes.covariance)
        else:
            engine.add_vision_camera(stamp, vision.T_world_camera[k], vision.covariance)
    ours = len(events) / (time.process_time() - start)
    baseline = naive_fusion_ekf(events, imu, fixes.enu_measured, vision, config)
    print(f'fusion:  {ours:8.0f} updates/s (target >= 2000; IMU {len(imu.stamps_ns)}, vision {len(vision.stamps_ns)}, '
          f'GPS {len(fixes.stamps_ns)})   naive filterpy EKF, same model: {baseline:8.0f}/s   '
          f'ratio {ours / baseline:.2f}x')
    return imu, ours


def outage_table(outage_s: float):
    """Rows: each GPS grade with the alignment fitted online (from vision pairs before the
    outage), plus the standard GPS with a known (surveyed) alignment, where the online fit
    cannot converge on a short path."""
    start = 28.0
    duration = start + outage_s + 7.0
    print(f'\n{outage_s:.0f} s total vision outage at t = {start:.0f} s (camera <= 0.5 m/s, MEMS IMU, vision 15 Hz);'
          ' position error over the outage, m')
    print(f'  {"aid":44s} {"with GP correction":>22s} {"without":>22s}')
    rows = [(f'{name}, aligned online', gps, WORLD_IN_ENU, {}) for name, gps in GPS.items() if gps]
    rows.insert(2, ('standard (1.5 m, 1 Hz), alignment known', GPS['standard (1.5 m, 1 Hz)'], None,
                    {'gps_world': 'enu'}))
    rows.append(('no GPS', None, None, {}))
    table = {}
    for name, gps, world_in_enu, options in rows:
        g = None if gps is None else {**gps, **({'world_in_enu': world_in_enu} if world_in_enu else {})}
        scenario = Scenario.from_text(walk_scenario_text(duration, seed=22, gps=g), base_dir='.')
        if options.get('gps_world') == 'enu':
            options = {**options, 'datum': Datum(*scenario.gps.datum)}
        vision = vision_poses(scenario, outages_s=[(start, start + outage_s)], rng=np.random.default_rng(22))
        cells = []
        for correction in (True, False):
            run = run_sim(scenario, engine_config_for(scenario, outage_correction=correction, **options), vision,
                          seed=22)
            errors = run.position_errors_m()[run.window(start, start + outage_s)]
            cells.append(f'max {errors.max():6.3f} rms {np.sqrt(np.mean(errors**2)):6.3f}')
        used = gps is not None and (options or run.engine.gps_alignment.alignment is not None)
        note = '' if gps is None or used else '  (never aligned: path < 20 sigma, GPS unused)'
        table[name] = cells
        print(f'  {name:44s} {cells[0]:>22s} {cells[1]:>22s}{note}')
    return table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='shorter streams (smoke run)')
    args = parser.parse_args()
    duration = 20.0 if args.quick else 60.0
    scenario = Scenario.from_text(walk_scenario_text(duration, seed=20), base_dir='.')
    series = imu_series(scenario, np.random.default_rng(20))
    bench_imu_ekf(scenario, series)
    bench_fusion(duration)
    outage_table(5.0)
    if not args.quick:
        outage_table(15.0)
    return 0


if __name__ == '__main__':
    sys.exit(main())
