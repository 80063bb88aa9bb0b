"""The tracker on the simulator's frames (ar_tracking.sim, scenario truth): accuracy and flips."""
import numpy as np
import pytest

from ar_tracking.geometry.transforms import rotation_angle_deg
from ar_tracking.markers import MarkerConfigError
from ar_tracking.markers.pose import ippe_square
from ar_tracking.markers.tracker import MarkerInputError, MarkerTracker, TrackerConfig
from ar_tracking.sim import Scenario, render_frame

REPO = __import__('pathlib').Path(__file__).resolve().parents[1]


def scenario(camera: str, waypoints: str, marker: str, rate_hz: float, duration_s: float, noise: float, seed=3):
    return Scenario.from_text(f'''
name: marker_test
duration_s: {duration_s}
seed: {seed}
camera:
  info: bags/cameras/{camera}
  rate_hz: {rate_hz}
  noise: {{gaussian_sigma: {noise}, shot_full_well: 4000}}
  trajectory:
    waypoints: {waypoints}
objects:
  - {{name: m, type: marker, pose: {{position: [0, 0, 0]}}, {marker}}}
''', base_dir=REPO)


# From an oblique 3 m view round to 0.34 m, marker seen 10-40 deg off its normal.
SWEEP = '''
      - {t_s: 0, position: [1.3, 0.6, 2.6], look_at: [0, 0, 0], up: [0, 1, 0]}
      - {t_s: 3, position: [-0.5, 0.4, 1.2], look_at: [0, 0, 0], up: [0, 1, 0]}
      - {t_s: 6, position: [0.12, -0.1, 0.3], look_at: [0, 0, 0], up: [0, 1, 0]}'''


@pytest.mark.parametrize('backend, dictionary', [('aruco', 'DICT_4X4_50'), ('apriltag', 'DICT_APRILTAG_36h11')])
def test_accuracy_on_simulated_sweep(backend, dictionary):
    sim = scenario('sim_640x480.yaml', SWEEP, f'dictionary: {dictionary}, id: 7, size_m: 0.2', 5, 6, 0.006)
    tracker = MarkerTracker(TrackerConfig(dictionary=dictionary, backend=backend, default_size_m=0.2))
    rng = np.random.default_rng(0)
    position_pct, rotation_deg, distances = [], [], []
    for t_ns in sim.frame_times_ns():
        targets = tracker.process(render_frame(sim, int(t_ns), rng), sim.camera_model, int(t_ns)).targets
        T = sim.T_camera_object('m', int(t_ns))
        distances.append(np.linalg.norm(T[:3, 3]))
        if targets:
            position_pct.append(100 * np.linalg.norm(targets[0].T_camera_target[:3, 3] - T[:3, 3]) / distances[-1])
            rotation_deg.append(rotation_angle_deg(targets[0].T_camera_target[:3, :3].T @ T[:3, :3]))
    print(f'{backend}: {len(position_pct)}/{len(distances)} frames at {min(distances):.2f}-{max(distances):.2f} m, '
          f'median position {np.median(position_pct):.3f} % of distance, rotation {np.median(rotation_deg):.3f} deg')
    assert min(distances) < 0.35 and max(distances) > 2.9
    assert len(position_pct) >= len(distances) - 2
    assert np.median(position_pct) <= 0.5
    assert np.median(rotation_deg) <= 0.5


def test_no_flip_on_small_frontal_marker_where_plain_ippe_flips():
    """A 5 cm marker from an oblique 0.35 m view to ~12 deg off frontal at 1.2-1.4 m (~20 px), noise.

    A flip is the other IPPE solution taken where the two are farther apart than twice the
    rotation uncertainty (else the two are the same pose within noise).
    """
    waypoints = '''
      - {t_s: 0, position: [0.3, 0.12, 0.35], look_at: [0, 0, 0], up: [0, 1, 0]}
      - {t_s: 1.5, position: [0.2, 0.1, 1.2], look_at: [0, 0, 0], up: [0, 1, 0]}
      - {t_s: 5, position: [0.28, 0.12, 1.4], look_at: [0, 0, 0], up: [0, 1, 0]}'''
    sim = scenario('sim_640x480_pinhole.yaml', waypoints, 'dictionary: DICT_4X4_50, id: 3, size_m: 0.05', 10, 5, 0.02,
                   seed=4)
    tracker = MarkerTracker(TrackerConfig(dictionary='DICT_4X4_50', default_size_m=0.05))
    rng = np.random.default_rng(0)
    plain_flips = tracker_flips = judged = 0
    for t_ns in sim.frame_times_ns():
        image = render_frame(sim, int(t_ns), rng)
        targets = tracker.process(image, sim.camera_model, int(t_ns)).targets
        _, detections = tracker.detect(image)
        if not targets or not detections:
            continue
        R_true = sim.T_camera_object('m', int(t_ns))[:3, :3]
        solutions = ippe_square(tracker.pinhole.ideal(detections[0].corners_px), 0.05, tracker.pinhole.K)
        branches = [s.T_camera_target[:3, :3] for s in solutions]
        rotation_std_deg = np.degrees(np.sqrt(np.linalg.eigvalsh(targets[0].covariance[3:, 3:]).max()))
        if rotation_angle_deg(branches[0].T @ branches[1]) < 2 * rotation_std_deg:
            continue
        judged += 1
        true_branch = np.argmin([rotation_angle_deg(b.T @ R_true) for b in branches])
        chosen = np.argmin([rotation_angle_deg(b.T @ targets[0].T_camera_target[:3, :3]) for b in branches])
        plain_flips += true_branch != 0  # plain per-frame IPPE keeps the better reprojection
        tracker_flips += chosen != true_branch
    print(f'{judged} frames with distinct IPPE solutions: plain per-frame IPPE flips in {plain_flips}, '
          f'the tracker in {tracker_flips}')
    assert judged >= 30
    assert plain_flips >= 5
    assert tracker_flips == 0


