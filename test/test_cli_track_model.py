"""`ar-tracking track-model` on rendered image files: JSON shape, pose against truth, bad input."""
import json

import cv2
import numpy as np
import pytest
import trimesh

from ar_tracking.camera.model import CameraModel, save_camera_yaml
from ar_tracking.cli.main import main
from ar_tracking.cli.track_model import read_init_poses
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy
from ar_tracking.markerless.scenes import SceneObject, box_mesh, render_frame, textured_background

CAMERA = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)


@pytest.fixture
def scene(tmp_path):
    trimesh.Trimesh(*box_mesh([200, 150, 100])).export(tmp_path / 'box.stl')
    save_camera_yaml(CAMERA, tmp_path / 'cam.yaml')
    background = textured_background(CAMERA)
    truth = []
    for k in range(3):
        T = make_transform(matrix_from_rpy(0.5, 0.5 + 0.01 * k, 0.2), [0.01 * k, 0.0, 1.0])
        frame = render_frame(CAMERA, [SceneObject(*box_mesh([0.2, 0.15, 0.1]), T)], background,
                             rng=np.random.default_rng(k))
        cv2.imwrite(str(tmp_path / f'frame{k}.png'), frame)
        truth.append(T)
    init = truth[0].copy()
    init[:3, 3] += [0.004, -0.003, 0.01]
    (tmp_path / 'init.txt').write_text(' '.join(f'{v:.9f}' for v in init.reshape(-1)))
    (tmp_path / 'init_nan.txt').write_text('1 0 0 nan  0 1 0 0  0 0 1 1  0 0 0 1')
    (tmp_path / 'init_scaled.txt').write_text('2 0 0 0  0 1 0 0  0 0 1 1  0 0 0 1')
    (tmp_path / 'init_mirrored.txt').write_text('-1 0 0 0  0 1 0 0  0 0 1 1  0 0 0 1')
    return tmp_path, truth


def test_json_with_init_pose(scene, capsys):
    folder, truth = scene
    code = main(['track-model', '--model', str(folder / 'box.stl'), '--units', 'mm', '--camera',
                 str(folder / 'cam.yaml'), '--images', str(folder / 'frame*.png'), '--init-pose',
                 str(folder / 'init.txt'), '--json'])
    assert code == 0
    out, err = capsys.readouterr()
    document = json.loads(out)
    assert [f['index'] for f in document['frames']] == [0, 1, 2]
    assert 'tracking: 100%' in err and '3/3' in err
    for frame, T in zip(document['frames'], truth):
        (obj,) = frame['objects']
        assert obj['name'] == 'box' and obj['state'] == 'tracking' and 0.5 < obj['score'] <= 1
        T_est = np.array(obj['T_camera_model'])
        assert np.linalg.norm(T_est[:3, 3] - T[:3, 3]) < 0.003
        np.testing.assert_allclose(obj['reference_point_camera'], T_est[:3, 3], atol=1e-9)


@pytest.mark.parametrize('extra, message', [
    (['--units', 'furlong'], "box.stl: unknown unit 'furlong'"),
    (['--units', ''], 'box.stl: the unit of the model is not given'),
    (['--distance-m', '2.5', '0.8'], 'distance_m [2.5, 0.8] must be two finite numbers, low <= high'),
    (['--roll-deg', '30', '-30'], 'roll_deg [30.0, -30.0] must be two finite numbers, low <= high'),
    (['--images', '{folder}/nothing*.png'], 'matches no file'),
    (['--cache-dir', '/proc/no-such-folder'], '/proc/no-such-folder: cannot make the cache folder of trained views'),
    (['--init-pose', '/nonexistent/init.txt'], 'cannot read the initial pose'),
    (['--init-pose', '{folder}/init_nan.txt'], 'init_nan.txt: the initial pose must be finite numbers'),
    (['--init-pose', '{folder}/init_scaled.txt'],
     'init_scaled.txt: the rotation block (upper-left 3x3) is not a rotation: it must be orthonormal with det +1'),
    (['--init-pose', '{folder}/init_mirrored.txt'], 'init_mirrored.txt: the rotation block (upper-left 3x3) is not'),
    (['--camera', '{folder}/frame0.png'], 'frame0.png: cannot read camera calibration (not a text file'),
    # Refused by the argument parser, naming the option.
    (['--min-score', '2'], 'argument --min-score: 2 is not in [0, 1]'),
    (['--detect-min-score', '-0.1'], 'argument --detect-min-score: -0.1 is not in [0, 1]'),
    (['--max-false-alarm', '-1'], 'argument --max-false-alarm: -1 is not in (0, 1]'),
    (['--detect-max-false-alarm', '0'], 'argument --detect-max-false-alarm: 0 is not in (0, 1]'),
    (['--scale', '-1'], 'argument --scale: -1 is not in (0, 1e+06]'),
    (['--turn-check-every-n-frames', '-1'], 'argument --turn-check-every-n-frames: -1 is not in [0, inf)'),
])
def test_bad_input_exits_with_one_line(scene, capsys, extra, message):
    folder, _ = scene
    args = ['track-model', '--model', str(folder / 'box.stl'), '--units', 'mm', '--camera', str(folder / 'cam.yaml'),
            '--images', str(folder / 'frame*.png')] + [e.format(folder=folder) for e in extra]
    try:
        code = main(args)
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert message in err[-1]


