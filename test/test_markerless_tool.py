"""The demo's CAD tool on the demo's first 8.4 s of camera path, rendered by the simulator, tracked from the true
pose of the first frame: the scenario's own poses are the truth.

The camera closes from 1.75 m to 1.19 m and sees the tool's axis end-on around 6.5 s: the square base, the
only part whose edges fix the turn about the axis (modulo 90 degrees), hides under the round flange there.
The camera, lighting, noise, JPEG and the tool's colour and texture are the demo's. The same frames are also
tracked backwards in time (the camera receding), which turns a tracker's lag behind the motion into an error of
the opposite sign.
"""
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from ar_tracking.geometry.transforms import rotation_angle_deg, rotvec_to_matrix
from ar_tracking.markerless.model import load_model
from ar_tracking.markerless.refine import edge_pyramid, refine_pose
from ar_tracking.markerless.tracker import ObjectTracker
from ar_tracking.sim import Scenario
from ar_tracking.sim.scene import render_frame

REPO = Path(__file__).resolve().parents[1]
QUARTER_TURNS = [rotvec_to_matrix(np.array([0.0, 0.0, k * np.pi / 2])) for k in range(4)]


@pytest.fixture(scope='module')
def path():
    """The model, the camera model and per frame (truth, grey image)."""
    demo = yaml.safe_load((REPO / 'bags' / 'scenarios' / 'demo.yaml').read_text())
    camera = dict(demo['camera'], info=str(REPO / 'bags' / 'cameras' / 'sim_640x480.yaml'), jpeg_in_raw=True)
    camera['trajectory'] = {'waypoints': camera['trajectory']['waypoints'][:3]}
    tool = next(o for o in demo['objects'] if o['name'] == 'tool')
    tool = dict(tool, mesh=str(REPO / 'bags' / 'meshes' / 'tool.stl'))
    scenario = Scenario.from_text(yaml.safe_dump({'name': 'tool', 'duration_s': 8.4, 'seed': 42, 'camera': camera,
                                                  'objects': [tool]}))
    model = load_model(REPO / 'bags' / 'meshes' / 'tool.stl', units='m', name='tool')
    rng = np.random.default_rng(0)
    frames = []
    for stamp in scenario.frame_times_ns():
        image = render_frame(scenario, int(stamp), rng)
        frames.append((scenario.T_camera_object('tool', int(stamp)),
                       cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image))
    return model, scenario.camera_model, frames


def _track(model, camera, frames):
    """Per frame (truth, state) with the demo's tracker parameters, from the true pose of the first frame."""
    demo_parameters = yaml.safe_load((REPO / 'params' / 'demo.launch.yaml').read_text())
    node = next(n for n in demo_parameters['nodes'] if n['executable'] == 'markerless_tracker')['parameters']
    tracker = ObjectTracker(model, camera, **{k: node[k] for k in ('motion_sigma_deg', 'acceleration_sigma_m',
                                                                  'acceleration_sigma_deg')})
    tracker.init_pose(frames[0][0])
    return [(truth, tracker.update(edge_pyramid(gray, 4))) for truth, gray in frames]


@pytest.fixture(scope='module')
def tracked(path):
    model, camera, frames = path
    return model, _track(model, camera, frames)


def _depth_errors_pct(model, truths, reference_points):
    true = [T[:3, :3] @ model.reference_point + T[:3, 3] for T in truths]
    return np.array([np.linalg.norm(p) / np.linalg.norm(q) - 1 for p, q in zip(reference_points, true)]) * 100


def test_depth_of_the_tool_at_1_2_to_1_75_m(path, tracked):
    """The tracked depth is no further off than one frame's refinement from the truth, and does not lag.

    The edges alone, refined from the true pose of each frame, put the tool nearer than it is on these frames
    (about -0.8 % median). A prior of constant pose lagged behind the approaching camera and so seemed to cancel
    that (median -0.03 %; tracked backwards, -1.27 %); the constant-velocity prior does not lag.
    """
    model, camera, frames = path
    forward = tracked[1]
    backward = _track(model, camera, frames[::-1])
    for _, state in forward + backward:
        assert state.state == 'tracking'
    errors = _depth_errors_pct(model, [t for t, _ in forward], [s.reference_point_camera for _, s in forward])
    back = _depth_errors_pct(model, [t for t, _ in backward], [s.reference_point_camera for _, s in backward])
    refined = [refine_pose(model, camera, edge_pyramid(gray, 4), truth, schedule=((0, 6), (0, 3)))
               for truth, gray in frames]
    from_truth = _depth_errors_pct(model, [t for t, _ in frames],
                                   [r.T_camera_model[:3, :3] @ model.reference_point + r.T_camera_model[:3, 3]
                                    for r in refined])
    print(f'tool at 1.19-1.75 m, {len(errors)} frames: depth error median {np.median(errors):+.3f} %, '
          f'median |error| {np.median(np.abs(errors)):.3f} %; tracked backwards {np.median(back):+.3f} %; each '
          f'frame refined from the truth {np.median(from_truth):+.3f} %')
    assert abs(np.median(errors)) <= abs(np.median(from_truth))
    assert abs(np.median(errors) - np.median(back)) <= 0.2


def test_turn_about_the_axis_held_through_the_end_on_view(tracked):
    """Through the end-on view the pose follows the camera's turn (the prior's velocity) and the published sigma
    of the turn about the axis grows.

    Without the prior and the pair rule this path lost the tool twice and turned it up to 109 deg (46 deg modulo
    the symmetry); with a prior of constant pose, up to 7.4 deg as the base reappeared.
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
    assert modulo.max() <= 5.0 and plain.max() <= 5.0
    assert np.median(roll_sigma[end_on]) > 1.2 * np.median(roll_sigma[seen])
