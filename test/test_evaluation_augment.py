"""Occluder layers over images: silhouette against ar_tracking.render, untouched pixels, z-buffer, bad files."""
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from ar_tracking.camera.model import load_camera_yaml
from ar_tracking.evaluation.augment import AugmentError, composite, load_occluders, render_occluders
from ar_tracking.geometry.transforms import invert_transform, make_transform, matrix_from_rpy, matrix_to_quat_xyzw
from ar_tracking.render import render_silhouette

BAGS = Path(__file__).resolve().parent.parent / 'bags'
CAMERA = load_camera_yaml(BAGS / 'cameras' / 'sim_640x480.yaml')      # distorted: the layer is resampled
BOOM = f"""
occluders:
  - {{mesh: {BAGS / 'meshes' / 'boom.obj'}, frame: camera, offset_m: [0.0, 0.23, 0.54], rpy_deg: [30, 0, 0],
     color: [0.12, 0.12, 0.14]}}
"""


def _spec(tmp_path, text):
    path = tmp_path / 'occluder.yaml'
    path.write_text(text)
    return load_occluders(path)


def iou(a, b):
    return (a & b).sum() / (a | b).sum()


def test_boom_pixels_are_the_render_silhouette_and_the_rest_is_untouched(tmp_path):
    spec = _spec(tmp_path, BOOM)
    image = np.random.default_rng(0).integers(0, 256, (CAMERA.height, CAMERA.width, 3), dtype=np.uint8)
    layer = render_occluders(CAMERA, spec)
    out = composite(image, 'bgr8', layer)
    truth = render_silhouette(CAMERA, spec.occluders[0].T, spec.occluders[0].mesh)
    assert truth.sum() > 5000                       # the boom covers a real part of the view
    changed = np.any(out != image, axis=2)
    assert iou(changed, truth) >= 0.98
    assert np.array_equal(out[~layer.mask], image[~layer.mask])
    # Lambert shading of a dark albedo: every drawn pixel is darker than the albedo at full light.
    assert out[layer.mask].max() <= round(0.14 * 255 * 1.0) + 1
    assert image.flags.writeable and not np.shares_memory(out, image)


def test_without_supersampling_the_layer_is_the_plain_silhouette(tmp_path):
    spec = _spec(tmp_path, 'supersample: 1\n' + BOOM)
    truth = render_silhouette(CAMERA, spec.occluders[0].T, spec.occluders[0].mesh, supersample=1)
    assert iou(render_occluders(CAMERA, spec).mask, truth) > 0.999


@pytest.mark.parametrize('encoding, channels', [('bgr8', 3), ('rgb8', 3), ('bgra8', 4), ('mono8', 1)])
def test_colour_goes_into_the_encodings_channel_order(tmp_path, encoding, channels):
    spec = _spec(tmp_path, BOOM.replace('[0.12, 0.12, 0.14]', '[1.0, 0.0, 0.0]'))   # pure blue albedo
    shape = (CAMERA.height, CAMERA.width) + ((channels,) if channels > 1 else ())
    out = composite(np.zeros(shape, np.uint8), encoding, render_occluders(CAMERA, spec))
    drawn = out[render_occluders(CAMERA, spec).mask]
    if encoding == 'mono8':
        assert drawn.max() > 0                      # grey of a blue boom
    else:
        blue = 0 if encoding.startswith('bgr') else 2
        assert drawn[:, blue].min() > 0 and drawn[:, 2 - blue].max() == 0


def test_mocap_placement_equals_the_camera_placement_it_implies(tmp_path):
    rpy_deg = [17.0, -11.0, 29.0]
    T_camera_box = make_transform(matrix_from_rpy(*np.radians(rpy_deg)), [0.05, -0.02, 0.8])
    T_camera_mocap = make_transform(matrix_from_rpy(2.0, 0.1, -1.0), [0.4, 1.5, -0.3])
    T_mocap_box = invert_transform(T_camera_mocap) @ T_camera_box
    box = {'shape': {'type': 'box', 'size_m': [0.2, 0.1, 0.15]}}
    in_camera = _spec(tmp_path, yaml.safe_dump({'occluders': [
        {**box, 'frame': 'camera', 'offset_m': [0.05, -0.02, 0.8], 'rpy_deg': rpy_deg}]}))
    in_mocap_occluders = [{**box, 'frame': 'mocap', 'pose': {
        'position': T_mocap_box[:3, 3].tolist(), 'quat_xyzw': matrix_to_quat_xyzw(T_mocap_box[:3, :3]).tolist()}}]
    in_mocap = _spec(tmp_path, yaml.safe_dump({'camera_pose': {'topic': '/mocap/camera/pose'},
                                               'occluders': in_mocap_occluders}))
    a = render_occluders(CAMERA, in_camera)
    b = render_occluders(CAMERA, in_mocap, T_camera_mocap)
    assert a.mask.sum() > 2000
    assert iou(a.mask, b.mask) > 0.999
    with pytest.raises(AugmentError, match='camera pose'):
        render_occluders(CAMERA, in_mocap)
    # A static camera given by its pose in the mocap frame places the box the same way.
    static = _spec(tmp_path, yaml.safe_dump({
        'camera_pose': {'static': {'position': invert_transform(T_camera_mocap)[:3, 3].tolist(),
                                   'quat_xyzw': matrix_to_quat_xyzw(T_camera_mocap[:3, :3].T).tolist()}},
        'occluders': in_mocap_occluders}))
    assert iou(a.mask, render_occluders(CAMERA, static, static.T_camera_mocap).mask) > 0.999


