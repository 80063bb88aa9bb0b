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


@pytest.mark.shared_data
def test_the_drift_warning_goes_to_stderr_in_text_mode(shared_data, capsys):
    """stdout is the result; the warning went there, between the figures."""
    bag = shared_data / 'robot_localization' / 'test1.bag'
    assert main(['calibrate', 'gps-camera', str(bag), '--params', str(PARAMS), '--gps-topic', '/fix']) == 0
    out, err = capsys.readouterr()
    assert 'segment yaws' in out and 'heading drift' not in out.lower()
    assert 'warning: ' in err and 'heading drift' in err


@pytest.mark.shared_data
@pytest.mark.parametrize('segment_s, message', [
    ('0.01', '--segment-s 0.01: 0 of the '),
    ('10000', '--segment-s 10000: 1 of the 1 segments of this'),
])
def test_a_segment_length_that_leaves_no_drift_check_is_one_error(shared_data, tmp_path, capsys, segment_s, message):
    """Segments too short to span 10 m, or one for the whole run, gave 'segment yaws [] spread 0.00 deg', exit 0."""
    bag = shared_data / 'robot_localization' / 'test1.bag'
    assert main(['calibrate', 'gps-camera', str(bag), '--params', str(PARAMS), '--gps-topic', '/fix',
                 '--segment-s', segment_s, '--plot', str(tmp_path / 'gps.png')]) == 2
    err = capsys.readouterr().err
    assert err.splitlines()[-1].startswith(f'ar-tracking calibrate gps-camera: error: {message}')
    assert 'heading drift check needs 2' in err.splitlines()[-1]
    assert 'gps-camera:' in err and 'fuse-bag' not in err      # the progress bar names this command
    assert not (tmp_path / 'gps.png').exists()
