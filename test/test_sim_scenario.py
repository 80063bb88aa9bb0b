"""Scenario parsing: truth, determinism, occlusion fractions and one clear error per bad input."""
from pathlib import Path

import numpy as np
import pytest

from ar_tracking.errors import ArTrackingError
from ar_tracking.geometry.transforms import invert_transform
from ar_tracking.sim import Scenario, ScenarioError, render_frame

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((REPO / 'bags' / 'scenarios').glob('*.yaml'))

BASE = """
name: base
duration_s: 2
camera:
  info: {camera}
  rate_hz: 5
  trajectory:
    waypoints:
      - {{t_s: 0, position: [0.0, 0.0, 1.0], look_at: [0, 0, 0], up: [0, 1, 0]}}
      - {{t_s: 2, position: [0.1, 0.0, 0.8], look_at: [0, 0, 0], up: [0, 1, 0]}}
objects:
  - {{name: m, type: marker, dictionary: DICT_4X4_50, id: 1, size_m: 0.1, pose: {{position: [-0.1, 0, 0]}}}}
  - {{name: tool, type: mesh, mesh: {mesh}, pose: {{position: [0.1, 0, 0]}}}}
occluders:
  - {{type: patches, targets: [m, tool], fraction: {fraction}, count: 3}}
"""


def text(camera=REPO / 'bags/cameras/sim_640x480.yaml', mesh=REPO / 'bags/meshes/tool.stl', fraction=0.3):
    return BASE.format(camera=camera, mesh=mesh, fraction=fraction)


