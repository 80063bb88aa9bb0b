"""Fusion on simulated streams: the simulator's IMU and GPS, vision poses from its camera truth.

Vision here is what a tracker would report: the true camera pose at the camera rate with
Gaussian position/rotation noise and the declared covariance, absent during outages. Used
by the acceptance tests and ``bench/bench_fusion.py`` so both measure the same thing.
"""
from dataclasses import dataclass

import numpy as np
import yaml

from ar_tracking.fusion.engine import EngineConfig, FusionEngine
from ar_tracking.fusion.filter import FilterNoise
from ar_tracking.geometry.transforms import invert_transform, rotvec_to_matrix
from ar_tracking.sim import NS, Scenario
from ar_tracking.sim.sensors import gps_series, imu_series

# The simulator's MEMS-grade IMU (the noise of its scenario files, Kalibr densities), with
# turn-on biases larger than its demo's.
MEMS_IMU = {'rate_hz': 200.0, 'gyro_noise_density': 1.7e-4, 'gyro_random_walk': 2.0e-5,
            'accel_noise_density': 2.0e-3, 'accel_random_walk': 3.0e-3,
            'gyro_bias': [0.004, -0.003, 0.005], 'accel_bias': [0.05, -0.04, 0.03]}


def walk_scenario_text(duration_s: float = 60.0, seed: int = 0, R_CI_rpy_deg=(90.0, 0.0, 90.0), gps: dict | None = None,
                       camera_info: str = 'bags/cameras/sim_640x480.yaml', max_speed_mps: float = 0.36) -> str:
    """A hand-held camera walking a Lissajous loop (speed <= max_speed_mps) while turning about all axes."""
    times = np.arange(0.0, duration_s + 1e-9, 1.0)
    w = 2 * np.pi
    # Amplitudes chosen so the peak speed of the loop is max_speed_mps.
    ax, ay, az = 2.0, 1.5, 0.3
    peak = np.sqrt((ax * w / 40) ** 2 + (ay * w / 20) ** 2 + (az * w / 15) ** 2)
    k = max_speed_mps / peak
    waypoints = []
    for t in times:
        p = [k * ax * np.sin(w * t / 40), k * ay * np.sin(w * t / 20), 1.5 + k * az * np.sin(w * t / 15)]
        rpy = [-90 + 20 * np.sin(w * t / 17), 15 * np.sin(w * t / 11), 40 * np.sin(w * t / 23)]
        waypoints.append({'t_s': float(t), 'position': [round(float(x), 6) for x in p],
                          'rpy_deg': [round(float(x), 6) for x in rpy]})
    doc = {'name': 'fusion_walk', 'duration_s': float(duration_s), 'seed': int(seed),
           'camera': {'info': camera_info, 'rate_hz': 15.0, 'trajectory': {'waypoints': waypoints}},
           'imu': {**MEMS_IMU, 'R_CI_rpy_deg': list(map(float, R_CI_rpy_deg)), 'T_CI_m': [0.02, -0.03, 0.01]}}
    if gps is not None:
        doc['gps'] = {'datum': [46.2044, 6.1432, 400.0], 'lever_arm_m': [0.0, 0.0, 0.0], **gps}
    return yaml.safe_dump(doc, sort_keys=False)


@dataclass
class VisionPoses:
    stamps_ns: np.ndarray
    T_world_camera: np.ndarray      # (N, 4, 4) measured
    covariance: np.ndarray          # 6x6, world axes


def vision_poses(scenario: Scenario, outages_s=(), sigma_position_m=0.003, sigma_rotation_rad=np.radians(0.2),
                 rng=None) -> VisionPoses:
    rng = np.random.default_rng(0) if rng is None else rng
    stamps = scenario.frame_times_ns()
    t = stamps / NS
    keep = np.ones(len(t), bool)
    for start, end in outages_s:
        keep &= ~((t >= start) & (t < end))
    T = scenario.camera_trajectory.poses(t[keep])
    for k in range(len(T)):
        T[k, :3, 3] += rng.normal(0.0, sigma_position_m, 3)
        T[k, :3, :3] = rotvec_to_matrix(rng.normal(0.0, sigma_rotation_rad, 3)) @ T[k, :3, :3]
    cov = np.diag([sigma_position_m**2] * 3 + [sigma_rotation_rad**2] * 3)
    return VisionPoses(stamps[keep], T, cov)


