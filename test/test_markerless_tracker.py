"""Tracking state, planar templates and several objects, on rendered frames (the 450-frame length test
runs on a simulator bag: test_markerless_simulator.py)."""
import numpy as np
import pytest
import trimesh

from ar_tracking.camera.model import CameraModel
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy
from ar_tracking.markerless.model import ModelError, load_object_model
from ar_tracking.markerless.refine import edge_pyramid
from ar_tracking.markerless.scenes import Lighting, SceneObject, box_mesh, render_frame, textured_background
from ar_tracking.markerless.tracker import MultiTracker, ObjectTracker

CAMERA = CameraModel.from_intrinsics(720, 576, 800.0, 800.0, 359.5, 287.5)
SIZE = (0.15, 0.10, 0.08)


@pytest.fixture(scope='module')
def mesh_path(tmp_path_factory):
    path = tmp_path_factory.mktemp('m') / 'part.stl'
    trimesh.Trimesh(*box_mesh(SIZE)).export(path)
    return path


def test_nothing_in_view_is_lost_without_a_pose(mesh_path):
    model = load_object_model(mesh_path, units='m')
    tracker = ObjectTracker(model, CAMERA)
    tracker.init_pose(make_transform(np.eye(3), [0, 0, 1.0]))
    from ar_tracking.markerless.refine import edge_pyramid
    state = tracker.update(edge_pyramid(textured_background(CAMERA).astype(np.uint8), 4))
    assert state.state == 'lost' and state.T_camera_model is None and state.reference_point_camera is None


def test_names_must_differ(mesh_path):
    model = load_object_model(mesh_path, units='m')
    with pytest.raises(ModelError, match='share a name'):
        MultiTracker([ObjectTracker(model, CAMERA), ObjectTracker(model, CAMERA)])


def poster(path):
    import cv2

    from ar_tracking.markerless.scenes import printed_pattern
    image = printed_pattern()
    cv2.imwrite(str(path), image)
    return image


def test_planar_template_tracks_under_a_lighting_change(tmp_path):
    from ar_tracking.markerless.model import load_planar_template
    from ar_tracking.markerless.refine import edge_pyramid
    from ar_tracking.markerless.scenes import render_template

    camera = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
    image = poster(tmp_path / 'poster.png')
    model = load_planar_template(tmp_path / 'poster.png', width_m=0.4)
    tracker = ObjectTracker(model, camera)
    background = textured_background(camera)
    rng = np.random.default_rng(1)
    errors, scores = [], []
    for k in range(10):
        T = make_transform(matrix_from_rpy(np.pi + 0.3 + 0.01 * k, -0.2, 0.1), [0.01 * k, 0.0, 1.0])
        frame = render_template(camera, image, 0.4, T, background, Lighting(gain=0.8, gamma=1.3), rng=rng)
        if k == 0:
            tracker.init_pose(make_transform(T[:3, :3], T[:3, 3] + [0.005, -0.004, 0.01]))
        state = tracker.update(edge_pyramid(frame))
        assert state.state == 'tracking' and state.score > 0.8
        errors.append(np.linalg.norm(state.T_camera_model[:3, 3] - T[:3, 3]))
        scores.append(state.score)
    print(f'planar template at 1 m: median position error {np.median(errors) * 1000:.2f} mm, '
          f'median score {np.median(scores):.3f}')
    assert np.median(errors) < 0.001, errors


def test_template_larger_than_the_image_is_refused(tmp_path):
    from ar_tracking.markerless.detect import DetectionError, PoseRange, train
    from ar_tracking.markerless.model import load_planar_template

    poster(tmp_path / 'poster.png')
    model = load_planar_template(tmp_path / 'poster.png', width_m=0.4)
    with pytest.raises(DetectionError, match='poster.png.*larger than the 640x480 image'):
        train(model, CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5),
              PoseRange(distance_m=(0.2, 1.0), reference_rpy_deg=(180.0, 0.0, 0.0)), progress=False)


# Frames: B background, O the box. Detection runs on one untracked frame in 3 (frames 0, 3, 6, ...);
# a detection is reported only once the next frame's refinement confirms it.
BUDGET_CASES = [
    # name, frames, expected states, expected detection attempts
    ('found on the next due frame, confirmed on the one after', 'BBBBOOOOO',
     ['searching'] * 7 + ['tracking'] * 2, 3),
    ('a detection the next frame does not confirm is never reported', 'BBBOBBB', ['searching'] * 7, 3),
]


