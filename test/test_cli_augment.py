"""`ar-tracking augment` on simulator bags: images rendered over, everything else byte-identical."""
import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml
from scipy.ndimage import binary_dilation

from ar_tracking.bag import BagWriter, open_bag
from ar_tracking.camera.model import load_camera_yaml
from ar_tracking.cli.main import main
from ar_tracking.geometry.transforms import invert_transform, make_transform, matrix_from_rpy
from ar_tracking.meshes import load_mesh, mesh_from_arrays
from ar_tracking.render import render_silhouette
from ar_tracking.sim import Scenario
from ar_tracking.sim.bag_output import write_bag
from msg_adapters.camera_info import camera_info_to_model, model_to_camera_info
from msg_adapters.image import array_to_image, compressed_to_bgr, image_to_array
from msg_adapters.pose import StampedPose, pose_to_pose_stamped
from msg_adapters.time import header_fields

SCENARIOS = Path(__file__).resolve().parent.parent / 'bags' / 'scenarios'
BOOM_MESH = SCENARIOS.parent / 'meshes' / 'boom.obj'
BOOM = {'mesh': str(BOOM_MESH), 'frame': 'camera', 'offset_m': [0.0, 0.23, 0.54], 'rpy_deg': [30, 0, 0],
        'color': [0.12, 0.12, 0.14]}
# A block standing in the world, 2 m in front of the camera's start (straight_in looks down -z at the map).
BLOCK = {'shape': {'type': 'box', 'size_m': [0.3, 0.15, 0.1]}, 'frame': 'mocap', 'pose': {'position': [0.05, 0.1, 1.1]}}


def _bag(tmp_path, compressed=False, name='bag'):
    doc = yaml.safe_load((SCENARIOS / 'straight_in.yaml').read_text())
    doc['duration_s'] = 1.0
    doc['camera']['rate_hz'] = 10
    scenario = Scenario.from_text(yaml.safe_dump(doc), base_dir=SCENARIOS)
    write_bag(scenario, tmp_path / name, compressed=compressed, progress=False)
    return tmp_path / name, scenario


def _occluder_file(tmp_path, *occluders, name='occluder.yaml', **extra):
    path = tmp_path / name
    path.write_text(yaml.safe_dump({'occluders': list(occluders), **extra}))
    return path


def _augment(bag, occluder, out, *more):
    return main(['augment', str(bag), '--occluder', str(occluder), '--out', str(out), '--json', *more])


def _by_topic(path):
    records = {}
    for r in open_bag(path).messages():
        records.setdefault(r.topic, []).append(r)
    return records


def _boom_silhouette(camera):
    T_camera_boom = make_transform(matrix_from_rpy(*np.radians(BOOM['rpy_deg'])), BOOM['offset_m'])
    return render_silhouette(camera, T_camera_boom, load_mesh(BOOM_MESH))


def iou(a, b):
    return (a & b).sum() / (a | b).sum()


def test_raw_bag_boom_where_the_silhouette_is_and_everything_else_unchanged(tmp_path, capsys):
    bag, _ = _bag(tmp_path)
    assert _augment(bag, _occluder_file(tmp_path, BOOM), tmp_path / 'out') == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert 'augment' in captured.err                                    # the progress bar
    assert summary['frames_drawn'] == {'/camera/image_raw': 10}

    before, after = open_bag(bag), open_bag(tmp_path / 'out')
    assert {t.name: (t.msgtype, t.count) for t in before.topics} == {t.name: (t.msgtype, t.count) for t in after.topics}
    assert {t.name: t.qos for t in before.topics} == {t.name: t.qos for t in after.topics}
    assert after.custom_data.items() >= before.custom_data.items()
    assert 'ar_tracking.augment' in after.custom_data
    old, new = _by_topic(bag), _by_topic(tmp_path / 'out')
    for topic, records in old.items():
        assert [r.log_time_ns for r in records] == [r.log_time_ns for r in new[topic]]
        if topic != '/camera/image_raw':
            assert [r.raw for r in records] == [r.raw for r in new[topic]], topic

    camera = camera_info_to_model(old['/camera/camera_info'][0].message)
    truth = _boom_silhouette(camera)
    # Pixels the silhouette leaves alone keep their recorded values exactly (a 1-px band at the
    # outline may differ between the two rasterisations, supersampled or not).
    far = ~binary_dilation(truth, iterations=1)
    for a, b in zip(old['/camera/image_raw'], new['/camera/image_raw']):
        assert header_fields(a.message) == header_fields(b.message)
        assert a.message.encoding == b.message.encoding
        original, drawn = image_to_array(a.message), image_to_array(b.message)
        changed = np.any(original != drawn, axis=2)
        assert iou(changed, truth) >= 0.98
        assert np.array_equal(original[far], drawn[far])