def test_nearer_occluder_hides_the_farther_one(tmp_path):
    text = """
occluders:
  - {shape: {type: box, size_m: [0.2, 0.2, 0.01]}, frame: camera, offset_m: [0, 0, 1.0], color: [0, 0, 1]}
  - {shape: {type: box, size_m: [0.1, 0.1, 0.01]}, frame: camera, offset_m: [0, 0, 2.0], color: [0, 1, 0]}
"""
    layer = render_occluders(CAMERA, _spec(tmp_path, text))
    out = composite(np.zeros((CAMERA.height, CAMERA.width, 3), np.uint8), 'bgr8', layer)
    centre = out[200:280, 280:360]
    assert centre[..., 2].min() > 0 and centre[..., 1].max() == 0   # red box in front, green one hidden
    # Listed the other way round, the z-buffer gives the same picture.
    swapped = '\n'.join([text.splitlines()[0], text.splitlines()[1], text.splitlines()[3], text.splitlines()[2]])
    other = composite(np.zeros_like(out), 'bgr8', render_occluders(CAMERA, _spec(tmp_path, swapped)))
    assert np.array_equal(out, other)


@pytest.mark.parametrize('text, message', [
    ('occluders: []', 'occluders: give at least one occluder'),
    ('occluders:\n  - {mesh: nope.obj, offset_m: [0, 0, 1]}', 'occluders[0].mesh'),
    ('occluders:\n  - {shape: {type: box, size_m: [1, 1, 1]}, offset_m: [0, 1]}', 'occluders[0].offset_m'),
    ('occluders:\n  - {shape: {type: box, size_m: [1, 1, 1]}, frame: world, offset_m: [0, 0, 1]}',
     "occluders[0].frame: 'world' is not one of"),
    ('occluders:\n  - {shape: {type: box, size_m: [1, 1, 1]}, frame: mocap, pose: {position: [0, 0, 1]}}',
     'camera_pose: missing'),
    ('occluders:\n  - {shape: {type: box, size_m: [1, 1, 1]}, offset_m: [0, 0, 1], color: [2, 0, 0]}',
     'occluders[0].color'),
    ('occluders: [', 'not valid YAML'),
    ('- {mesh: boom.obj}', 'occluder.yaml: not an occluder file: expected a YAML mapping with occluders (and lighting, '
                           'camera_pose, supersample), got a list'),
    ('', 'occluder.yaml: not an occluder file: expected a YAML mapping with occluders'),
    ('supersample: 0\noccluders:\n  - {shape: {type: box, size_m: [1, 1, 1]}, offset_m: [0, 0, 1]}', 'supersample'),
    ('camera_pose: {topic: /a, static: {position: [0, 0, 0]}}\noccluders:\n'
     '  - {shape: {type: box, size_m: [1, 1, 1]}, frame: mocap, pose: {position: [0, 0, 1]}}', 'give either topic'),
    ('occluders:\n  - {shape: {type: box, size_m: [1, -1, 1]}, offset_m: [0, 0, 1]}',
     'occluders[0].shape.size_m: [1.0, -1.0, 1.0] must be three positive lengths'),
    # A misspelt key would leave its default in place without a word.
    ('occluders:\n  - {shape: {type: box, size_m: [1, 1, 1]}, offset_m: [0, 0, 1], colour: [1, 0, 0]}',
     "occluders[0].colour: unknown key; did you mean 'color'?"),
    ('lighting: {ambiant: 0.5}\noccluders:\n  - {shape: {type: box, size_m: [1, 1, 1]}, offset_m: [0, 0, 1]}',
     "lighting.ambiant: unknown key; did you mean 'ambient'?"),
    ('occluders:\n  - {shape: {type: box, size_m: [1, 1, 1]}, frame: mocap, pose: {position: [0, 0, 1]}}\n'
     'camera_pose: {topic: /a, max_gap: 0.1}', "camera_pose.max_gap: unknown key; did you mean 'max_gap_s'?"),
])
def test_bad_occluder_files_name_the_key(tmp_path, text, message):
    with pytest.raises(AugmentError, match=re.escape(message)):
        _spec(tmp_path, text)


def test_a_mesh_given_as_the_occluder_file_says_so(tmp_path):
    path = tmp_path / 'boom.obj'
    path.write_text('# a boom\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n')
    with pytest.raises(AugmentError, match=re.escape(
            'boom.obj: not an occluder file: expected a YAML mapping with occluders (and lighting, camera_pose, '
            'supersample), got plain text (.obj is a mesh: name it in the occluder file, '
            'occluders: [{mesh: boom.obj, ...}])')):
        load_occluders(path)


def test_images_it_cannot_draw_into_are_refused(tmp_path):
    layer = render_occluders(CAMERA, _spec(tmp_path, BOOM))
    with pytest.raises(AugmentError, match='16UC1'):
        composite(np.zeros((CAMERA.height, CAMERA.width), np.uint16), '16UC1', layer)
    with pytest.raises(AugmentError, match='320x240'):
        composite(np.zeros((240, 320, 3), np.uint8), 'bgr8', layer)
