"""ar-tracking detect-markers on the real AprilTag photos and on a rendered frame with pose."""
import json

import cv2
import numpy as np
import pytest

from ar_tracking.camera.model import CameraModel, save_camera_yaml
from ar_tracking.cli.main import main
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy
from ar_tracking.markers.dictionaries import get_dictionary
from ar_tracking.render.markers import MarkerRenderer, PlacedMarker


@pytest.mark.shared_data
def test_json_on_real_photos(shared_data, capsys):
    images = sorted(str(p) for p in (shared_data / 'apriltag').glob('*.jpg'))
    assert main(['detect-markers', *images, '--dictionary', 'DICT_APRILTAG_36h11', '--backend', 'apriltag',
                 '--json']) == 0
    document = json.loads(capsys.readouterr().out)
    counts = [len(entry['detections']) for entry in document['images']]
    assert [entry['path'] for entry in document['images']] == images
    assert sum(counts) >= 46
    detection = document['images'][0]['detections'][0]
    assert detection['id'] == 0 and np.shape(detection['corners']) == (4, 2) and detection['margin'] > 0
    assert 'pose' not in detection


def test_pose_and_covariance_with_camera(tmp_path, capsys):
    camera = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5, D=(-0.05, 0.01, 0, 0, 0))
    save_camera_yaml(camera, tmp_path / 'cam.yaml')
    T = make_transform(matrix_from_rpy(np.pi + 0.3, 0.1, 0.2), [0.05, 0.02, 0.8])
    image = MarkerRenderer(camera).render(get_dictionary('DICT_5X5_100'), [PlacedMarker(42, 0.12, T)])
    cv2.imwrite(str(tmp_path / 'frame.png'), image)
    assert main(['detect-markers', str(tmp_path / 'frame.png'), '--dictionary', 'DICT_5X5_100',
                 '--camera', str(tmp_path / 'cam.yaml'), '--size', '0.12', '--json']) == 0
    (detection,) = json.loads(capsys.readouterr().out)['images'][0]['detections']
    assert detection['id'] == 42 and detection['margin'] is None
    T_est = np.array(detection['pose']['T_camera_marker'])
    assert np.linalg.norm(T_est[:3, 3] - T[:3, 3]) < 0.005 * 0.8
    assert np.all(np.linalg.eigvalsh(np.array(detection['pose']['covariance'])) > 0)


def test_markers_sharing_an_id_each_get_their_own_pose(tmp_path, capsys):
    """A sheet of one tag printed twice: one pose per marker, each its own (they all had one target's)."""
    camera = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
    save_camera_yaml(camera, tmp_path / 'cam.yaml')
    truths = [make_transform(matrix_from_rpy(np.pi + 0.2, 0.1, 0.3), [-0.15, 0.02, 0.9]),
              make_transform(matrix_from_rpy(np.pi - 0.3, -0.2, -0.5), [0.16, -0.05, 1.1])]
    image = MarkerRenderer(camera).render(get_dictionary('DICT_4X4_50'), [PlacedMarker(3, 0.1, T) for T in truths])
    cv2.imwrite(str(tmp_path / 'sheet.png'), image)
    assert main(['detect-markers', str(tmp_path / 'sheet.png'), '--dictionary', 'DICT_4X4_50',
                 '--camera', str(tmp_path / 'cam.yaml'), '--size', '0.1', '--json']) == 0
    detections = json.loads(capsys.readouterr().out)['images'][0]['detections']
    assert [d['id'] for d in detections] == [3, 3]
    for d in detections:
        T_est = np.array(d['pose']['T_camera_marker'])
        nearest = min(truths, key=lambda T: np.linalg.norm(T[:3, 3] - T_est[:3, 3]))
        assert np.linalg.norm(T_est[:3, 3] - nearest[:3, 3]) < 0.005 * nearest[2, 3]
    positions = [np.array(d['pose']['T_camera_marker'])[:3, 3] for d in detections]
    assert np.linalg.norm(positions[0] - positions[1]) > 0.2


@pytest.mark.parametrize('extra, message', [
    (['--dictionary', 'DICT_9X9_1'], 'unknown marker dictionary'),
    (['--dictionary', '{folder}/README.txt'], 'README.txt: not a dictionary YAML: a custom dictionary file is named '
                                              '*.yaml or *.yml, this one is *.txt'),
    (['--dictionary', '{folder}/markers'], 'markers: not a dictionary YAML: a custom dictionary file is named '
                                           '*.yaml or *.yml, this one has no suffix'),
    (['--dictionary', 'DICT_4X4_50', '--size', '0.1'], '--camera and --size go together'),
    (['--dictionary', 'DICT_4X4_50', '--backend', 'apriltag'], 'aruco backend'),
])
def test_bad_input_exits_non_zero_with_one_line(tmp_path, capsys, extra, message):
    cv2.imwrite(str(tmp_path / 'blank.png'), np.full((48, 64), 200, np.uint8))
    (tmp_path / 'README.txt').write_text('marker notes')
    (tmp_path / 'markers').write_text('0: [1]')
    assert main(['detect-markers', str(tmp_path / 'blank.png'), *[e.format(folder=tmp_path) for e in extra]]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_unreadable_image(tmp_path, capsys):
    (tmp_path / 'notes.txt').write_text('not an image')
    assert main(['detect-markers', str(tmp_path / 'notes.txt'), '--dictionary', 'DICT_4X4_50']) == 2
    assert 'not an image' in capsys.readouterr().err