def test_compressed_bag_is_reencoded_with_the_boom(tmp_path, capsys):
    bag, _ = _bag(tmp_path, compressed=True)
    assert _augment(bag, _occluder_file(tmp_path, BOOM), tmp_path / 'out', '--quiet') == 0
    assert json.loads(capsys.readouterr().out)['frames_drawn'] == {'/camera/image_raw/compressed': 10}
    old, new = _by_topic(bag), _by_topic(tmp_path / 'out')
    assert {t: len(r) for t, r in old.items()} == {t: len(r) for t, r in new.items()}
    a, b = old['/camera/image_raw/compressed'][5], new['/camera/image_raw/compressed'][5]
    assert header_fields(a.message) == header_fields(b.message) and b.message.format == a.message.format
    camera = camera_info_to_model(old['/camera/camera_info'][0].message)
    truth = _boom_silhouette(camera)
    drawn = compressed_to_bgr(b.message).astype(int)
    inside = drawn[truth]
    assert np.median(inside) < 0.14 * 255 + 8                     # dark boom, up to JPEG noise
    assert np.median(compressed_to_bgr(a.message).astype(int)[truth]) > 60     # was the grey background


def test_world_occluder_follows_the_mocap_camera_pose(tmp_path, capsys):
    bag, scenario = _bag(tmp_path)
    occluder = _occluder_file(tmp_path, BLOCK, camera_pose={'topic': '/mocap/camera/pose'})
    assert _augment(bag, occluder, tmp_path / 'out', '--quiet') == 0
    assert json.loads(capsys.readouterr().out)['frames_without_camera_pose'] == 0
    old, new = _by_topic(bag), _by_topic(tmp_path / 'out')
    camera = scenario.camera_model
    box = trimesh.creation.box(extents=BLOCK['shape']['size_m'])
    block = mesh_from_arrays(box.vertices, box.faces)
    T_world_block = make_transform(np.eye(3), BLOCK['pose']['position'])
    sizes = []
    for a, b in zip(old['/camera/image_raw'], new['/camera/image_raw']):
        stamp_ns, _ = header_fields(a.message)
        # straight_in has world_in_mocap = identity; the truth pose comes from the scenario, not the bag.
        T_camera_block = invert_transform(scenario.truth(stamp_ns)['camera']) @ T_world_block
        truth = render_silhouette(camera, T_camera_block, block)
        changed = np.any(image_to_array(a.message) != image_to_array(b.message), axis=2)
        assert iou(changed, truth) >= 0.98
        sizes.append(truth.sum())
    assert sizes[-1] > sizes[0] > 1000                               # the camera approaches: the block grows


def test_bad_inputs_exit_non_zero_and_write_nothing(tmp_path, capsys):
    bag, _ = _bag(tmp_path)
    occluder = _occluder_file(tmp_path, BOOM)
    cases = [
        ([str(bag), '--occluder', str(tmp_path / 'missing.yaml')], 'missing.yaml'),
        ([str(bag), '--occluder', str(_occluder_file(tmp_path, {**BOOM, 'frame': 'mocap', 'pose': {}},
                                                     name='no_camera_pose.yaml'))],
         'camera_pose'),
        ([str(tmp_path / 'nobag'), '--occluder', str(occluder)], 'nobag'),
        ([str(bag), '--occluder', str(occluder), '--jpeg-quality', '0'], 'outside 1..100'),
    ]
    for argv, reason in cases:
        assert main(['augment', *argv, '--out', str(tmp_path / 'out'), '--quiet']) == 2
        assert reason in capsys.readouterr().err
        assert not (tmp_path / 'out').exists()
    # A mocap-frame occluder whose camera pose topic is not a pose type.
    wrong = _occluder_file(tmp_path, BLOCK, name='wrong.yaml', camera_pose={'topic': '/camera/camera_info'})
    assert main(['augment', str(bag), '--occluder', str(wrong), '--out', str(tmp_path / 'out'), '--quiet']) == 2
    assert 'not a pose type' in capsys.readouterr().err
    assert not (tmp_path / 'out').exists()
    # The output is never overwritten.
    (tmp_path / 'taken').mkdir()
    assert main(['augment', str(bag), '--occluder', str(occluder), '--out', str(tmp_path / 'taken')]) == 2
    assert 'exists' in capsys.readouterr().err


