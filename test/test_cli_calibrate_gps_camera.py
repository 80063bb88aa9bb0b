"""`ar-tracking calibrate gps-camera` on the Husky bag: the alignment, and the heading drift it must expose."""
import json
from pathlib import Path

import pytest

from ar_tracking.cli.main import main

PARAMS = Path(__file__).resolve().parents[1] / 'params' / 'robot_localization_test1.yaml'


@pytest.mark.shared_data
def test_husky_gps_alignment_flags_the_heading_drift(shared_data, tmp_path, capsys):
    bag = shared_data / 'robot_localization' / 'test1.bag'
    assert main(['calibrate', 'gps-camera', str(bag), '--params', str(PARAMS), '--gps-topic', '/fix',
                 '--json', '--plot', str(tmp_path / 'gps.png')]) == 0
    doc = json.loads(capsys.readouterr().out)
    # The data README: one fitted rotation leaves ~21 m RMS, the heading drifts ~27 degrees.
    assert doc['single_rotation_all_pairs']['rms_m'] > 15.0
    assert doc['single_rotation_all_pairs']['pairs'] > 900
    drift = doc['heading_drift']
    assert drift['drift_detected'] and 20.0 < drift['drift_deg'] < 50.0
    assert 'heading drift' in doc['warning']
    # The first and last minutes alone differ by about the README's figure.
    assert 10.0 < abs(drift['segment_yaw_deg'][-1] - drift['segment_yaw_deg'][0]) < 40.0
    assert (tmp_path / 'gps.png').stat().st_size > 5000