@pytest.mark.parametrize('name, frames, states, attempts', BUDGET_CASES, ids=[c[0] for c in BUDGET_CASES])
def test_detection_budget_and_confirmation(mesh_path, name, frames, states, attempts):
    from ar_tracking.markerless.detect import Detector, PoseRange, train
    from ar_tracking.markerless.refine import edge_pyramid

    model = load_object_model(mesh_path, units='m')
    T = make_transform(matrix_from_rpy(0.5, 0.5, 0.2), [0.02, 0.01, 1.0])
    background = textured_background(CAMERA)
    seen = render_frame(CAMERA, [SceneObject(*box_mesh(SIZE), T)], background)
    pose_range = PoseRange(longitude_deg=(-10, 10), latitude_deg=(-10, 10), distance_m=(0.9, 1.1),
                           reference_rpy_deg=tuple(np.degrees([0.5, 0.5, 0.2])), view_step_deg=10.0)
    detector = Detector(model, CAMERA, train(model, CAMERA, pose_range, progress=False), min_score=0.75)
    tracker = ObjectTracker(model, CAMERA, detector, min_score=0.5, detect_every_n_frames=3, confirm_frames=1)
    got = []
    for kind in frames:
        state = tracker.update(edge_pyramid(seen if kind == 'O' else background.astype(np.uint8)))
        got.append(state.state)
        assert (state.T_camera_model is not None) == (state.state == 'tracking')
        if state.state == 'tracking':
            assert np.linalg.norm(state.reference_point_camera - T[:3, 3]) < 0.005
    assert got == states
    assert tracker.detection_attempts == attempts


def test_a_symmetric_twin_out_of_the_range_is_dropped(tmp_path):
    """A square-based block a quarter turn round looks the same: a detection tracked into that twin (the
    turn about its axis is what its edges pin least) is dropped, and the detection, over a roll range of
    +-20 deg, brings back the pose it was set to find. A twin given by init_pose is tracked as given."""
    from ar_tracking.geometry.transforms import rotation_angle_deg, rotvec_to_matrix
    from ar_tracking.markerless.detect import Detector, PoseRange, train
    from ar_tracking.markerless.refine import edge_pyramid

    size = (0.12, 0.12, 0.06)
    trimesh.Trimesh(*box_mesh(size)).export(tmp_path / 'block.stl')
    model = load_object_model(tmp_path / 'block.stl', units='m')
    rpy = (200.0, 15.0, 10.0)
    T = make_transform(matrix_from_rpy(*np.radians(rpy)), [0.02, -0.01, 1.0])
    twin = make_transform(T[:3, :3] @ rotvec_to_matrix([0, 0, np.pi / 2]), T[:3, 3])
    frame = edge_pyramid(render_frame(CAMERA, [SceneObject(*box_mesh(size), T)], textured_background(CAMERA)))
    pose_range = PoseRange(longitude_deg=(-10, 10), latitude_deg=(-10, 10), roll_deg=(-20, 20), distance_m=(0.9, 1.1),
                           reference_rpy_deg=rpy, view_step_deg=10.0)
    detector = Detector(model, CAMERA, train(model, CAMERA, pose_range, progress=False), min_score=0.75)
    assert detector.in_range(T) and not detector.in_range(twin)
    tracker = ObjectTracker(model, CAMERA, detector, confirm_frames=0)
    tracker.init_pose(twin)
    assert rotation_angle_deg(tracker.update(frame).T_camera_model[:3, :3].T @ twin[:3, :3]) < 2.0
    tracker = ObjectTracker(model, CAMERA, detector, confirm_frames=0)
    assert tracker.update(edge_pyramid(textured_background(CAMERA).astype(np.uint8))).state == 'searching'
    tracker.T_camera_model = twin       # as if the detection of the last frame had drifted into the twin
    state = tracker.update(frame)
    assert state.state == 'tracking'
    assert rotation_angle_deg(state.T_camera_model[:3, :3].T @ T[:3, :3]) < 2.0
    assert np.linalg.norm(state.T_camera_model[:3, 3] - T[:3, 3]) < 0.005