@pytest.mark.parametrize('digits', [6, 9])
def test_an_init_pose_printed_with_few_digits_is_a_rotation(tmp_path, digits):
    T = make_transform(matrix_from_rpy(0.5, -1.1, 2.9), [0.1, -0.2, 1.5])
    path = tmp_path / 'init.txt'
    path.write_text(' '.join(f'{v:.{digits}g}' for v in T.reshape(-1)))
    (pose,) = read_init_poses(path, 1)
    np.testing.assert_allclose(pose, T, atol=10.0 ** -digits)


@pytest.mark.parametrize('x, y', [(2.5, 0.0), (-5.0, 0.0), (0.0, 3.0)], ids=['right', 'left', 'below'])
def test_an_init_pose_far_out_of_the_image_is_not_tracked(scene, capsys, x, y):
    """A non-convex model (its self-occlusion rendered) left of, right of or below the image, at 1 m:
    nothing of it is seen, so the frame reports it not tracked."""
    folder, _ = scene
    cube = trimesh.Trimesh(*box_mesh([50, 50, 50])).apply_translation([0, 0, 100])
    trimesh.util.concatenate([trimesh.Trimesh(*box_mesh([200, 150, 100])), cube]).export(folder / 'two_boxes.stl')
    (folder / 'far.txt').write_text(f'1 0 0 {x}  0 1 0 {y}  0 0 1 1  0 0 0 1')
    assert main(['track-model', '--model', str(folder / 'two_boxes.stl'), '--units', 'mm', '--camera',
                 str(folder / 'cam.yaml'), '--images', str(folder / 'frame0.png'), '--init-pose',
                 str(folder / 'far.txt'), '--json']) == 0
    out, err = capsys.readouterr()
    (frame,) = json.loads(out)['frames']
    (obj,) = frame['objects']
    assert obj['state'] != 'tracking' and obj['T_camera_model'] is None and obj['score'] == 0
    assert 'Traceback' not in err


def test_bag_input_gives_the_same_poses(scene, tmp_path, capsys):
    from ar_tracking.bag import BagWriter
    from msg_adapters.image import array_to_image

    folder, truth = scene
    bag = tmp_path / 'frames_bag'
    with BagWriter(bag) as writer:
        writer.add_topic('/camera/image_raw', 'sensor_msgs/msg/Image')
        for k in range(3):
            frame = cv2.imread(str(folder / f'frame{k}.png'), cv2.IMREAD_GRAYSCALE)
            stamp = 1_000_000_000 + k * 40_000_000
            writer.write('/camera/image_raw', stamp, array_to_image(frame, 'mono8', stamp, 'camera_optical_frame'))
    assert main(['track-model', '--model', str(folder / 'box.stl'), '--units', 'mm', '--camera',
                 str(folder / 'cam.yaml'), '--bag', str(bag), '--topic', '/camera/image_raw', '--init-pose',
                 str(folder / 'init.txt'), '--json']) == 0
    out, err = capsys.readouterr()
    document = json.loads(out)
    assert [f['path_or_stamp'] for f in document['frames']] == [1_000_000_000, 1_040_000_000, 1_080_000_000]
    assert 'tracking: 100%' in err and '3/3' in err
    for frame, T in zip(document['frames'], truth):
        T_est = np.array(frame['objects'][0]['T_camera_model'])
        assert np.linalg.norm(T_est[:3, 3] - T[:3, 3]) < 0.003
