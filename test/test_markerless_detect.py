"""Detection over a pose range: a found pose against truth, the cache, and ranges that cannot work."""
from pathlib import Path

import numpy as np
import pytest
import trimesh

from ar_tracking.camera.model import CameraModel
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy
from ar_tracking.markerless.detect import (DetectionError, Detector, PoseRange, _best_matches, _best_per_place,
                                           _best_shifted_mean, _shifted_responses, train)
from ar_tracking.markerless.model import load_object_model
from ar_tracking.markerless.refine import edge_pyramid
from ar_tracking.markerless.scenes import Lighting, SceneObject, box_mesh, render_frame, textured_background

CAMERA = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)


@pytest.fixture(scope='module')
def box(tmp_path_factory):
    path = tmp_path_factory.mktemp('m') / 'box.stl'
    trimesh.Trimesh(*box_mesh([0.2, 0.15, 0.1])).export(path)
    return load_object_model(path, units='m')


@pytest.mark.parametrize('effort', ['fast', 'thorough'])
def test_detects_within_a_narrow_range_under_a_lighting_change(box, tmp_path, effort):
    pose_range = PoseRange(longitude_deg=(-10, 10), latitude_deg=(-10, 10), distance_m=(0.9, 1.2),
                           reference_rpy_deg=(30, 30, 10), view_step_deg=10)
    shape = train(box, CAMERA, pose_range, cache_dir=tmp_path, progress=False)
    assert len(list(tmp_path.glob('box-*.npz'))) == 1
    again = train(box, CAMERA, pose_range, cache_dir=tmp_path, progress=False)
    assert [v.angles_deg for v in again.views] == [v.angles_deg for v in shape.views]
    detector = Detector(box, CAMERA, again, effort=effort)
    T = make_transform(matrix_from_rpy(*np.radians([31, 29, 11])), [0.05, -0.03, 1.05])
    frame = render_frame(CAMERA, [SceneObject(*box_mesh([0.2, 0.15, 0.1]), T)], textured_background(CAMERA),
                         Lighting(gain=0.9, gamma=1.3), rng=np.random.default_rng(3))
    result = detector.detect(edge_pyramid(frame, 4))
    assert result is not None and result.score > 0.6
    # A box looks the same turned by 180 degrees about an axis: compare the position only.
    assert np.linalg.norm(result.T_camera_model[:3, 3] - T[:3, 3]) < 0.005
    assert detector.detect(edge_pyramid(textured_background(CAMERA).astype(np.uint8), 4)) is None


@pytest.mark.parametrize('pose_range, message', [
    (PoseRange(distance_m=(0.2, 0.6)), 'larger than the'),
    (PoseRange(distance_m=(2.0, 1.0)), r'distance_m \[2.0, 1.0\] must be two finite numbers, low <= high'),
    (PoseRange(distance_m=(-1.0, 1.0)), 'distance_m .* must be positive'),
    (PoseRange(longitude_deg=(30.0, -30.0)), 'longitude_deg .* low <= high'),
    (PoseRange(roll_deg=(0.0,)), 'roll_deg .* two finite numbers'),
    (PoseRange(latitude_deg=(-100.0, 0.0)), 'latitude_deg .* within -90..90'),
    (PoseRange(reference_rpy_deg=(0.0, float('nan'), 0.0)), 'reference_rpy_deg .* three numbers'),
    (PoseRange(view_step_deg=0.0), 'view_step_deg 0.0 must be positive'),
])
def test_ranges_that_cannot_work(box, pose_range, message):
    with pytest.raises(DetectionError, match=message) as info:
        train(box, CAMERA, pose_range, progress=False)
    assert 'box.stl' in str(info.value)


def test_range_that_sees_nothing(tmp_path):
    # A single open triangle seen from behind only: every view culls it.
    path = tmp_path / 'leaf.stl'
    trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], [[0, 1, 2]]).export(path)
    leaf = load_object_model(path, units='m', reference_point=[0, 0, 0], require_closed=False)
    with pytest.raises(DetectionError, match='no view of the pose range shows the model'):
        train(leaf, CAMERA, PoseRange(longitude_deg=(-20, 20), latitude_deg=(-20, 20)), progress=False)


def test_unknown_effort_is_refused(box):
    shape = train(box, CAMERA, PoseRange(longitude_deg=(0, 0), latitude_deg=(0, 0), distance_m=(1.0, 1.0)),
                  progress=False)
    with pytest.raises(DetectionError, match="effort 'greedy' is not one of"):
        Detector(box, CAMERA, shape, effort='greedy')