def engine_config_for(scenario: Scenario, **overrides) -> EngineConfig:
    """An engine whose noise model is the scenario's IMU, output in the camera frame."""
    imu = scenario.imu
    noise = FilterNoise(gyro_noise=max(imu.gyro_noise_density, 1e-5), accel_noise=max(imu.accel_noise_density, 1e-4),
                        gyro_bias_walk=max(imu.gyro_random_walk, 1e-7),
                        accel_bias_walk=max(imu.accel_random_walk, 1e-6),
                        initial_gyro_bias_sigma=0.01, initial_accel_bias_sigma=0.1)
    options = dict(noise=noise, imu_rate_hz=imu.rate_hz, T_body_camera=invert_transform(imu.T_camera_imu),
                   output_frame='camera')
    if scenario.gps is not None:
        options['gps_lever_arm_body'] = scenario.gps.lever_arm_m
    options.update(overrides)
    return EngineConfig(**options).validate()


@dataclass
class SimRun:
    stamps_ns: np.ndarray
    T_world_camera: np.ndarray   # fused, (N, 4, 4)
    truth: np.ndarray            # (N, 4, 4)
    sources: np.ndarray          # (N,) str
    engine: FusionEngine

    def position_errors_m(self) -> np.ndarray:
        return np.linalg.norm(self.T_world_camera[:, :3, 3] - self.truth[:, :3, 3], axis=1)

    def rotation_errors_deg(self) -> np.ndarray:
        R_err = np.einsum('nji,njk->nik', self.truth[:, :3, :3], self.T_world_camera[:, :3, :3])
        c = (np.trace(R_err, axis1=1, axis2=2) - 1) / 2
        return np.degrees(np.arccos(np.clip(c, -1, 1)))

    def window(self, start_s: float, end_s: float) -> np.ndarray:
        t = self.stamps_ns / NS
        return (t >= start_s) & (t < end_s)


def run_sim(scenario: Scenario, config: EngineConfig, vision: VisionPoses | None, seed: int = 0,
            use_gps: bool = True) -> SimRun:
    """Feed the scenario's IMU (+ GPS) and the vision poses to an engine in stamp order."""
    rng = np.random.default_rng(seed)
    imu = imu_series(scenario, rng)
    events = [(int(s), 0, 'imu', k) for k, s in enumerate(imu.stamps_ns)]
    gps = gps_series(scenario, rng) if (use_gps and scenario.gps is not None) else None
    if gps is not None:
        events += [(int(s), 1, 'gps', k) for k, s in enumerate(gps.stamps_ns)]
    if vision is not None:
        events += [(int(s), 2, 'vision', k) for k, s in enumerate(vision.stamps_ns)]
    events.sort()
    engine = FusionEngine(config)
    stamps, poses, sources = [], [], []
    for stamp, _, kind, k in events:
        if kind == 'imu':
            out = engine.add_imu(stamp, imu.gyro[k], imu.accel[k])
        elif kind == 'gps':
            lat, lon, alt = gps.lla[k]
            out = engine.add_gps(stamp, scenario.gps.status, lat, lon, alt, gps.covariance)
        else:
            out = engine.add_vision_camera(stamp, vision.T_world_camera[k], vision.covariance)
        if out is not None and kind == 'imu':
            stamps.append(out.stamp_ns)
            poses.append(out.T_world_output)
            sources.append(out.source)
    stamps = np.array(stamps, dtype=np.int64)
    truth = scenario.camera_trajectory.poses(stamps / NS)
    return SimRun(stamps, np.array(poses), truth, np.array(sources), engine)
