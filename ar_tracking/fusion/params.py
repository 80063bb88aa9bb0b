"""The fusion node's parameters: one table for the node's declarations, the params YAML and fuse-bag.

A params file is the usual ROS 2 form (``fusion: {ros__parameters: {...}}``); ``load_params``
reads it without ROS so that ``ar-tracking fuse-bag`` and the node share one configuration.
"""
import numpy as np

from ar_tracking.fusion import FusionInputError
from ar_tracking.fusion.engine import EngineConfig
from ar_tracking.fusion.filter import FilterNoise
from ar_tracking.fusion.gps import Datum
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy, quat_xyzw_to_matrix
from ar_tracking.errors import read_yaml

# name: (default, description, (low, high) or None)
FUSION_PARAMETERS = {
    'world_frame': ('world', 'Frame of the fused pose (ENU, z up)', None),
    'body_frame': ('imu_link', 'The filter body: the frame the IMU samples are rotated into', None),
    'output_frame': ('body', "Pose published: 'body' or 'camera' (through T_body_camera)", None),
    'camera_frame': ('camera_optical_frame', 'Child frame when output_frame is camera', None),
    'imu_topic': ('/imu/data', 'sensor_msgs/Imu input (imu_ekf output or a raw IMU)', None),
    'use_imu_orientation': (False, 'Fuse the orientation the IMU message carries (absent per REP 145 is skipped); '
                            'only when that orientation is in world_frame', None),
    'imu_rate_hz': (200.0, 'Configured IMU rate; other rates are handled and counted', (1.0, 10000.0)),
    'odom_topic': ('', 'nav_msgs/Odometry wheel odometry (twist linear velocity used); empty: none', None),
    'gps_topic': ('/gps/fix', 'sensor_msgs/NavSatFix input; empty: none', None),
    'vision_topics': (['/markers/board/pose'], 'PoseWithCovarianceStamped inputs from trackers', None),
    'vision_target_poses': ([0.0], 'T_world_target per vision topic, 7 numbers each (x y z qx qy qz qw); '
                            'a message whose frame_id is world_frame is the camera-in-world pose instead', None),
    'T_body_imu': ([0.0] * 6, 'IMU pose in the body: x y z roll pitch yaw (m, rad)', None),
    'T_body_camera': ([0.0] * 6, 'Camera pose in the body: x y z roll pitch yaw (m, rad)', None),
    'gps_lever_arm': ([0.0] * 3, 'GPS antenna position in the body frame (m)', None),
    'gyro_noise': (0.003, 'Gyro white noise density, rad/s/sqrt(Hz)', (1e-7, 10.0)),
    'accel_noise': (0.05, 'Accelerometer white noise density, m/s^2/sqrt(Hz)', (1e-7, 100.0)),
    'gyro_bias_walk': (3e-5, 'Gyro bias random walk, rad/s^2/sqrt(Hz)', (1e-10, 1.0)),
    'accel_bias_walk': (1e-3, 'Accelerometer bias random walk, m/s^3/sqrt(Hz)', (1e-10, 10.0)),
    'gate_probability': (0.9999, 'Chi-square quantile of the Mahalanobis gate (1.0: no gate)', (0.5, 1.0)),
    'history_s': (1.0, 'Late measurements up to this age are re-filtered', (0.01, 30.0)),
    'reset_jump_s': (3.0, 'A stamp jump larger than this (bag loop) resets the filter', (0.1, 3600.0)),
    'vision_timeout_s': (0.25, 'Vision counts as tracking while its last update is this recent', (0.01, 10.0)),
    'relock_after_s': (1.0, 'Vision gated without a break this long re-seeds the pose from it (the filter is lost)',
                       (0.05, 60.0)),
    'gps_timeout_s': (3.0, 'GPS counts as present while its last fix is this recent', (0.1, 60.0)),
    'initial_position': ([0.0], 'Known start position x y z; one value: unknown (first vision pose or GPS)', None),
    'datum': ([0.0], 'GPS datum latitude, longitude, altitude (deg, deg, m); one value: the first good fix', None),
    'gps_world': ('align', "'align': GPS fitted to the camera world online; 'enu': the world is ENU at the datum",
                  None),
    'gps_yaw_only': (True, 'Fit only a yaw (both frames gravity-aligned) in the GPS alignment', None),
    'gps_in_main': ('outage', "When GPS enters the main filter: 'outage', 'always' or 'never'", None),
    'outage_correction': (True, 'Predict the aid-vs-vision offset with a Gaussian process during outages', None),
    'rejoin_time_constant_s': (1.0, 'Time constant of the return to vision after an outage', (0.01, 60.0)),
}