@pytest.mark.parametrize('step', [2, 3])
def test_shifted_responses_equal_direct_indexing(step):
    rng = np.random.default_rng(step)
    response = rng.random((8, 23, 31)).astype(np.float32)
    pad = 5
    keys = np.column_stack([rng.integers(0, 8, 60), rng.integers(0, 2 * pad + 1, 60), rng.integers(0, 2 * pad + 1, 60)])
    ys, xs = np.mgrid[0:23:step, 0:31:step]
    padded = np.pad(response, ((0, 0), (pad, pad), (pad, pad)))
    direct = padded[keys[:, 0, None], keys[:, 1, None] + ys.reshape(-1), keys[:, 2, None] + xs.reshape(-1)]
    np.testing.assert_array_equal(_shifted_responses(response, keys, pad, ys.shape, step), direct)


@pytest.mark.parametrize('radius', [0, 1, 3])
def test_best_shifted_mean_equals_the_mean_of_each_shifted_gather(radius):
    rng = np.random.default_rng(radius)
    width = 17
    flat = rng.integers(0, 256, 8 * 15 * width).astype(np.uint8)
    index = rng.integers(3 * width + 3, len(flat) - 3 * width - 3, (4, 5, 12))
    got = _best_shifted_mean(flat, index, width, radius)
    side = 2 * radius + 1
    assert got.shape == (4, 5, side * side)
    for k in range(side * side):
        dy, dx = divmod(k, side)
        direct = flat[index + (dy - radius) * width + dx - radius].astype(float).mean(axis=-1) / 255
        np.testing.assert_allclose(got[..., k], direct, rtol=1e-6)


@pytest.mark.parametrize('seed, k, m', [(0, 1, 1), (1, 4, 2), (2, 3, 5)])
def test_best_matches_are_each_templates_and_each_positions_best(seed, k, m):
    from scipy.sparse import csr_matrix

    rng = np.random.default_rng(seed)
    n_t, n_keys, n_p = 9, 20, 13
    # Templates of 4-6 points, one (bin, offset) twice in some; coarse response bytes, so scores tie often.
    rows, cols = [], []
    for t in range(n_t):
        points = list(rng.choice(n_keys, rng.integers(4, 7), replace=False))
        points += points[:1] if t % 3 == 0 else []
        rows += [t] * len(points)
        cols += points
    matrix = csr_matrix((np.ones(len(rows), np.int32), (rows, cols)), shape=(n_t, n_keys))
    counts = np.bincount(rows, minlength=n_t)
    shifted = (rng.integers(0, 4, (n_keys, n_p)) * 85).astype(np.uint8)
    busy = rng.random(n_p) > 0.3
    scores = (matrix.toarray() @ shifted.astype(np.int64) * (1.0 / (255.0 * counts))[:, None]).astype(np.float32)
    scores[:, ~busy] = 0
    best, best_score, own, own_score = _best_matches(matrix.indptr, matrix.indices, matrix.data, counts, shifted,
                                                     busy, k, m)
    np.testing.assert_array_equal(best_score, -np.sort(-scores, axis=1)[:, :k])
    np.testing.assert_array_equal(np.take_along_axis(scores, best, axis=1), best_score)
    np.testing.assert_array_equal(own_score, -np.sort(-scores.T, axis=1)[:, :m])
    np.testing.assert_array_equal(scores[own, np.arange(n_p)[:, None]], own_score)
    # Ties go to the first template, as argmax gives them.
    np.testing.assert_array_equal(own[:, 0], scores.argmax(axis=0))


@pytest.mark.parametrize('scores, pixels, per_place, chosen', [
    # Two cells (PLACE_RADIUS_PX = 40): the best two of the first, the only one of the second.
    ([0.9, 0.8, 0.7, 0.95], [[1, 1], [10, 10], [39, 0], [41, 0]], 2, [0, 1, 3]),
    ([0.9, 0.8, 0.7, 0.95], [[1, 1], [10, 10], [39, 0], [41, 0]], 1, [0, 3]),
    ([0.5, 0.6, 0.7], [[0, 0], [0, 50], [50, 0]], 1, [0, 1, 2]),
])
def test_best_per_place(scores, pixels, per_place, chosen):
    assert sorted(_best_per_place(np.array(scores), np.array(pixels, float), per_place)) == chosen