@pytest.mark.parametrize('path', SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_every_shipped_scenario_loads_and_renders(path):
    s = Scenario.from_yaml(path)
    image = render_frame(s, int(s.frame_times_ns()[-1]), np.random.default_rng(0))
    assert image.shape[:2] == (s.camera_model.height, s.camera_model.width)
    assert image.std() > 5


def test_truth_is_the_trajectory_and_objects_are_placed():
    s = Scenario.from_text(text(), source='base.yaml')
    truth = s.truth(2_000_000_000)
    assert np.allclose(truth['camera'][:3, 3], [0.1, 0.0, 0.8])
    # The optical axis looks at the origin.
    assert np.allclose(truth['camera'][:3, 2], -np.array([0.1, 0, 0.8]) / np.linalg.norm([0.1, 0, 0.8]))
    assert np.allclose(truth['tool'][:3, 3], [0.1, 0, 0])
    T = s.T_camera_object('m', 2_000_000_000)
    assert np.allclose(T, invert_transform(truth['camera']) @ truth['m'])
    # The marker centre projects where the truth corners' centre does.
    corners = s.marker_corners_px(2_000_000_000)[('m', 1)]
    assert np.allclose(s.camera_model.project(T[:3, 3][None])[0], corners.mean(axis=0), atol=0.5)


def test_same_seed_same_frame_other_seed_other_noise():
    s = Scenario.from_text(text().replace('rate_hz: 5', 'rate_hz: 5\n  noise: {gaussian_sigma: 0.02}'), source='b.yaml')
    a = render_frame(s, 0, np.random.default_rng([1, 2]))
    b = render_frame(s, 0, np.random.default_rng([1, 2]))
    c = render_frame(s, 0, np.random.default_rng([9, 2]))
    assert np.array_equal(a, b) and not np.array_equal(a, c)


@pytest.mark.parametrize('fraction', [0.0, 0.25, 0.6, 1.0])
def test_patches_cover_the_requested_fraction_of_each_silhouette(fraction):
    clear = Scenario.from_text(text(fraction=0.0), source='b.yaml')
    s = Scenario.from_text(text(fraction=fraction), source='b.yaml')
    _, before = render_frame(clear, 1_000_000_000, None, with_truth=True)
    _, after = render_frame(s, 1_000_000_000, None, with_truth=True)
    for k, name in enumerate(before.names):
        silhouette = before.owner == k
        covered = (after.owner[silhouette] == -2).mean()
        assert covered == pytest.approx(fraction, abs=0.03), name


def test_total_occlusion_hides_every_marker():
    import cv2
    s = Scenario.from_yaml(REPO / 'bags/scenarios/total_occlusion.yaml')
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
    seen = det.detectMarkers(render_frame(s, 3_000_000_000, None))[1]
    hidden = det.detectMarkers(render_frame(s, 5_000_000_000, None))[1]
    assert seen is not None and len(seen) == 1
    assert hidden is None or len(hidden) == 0


CAMERA = str(REPO / 'bags/cameras/sim_640x480.yaml')
MESH = str(REPO / 'bags/meshes/tool.stl')
ONE_WAYPOINT = '      - {t_s: 2, position: [0.1, 0.0, 0.8], look_at: [0, 0, 0], up: [0, 1, 0]}\n'


def with_file(name, content, replace):
    """A mutation that writes ``content`` into tmp/name and points the scenario's ``replace`` at it."""
    def mutate(t, tmp):
        path = tmp / name
        path.write_bytes(content) if isinstance(content, bytes) else path.write_text(content)
        return t.replace(replace, str(path))
    return mutate


def zero_focal_camera():
    return (REPO / 'bags/cameras/sim_640x480.yaml').read_text().replace(
        'data: [525.0, 0.0, 319.5, 0.0, 525.0', 'data: [0.0, 0.0, 319.5, 0.0, 0.0')


BAD_PLY = b'ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n'

BAD_INPUTS = [
    # (what, mutate(text, tmp) -> text, key named in the error, words in the error)
    ('unknown dictionary', lambda t, d: t.replace('DICT_4X4_50', 'DICT_9X9_7'),
     'objects[0].dictionary', 'unknown marker dictionary'),
    ('missing mesh file', lambda t, d: t.replace(MESH, str(d / 'nope.stl')), 'objects[1].mesh', 'not found'),
    ('broken mesh', with_file('broken.ply', BAD_PLY, MESH), 'objects[1].mesh', 'broken.ply'),
    ('empty mesh', with_file('empty.obj', '# nothing\n', MESH), 'objects[1].mesh', 'empty'),
    ('one waypoint', lambda t, d: t.replace(ONE_WAYPOINT, ''), 'camera.trajectory.waypoints', 'at least two'),
    ('zero focal length', with_file('cam.yaml', zero_focal_camera(), CAMERA), 'camera.info', 'focal length'),
    ('fraction above 1', lambda t, d: t.replace('fraction: 0.3', 'fraction: 1.5'),
     'occluders[0].fraction', 'outside [0.0, 1.0]'),
    ('fraction below 0', lambda t, d: t.replace('fraction: 0.3', 'fraction: -0.1'),
     'occluders[0].fraction', 'outside [0.0, 1.0]'),
    ('unknown target', lambda t, d: t.replace('targets: [m, tool]', 'targets: [m, hammer]'),
     'occluders[0].targets', 'hammer'),
    ('no pixel samples', lambda t, d: t.replace('rate_hz: 5', 'rate_hz: 5\n  pixel_samples: 0'),
     'camera.pixel_samples', 'outside [1, 8]'),
    # A misspelt key would leave its default in place without a word.
    ('misspelt top-level key', lambda t, d: t.replace('duration_s: 2', 'duration_s: 2\nsed: 3'),
     'sed', "did you mean 'seed'"),
    ('misspelt camera key', lambda t, d: t.replace('rate_hz: 5', 'rate_hz: 5\n  nosie: 4'),
     'camera.nosie', "did you mean 'noise'"),
    ('misspelt object key', lambda t, d: t.replace('id: 1, size_m', 'id: 1, sise_m: 0.2, size_m'),
     'objects[0].sise_m', "did you mean 'size_m'"),
    ('misspelt pose key', lambda t, d: t.replace('pose: {position: [0.1, 0, 0]}', 'pose: {position: [0.1, 0, 0], rpy: [0, 0, 90]}'),
     'objects[1].pose.rpy', "did you mean 'rpy_deg'"),
    ('misspelt occluder key', lambda t, d: t.replace('count: 3', 'cuont: 3'), 'occluders[0].cuont', "did you mean 'count'"),
    ('misspelt waypoint key', lambda t, d: t.replace('{t_s: 2, position', '{t_s: 2, lok_at: [0, 0, 0], position'),
     'camera.trajectory.waypoints', "unknown key 'lok_at'; did you mean 'look_at'?"),
    # PyYAML's own message spans four lines, quoting the text with a caret under the column.
    ('YAML syntax error', lambda t, d: t.replace('rate_hz: 5', 'rate_hz: 5: 6'),
     'not valid YAML: line 6, column 13', 'mapping values are not allowed here'),
]


@pytest.mark.parametrize('what, mutate, key, words', BAD_INPUTS, ids=[b[0] for b in BAD_INPUTS])
def test_bad_input_is_one_error_naming_the_key(tmp_path, what, mutate, key, words):
    bad = mutate(text(), tmp_path)
    assert bad != text()
    with pytest.raises(ScenarioError) as info:
        Scenario.from_text(bad, source='bad.yaml')
    message = str(info.value)
    assert isinstance(info.value, ArTrackingError)
    assert f'bad.yaml: {key}' in message and words in message, message
    assert '\n' not in message, message


def test_a_binary_file_is_no_scenario(tmp_path):
    path = tmp_path / 'tool.stl'
    path.write_bytes(b'solid \xff\xfe\x00binary')
    with pytest.raises(ScenarioError, match=r'tool.stl: cannot read scenario \(not a text file'):
        Scenario.from_yaml(path)


def test_pixel_samples_integrate_the_image_and_keep_the_truth_at_pixel_centres():
    """pixel_samples 3 (each pixel averages 3 x 3 points of its area) against the default 1:
    the same scene at pixel centres (owner and depth defined alike on >= 99 % of pixels: they
    differ only on silhouettes, where the canvas point nearest a centre moves; depth within
    0.1 % on >= 99 % of them, measured 0.02 % at the 99th percentile on a tilted face), the same light (mean grey within
    0.5 level), and other values along the edges."""
    one = Scenario.from_text(text(), source='one.yaml')
    three = Scenario.from_text(text().replace('rate_hz: 5', 'rate_hz: 5\n  pixel_samples: 3'), source='three.yaml')
    assert (one.imaging.pixel_samples, three.imaging.pixel_samples) == (1, 3)
    a, truth_a = render_frame(one, 1_000_000_000, None, with_truth=True)
    b, truth_b = render_frame(three, 1_000_000_000, None, with_truth=True)
    same = truth_a.owner == truth_b.owner
    print(f'owner equal on {100 * same.mean():.2f} %, mean grey {a.mean():.2f} / {b.mean():.2f}, '
          f'{np.mean(a != b) * 100:.1f} % of values differ')
    assert same.mean() >= 0.99
    solid = np.isfinite(truth_a.depth) & np.isfinite(truth_b.depth)
    assert np.mean(np.isfinite(truth_a.depth) == np.isfinite(truth_b.depth)) >= 0.99
    both = same & solid
    assert np.mean(np.isclose(truth_a.depth[both], truth_b.depth[both], rtol=1e-3)) >= 0.99
    assert abs(float(a.mean()) - float(b.mean())) < 0.5
    assert np.any(a != b)
