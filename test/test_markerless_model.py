"""Model loading: reference point at the centre of gravity, a template's frame, one clear error per bad input."""
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh

from ar_tracking.geometry.transforms import invert_transform, rotation_angle_deg
from ar_tracking.markerless.model import ModelError, load_model, load_object_model, load_planar_template
from ar_tracking.markerless.scenes import printed_pattern

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def meshes(tmp_path):
    # A plain bar, valid in metres.
    a = trimesh.creation.box(extents=[0.2, 0.05, 0.05])
    solid = a
    solid.export(tmp_path / 'bar.stl')
    open_mesh = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    open_mesh.update_faces(np.arange(len(open_mesh.faces)) != 0)
    open_mesh.export(tmp_path / 'open.stl')
    two_cubes = trimesh.util.concatenate([trimesh.creation.box(extents=[0.1] * 3),
                                          trimesh.creation.box(extents=[0.1] * 3).apply_translation([0.1, 0.1, 0])])
    two_cubes.export(tmp_path / 'nonmanifold.stl')
    (tmp_path / 'empty.obj').write_text('# nothing\n')
    (tmp_path / 'model.xyz').write_text('0 0 0\n')
    return tmp_path


def test_reference_point_defaults_to_centre_of_gravity(tmp_path):
    # A wedge: its centroid is a third of the way up, not half.
    prism = trimesh.Trimesh(vertices=[[0, 0, 0], [0.3, 0, 0], [0, 0.3, 0], [0, 0, 0.1], [0.3, 0, 0.1], [0, 0.3, 0.1]],
                            faces=[[0, 2, 1], [3, 4, 5], [0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4], [2, 0, 3],
                                   [2, 3, 5]])
    assert prism.is_watertight
    prism.export(tmp_path / 'prism.stl')
    model = load_object_model(tmp_path / 'prism.stl', units='m')
    np.testing.assert_allclose(model.reference_point, [0.1, 0.1, 0.05], atol=1e-9)
    joint = load_object_model(tmp_path / 'prism.stl', units='m', reference_point=[0, 0, 0])
    np.testing.assert_allclose(joint.reference_point, 0)


@pytest.mark.parametrize('name, kwargs, message', [
    ('empty.obj', {'units': 'm'}, 'empty'),
    ('open.stl', {'units': 'm'}, 'not a closed solid'),
    ('nonmanifold.stl', {'units': 'm'}, 'not a closed solid'),
    ('bar.stl', {'units': None}, 'unit of the model is not given'),
    ('bar.stl', {'units': ''}, 'unit of the model is not given'),
    ('bar.stl', {'units': 'furlong'}, "unknown unit 'furlong'"),
    ('bar.stl', {'units': 'mm'}, 'wrong unit'),
    ('model.xyz', {'units': 'm'}, 'unknown model format'),
    ('missing.stl', {'units': 'm'}, 'not found'),
])
def test_bad_models_name_the_file(meshes, name, kwargs, message):
    with pytest.raises(ModelError, match=message) as info:
        load_object_model(meshes / name, **kwargs)
    assert name in str(info.value)


def test_planar_template(tmp_path):
    image = np.full((120, 160), 200, np.uint8)
    cv2.rectangle(image, (30, 20), (130, 100), 40, -1)
    cv2.imwrite(str(tmp_path / 'poster.png'), image)
    model = load_planar_template(tmp_path / 'poster.png', width_m=0.32)
    assert model.planar and len(model.edge_points) > 100
    # Edge points lie on the dark rectangle (2 mm per template pixel) and on the pattern's outline.
    xy = model.edge_points.mean(axis=1)[:, :2]
    inner = np.abs(xy).max(axis=1) < 0.11
    assert np.abs(xy[inner, 0]).max() == pytest.approx(0.1, abs=0.006)
    outline = ~inner
    assert np.allclose(np.maximum(np.abs(xy[outline, 0]) / 0.16, np.abs(xy[outline, 1]) / 0.12), 1.0)
    with pytest.raises(ModelError, match='physical width'):
        load_model(tmp_path / 'poster.png')
    cv2.imwrite(str(tmp_path / 'flat.png'), np.full((50, 50), 128, np.uint8))
    with pytest.raises(ModelError, match='too few edges'):
        load_planar_template(tmp_path / 'flat.png', width_m=0.1)