def test_a_detection_spread_over_frames(mesh_path):
    """A search refines ``budget`` candidates per step, each step on its own image, until none is left;
    a tracker with a budget goes on with the same search frame after frame (the one begun on the frame
    that lost the object too: the object is found again once a search begins on a frame showing it), and
    while it confirms a detection after a loss the object is 'lost', without a pose."""
    from ar_tracking.markerless.detect import Detector, PoseRange, train
    from ar_tracking.markerless.refine import edge_pyramid

    model = load_object_model(mesh_path, units='m')
    T = make_transform(matrix_from_rpy(0.5, 0.5, 0.2), [0.02, 0.01, 1.0])
    background = textured_background(CAMERA)
    seen = edge_pyramid(render_frame(CAMERA, [SceneObject(*box_mesh(SIZE), T)], background))
    empty = edge_pyramid(background.astype(np.uint8))
    pose_range = PoseRange(longitude_deg=(-10, 10), latitude_deg=(-10, 10), distance_m=(0.9, 1.1),
                           reference_rpy_deg=tuple(np.degrees([0.5, 0.5, 0.2])), view_step_deg=10.0)
    detector = Detector(model, CAMERA, train(model, CAMERA, pose_range, progress=False), min_score=0.75)
    search = detector.search(seen)
    n = len(search.pending)
    found = []
    for step in range(n):
        assert not search.done
        result = search.step(seen, 1)
        assert len(search.pending) == n - step - 1
        if result is not None:
            found.append(np.linalg.norm(result.T_camera_model[:3, 3] - T[:3, 3]))
    assert search.done and found and min(found) < 0.005
    tracker = ObjectTracker(model, CAMERA, detector, detect_budget=2)
    states = [tracker.update(p) for p in [seen] * 4 + [empty] + [seen] * 8]
    for state in states:
        assert (state.T_camera_model is not None) == (state.state == 'tracking')
    names = [s.state for s in states]
    first = names.index('tracking')
    assert names[:first] == ['searching'] * first and tracker.detection_attempts >= first
    assert names[4] == 'lost' and names[-1] == 'tracking'
    back = names.index('tracking', 5)
    assert names[5:back] == ['lost'] * (back - 5) and back >= 6 and all(n == 'tracking' for n in names[back:])


@pytest.mark.parametrize('every, turn_left_deg', [(0, (15, 60)), (3, (0, 3))])
def test_a_turn_the_end_on_view_left_wrong_is_corrected(every, turn_left_deg):
    """The demo's tool on the straight-in approach from 0.8 m, tracked from its true pose turned 42 deg about
    its axis: seen from above it is round but for the corners of its base, and the refinement keeps the wrong
    turn (a local minimum half a quarter-turn from the truth): 25 deg are left after a second (on the scenario's
    own bag it stayed at 41-46 deg to the end). With the turn check the turn goes back to the truth."""
    from pathlib import Path

    from ar_tracking.geometry.transforms import rotvec_to_matrix
    from ar_tracking.markerless.model import load_model
    from ar_tracking.sim.scenario import Scenario
    from ar_tracking.sim.scene import render_frame as render_scenario

    root = Path(__file__).resolve().parents[1]
    scenario = Scenario.from_yaml(root / 'bags/scenarios/straight_in.yaml')
    tool = load_model(root / 'bags/meshes/tool.stl', units='m', name='tool')
    tracker = ObjectTracker(tool, scenario.camera_model, turn_check_every_n_frames=every)
    stamps = scenario.frame_times_ns()[120:135]
    T = scenario.T_camera_object('tool', int(stamps[0]))
    tracker.init_pose(T @ make_transform(rotvec_to_matrix([0, 0, np.radians(42)]), [0, 0, 0]))
    for k, stamp in enumerate(stamps):
        state = tracker.update(edge_pyramid(render_scenario(scenario, int(stamp), np.random.default_rng(k))))
        assert state.state == 'tracking'
    truth = scenario.T_camera_object('tool', int(stamps[-1]))
    # The turn about the tool's axis (model z), modulo the base's quarter-turn symmetry.
    R = truth[:3, :3].T @ state.T_camera_model[:3, :3]
    turn = abs((np.degrees(np.arctan2(R[1, 0], R[0, 0])) + 45) % 90 - 45)
    assert turn_left_deg[0] <= turn <= turn_left_deg[1]
