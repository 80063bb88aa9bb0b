"""`ar-tracking calibrate extrinsic` on a simulator bag: the camera pose in the mocap frame against the scenario."""
import json
from pathlib import Path

import numpy as np
import pytest

from ar_tracking.cli.main import main
from ar_tracking.geometry.transforms import invert_transform, rotation_angle_deg
from ar_tracking.sim import Scenario
from ar_tracking.sim.bag_output import write_bag

SCENARIO = Path(__file__).resolve().parent.parent / 'bags' / 'scenarios' / 'extrinsic_board.yaml'
BOARD = ['--board-topic', '/mocap/board/pose', '--cols', '9', '--rows', '6', '--square', '0.04']


@pytest.fixture(scope='module')
def board_bag(tmp_path_factory):
    scenario = Scenario.from_yaml(SCENARIO)
    path = tmp_path_factory.mktemp('extrinsic') / 'bag'
    write_bag(scenario, path, progress=False)
    # Truth, from the scenario alone: the camera is static and the board is its mocap body.
    T_camera_mocap = invert_transform(scenario.mocap.T_mocap_world @ scenario.truth(0)['camera'])
    return path, T_camera_mocap


@pytest.mark.parametrize('start, initial, before_px', [
    ('hand-eye', [], (0.0, 5.0)),
    # A rough guess (20 cm, 20 degrees off): hundreds of pixels, as the study's ~280 px start.
    ('initial', ['--initial', '1.38', '-0.25', '0.22', '18', '6', '28'], (150.0, 2000.0)),
])
def test_recovers_the_camera_pose_within_2_mm_and_0_1_degree(board_bag, capsys, start, initial, before_px):
    bag, truth = board_bag
    assert main(['calibrate', 'extrinsic', str(bag), *BOARD, *initial, '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    X = np.array(doc['T_camera_mocap'])
    error = invert_transform(truth) @ X
    assert np.linalg.norm(error[:3, 3]) < 0.002
    assert rotation_angle_deg(error[:3, :3]) < 0.1
    # The board is the body: T_body_board = identity.
    Y = np.array(doc['T_body_board'])
    assert np.linalg.norm(Y[:3, 3]) < 0.002 and rotation_angle_deg(Y[:3, :3]) < 0.1
    assert doc['start'] == start and doc['views'] == doc['board_found'] == 48
    assert before_px[0] <= doc['mean_corner_error_before_px'] <= before_px[1]
    assert doc['mean_corner_error_after_px'] < 0.5
    assert np.allclose(doc['T_mocap_camera']['position_m'], invert_transform(X)[:3, 3])


@pytest.mark.parametrize('argv, reason', [
    (['--board-topic', '/camera/camera_info', '--cols', '9', '--rows', '6', '--square', '0.04'], 'not a pose type'),
    (['--image-topic', '/mocap/camera/pose', *BOARD], 'not Image or CompressedImage'),
    (['--camera-info-topic', '/nope', *BOARD], "no CameraInfo on '/nope'"),
])
def test_bad_input_is_one_line_and_exit_2(board_bag, capsys, argv, reason):
    bag, _ = board_bag
    assert main(['calibrate', 'extrinsic', str(bag), *argv]) == 2
    assert reason in capsys.readouterr().err
