"""`ar-tracking fuse-bag` on robot_localization's real Husky bag: upstream's EKF acceptance."""
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from ar_tracking.cli.main import main

PARAMS = Path(__file__).resolve().parents[1] / 'params' / 'robot_localization_test1.yaml'
# robot_localization's test_ekf_localization_node_bag1: final position and tolerance.
UPSTREAM_FINAL = np.array([-40.0454, -76.9988, -2.6974])
UPSTREAM_TOLERANCE_M = 1.0452


@pytest.mark.shared_data
def test_husky_bag_ends_where_upstreams_ekf_test_asserts(shared_data, tmp_path, capsys):
    bag = shared_data / 'robot_localization' / 'test1.bag'
    plot = tmp_path / 'trajectory.png'
    assert main(['fuse-bag', str(bag), '--params', str(PARAMS), '--json', '--plot', str(plot)]) == 0
    doc = json.loads(capsys.readouterr().out)
    final = doc['final']
    distance = np.linalg.norm(np.array(final['position']) - UPSTREAM_FINAL)
    assert distance <= UPSTREAM_TOLERANCE_M, distance
    assert abs(np.linalg.norm(final['orientation_xyzw']) - 1) < 1e-6
    assert final['stamp'] == pytest.approx(1432235893.28, abs=0.05)
    # Every message of the two fused topics was used: none refused, none gated.
    assert doc['updates']['imu'] == 11865 and doc['updates']['odom'] == 3952
    assert doc['updates']['applied_odom'] == 3952
    assert doc['rejected'] == {}
    assert plot.stat().st_size > 5000


@pytest.mark.shared_data
def test_missing_topic_is_one_clear_error(shared_data, tmp_path, capsys):
    params = yaml.safe_load(PARAMS.read_text())
    params['fusion']['ros__parameters']['odom_topic'] = '/wheel/odom'
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump(params))
    assert main(['fuse-bag', str(shared_data / 'robot_localization' / 'test1.bag'), '--params', str(path),
                 '--json']) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    assert "'/wheel/odom'" in captured.err and 'not in the bag' in captured.err


def test_missing_params_section_is_one_clear_error(tmp_path, capsys):
    path = tmp_path / 'params.yaml'
    path.write_text('other_node: {ros__parameters: {}}\n')
    assert main(['fuse-bag', str(tmp_path / 'no.bag'), '--params', str(path), '--json']) == 2
    assert 'fusion: ros__parameters' in capsys.readouterr().err