def test_quick_refinement_stays_on_a_thin_tools_true_pose(tmp_path, bench_markerless):
    """The bench's tool (a handle, a thin shaft, a head) started at its simulator pose: the quick refinement that
    ranks detection candidates must stay there. A 6-DoF pass at level 1, where the shaft's blurred edges barely
    fix tilt and depth, slid it by more than 1 % of the distance in about half the poses."""
    path = tmp_path / 'tool.stl'
    bench_markerless.tool_mesh().export(path)
    tool = load_object_model(path, units='m')
    camera = bench_markerless.CAMERA
    shape = train(tool, camera, PoseRange(distance_m=(0.8, 2.5), reference_rpy_deg=(30, 30, 0)), progress=False)
    detector = Detector(tool, camera, shape)
    rng = np.random.default_rng(7)
    background = textured_background(camera)
    kept = 0
    for _ in range(10):
        T = bench_markerless.random_pose(rng)
        frame = render_frame(camera, [SceneObject(tool.vertices, tool.faces, T)], background, rng=rng)
        result = detector._quick(edge_pyramid(frame), T)
        kept += result is not None and np.linalg.norm(result.T_camera_model[:3, 3] - T[:3, 3]) < 0.01 * T[2, 3]
    assert kept >= 8


STRAIGHT_IN = Path(__file__).resolve().parents[1] / 'bags/scenarios/straight_in.yaml'
TOOL = Path(__file__).resolve().parents[1] / 'bags/meshes/tool.stl'
# The demo's range for its upright tool, as the scenarios' straight-in uses it.
TOOL_RANGE = PoseRange(longitude_deg=(-35, 35), latitude_deg=(-35, 35), roll_deg=(-30, 30), distance_m=(0.5, 3.2),
                       reference_rpy_deg=(180, 0, 0))


def _straight_in(with_tool: bool):
    """The straight-in approach (marker 7 and the tag map beside the tool), optionally without the tool."""
    import yaml

    from ar_tracking.sim.scenario import Scenario

    data = yaml.safe_load(STRAIGHT_IN.read_text())
    data['objects'] = [o for o in data['objects'] if with_tool or o['name'] != 'tool']
    return Scenario.from_text(yaml.safe_dump(data), base_dir=STRAIGHT_IN.parent)


@pytest.fixture(scope='module')
def tool_detector(tmp_path_factory):
    from ar_tracking.markerless.model import load_model

    scenario = _straight_in(True)
    tool = load_model(TOOL, units='m', name='tool')
    shape = train(tool, scenario.camera_model, TOOL_RANGE, tmp_path_factory.mktemp('views'), progress=False)
    return tool, shape, scenario.camera_model


def _frame(scenario, k: int):
    from ar_tracking.sim.scene import render_frame as render_scenario

    return render_scenario(scenario, int(scenario.frame_times_ns()[k]), np.random.default_rng(k))


def test_the_tools_outline_over_a_markers_pattern_is_no_detection(tool_detector):
    """Straight-in without the tool, from 2.9 to 2.6 m: the tool's disc laid round marker 7 matches its
    pattern's edges. Judged by its score alone, the best refined candidate reaches detect_min_score on some
    frames (a made-up pose); its false alarm is far above the detector's bound on every frame."""
    tool, shape, camera = tool_detector
    scenario = _straight_in(False)
    by_score = Detector(tool, camera, shape, 0.75, max_false_alarm=1.0)
    detector = Detector(tool, camera, shape, 0.75)
    made_up = 0
    for k in range(0, 37, 6):
        pyramid = edge_pyramid(_frame(scenario, k))
        made_up += by_score.detect(pyramid) is not None
        assert detector.detect(pyramid) is None, f'frame {k}'
    assert made_up >= 1


def test_finds_the_tool_beside_the_markers(tool_detector):
    """The straight-in frames at 1.4-0.6 m: marker 7 and the tag map, denser in edges than the small tool,
    outscored it at every template stage until the scores were taken relative to the clutter's chance. Seen
    from above the tool is round (its flange hides the square base), so its turn about its axis is not
    judged, only the axis and the reference point."""
    tool, shape, camera = tool_detector
    scenario = _straight_in(True)
    detector = Detector(tool, camera, shape, 0.75)
    for k in (90, 100, 110, 120, 130, 140):
        result = detector.detect(edge_pyramid(_frame(scenario, k)))
        assert result is not None, f'frame {k}'
        T = scenario.T_camera_object('tool', int(scenario.frame_times_ns()[k]))
        truth, found = (M[:3, :3] @ tool.reference_point + M[:3, 3] for M in (T, result.T_camera_model))
        assert np.linalg.norm(found - truth) < 0.02 * np.linalg.norm(truth), f'frame {k}'
        assert np.degrees(np.arccos(np.clip(T[:3, 2] @ result.T_camera_model[:3, 2], -1, 1))) < 5, f'frame {k}'