def load_params(path, node_name: str = 'fusion') -> dict:
    """The ros__parameters of ``node_name`` in a ROS 2 params file, over the defaults."""
    document = read_yaml(path, FusionInputError, 'fusion parameters')
    section = None
    for key in (node_name, f'/{node_name}', '/**'):
        if isinstance(document, dict) and isinstance(document.get(key), dict):
            section = document[key].get('ros__parameters')
            break
    if not isinstance(section, dict):
        raise FusionInputError(f'{path}: no "{node_name}: ros__parameters:" section')
    unknown = sorted(set(section) - set(FUSION_PARAMETERS) - {'use_sim_time', 'diagnostics_period_s'})
    if unknown:
        raise FusionInputError(f'{path}: unknown parameter(s) {unknown}')
    for name, value in section.items():
        if name in FUSION_PARAMETERS:
            problem = _type_problem(value, *FUSION_PARAMETERS[name][::2])
            if problem:
                raise FusionInputError(f'{path}: parameter {name} = {value!r} {problem}')
    params = {name: spec[0] for name, spec in FUSION_PARAMETERS.items()}
    params.update(section)
    return params


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _type_problem(value, default, bounds) -> str | None:
    """What keeps ``value`` from being the parameter the node would declare with ``default`` and ``bounds``
    (its rclpy descriptor refuses the same), or None."""
    if isinstance(default, bool):
        return None if isinstance(value, bool) else 'must be true or false'
    if isinstance(default, str):
        return None if isinstance(value, str) else 'must be a string'
    if isinstance(default, list):
        kind = str if default and isinstance(default[0], str) else None
        if not isinstance(value, list) or not all(isinstance(v, str) if kind else _is_number(v) for v in value):
            return f'must be a list of {"strings" if kind else "numbers"}'
        return None if kind or np.all(np.isfinite(value)) else 'must hold finite numbers'
    if not (_is_number(value) and np.isfinite(value)):
        return 'must be a finite number'
    if bounds is not None and not bounds[0] <= value <= bounds[1]:
        return f'is out of range {bounds[0]:g}..{bounds[1]:g}'
    return None


def pose_from_xyzrpy(values, name: str) -> np.ndarray:
    v = np.asarray(values, float).reshape(-1)
    if v.size != 6 or not np.all(np.isfinite(v)):
        raise FusionInputError(f'parameter {name}: needs 6 finite numbers x y z roll pitch yaw, got {v.tolist()}')
    return make_transform(matrix_from_rpy(*v[3:]), v[:3])


def _optional_vector(values, size: int, name: str):
    v = np.asarray(values, float).reshape(-1)
    if v.size <= 1:
        return None
    if v.size != size or not np.all(np.isfinite(v)):
        raise FusionInputError(f'parameter {name}: needs {size} finite numbers (or one to leave it unset)')
    return v


def engine_config(params: dict) -> EngineConfig:
    noise = FilterNoise(gyro_noise=float(params['gyro_noise']), accel_noise=float(params['accel_noise']),
                        gyro_bias_walk=float(params['gyro_bias_walk']),
                        accel_bias_walk=float(params['accel_bias_walk']),
                        gate_probability=float(params['gate_probability']))
    datum = _optional_vector(params['datum'], 3, 'datum')
    lever = np.asarray(params['gps_lever_arm'], float).reshape(-1)
    if lever.size != 3:
        raise FusionInputError('parameter gps_lever_arm: needs 3 numbers')
    return EngineConfig(
        noise=noise, imu_rate_hz=float(params['imu_rate_hz']), history_s=float(params['history_s']),
        reset_jump_s=float(params['reset_jump_s']), vision_timeout_s=float(params['vision_timeout_s']),
        relock_after_s=float(params['relock_after_s']),
        gps_timeout_s=float(params['gps_timeout_s']),
        T_body_imu=pose_from_xyzrpy(params['T_body_imu'], 'T_body_imu'),
        T_body_camera=pose_from_xyzrpy(params['T_body_camera'], 'T_body_camera'),
        gps_lever_arm_body=lever, output_frame=str(params['output_frame']),
        initial_position=_optional_vector(params['initial_position'], 3, 'initial_position'),
        datum=None if datum is None else Datum(*map(float, datum)),
        gps_world=str(params['gps_world']), gps_yaw_only=bool(params['gps_yaw_only']),
        gps_in_main=str(params['gps_in_main']), outage_correction=bool(params['outage_correction']),
        rejoin_time_constant_s=float(params['rejoin_time_constant_s'])).validate()


def vision_target_poses(params: dict) -> dict:
    """topic -> T_world_target (None where the topic gives the camera in the world)."""
    topics = list(params['vision_topics'])
    values = np.asarray(params['vision_target_poses'], float).reshape(-1)
    if values.size <= 1:
        return dict.fromkeys(topics)
    if values.size != 7 * len(topics):
        raise FusionInputError(f'parameter vision_target_poses: needs 7 numbers per vision topic '
                               f'({7 * len(topics)}), got {values.size}')
    poses = {}
    for topic, v in zip(topics, values.reshape(-1, 7)):
        try:
            poses[topic] = make_transform(quat_xyzw_to_matrix(v[3:]), v[:3])
        except ValueError as exc:
            raise FusionInputError(f'parameter vision_target_poses for {topic}: {exc}') from None
    return poses