def test_camera_model_from_a_file_when_the_bag_has_no_camera_info(tmp_path, capsys):
    camera = load_camera_yaml(SCENARIOS.parent / 'cameras' / 'sim_640x480.yaml')
    with BagWriter(tmp_path / 'bare') as bag:
        bag.add_topic('/cam/image', 'sensor_msgs/msg/Image')
        for k in range(3):
            grey = np.full((camera.height, camera.width, 3), 128, np.uint8)
            bag.write('/cam/image', k, array_to_image(grey, 'bgr8', k, 'camera_optical_frame'))
    occluder = _occluder_file(tmp_path, BOOM)
    assert main(['augment', str(tmp_path / 'bare'), '--occluder', str(occluder), '--out', str(tmp_path / 'out')]) == 2
    assert 'has no /cam/camera_info topic; give --camera-info' in capsys.readouterr().err
    assert _augment(tmp_path / 'bare', occluder, tmp_path / 'out', '--quiet', '--camera-info',
                    str(SCENARIOS.parent / 'cameras' / 'sim_640x480.yaml')) == 0
    assert json.loads(capsys.readouterr().out)['frames_drawn'] == {'/cam/image': 3}
    drawn = image_to_array(next(iter(open_bag(tmp_path / 'out').messages())).message)
    assert iou(np.any(drawn != 128, axis=2), _boom_silhouette(camera)) >= 0.98
    # A static camera given by its pose in the mocap frame (as `calibrate extrinsic` reports it).
    T_mocap_camera = make_transform(matrix_from_rpy(*np.radians([5, -3, 40])), [1.2, -0.1, 0.1])
    T_mocap_block = T_mocap_camera @ make_transform(np.eye(3), [0.05, 0.0, 1.5])
    static = _occluder_file(tmp_path, {**BLOCK, 'pose': {'position': T_mocap_block[:3, 3].tolist(),
                                                         'rpy_deg': [5, -3, 40]}},
                            name='static.yaml',
                            camera_pose={'static': {'position': [1.2, -0.1, 0.1], 'rpy_deg': [5, -3, 40]}})
    assert _augment(tmp_path / 'bare', static, tmp_path / 'out2', '--quiet', '--camera-info',
                    str(SCENARIOS.parent / 'cameras' / 'sim_640x480.yaml')) == 0
    capsys.readouterr()
    box = trimesh.creation.box(extents=BLOCK['shape']['size_m'])
    block = mesh_from_arrays(box.vertices, box.faces)
    truth = render_silhouette(camera, make_transform(np.eye(3), [0.05, 0.0, 1.5]), block)
    for record in open_bag(tmp_path / 'out2').messages():
        assert iou(np.any(image_to_array(record.message) != 128, axis=2), truth) >= 0.98


def test_frames_without_a_camera_pose_are_copied_and_counted(tmp_path, capsys):
    camera = load_camera_yaml(SCENARIOS.parent / 'cameras' / 'sim_640x480.yaml')
    with BagWriter(tmp_path / 'partial') as bag:
        bag.add_topic('/camera/camera_info', 'sensor_msgs/msg/CameraInfo')
        bag.add_topic('/camera/image_raw', 'sensor_msgs/msg/Image')
        bag.add_topic('/mocap/camera/pose', 'geometry_msgs/msg/PoseStamped')
        for k in range(4):
            stamp_ns = k * 100_000_000
            bag.write('/camera/camera_info', stamp_ns, model_to_camera_info(camera, stamp_ns, 'camera_optical_frame'))
            grey = np.full((camera.height, camera.width, 3), 128, np.uint8)
            bag.write('/camera/image_raw', stamp_ns, array_to_image(grey, 'bgr8', stamp_ns, 'camera_optical_frame'))
            if k < 3:      # mocap stops before the last frame
                pose = pose_to_pose_stamped(StampedPose(stamp_ns, 'mocap', np.eye(4)))
                bag.write('/mocap/camera/pose', stamp_ns, pose)
    block = {**BLOCK, 'pose': {'position': [0.0, 0.0, 1.5]}}
    occluder = _occluder_file(tmp_path, block, camera_pose={'topic': '/mocap/camera/pose'})
    assert _augment(tmp_path / 'partial', occluder, tmp_path / 'out', '--quiet') == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary['frames_drawn'] == {'/camera/image_raw': 3} and summary['frames_without_camera_pose'] == 1
    old, new = _by_topic(tmp_path / 'partial')['/camera/image_raw'], _by_topic(tmp_path / 'out')['/camera/image_raw']
    assert [a.raw == b.raw for a, b in zip(old, new)] == [False, False, False, True]


def test_failure_while_writing_leaves_no_output(tmp_path, capsys):
    camera = load_camera_yaml(SCENARIOS.parent / 'cameras' / 'sim_640x480.yaml')
    with BagWriter(tmp_path / 'depth') as bag:
        bag.add_topic('/camera/camera_info', 'sensor_msgs/msg/CameraInfo')
        bag.add_topic('/camera/image_raw', 'sensor_msgs/msg/Image')
        for k in range(3):
            bag.write('/camera/camera_info', k, model_to_camera_info(camera, k, 'camera_optical_frame'))
            depth = np.full((camera.height, camera.width), 1000, np.uint16)
            bag.write('/camera/image_raw', k, array_to_image(depth, '16UC1', k, 'camera_optical_frame'))
    assert main(['augment', str(tmp_path / 'depth'), '--occluder', str(_occluder_file(tmp_path, BOOM)),
                 '--out', str(tmp_path / 'out'), '--quiet']) == 2
    assert 'cannot draw into 16UC1 images' in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ['depth', 'occluder.yaml']


@pytest.mark.parametrize('storage', ['mcap'])
def test_output_storage_can_be_chosen(tmp_path, capsys, storage):
    bag, _ = _bag(tmp_path)
    assert _augment(bag, _occluder_file(tmp_path, BOOM), tmp_path / 'out', '--quiet', '--storage', storage) == 0
    capsys.readouterr()
    assert open_bag(tmp_path / 'out').storage == storage
