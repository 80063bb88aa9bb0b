"""Zhang calibration: OpenCV's real chessboard views (published result), and rendered ChArUco / circle views."""
import json
import shutil

import cv2
import numpy as np
import pytest

from ar_tracking.calibration import CalibrationError
from ar_tracking.calibration.patterns import BoardSpec, detect, edge_width_px
from ar_tracking.calibration.zhang import ViewSelection, calibrate, select_views
from ar_tracking.camera.model import CameraModel, load_camera_yaml
from ar_tracking.cli.main import main
from ar_tracking.geometry.transforms import matrix_from_rpy

PUBLISHED_FX = 535.92  # OpenCV's left_intrinsics.yml (fix aspect ratio)
CHESSBOARD = ['--pattern', 'chessboard', '--cols', '9', '--rows', '6', '--square', '0.025']


def run_cli(capsys, *argv):
    code = main(['calibrate', 'camera', *argv, '--json'])
    out = capsys.readouterr()
    return code, (json.loads(out.out) if code == 0 else None), out.err


@pytest.mark.shared_data
@pytest.mark.parametrize('flags, max_rms', [([], 0.41), (['--fix-aspect-ratio'], 0.40)])
def test_opencv_chessboard_meets_published_result(shared_data, tmp_path, capsys, flags, max_rms):
    out = tmp_path / 'cam.yaml'
    code, report, err = run_cli(capsys, '--images', str(shared_data / 'opencv_chessboard' / 'left*.jpg'),
                                *CHESSBOARD, *flags, '--out', str(out))
    assert code == 0, err
    assert set(report) >= {'rms', 'camera_matrix', 'distortion', 'views_used', 'views_rejected'}
    assert report['rms'] <= max_rms
    K = np.array(report['camera_matrix'])
    assert abs(K[0, 0] - PUBLISHED_FX) / PUBLISHED_FX < 0.005
    if flags:
        assert K[0, 0] == K[1, 1]
    assert report['views_used'] + report['views_rejected'] == 13 and report['views_used'] >= 12
    model = load_camera_yaml(out)
    np.testing.assert_allclose(model.K, K)
    assert (model.width, model.height) == (640, 480)
    assert 'detecting' in err  # the progress bar went to stderr


@pytest.mark.shared_data
def test_blurred_duplicate_and_foreign_views_are_rejected(shared_data, tmp_path, capsys):
    for path in sorted((shared_data / 'opencv_chessboard').glob('left0*.jpg')):
        shutil.copy(path, tmp_path / path.name)
    left01 = cv2.imread(str(tmp_path / 'left01.jpg'))
    cv2.imwrite(str(tmp_path / 'left01_blurred.png'), cv2.GaussianBlur(left01, (0, 0), 2.5))
    shifted = cv2.warpAffine(left01, np.float32([[1, 0, 1.5], [0, 1, -1.0]]), (640, 480),
                             borderMode=cv2.BORDER_REPLICATE)
    cv2.imwrite(str(tmp_path / 'left01_shifted.png'), shifted)
    cv2.imwrite(str(tmp_path / 'noise.png'), np.random.default_rng(0).integers(0, 255, (480, 640), np.uint8))
    code, report, err = run_cli(capsys, '--images', str(tmp_path / '*'), *CHESSBOARD, '--out', str(tmp_path / 'c.yaml'),
                                '--plot', str(tmp_path / 'report.png'))
    assert code == 0, err
    assert cv2.imread(str(tmp_path / 'report.png')) is not None
    reasons = {r['view'].rsplit('/', 1)[-1]: r['reason'] for r in report['rejected']}
    assert reasons['left01_blurred.png'].startswith('blurred')
    assert reasons['left01_shifted.png'].startswith('near-duplicate of')
    assert 'not found' in reasons['noise.png']
    assert report['views_used'] == 9 - sum(1 for r in reasons.values() if r.startswith('outlier'))


def test_sharpness_measure_tracks_blur():
    board = np.kron((np.indices((6, 8)).sum(axis=0) % 2) * 255, np.ones((40, 40))).astype(np.uint8)
    points = np.array([[10, 10], [309, 10], [309, 229], [10, 229]], float)
    widths = [edge_width_px(cv2.GaussianBlur(board, (0, 0), s), points) for s in (0.5, 1.5, 3.0)]
    assert widths[0] < 2.5 and np.all(np.diff(widths) > 0)
    assert abs(widths[2] / 3.0 - 2.5) < 0.3  # about 2.5 sigma for a blurred step


