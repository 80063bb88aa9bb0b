"""The demo's CAD tool on the demo's first 8.4 s of camera path, rendered by the simulator, tracked from the true
pose of the first frame: the scenario's own poses are the truth.

The camera closes from 1.75 m to 1.19 m and sees the tool's axis end-on around 6.5 s: the square base, the
only part whose edges fix the turn about the axis (modulo 90 degrees), hides under the round flange there.
The camera, lighting, noise, JPEG and the tool's colour and texture are the demo's.
"""
from pathlib import Path

import numpy as np
import pytest
import yaml

from ar_tracking.geometry.transforms import rotation_angle_deg, rotvec_to_matrix
from ar_tracking.markerless.model import load_model
from ar_tracking.markerless.refine import edge_pyramid
from ar_tracking.markerless.tracker import ObjectTracker
from ar_tracking.sim import Scenario
from ar_tracking.sim.scene import render_frame

REPO = Path(__file__).resolve().parents[1]
QUARTER_TURNS = [rotvec_to_matrix(np.array([0.0, 0.0, k * np.pi / 2])) for k in range(4)]


@pytest.fixture(scope='module')
def tracked():
    """Per frame: (truth, state) with the demo's tracker parameters."""
    demo = yaml.safe_load((REPO / 'bags' / 'scenarios' / 'demo.yaml').read_text())
    camera = dict(demo['camera'], info=str(REPO / 'bags' / 'cameras' / 'sim_640x480.yaml'), jpeg_in_raw=True)
    camera['trajectory'] = {'waypoints': camera['trajectory']['waypoints'][:3]}
    tool = next(o for o in demo['objects'] if o['name'] == 'tool')
    tool = dict(tool, mesh=str(REPO / 'bags' / 'meshes' / 'tool.stl'))
    scenario = Scenario.from_text(yaml.safe_dump({'name': 'tool', 'duration_s': 8.4, 'seed': 42, 'camera': camera,
                                                  'objects': [tool]}))
    model = load_model(REPO / 'bags' / 'meshes' / 'tool.stl', units='m', name='tool')
    demo_parameters = yaml.safe_load((REPO / 'params' / 'demo.launch.yaml').read_text())
    node = next(n for n in demo_parameters['nodes'] if n['executable'] == 'markerless_tracker')['parameters']
    tracker = ObjectTracker(model, scenario.camera_model, motion_sigma_deg=node['motion_sigma_deg'])
    rng = np.random.default_rng(0)
    out = []
    for k, stamp in enumerate(scenario.frame_times_ns()):
        truth = scenario.T_camera_object('tool', int(stamp))
        if k == 0:
            tracker.init_pose(truth)
        out.append((truth, tracker.update(edge_pyramid(render_frame(scenario, int(stamp), rng), 4))))
    return model, out


def test_depth_of_the_tool_at_1_2_to_1_75_m(tracked):
    model, frames = tracked
    errors = []
    for truth, state in frames:
        assert state.state == 'tracking'
        reference = truth[:3, :3] @ model.reference_point + truth[:3, 3]
        errors.append(np.linalg.norm(state.reference_point_camera) / np.linalg.norm(reference) - 1)
    errors = np.array(errors) * 100
    print(f'tool at 1.19-1.75 m, {len(errors)} frames: depth error median {np.median(errors):+.3f} %, '
          f'median |error| {np.median(np.abs(errors)):.3f} %')
    assert abs(np.median(errors)) <= 0.2


def test_turn_about_the_axis_held_through_the_end_on_view(tracked):
    """While the base hides, the turn about the axis is held (the prior) and its published sigma grows.

    Without the prior and the pair rule this path lost the tool twice and turned it up to 109 deg (46 deg
    modulo the symmetry); the 5 deg a user would want is not reached yet (7.4 deg, as the base reappears).
    """
    model, frames = tracked
    plain, modulo, roll_sigma, view = [], [], [], []
    for truth, state in frames:
        assert state.state == 'tracking'
        R = state.T_camera_model[:3, :3].T @ truth[:3, :3]
        plain.append(rotation_angle_deg(R))
        modulo.append(min(rotation_angle_deg(R @ q) for q in QUARTER_TURNS))
        axis = truth[:3, 2]
        # The covariance is at the reference point in camera axes (ROS order): rotation block, along the axis.
        roll_sigma.append(np.degrees(np.sqrt(axis @ state.covariance[3:, 3:] @ axis)))
        reference = truth[:3, :3] @ model.reference_point + truth[:3, 3]
        view.append(np.degrees(np.arccos(abs(axis @ reference) / np.linalg.norm(reference))))
    plain, modulo, roll_sigma, view = map(np.array, (plain, modulo, roll_sigma, view))
    end_on = view < 3.0
    seen = view > 15.0
    print(f'rotation error: max {plain.max():.2f} deg, modulo 90 deg about the axis {modulo.max():.2f} deg, '
          f'median {np.median(plain):.2f} deg; sigma of the turn about the axis {np.median(roll_sigma[end_on]):.2f} '
          f'deg end-on ({np.count_nonzero(end_on)} frames), {np.median(roll_sigma[seen]):.2f} deg 15+ deg off it')
    assert end_on.any() and seen.any()
    assert modulo.max() <= 10.0 and plain.max() <= 10.0
    assert np.median(roll_sigma[end_on]) > 1.2 * np.median(roll_sigma[seen])