def test_convex_only_when_the_solid_fills_its_hull(tmp_path):
    # Handle, shaft and head as three touching convex solids: every edge folds outwards, yet the head
    # hides the shaft's edges behind it, so the model needs the depth test.
    handle = trimesh.creation.box(extents=[0.16, 0.05, 0.04])
    shaft = trimesh.creation.cylinder(radius=0.012, height=0.12, sections=32)
    shaft.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    shaft.apply_translation([0.14, 0, 0])
    head = trimesh.creation.box(extents=[0.03, 0.06, 0.03]).apply_translation([0.215, 0, 0])
    trimesh.util.concatenate([handle, shaft, head]).export(tmp_path / 'tool.stl')
    handle.export(tmp_path / 'handle.stl')
    assert not load_object_model(tmp_path / 'tool.stl', units='m').convex
    assert load_object_model(tmp_path / 'handle.stl', units='m').convex


def test_a_curve_of_many_short_segments_is_sampled_by_its_length(tmp_path):
    """A 256-sided cylinder seen end-on: its rim is 256 sub-pixel segments, sampled every ~3 px of length."""
    from ar_tracking.camera.model import CameraModel
    from ar_tracking.geometry.transforms import make_transform
    from ar_tracking.markerless.edges import sample_visible

    trimesh.creation.cylinder(radius=0.02, height=0.05, sections=256).export(tmp_path / 'rod.stl')
    rod = load_object_model(tmp_path / 'rod.stl', units='m')
    camera = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
    samples = sample_visible(rod, camera, make_transform(np.eye(3), [0, 0, 1.0]), step_px=3.0)
    near_rim = 2 * np.pi * 0.02 * 600 / 0.975       # the rim facing the camera, 0.975 m away, in pixels
    # Segment ends are skipped (corners), so a little under one sample per 3 px; one per segment would be 256.
    assert 0.75 * near_rim / 3.0 <= len(samples) <= near_rim / 3.0 + 1, len(samples)


def test_edges_hidden_behind_another_part_are_not_sampled(tmp_path):
    """A plate in front of two cubes, through a distorted lens: one cube wholly behind the plate, one
    beside it. No sample of the hidden cube, the visible one's front edges all sampled."""
    from ar_tracking.camera.model import CameraModel
    from ar_tracking.geometry.transforms import make_transform
    from ar_tracking.markerless.edges import sample_visible

    plate = trimesh.creation.box(extents=[0.2, 0.2, 0.02])
    hidden = trimesh.creation.box(extents=[0.05] * 3).apply_translation([0.0, 0.0, 0.15])
    beside = trimesh.creation.box(extents=[0.05] * 3).apply_translation([0.2, 0.0, 0.15])
    trimesh.util.concatenate([plate, hidden, beside]).export(tmp_path / 'parts.stl')
    parts = load_object_model(tmp_path / 'parts.stl', units='m', reference_point=[0, 0, 0])
    assert not parts.convex
    camera = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5, D=(-0.1, 0.02, 0, 0, 0))
    samples = sample_visible(parts, camera, make_transform(np.eye(3), [-0.08, 0.0, 1.0]), step_px=3.0)
    x, z = samples.points_model[:, 0], samples.points_model[:, 2]
    assert not np.any((np.abs(x) < 0.03) & (z > 0.1)), 'samples of the cube behind the plate'
    # The cube beside the plate: the square facing the camera, 0.05 m = 27 px a side at 1.125 m, a sample
    # every 3 px but near the corners.
    front = (x > 0.17) & (np.abs(z - 0.125) < 1e-6)
    assert np.count_nonzero(front) >= 0.8 * 4 * 0.05 * 600 / 1.125 / 3.0, np.count_nonzero(front)