@pytest.mark.shared_data
@pytest.mark.parametrize('pattern_args, reason', [
    (['--pattern', 'chessboard', '--cols', '7', '--rows', '4', '--square', '0.025'], 'found in none'),
    (CHESSBOARD + ['--max-blur', '0.5'], 'usable view'),
])
def test_unusable_input_exits_with_one_reason(shared_data, tmp_path, capsys, pattern_args, reason):
    for name in ('left01.jpg', 'left02.jpg', 'left03.jpg', 'left04.jpg'):
        shutil.copy(shared_data / 'opencv_chessboard' / name, tmp_path / name)
    code, _, err = run_cli(capsys, '--images', str(tmp_path / '*.jpg'), *pattern_args,
                           '--out', str(tmp_path / 'c.yaml'))
    assert code == 2 and reason in err and len(err.strip().splitlines()[-1]) > 0
    assert not (tmp_path / 'c.yaml').exists()


def test_no_matching_images_and_mixed_sizes(tmp_path, capsys):
    code, _, err = run_cli(capsys, '--images', str(tmp_path / '*.png'), *CHESSBOARD, '--out', str(tmp_path / 'c.yaml'))
    assert code == 2 and 'matches no file' in err
    cv2.imwrite(str(tmp_path / 'a.png'), np.zeros((480, 640), np.uint8))
    cv2.imwrite(str(tmp_path / 'b.png'), np.zeros((240, 320), np.uint8))
    code, _, err = run_cli(capsys, '--images', str(tmp_path / '*.png'), *CHESSBOARD, '--out', str(tmp_path / 'c.yaml'))
    assert code == 2 and 'differs from the first view' in err


@pytest.mark.parametrize('option, value, message', [
    ('--out', '/nonexistent/dir/c.yaml', 'argument --out: /nonexistent/dir/c.yaml: the folder /nonexistent/dir does '
                                         'not exist'),
    ('--out', '{folder}', 'argument --out: {folder} is a folder; give the name of the file to write'),
    ('--plot', '/nonexistent/dir/p.png', 'argument --plot: /nonexistent/dir/p.png: the folder /nonexistent/dir does '
                                         'not exist'),
])
def test_an_output_that_cannot_be_written_is_refused_before_the_detection(tmp_path, capsys, option, value, message):
    cv2.imwrite(str(tmp_path / 'a.png'), np.zeros((48, 64), np.uint8))
    argv = {'--out': str(tmp_path / 'c.yaml'), option: value.format(folder=tmp_path)}
    try:
        code = main(['calibrate', 'camera', '--images', str(tmp_path / '*.png'), *CHESSBOARD,
                     *[a for item in argv.items() for a in item]])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and 'detecting' not in err
    (line,) = err.strip().splitlines()
    assert message.format(folder=tmp_path) in line


# Rendered views: a board texture warped by a known pinhole camera.
K_TRUE = np.array([[620.0, 0.0, 318.0], [0.0, 615.0, 243.0], [0.0, 0.0, 1.0]])
PX_PER_M = 5000.0


def charuco_texture(board: BoardSpec):
    size = (int(board.cols * board.square_m * PX_PER_M), int(board.rows * board.square_m * PX_PER_M))
    return board.charuco_board().generateImage(size, marginSize=0, borderBits=1)


def circles_texture(board: BoardSpec):
    # Circle (i, j) at ((i + 1) s, (j + 1) s): a one-spacing white margin around the grid.
    s = board.square_m * PX_PER_M
    tex = np.full((int((board.rows + 1) * s), int((board.cols + 1) * s)), 255, np.uint8)
    for j in range(board.rows):
        for i in range(board.cols):
            # Texture pixel centres sit at (x + 0.5) / PX_PER_M metres.
            cv2.circle(tex, (int(round(((i + 1) * s - 0.5) * 16)), int(round(((j + 1) * s - 0.5) * 16))),
                       int(0.3 * s * 16), 0, -1, cv2.LINE_AA, shift=4)
    return tex


