"""End to end on the simulator: `ar-tracking simulate` writes a bag from a scenario (written here into a
tmp folder), the tracker reads the bag, and the scenario's own poses are the truth.

The camera is the 720x576 one with lens distortion; frames have read noise, an illumination
gradient and (distance test) a brightness step.
"""
import json

import numpy as np
import pytest
import trimesh
import yaml

from ar_tracking.cli.main import main
from ar_tracking.geometry.transforms import rotation_angle_deg
from ar_tracking.sim import Scenario

REPO_CAMERAS = __import__('pathlib').Path(__file__).resolve().parents[1] / 'bags' / 'cameras'
BOX_M = [0.2, 0.15, 0.1]
PART_M = [0.15, 0.1, 0.08]


def scenario_file(folder, distance_m: float):
    document = {
        'name': f'box_{distance_m:g}m', 'duration_s': 1.0, 'seed': 3,
        'camera': {
            'info': str(REPO_CAMERAS / 'sim_720x576.yaml'), 'rate_hz': 4, 'encoding': 'mono8',
            'noise': {'gaussian_sigma': 0.008},
            'lighting': {'gradient': {'from': 1.3, 'to': 0.6, 'angle_deg': 30},
                         'brightness_steps': [{'t_s': 0.5, 'factor': 0.6}]},
            'pose': {'position': [0.0, -distance_m, 0.0], 'look_at': [0.0, 0.0, 0.0], 'up': [0, 0, 1]},
        },
        'objects': [{
            'name': 'box', 'type': 'mesh', 'shape': {'type': 'box', 'size_m': BOX_M}, 'color': [0.8, 0.8, 0.75],
            'trajectory': {'waypoints': [{'t_s': 0, 'position': [0.0, 0.0, 0.0], 'rpy_deg': [25, 15, 40]},
                                         {'t_s': 1, 'position': [0.02, 0.0, 0.01], 'rpy_deg': [27, 15, 43]}]},
        }],
    }
    path = folder / f'box_{distance_m:g}.yaml'
    path.write_text(yaml.safe_dump(document))
    return path


@pytest.mark.parametrize('distance_m', [1.0, 1.3, 1.5, 2.0])
def test_distance_of_a_simulated_box(tmp_path, capsys, distance_m):
    scenario_path = scenario_file(tmp_path, distance_m)
    bag = tmp_path / 'bag'
    assert main(['simulate', str(scenario_path), '--out', str(bag), '--quiet']) == 0
    scenario = Scenario.from_yaml(scenario_path)
    stamps = scenario.frame_times_ns()
    truth = [scenario.T_camera_object('box', int(t)) for t in stamps]
    trimesh.creation.box(extents=BOX_M).export(tmp_path / 'box.stl')
    init = truth[0].copy()
    init[:3, 3] *= 1.01
    (tmp_path / 'init.txt').write_text(' '.join(f'{v:.9f}' for v in init.reshape(-1)))
    (tmp_path / 'cam.yaml').write_text((REPO_CAMERAS / 'sim_720x576.yaml').read_text())
    capsys.readouterr()
    assert main(['track-model', '--model', str(tmp_path / 'box.stl'), '--units', 'm', '--camera',
                 str(tmp_path / 'cam.yaml'), '--bag', str(bag), '--topic', '/camera/image_raw',
                 '--init-pose', str(tmp_path / 'init.txt'), '--json']) == 0
    frames = json.loads(capsys.readouterr().out)['frames']
    assert len(frames) == len(stamps)
    errors = []
    for frame, T in zip(frames, truth):
        (obj,) = frame['objects']
        assert obj['state'] == 'tracking'
        T_est = np.array(obj['T_camera_model'])
        errors.append(np.linalg.norm(obj['reference_point_camera']) / np.linalg.norm(T[:3, 3]) - 1)
        assert rotation_angle_deg(T_est[:3, :3].T @ T[:3, :3]) < 1.0
    print(f'simulator, box at {distance_m} m: distance errors {np.round(np.array(errors) * 100, 3).tolist()} %')
    assert np.max(np.abs(errors)) <= 0.005, errors


