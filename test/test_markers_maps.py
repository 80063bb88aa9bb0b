"""Marker maps and boards: YAML, overlap refusal, joint pose under occlusion and with an outlier."""
from pathlib import Path

import numpy as np
import pytest

from ar_tracking.camera.model import CameraModel
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy, rotation_angle_deg, rpy_from_matrix
from ar_tracking.markers import MarkerConfigError
from ar_tracking.markers.dictionaries import get_dictionary
from ar_tracking.markers.maps import TargetsConfig, load_targets_yaml, map_from_poses
from ar_tracking.markers.tracker import MarkerTracker, TrackerConfig
from ar_tracking.sim import Scenario, render_frame

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / 'params' / 'markers' / 'example_map.yaml'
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


def site_scenario(entries, hidden, moved):
    """The site map in the simulator, viewed from 1.6-2.1 m: ``hidden`` markers are not there
    (occluded), ``moved`` is knocked 5 cm along its x off its surveyed place."""
    lines = []
    for marker_id, size_m, T_site_marker in entries:
        if marker_id in hidden:
            continue
        position = T_site_marker[:3, 3] + (T_site_marker[:3, 0] * 0.05 if marker_id == moved else 0.0)
        rpy_deg = np.degrees(rpy_from_matrix(T_site_marker[:3, :3]))
        lines.append(f'      - {{id: {marker_id}, size_m: {size_m}, position: {position.tolist()}, '
                     f'rpy_deg: {rpy_deg.tolist()}}}')
    markers = '\n'.join(lines)
    return Scenario.from_text(f'''
name: site_map
duration_s: 2
seed: 4
camera:
  info: bags/cameras/sim_640x480.yaml
  rate_hz: 3
  noise: {{gaussian_sigma: 0.006, shot_full_well: 4000}}
  trajectory:
    waypoints:
      - {{t_s: 0, position: [0.3, -0.2, 1.6], look_at: [0, 0, 0], up: [0.2, 1, 0]}}
      - {{t_s: 2, position: [-0.4, 0.3, 2.0], look_at: [0.05, 0, 0], up: [-0.2, 1, 0]}}
objects:
  - name: site
    type: marker_map
    dictionary: DICT_4X4_50
    markers:
{markers}
''', base_dir=REPO)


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
    # What cv2.aruco would fail on with a SystemError, and names no topic can carry.
    ('maps: [{name: b, grid_board: {cols: -3, rows: 2, marker_size_m: 0.04, separation_m: 0.01}}]',
     r"map.yaml: grid_board 'b': the counts \[-3, 2\] must be integers of at least 1"),
    ('maps: [{name: b, grid_board: {cols: 3, rows: 2, marker_size_m: 0.0, separation_m: 0.01}}]',
     'marker_size_m 0.0 must be a positive length'),
    ('maps: [{name: b, grid_board: {cols: 3, rows: 2, marker_size_m: 0.04, separation_m: -0.01}}]',
     'separation_m -0.01 must be zero or a positive length'),
    ('maps: [{name: c, charuco_board: {squares_x: 1, squares_y: 4, square_m: 0.04, marker_m: 0.03}}]',
     "charuco_board 'c': the counts"),
    ('maps: [{name: m, markers: [{id: 1, size_m: .nan}]}]', 'marker 1 size_m nan must be a positive length'),
    ('maps: [{name: m, markers: [{id: 1, size_m: -0.1}]}]', 'marker 1 size_m -0.1 must be a positive length'),
    ('maps: [{name: m, markers: [{id: 1, size_m: 0.1, xyz: [.nan, 0, 0]}]}]', 'xyz and rpy_deg must be three finite'),
    ('maps: [{name: m, markers: [{id: 1, size_m: 0.1, xyz: [0, 0]}]}]', 'xyz and rpy_deg must be three finite'),
    ("maps: [{name: 'bad name!', markers: [{id: 1, size_m: 0.1}]}]",
     "target name 'bad name!' cannot be part of a topic"),
    ("pairs: [{name: 'a b/../c', from: x, to: y}]", r"target name 'a b/../c' cannot be part of a topic"),
])
def test_bad_maps_are_refused(tmp_path, text, message):
    path = tmp_path / 'map.yaml'
    path.write_text(text)
    with pytest.raises(MarkerConfigError, match=message):
        load_targets_yaml(path, DICTIONARY)


def test_tilted_neighbours_do_not_count_as_overlap():
    site_map()  # tilted markers 0.2 m apart: valid


def test_map_survives_30_percent_occlusion_and_rejects_a_moved_marker():
    """Simulator frames (scenario truth): 6 of 20 markers hidden, one off its surveyed place."""
    marker_map, entries = site_map()
    rng = np.random.default_rng(4)
    hidden = {int(i) for i in rng.choice(20, size=6, replace=False)}  # 30 % of the markers
    moved = next(i for i in range(20) if i not in hidden)
    sim = site_scenario(entries, hidden, moved)
    tracker = MarkerTracker(TrackerConfig(dictionary='DICT_4X4_50', flow_max_frames=0),
                            TargetsConfig(maps=[marker_map]))
    worst_pct, frames = 0.0, 0
    for t_ns in sim.frame_times_ns():
        T = sim.T_camera_object('site', int(t_ns))
        result = tracker.process(render_frame(sim, int(t_ns), rng), sim.camera_model, int(t_ns))
        (target,) = result.targets
        assert target.name == 'site' and len(target.extra['marker_ids']) >= 12
        assert result.outlier_ids == {'site': [moved]}
        worst_pct = max(worst_pct, 100 * np.linalg.norm(target.T_camera_target[:3, 3] - T[:3, 3]) / T[2, 3])
        assert rotation_angle_deg(target.T_camera_target[:3, :3].T @ T[:3, :3]) < 0.5
        frames += 1
    print(f'map with 30 % occluded and one moved marker, {frames} frames: worst position error {worst_pct:.3f} % '
          f'of distance')
    assert frames == 6 and worst_pct <= 1.0


def test_grid_and_charuco_boards_track(tmp_path):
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
