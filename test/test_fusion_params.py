"""Fusion parameters: the shipped params files load, and bad values are refused with a reason."""
from pathlib import Path

import numpy as np
import pytest
import yaml

from ar_tracking.fusion import FusionInputError
from ar_tracking.fusion.params import engine_config, load_params, vision_target_poses

PARAMS = Path(__file__).resolve().parents[1] / 'params'


@pytest.mark.parametrize('name', ['fusion.yaml', 'robot_localization_test1.yaml'])
def test_shipped_params_files_load(name):
    config = engine_config(load_params(PARAMS / name))
    assert config.history_s < config.reset_jump_s


def test_husky_mounting_is_the_readme_transform():
    config = engine_config(load_params(PARAMS / 'robot_localization_test1.yaml'))
    # imu_link's y axis is up on the Husky (its accelerometer reads +9.8 on y at rest).
    np.testing.assert_allclose(config.T_body_imu[:3, :3] @ [0, 1, 0], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(config.T_body_imu[:3, 3], [0, -0.3, 0.52])


def write(tmp_path, params: dict) -> Path:
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump({'fusion': {'ros__parameters': params}}))
    return path


BAD = {
    'unknown parameter': ({'gyro_nosie': 0.1}, 'unknown parameter'),
    'short pose': ({'T_body_imu': [0.0, 1.0]}, 'T_body_imu'),
    'bad datum': ({'datum': [1.0, 2.0]}, 'datum'),
    'history not below reset': ({'history_s': 5.0, 'reset_jump_s': 2.0}, 'history_s'),
    'unknown output frame': ({'output_frame': 'map'}, 'output_frame'),
    'target poses per topic': ({'vision_topics': ['/a', '/b'], 'vision_target_poses': [0.0] * 7}, '7 numbers'),
    # What the node's descriptors refuse, and fuse-bag ran with (or died of) before.
    'gate out of range': ({'gate_probability': 0.0}, r'gate_probability = 0.0 is out of range 0.5..1'),
    'gate above one': ({'gate_probability': 1.5}, 'is out of range 0.5..1'),
    'infinite noise': ({'gyro_noise': float('inf')}, 'gyro_noise = inf must be a finite number'),
    'string for a bool': ({'use_imu_orientation': 'false'}, "use_imu_orientation = 'false' must be true or false"),
    'string for a number': ({'imu_rate_hz': 'fast'}, "imu_rate_hz = 'fast' must be a finite number"),
    'list for a number': ({'imu_rate_hz': [1, 2]}, 'must be a finite number'),
    'null for a number': ({'imu_rate_hz': None}, 'must be a finite number'),
    'strings for numbers': ({'initial_position': ['a', 'b', 'c']}, 'must be a list of numbers'),
    'number for topics': ({'vision_topics': 5}, 'vision_topics = 5 must be a list of strings'),
    'number for a topic': ({'gps_topic': 5}, 'gps_topic = 5 must be a string'),
}


@pytest.mark.parametrize('case', BAD)
def test_bad_params_are_refused(tmp_path, case):
    params, message = BAD[case]
    with pytest.raises(FusionInputError, match=message):
        loaded = load_params(write(tmp_path, params))
        engine_config(loaded)
        vision_target_poses(loaded)


def test_missing_section_is_refused(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('imu_ekf: {ros__parameters: {}}\n')
    with pytest.raises(FusionInputError, match='fusion: ros__parameters'):
        load_params(path)