def test_length_between_two_parts_over_450_frames(tmp_path):
    """Issue 6: two parts 230 mm apart at ~1.5 m, translating and turning slightly, 450 frames, no score filter."""
    from ar_tracking.bag import open_bag
    from ar_tracking.markerless.model import load_object_model
    from ar_tracking.markerless.tracker import MultiTracker, ObjectTracker, distance_from_camera_m, measure_pair
    from msg_adapters.image import compressed_to_array
    from msg_adapters.time import header_fields

    def part(name, x):
        waypoints = [{'t_s': 0, 'position': [x, 0.0, 0.0], 'rpy_deg': [25, 15, 40]},
                     {'t_s': 7, 'position': [x + 0.055, 0.05, 0.03], 'rpy_deg': [28, 15, 44]},
                     {'t_s': 15, 'position': [x - 0.015, 0.1, -0.02], 'rpy_deg': [24, 17, 38]}]
        return {'name': name, 'type': 'mesh', 'shape': {'type': 'box', 'size_m': PART_M}, 'color': [0.8, 0.8, 0.75],
                'trajectory': {'waypoints': waypoints}}

    document = {
        'name': 'two_parts', 'duration_s': 15.0, 'seed': 5,
        'camera': {'info': str(REPO_CAMERAS / 'sim_720x576.yaml'), 'rate_hz': 30, 'encoding': 'mono8',
                   'noise': {'gaussian_sigma': 0.008},
                   'lighting': {'gradient': {'from': 1.2, 'to': 0.7, 'angle_deg': 10}},
                   'pose': {'position': [0.0, -1.5, 0.0], 'look_at': [0.0, 0.0, 0.0], 'up': [0, 0, 1]}},
        # Both parts follow the same path 230 mm apart, so their distance is 230 mm throughout.
        'objects': [part('a', -0.115), part('b', 0.115)],
    }
    scenario_path = tmp_path / 'two_parts.yaml'
    scenario_path.write_text(yaml.safe_dump(document))
    bag = tmp_path / 'bag'
    # JPEG frames (CompressedImage): 450 raw 720x576 frames would take 190 MB of tmp space.
    assert main(['simulate', str(scenario_path), '--out', str(bag), '--quiet', '--compressed']) == 0
    scenario = Scenario.from_yaml(scenario_path)
    trimesh.creation.box(extents=PART_M).export(tmp_path / 'part.stl')
    trackers = [ObjectTracker(load_object_model(tmp_path / 'part.stl', units='m', name=n), scenario.camera_model)
                for n in 'ab']
    multi = MultiTracker(trackers)
    lengths_mm, alignment_deg, range_error = [], [], []
    for k, record in enumerate(open_bag(bag).messages(['/camera/image_raw/compressed'])):
        stamp_ns, _ = header_fields(record.message)
        if k == 0:
            for tracker, name in zip(trackers, 'ab'):
                start = scenario.T_camera_object(name, stamp_ns).copy()
                start[:3, 3] *= 1.01
                tracker.init_pose(start)
        a, b = multi.update(compressed_to_array(record.message))
        pair = measure_pair(a, b)
        lengths_mm.append(pair.distance_m * 1000)
        alignment_deg.append(pair.rotation_deg)
        truth = np.linalg.norm(scenario.T_camera_object('a', stamp_ns)[:3, 3])
        range_error.append(distance_from_camera_m(a) / truth - 1)
    lengths_mm = np.array(lengths_mm)
    print(f'length over {len(lengths_mm)} frames: mean {lengths_mm.mean():.3f} mm, std {lengths_mm.std():.3f} mm; '
          f'distance to camera max error {np.max(np.abs(range_error)) * 100:.3f} %')
    assert len(lengths_mm) == 450
    assert abs(lengths_mm.mean() - 230.0) <= 1.0 and lengths_mm.std() <= 1.0, (lengths_mm.mean(), lengths_mm.std())
    # Same orientation: the alignment cue reads (close to) zero.
    assert np.median(alignment_deg) < 0.5
    assert np.max(np.abs(range_error)) <= 0.005