def render_views(texture, count, seed):
    rng = np.random.default_rng(seed)
    h, w = texture.shape
    S = np.array([[1 / PX_PER_M, 0, 0.5 / PX_PER_M], [0, 1 / PX_PER_M, 0.5 / PX_PER_M], [0, 0, 1]])
    centre = np.array([w, h]) / PX_PER_M / 2
    views = []
    for _ in range(count):
        R = matrix_from_rpy(*np.deg2rad(rng.uniform(-30, 30, 3)))
        t = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.04, 0.04), rng.uniform(0.38, 0.5)])
        t = t - R @ np.array([*centre, 0])
        H = K_TRUE @ np.column_stack([R[:, 0], R[:, 1], t]) @ S
        views.append(cv2.warpPerspective(texture, H, (640, 480), flags=cv2.INTER_AREA, borderValue=160))
    return views


@pytest.mark.parametrize('board, texture', [
    (BoardSpec('charuco', 7, 5, 0.03, 0.022, 'DICT_5X5_100'), charuco_texture),
    (BoardSpec('circles', 7, 5, 0.03), lambda b: circles_texture(b)),
])
def test_rendered_board_recovers_known_intrinsics(board, texture):
    views = render_views(texture(board), 12, seed=5)
    detections = [detect(v, board, f'view{k}') for k, v in enumerate(views)]
    found = [d for d in detections if d is not None]
    assert len(found) >= 10
    report = calibrate(select_views(found, (640, 480)), (640, 480))
    assert report.rms_px < 0.3
    np.testing.assert_allclose(report.model.K, K_TRUE, rtol=0.01, atol=1.5)
    # The views hold no distortion: over the field they cover, the fitted distortion moves pixels little.
    pinhole = CameraModel(width=640, height=480, K=report.model.K)
    u, v = np.meshgrid(np.linspace(160, 480, 9), np.linspace(120, 360, 7))
    xy = pinhole.pixels_to_unit_plane(np.column_stack([u.ravel(), v.ravel()]))
    assert np.abs(report.model.unit_plane_to_pixels(xy) - pinhole.unit_plane_to_pixels(xy)).max() < 0.5


def test_fewer_than_three_views_is_refused():
    with pytest.raises(CalibrationError, match='2 usable view'):
        calibrate(ViewSelection(used=[None, None]), (640, 480))


@pytest.mark.parametrize('kwargs, match', [
    (dict(pattern='hexagons', cols=5, rows=4, square_m=0.02), 'not one of'),
    (dict(pattern='chessboard', cols=1, rows=4, square_m=0.02), 'at least 2x2'),
    (dict(pattern='charuco', cols=5, rows=4, square_m=0.02), 'needs --marker'),
    (dict(pattern='charuco', cols=5, rows=4, square_m=0.02, marker_m=0.01, dictionary='DICT_NOPE'), 'dictionary'),
    (dict(pattern='circles', cols=5, rows=4, square_m=0.0), 'not positive'),
])
def test_bad_board_spec(kwargs, match):
    with pytest.raises(CalibrationError, match=match):
        BoardSpec(**kwargs)


@pytest.mark.shared_data
def test_views_from_a_bag_give_the_same_calibration_as_the_files(shared_data, tmp_path, capsys):
    from ar_tracking.bag import BagWriter
    from msg_adapters.image import array_to_image

    files = sorted((shared_data / 'opencv_chessboard').glob('left0*.jpg'))
    with BagWriter(tmp_path / 'views') as bag:
        bag.add_topic('/camera/image_raw', 'sensor_msgs/msg/Image')
        for k, path in enumerate(files):
            gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
            bag.write('/camera/image_raw', (k + 1) * 10**8, array_to_image(gray, 'mono8', (k + 1) * 10**8, 'camera'))
    for path in files:
        shutil.copy(path, tmp_path / path.name)
    code, from_files, err = run_cli(capsys, '--images', str(tmp_path / '*.jpg'), *CHESSBOARD,
                                    '--out', str(tmp_path / 'a.yaml'))
    assert code == 0, err
    code, from_bag, err = run_cli(capsys, '--bag', str(tmp_path / 'views'), *CHESSBOARD,
                                  '--out', str(tmp_path / 'b.yaml'))
    assert code == 0, err
    assert from_bag['views_used'] == from_files['views_used'] == len(files) - from_files['views_rejected']
    assert from_bag['rms'] == pytest.approx(from_files['rms'], rel=1e-9)
    np.testing.assert_allclose(from_bag['camera_matrix'], from_files['camera_matrix'], rtol=1e-9)
    code, _, err = run_cli(capsys, '--bag', str(tmp_path / 'views'), '--topic', '/nope', *CHESSBOARD,
                           '--out', str(tmp_path / 'c.yaml'))
    assert code == 2 and '/nope' in err