def test_bad_input_and_config():
    tracker = MarkerTracker(TrackerConfig())
    sim = scenario('sim_640x480.yaml', SWEEP, 'dictionary: DICT_4X4_50, id: 7, size_m: 0.2', 5, 1, 0.0)
    image = render_frame(sim, 0, None)
    with pytest.raises(MarkerInputError, match='image is 320x240 but camera_info says 640x480'):
        tracker.process(image[:240, :320], sim.camera_model, 0)
    sim.camera_model.K[0, 0] = 0.0
    with pytest.raises(MarkerInputError, match='fx=0') as refused:
        tracker.process(image, sim.camera_model, 0)
    assert refused.value.kind == 'camera_info'
    for bad in [dict(unknown_ids='shout'), dict(default_size_m=-0.1), dict(sizes_m={3: float('nan')}),
                dict(dictionary='DICT_5X5_51'), dict(backend='apriltag')]:
        with pytest.raises(MarkerConfigError):
            MarkerTracker(TrackerConfig(**bad))


def test_every_configured_target_every_frame_with_its_state():
    """targets + unseen is the complete set: searching before first sight, lost after."""
    sim = scenario('sim_640x480.yaml', SWEEP, 'dictionary: DICT_4X4_50, id: 7, size_m: 0.2', 5, 1, 0.0)
    tracker = MarkerTracker(TrackerConfig(dictionary='DICT_4X4_50', default_size_m=0.2, marker_ids=(7, 9),
                                          flow_max_frames=0))
    image = render_frame(sim, 0, None)
    states = []
    for k, frame in enumerate([np.full_like(image, 128), image, np.full_like(image, 128)]):
        result = tracker.process(frame, sim.camera_model, k * 100_000_000)
        states.append({t.name: (t.state, t.T_camera_target is None) for t in result.all_targets})
    assert states == [{'marker_7': ('searching', True), 'marker_9': ('searching', True)},
                      {'marker_7': ('tracking', False), 'marker_9': ('searching', True)},
                      {'marker_7': ('lost', True), 'marker_9': ('searching', True)}]


def test_degenerate_corners_give_no_pose_and_leave_the_others():
    """Corners on one line (IPPE finds no pose for them): that marker is left out of the frame
    (reported unseen), the other marker of the frame is located as usual."""
    from ar_tracking.camera.model import CameraModel
    from ar_tracking.markers.detect import Detection
    camera = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
    tracker = MarkerTracker(TrackerConfig(default_size_m=0.1, marker_ids=(1, 2)))
    square = np.array([[280.0, 200.0], [360.0, 200.0], [360.0, 280.0], [280.0, 280.0]])
    line = np.array([[100.0, 100.0], [110.0, 100.0], [120.0, 100.0], [130.0, 100.0]])
    result = tracker.process_detections(np.zeros((480, 640), np.uint8), [Detection(1, line), Detection(2, square)],
                                        tracker.pinhole_for(camera), 1)
    assert [t.name for t in result.targets] == ['marker_2']
    assert np.allclose(result.targets[0].T_camera_target[:3, 3], [0.0, 0.0, 0.75], atol=1e-3)
    assert [(t.name, t.state) for t in result.unseen] == [('marker_1', 'searching')]


def test_an_id_seen_twice_in_a_frame_locates_no_target():
    """Two markers with one id (a second print, a reflection): either could be the target, so neither is taken
    (the last one decoded was, silently); the frame's other markers are located as usual."""
    from ar_tracking.camera.model import CameraModel
    from ar_tracking.markers.detect import Detection
    camera = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
    tracker = MarkerTracker(TrackerConfig(default_size_m=0.1, marker_ids=(1, 2)))
    square = np.array([[280.0, 200.0], [360.0, 200.0], [360.0, 280.0], [280.0, 280.0]])
    detections = [Detection(1, square - 150), Detection(2, square), Detection(1, square + 120)]
    result = tracker.process_detections(np.zeros((480, 640), np.uint8), detections, tracker.pinhole_for(camera), 1)
    assert result.duplicate_ids == [1]
    assert [t.name for t in result.targets] == ['marker_2']
    assert [(t.name, t.state) for t in result.unseen] == [('marker_1', 'searching')]
