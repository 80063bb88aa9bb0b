"""`ar-tracking calibrate extrinsic` on a simulator bag: the camera pose in the mocap frame against the scenario."""
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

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


@pytest.fixture(scope='module')
def one_axis_bag(tmp_path_factory):
    """The board only rolls (0 -> 20 degrees in 2 s): one rotation axis leaves the pose free along it."""
    scenario = yaml.safe_load(SCENARIO.read_text())
    scenario['camera']['info'] = str((SCENARIO.parent / scenario['camera']['info']).resolve())
    scenario['duration_s'] = 2
    scenario['objects'][0]['trajectory']['waypoints'] = [
        {'t_s': 0.0, 'position': [0.0, 0.0, 0.0], 'rpy_deg': [0, 0, 0]},
        {'t_s': 2.0, 'position': [0.0, 0.0, 0.0], 'rpy_deg': [20, 0, 0]}]
    folder = tmp_path_factory.mktemp('one_axis')
    (folder / 'one_axis.yaml').write_text(yaml.safe_dump(scenario))
    write_bag(Scenario.from_yaml(folder / 'one_axis.yaml'), folder / 'bag', progress=False)
    return folder / 'bag', None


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


BOARD_SIZE = ['--cols', '9', '--rows', '6']
NOT_EXPLAINED = 'the fit does not explain the corners'


@pytest.mark.parametrize('bag_fixture, argv, reason', [
    ('board_bag', ['--board-topic', '/camera/camera_info', *BOARD_SIZE, '--square', '0.04'], 'not a pose type'),
    ('board_bag', ['--image-topic', '/mocap/camera/pose', *BOARD], 'not Image or CompressedImage'),
    ('board_bag', ['--camera-info-topic', '/nope', *BOARD], "no CameraInfo on '/nope'"),
    # The static camera's body given as the board's: it was solved, 8.5e14 m away, 76 px.
    ('board_bag', ['--board-topic', '/mocap/camera/pose', *BOARD_SIZE, '--square', '0.04'],
     'mocap body /mocap/camera/pose does not rotate between views (at most 0.0 degrees; it must rotate > 5 '
     'degrees about two axes): is mocap body /mocap/camera/pose the board\'s?'),
    ('board_bag', ['--board-topic', '/mocap/camera/pose', *BOARD_SIZE, '--square', '0.04',
                   '--initial', '1.38', '-0.25', '0.22', '18', '6', '28'], 'does not rotate between views'),
    # It was 38 mm off the truth at 0.039 px.
    ('one_axis_bag', BOARD, 'mocap body /mocap/board/pose rotates about one axis only'),
    # Millimetres for metres (121, 156, -829 m at 14 px) and a wrong size (30 cm off at 6.5 px).
    ('board_bag', ['--board-topic', '/mocap/board/pose', *BOARD_SIZE, '--square', '40'], NOT_EXPLAINED),
    ('board_bag', ['--board-topic', '/mocap/board/pose', *BOARD_SIZE, '--square', '0.025'], NOT_EXPLAINED),
])
def test_bad_input_is_one_line_and_exit_2(request, capsys, bag_fixture, argv, reason):
    bag, _ = request.getfixturevalue(bag_fixture)
    assert main(['calibrate', 'extrinsic', str(bag), *argv, '--json']) == 2
    out, err = capsys.readouterr()
    # The progress bar shares stderr; the error is its one last line.
    assert out == '' and reason in err.splitlines()[-1] and err.count('error:') == 1