def _template_scenario(folder, camera_file, lighting):
    from ar_tracking.sim import Scenario
    return Scenario.from_text(f"""
name: template_frame
duration_s: 1
camera:
  info: {REPO / 'bags/cameras' / camera_file}
  rate_hz: 10
  lighting: {lighting}
  pose: {{position: [0.03, -0.02, 1.0], look_at: [0, 0, 0], up: [0, 1, 0]}}
objects:
  - {{name: poster, type: template, image: poster.png, width_m: 0.4, pose: {{rpy_deg: [12, -8, 5]}}}}
""", base_dir=folder, source='template_frame.yaml')


@pytest.fixture(scope='module')
def simulated_poster(tmp_path_factory):
    """The poster as the simulator's ``type: template`` and T_camera_model by its truth."""
    folder = tmp_path_factory.mktemp('template')
    cv2.imwrite(str(folder / 'poster.png'), printed_pattern(corner_mark=True))
    scenario = _template_scenario(folder, 'sim_640x480.yaml', '{ambient: 0.9, diffuse: 0.1, background: 0.45}')
    truth = scenario.truth(0)
    return folder, scenario, invert_transform(truth['camera']) @ truth['poster']


def test_a_templates_frame_is_the_simulators(simulated_poster):
    """Corners (TL, TR, BR, BL as printed) and normal (out of the printed face) as the simulator's template."""
    from ar_tracking.render.textures import image_texture
    folder, _, _ = simulated_poster
    model = load_planar_template(folder / 'poster.png', width_m=0.4)
    texture = image_texture(cv2.imread(str(folder / 'poster.png')), 0.4)
    assert np.allclose(model.vertices, texture.corners_target())
    assert np.allclose(model.face_normals, texture.normal())


def test_a_template_tracked_from_the_simulators_truth_stays_there(simulated_poster):
    from ar_tracking.markerless.refine import edge_pyramid
    from ar_tracking.markerless.tracker import ObjectTracker
    from ar_tracking.sim import render_frame
    folder, scenario, T = simulated_poster
    gray = cv2.cvtColor(render_frame(scenario, 0, np.random.default_rng(0)), cv2.COLOR_BGR2GRAY)
    tracker = ObjectTracker(load_planar_template(folder / 'poster.png', width_m=0.4), scenario.camera_model)
    start = T.copy()
    start[:3, 3] += [0.004, -0.003, 0.01]
    tracker.init_pose(start)
    state = tracker.update(edge_pyramid(gray))
    assert state.state == 'tracking' and state.score > 0.9
    assert rotation_angle_deg(state.T_camera_model[:3, :3].T @ T[:3, :3]) < 0.2
    assert np.linalg.norm(state.T_camera_model[:3, 3] - T[:3, 3]) < 0.002


def test_the_test_scenes_template_is_the_simulators(simulated_poster):
    """``scenes.render_template`` at a pose draws what the simulator draws there (pinhole, flat light)."""
    from ar_tracking.camera.model import load_camera_yaml
    from ar_tracking.markerless.scenes import render_template
    from ar_tracking.sim import render_frame
    folder, _, T = simulated_poster
    scenario = _template_scenario(folder, 'sim_640x480_pinhole.yaml', '{ambient: 1.0, diffuse: 0.0, background: 0.45}')
    simulated = cv2.cvtColor(render_frame(scenario, 0, None), cv2.COLOR_BGR2GRAY).astype(float)
    ours = render_template(load_camera_yaml(REPO / 'bags/cameras/sim_640x480_pinhole.yaml'),
                           cv2.imread(str(folder / 'poster.png'), cv2.IMREAD_GRAYSCALE), 0.4, T,
                           np.full((480, 640), 0.45 * 255), noise_sigma=0).astype(float)
    assert np.abs(simulated - ours).mean() < 1.0
