"""Marker maps and boards: YAML, overlap refusal, joint pose under occlusion and with an outlier."""
from pathlib import Path

import numpy as np
import pytest

from ar_tracking.camera.model import CameraModel
from ar_tracking.geometry.transforms import compose, make_transform, matrix_from_rpy, rotation_angle_deg
from ar_tracking.markers import MarkerConfigError
from ar_tracking.markers.dictionaries import get_dictionary
from ar_tracking.markers.maps import TargetsConfig, load_targets_yaml, map_from_poses
from ar_tracking.markers.synthetic import PlacedMarker, SyntheticCamera
from ar_tracking.markers.tracker import MarkerTracker, TrackerConfig

EXAMPLE = Path(__file__).resolve().parents[1] / 'params' / 'markers' / 'example_map.yaml'
CAMERA = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5, D=(-0.05, 0.01, 0, 0, 0))
DICTIONARY = get_dictionary('DICT_4X4_50')


def site_map(rows=4, cols=5, size_m=0.08, pitch_m=0.2):
    """20 markers on a wall, some tilted, ids 0..19."""
    entries = []
    for r in range(rows):
        for c in range(cols):
            tilt = matrix_from_rpy(0.0, np.radians(15 * ((r + c) % 3 - 1)), 0.0)
            entries.append((r * cols + c, size_m,
                            make_transform(tilt, [(c - 2) * pitch_m, (r - 1.5) * pitch_m, 0.02 * (r % 2)])))
    return map_from_poses('site', entries), entries


def render_map(synthetic, T_camera_site, entries, rng, skip=(), moved=None):
    markers = []
    for marker_id, size_m, T_site_marker in entries:
        if marker_id in skip:
            continue
        T = compose(T_camera_site, T_site_marker)
        if marker_id == moved:
            T = compose(T, make_transform(np.eye(3), [0.05, 0.0, 0.0]))  # knocked 5 cm off its surveyed place
        markers.append(PlacedMarker(marker_id, size_m, T))
    return synthetic.render(DICTIONARY, markers, noise_sigma=2.0, rng=rng)


def test_example_yaml_loads():
    config = load_targets_yaml(EXAMPLE, DICTIONARY)
    assert [m.name for m in config.maps] == ['site', 'board']
    assert config.maps[1].ids == [20, 21, 22, 23, 24, 25]
    assert [p.name for p in config.pairs] == ['ruler'] and config.tools[0].hold_frames == 2


@pytest.mark.parametrize('text, message', [
    ('maps: [{name: m, markers: [{id: 1, size_m: 0.1, xyz: [0, 0, 0]}, {id: 2, size_m: 0.1, xyz: [0.05, 0, 0]}]}]',
     'markers 1 and 2 overlap'),
    ('maps: [{name: m, markers: [{id: 1, size_m: 0.1}, {id: 1, size_m: 0.1, xyz: [1, 0, 0]}]}]', 'appears twice'),
    ('maps: [{name: a, markers: [{id: 1, size_m: 0.1}]}, {name: b, markers: [{id: 1, size_m: 0.1}]}]',
     "in both 'a' and 'b'"),
    ('maps: [{name: m, markers: [{size_m: 0.1}]}]', 'malformed'),
    ('maps: [{name: m, markers: [{id: 77, size_m: 0.1}]}]', r'ids \[77\] are not in dictionary DICT_4X4_50'),
    ('maps: [{name: b, grid_board: {cols: 10, rows: 10, marker_size_m: 0.04, separation_m: 0.01}}]',
     'not in dictionary'),
])
def test_bad_maps_are_refused(tmp_path, text, message):
    path = tmp_path / 'map.yaml'
    path.write_text(text)
    with pytest.raises(MarkerConfigError, match=message):
        load_targets_yaml(path, DICTIONARY)


def test_tilted_neighbours_do_not_count_as_overlap():
    site_map()  # tilted markers 0.2 m apart: valid


@pytest.fixture(scope='module')
def synthetic():
    return SyntheticCamera(CAMERA, supersample=2)


def test_map_survives_30_percent_occlusion_and_rejects_a_moved_marker(synthetic):
    marker_map, entries = site_map()
    tracker = MarkerTracker(TrackerConfig(dictionary='DICT_4X4_50', flow_max_frames=0),
                            TargetsConfig(maps=[marker_map]))
    rng = np.random.default_rng(4)
    worst_pct = 0.0
    for k in range(6):
        T = make_transform(matrix_from_rpy(np.pi + 0.2 * np.sin(k), 0.25 * np.cos(k), 0.1 * k),
                           [0.03 * k, -0.02, 1.6 + 0.1 * k])
        hidden = rng.choice(20, size=6, replace=False)  # 30 % of the markers
        moved = int(next(i for i in range(20) if i not in hidden))
        image = render_map(synthetic, T, entries, rng, skip=hidden, moved=moved)
        result = tracker.process(image, CAMERA, k * 33_000_000)
        (target,) = result.targets
        assert target.name == 'site' and len(target.extra['marker_ids']) >= 12
        assert result.outlier_ids == {'site': [moved]}
        worst_pct = max(worst_pct, 100 * np.linalg.norm(target.T_camera_target[:3, 3] - T[:3, 3]) / T[2, 3])
        assert rotation_angle_deg(target.T_camera_target[:3, :3].T @ T[:3, :3]) < 0.5
    print(f'map with 30 % occluded and one moved marker: worst position error {worst_pct:.3f} % of distance')
    assert worst_pct <= 1.0


def test_grid_and_charuco_boards_track(synthetic, tmp_path):
    import cv2
    path = tmp_path / 'boards.yaml'
    path.write_text('maps:\n  - {name: charuco, charuco_board: {squares_x: 5, squares_y: 4, square_m: 0.04, '
                    'marker_m: 0.03}}\n')
    config = load_targets_yaml(path, DICTIONARY)
    board = config.boards['charuco']
    # Print the board as OpenCV draws it and view it through the camera by a homography.
    printed = board.generateImage((1000, 800), marginSize=0)
    T = make_transform(matrix_from_rpy(np.pi + 0.3, 0.2, 0.1), [0.01, 0.0, 0.45])
    half_w, half_h = 0.1, 0.08
    corners_board = np.array([[-half_w, half_h, 0], [half_w, half_h, 0], [half_w, -half_h, 0], [-half_w, -half_h, 0]])
    # A homography view of the print is exact for a pinhole camera.
    pinhole = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
    image_corners = pinhole.project(corners_board @ T[:3, :3].T + T[:3, 3])
    H = cv2.getPerspectiveTransform(np.float32([[-0.5, -0.5], [999.5, -0.5], [999.5, 799.5], [-0.5, 799.5]]),
                                    image_corners.astype(np.float32))
    image = cv2.warpPerspective(printed, H, (640, 480), flags=cv2.INTER_LINEAR, borderValue=128)
    tracker = MarkerTracker(TrackerConfig(dictionary='DICT_4X4_50'), config)
    (target,) = tracker.process(image, pinhole, 0).targets
    assert len(target.extra['marker_ids']) == 10
    assert np.linalg.norm(target.T_camera_target[:3, 3] - T[:3, 3]) < 0.005 * T[2, 3]
    assert rotation_angle_deg(target.T_camera_target[:3, :3].T @ T[:3, :3]) < 0.5
