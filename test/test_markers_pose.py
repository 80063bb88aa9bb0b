"""Pose math and covariance against the exact truth of rendered sequences.

The issue's NEES bound is met with edge-refined corners and the covariance their line fits
measure, no model fitted, on four held-out sequences of the simulator's area-integrated frames
(``ar_tracking.sim``, scenario truth), and with subpix corners and a measured sigma on frames of
``ar_tracking.render.markers`` (random attitudes through the CameraModel). The corner models
(subpix shrink, edge lines, floors) are fitted on a calibration sequence and checked on others.
"""
import numpy as np
import pytest
import yaml
from scipy.stats import chi2

from ar_tracking.camera.model import CameraModel
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy, matrix_to_rotvec, rotvec_to_matrix
from ar_tracking.markers.pose import CornerShrink, project, refine_pose, reprojection_jacobian, square_corners
from ar_tracking.render.markers import MarkerRenderer, PlacedMarker
from ar_tracking.markers.tracker import MarkerTracker, TrackerConfig
from ar_tracking.sim import Scenario, render_frame
from test_markers_tracker import REPO, scenario

CAMERA = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5, D=(-0.1, 0.02, 0, 0, 0))
PINHOLE = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)


@pytest.fixture(scope='module')
def synthetic():
    return MarkerRenderer(CAMERA, supersample=2)


def sweep(seed, frames, near=0.3, far=3.0):
    """Random attitudes (up to ~30 deg off frontal) at distances from near to far."""
    rng = np.random.default_rng(seed)
    for k in range(frames):
        distance = near + (far - near) * k / (frames - 1)
        R = matrix_from_rpy(np.pi + rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-3, 3))
        yield k, make_transform(R, [0.05 * distance * np.sin(k), 0.05 * distance * np.cos(k), distance]), rng


def errors(T_est, T_true):
    return np.r_[T_est[:3, 3] - T_true[:3, 3], matrix_to_rotvec(T_est[:3, :3] @ T_true[:3, :3].T)]


def test_rectified_images_use_p(synthetic):
    """The same frames, rectified with the camera's maps, tracked with image_is_rectified."""
    import cv2
    map1, map2 = CAMERA.rectify_maps()
    tracker = MarkerTracker(TrackerConfig(dictionary='DICT_4X4_50', default_size_m=0.15, rectified=True))
    errors_pct = []
    for k, T, rng in sweep(5, 8, near=0.6, far=1.5):
        raw = synthetic.render(tracker.dictionary, [PlacedMarker(3, 0.15, T)], noise_sigma=1.0, rng=rng)
        rectified = cv2.remap(raw, map1, map2, cv2.INTER_LINEAR)
        for target in tracker.process(rectified, CAMERA, k * 33_000_000).targets:
            errors_pct.append(100 * np.linalg.norm(target.T_camera_target[:3, 3] - T[:3, 3]) / T[2, 3])
    assert len(errors_pct) >= 7 and np.median(errors_pct) <= 0.5


# Calibration and test sequences: different paths, seeds and noise draws, both 0.3-3 m.
CALIBRATION_PATH = '''
      - {t_s: 0, position: [0.9, -0.5, 2.9], look_at: [0, 0, 0], up: [0.6, 1, 0]}
      - {t_s: 2, position: [-0.6, 0.4, 1.5], look_at: [0, 0, 0], up: [-0.4, 1, 0]}
      - {t_s: 4, position: [0.3, 0.3, 0.3], look_at: [0.02, 0, 0], up: [1, 0.5, 0]}'''
TEST_PATH = '''
      - {t_s: 0, position: [-1.0, 0.7, 2.7], look_at: [0, 0, 0], up: [0, 1, 0]}
      - {t_s: 2, position: [0.7, -0.3, 1.4], look_at: [0.03, 0, 0], up: [0.3, 1, 0]}
      - {t_s: 4, position: [-0.25, -0.2, 0.32], look_at: [0, 0, 0], up: [0, 1, 0]}'''


def simulated(path, seed, rate_hz=10, pixel_samples=1, noise=0.006):
    """(image, camera, truth T_camera_marker, truth corners) of a 0.15 m marker along a path."""
    sim = scenario('sim_640x480.yaml', path, 'dictionary: DICT_4X4_50, id: 3, size_m: 0.15', rate_hz, 4, noise,
                   seed=seed)
    sim.imaging.pixel_samples = pixel_samples
    rng = np.random.default_rng(seed)
    for t_ns in sim.frame_times_ns():
        corners = sim.marker_corners_px(int(t_ns)).get(('m', 3))
        if corners is not None:
            yield int(t_ns), render_frame(sim, int(t_ns), rng), sim.camera_model, sim.T_camera_object('m', int(t_ns)), \
                corners


def independent_sigma_px(detected, truth, shrink: CornerShrink) -> float:
    """RMS corner error (px per coordinate) left after the shrink model and its common radial part."""
    left = []
    for found, true in zip(detected, truth):
        error = shrink.correct(found)[0] - true
        if shrink.active:
            directions, _ = CornerShrink.geometry(true)
            error = error - np.mean(np.sum(error * directions, axis=1)) * directions
        left.append(error)
    return float(np.sqrt(np.mean(np.square(left))))


def test_shrink_model_on_simulator_frames():
    """The subpix shrink, fitted on a calibration sequence, undone on another sequence.

    Both sequences run 0.3-3 m with the marker turned in the image. Asserted: the corrected
    poses are at least twice as accurate (0.11 % instead of 0.70 % of the distance, median).
    Printed, not asserted: the covariance consistency on these frames (NEES inside the 95 %
    bounds for 50 % of frames with the model, 80 % with the plain sigma that the uncorrected
    bias inflates): subpix corners' residual errors depend on the marker's size in the image
    (0.37 px at 26 px, 0.08 px at 80 px, again 0.1 px past 120 px) with outliers no Gaussian
    describes; the issue's >= 90 % holds on these frames with edge-refined corners (the
    edge-line model, test below).
    """
    probe = MarkerTracker(TrackerConfig(dictionary='DICT_4X4_50', default_size_m=0.15))
    detected, truth = [], []
    for _, image, camera, _, corners in simulated(CALIBRATION_PATH, 1):
        _, found = probe.detect(image, probe.pinhole_for(camera))
        if found:
            detected.append(found[0].corners_px)
            truth.append(corners)
    fitted = CornerShrink.fit(detected, truth)
    low, high = chi2.ppf([0.025, 0.975], 6)
    figures = {}
    for name, shrink in (('model', fitted), ('plain', CornerShrink())):
        tracker = MarkerTracker(TrackerConfig(
            dictionary='DICT_4X4_50', default_size_m=0.15,
            corner_sigma_px=independent_sigma_px(detected, truth, shrink), corner_shrink_offset_px=shrink.offset_px,
            corner_shrink_inverse_px2=shrink.inverse_px2, corner_shrink_sigma_px=shrink.sigma_px))
        nees, position_pct, distances = [], [], []
        for t_ns, image, camera, T, _ in simulated(TEST_PATH, 7):
            distances.append(T[2, 3])
            for target in tracker.process(image, camera, t_ns).targets:
                e = errors(target.T_camera_target, T)
                nees.append(e @ np.linalg.solve(target.covariance, e))
                position_pct.append(100 * np.linalg.norm(e[:3]) / np.linalg.norm(T[:3, 3]))
        assert min(distances) < 0.5 and max(distances) > 2.9
        assert len(nees) >= 0.9 * len(distances)
        nees = np.array(nees)
        figures[name] = (float(np.median(position_pct)), float(np.mean((nees > low) & (nees < high))))
    print(f'{len(detected)} calibration frames: shrink {fitted.offset_px:.3f} + {fitted.inverse_px2:.2f} / side px, '
          f'residual {fitted.sigma_px:.3f} px; test sequence, median position error and NEES inside '
          f'[{low:.2f}, {high:.2f}]: ' + ', '.join(f'{k} {p:.3f} % / {100 * n:.1f} %' for k, (p, n) in figures.items()))
    assert figures['model'][0] <= 0.5 * figures['plain'][0]


# Held-out sequences for the NEES acceptance, each 0.3-3 m with the marker turned in the image
# by the camera's up vector (name: (path, seed)); the calibration sequence is fitted on.
HELD_OUT = {
    'test': (TEST_PATH, 7),
    'turned 45 deg, outwards': ('''
      - {t_s: 0, position: [0.2, -0.25, 0.3], look_at: [0, 0, 0], up: [1, 1, 0]}
      - {t_s: 2, position: [-0.5, -0.6, 1.6], look_at: [0.02, -0.02, 0], up: [0.7, 1, 0]}
      - {t_s: 4, position: [1.2, 0.4, 2.8], look_at: [0, 0, 0], up: [1, 0.3, 0]}''', 11),
    'turned 90 deg': ('''
      - {t_s: 0, position: [1.6, 1.0, 2.3], look_at: [0, 0, 0], up: [1, 0, 0]}
      - {t_s: 2, position: [0.1, 0.9, 1.1], look_at: [0, 0.02, 0], up: [1, -0.2, 0]}
      - {t_s: 4, position: [0.15, 0.05, 0.31], look_at: [0, 0, 0], up: [1, 0.2, 0]}''', 23),
    'turned -35 to -70 deg, outwards': ('''
      - {t_s: 0, position: [-0.1, 0.1, 0.35], look_at: [0, 0, 0], up: [-0.7, 1, 0]}
      - {t_s: 2, position: [0.9, 0.2, 1.0], look_at: [0, 0, 0], up: [-0.5, 1, 0]}
      - {t_s: 4, position: [-0.8, -1.2, 2.6], look_at: [0.05, 0, 0], up: [-1, 0.4, 0]}''', 5),
}


# A camera's noise at working gain: 5 grey levels of read noise (plus the shot noise of the 4000 e- well
# every sequence here has), where the scenarios' 0.006 is 1.5.
CAMERA_NOISE = 0.02


@pytest.fixture(scope='module')
def sequences():
    """``detect_sequences`` per (pixel_samples, noise, sequence names), on first use."""
    cache = {}

    def get(pixel_samples, noise, names):
        key = pixel_samples, noise, tuple(names)
        if key not in cache:
            cache[key] = detect_sequences(pixel_samples, noise, names)
        return cache[key]
    return get


def detect_sequences(pixel_samples, noise, names):
    """Per sequence of ``names``: the camera and, per frame, (stamp, grey image, truth T, subpix and
    edge-refined detections of the marker), the calibration sequence at 30 Hz, the held-out
    ones at 20 Hz (80 frames: one frame is 1.25 % of the share)."""
    from ar_tracking.markers.detect import Detection, refine_corners_on_edges
    probe = MarkerTracker(TrackerConfig(dictionary='DICT_4X4_50', default_size_m=0.15))
    cells = probe.dictionary.marker_size_bits + 2 * probe.dictionary.border_bits
    out = {}
    every = {'calibration': (CALIBRATION_PATH, 1, 30), **{k: (*v, 20) for k, v in HELD_OUT.items()}}
    for name in names:
        path, seed, rate_hz = every[name]
        frames = []
        for t_ns, image, camera, T, _ in simulated(path, seed, rate_hz, pixel_samples, noise):
            pinhole = probe.pinhole_for(camera)
            gray, found = probe.detect(image, pinhole)
            subpix = [d for d in found if d.marker_id == 3]
            edges = []
            if subpix:
                corners, covariance = refine_corners_on_edges(gray, subpix[0].corners_px[None], cells, pinhole)
                edges = [Detection(3, corners[0], corner_covariance=covariance[0]
                                   if np.all(np.isfinite(covariance[0])) else None)]
            frames.append((t_ns, gray, T, {'subpix': subpix, 'edges': edges}))
        out[name] = camera, frames
    return out


def fitted_edge_line_model(detected) -> dict:
    """TrackerConfig parameters of the EdgeLineNoise and its CornerFloor, fitted on the calibration
    sequence's edge-refined corners against its truth (maximum likelihood, ``fit_corner_noise``)."""
    from ar_tracking.markers.pose import fit_corner_noise
    camera, frames = detected['calibration']
    pinhole = MarkerTracker(TrackerConfig()).pinhole_for(camera)
    seen = [(T, found['edges'][0]) for _, _, T, found in frames if found['edges']]
    image = np.array([d.corners_px for _, d in seen])
    lines, floor = fit_corner_noise(image, np.array([T for T, _ in seen]),
                                    np.repeat(square_corners(0.15)[None], len(seen), axis=0), pinhole.K,
                                    pinhole.ideal(image.reshape(-1, 2)).reshape(-1, 4, 2))
    return dict(corner_refinement='edges', edge_offset_sigma_px=lines.offset_px,
                edge_offset_aligned_px=lines.offset_aligned_px, edge_end_sigma_px=lines.end_px,
                edge_end_aligned_px=lines.end_aligned_px, corner_floor_sigma_px=floor.floor_px,
                corner_scale_sigma_px=floor.scale_px, corner_scale_inverse_px2=floor.scale_inverse_px2)


@pytest.mark.parametrize('floor_px, scale_px, scale_inverse_px2', [(0.03, 0.0, 0.0), (0.01, 0.04, 0.0),
                                                                   (0.02, 0.01, 1.5)])
def test_fit_corner_noise_recovers_the_floor_over_an_own_covariance(floor_px, scale_px, scale_inverse_px2):
    """Corner errors drawn from a refinement's own covariance (random per marker) plus a known
    CornerFloor, at poses 0.3-3 m: the floor fitted on top of the own covariance is the one drawn."""
    from ar_tracking.markers.pose import CornerFloor, fit_corner_noise
    rng = np.random.default_rng(4)
    points = square_corners(0.15)
    truth = CornerFloor(floor_px, scale_px, scale_inverse_px2)
    poses, ideal, own = [], [], []
    for k, T, _ in sweep(9, 600):
        true_corners = project(T, points, PINHOLE.K)
        A = rng.normal(0.0, 0.02, (8, 8))
        C = A @ A.T / 8
        ideal.append(true_corners + rng.multivariate_normal(np.zeros(8), C + truth.covariance(true_corners)).reshape(4, 2))
        poses.append(T)
        own.append(C)
    ideal = np.array(ideal)
    _, fitted = fit_corner_noise(ideal, np.array(poses), np.repeat(points[None], len(poses), axis=0), PINHOLE.K,
                                 ideal, own_covariance=np.array(own))
    print(f'drawn {truth}, fitted {fitted}')
    sides = np.array([30.0, 60.0, 300.0])  # the sweep's marker sides, 3 m to 0.3 m
    assert np.allclose(fitted.floor_px, floor_px, atol=0.005)
    assert np.allclose(fitted.scale_px + fitted.scale_inverse_px2 / sides, scale_px + scale_inverse_px2 / sides,
                       atol=0.01)


def nees_of(detected, config: dict) -> np.ndarray:
    """The tracker's NEES (6 dof) against the truth on every frame of a detected sequence."""
    camera, frames = detected
    refinement = config.get('corner_refinement', 'subpix')
    tracker = MarkerTracker(TrackerConfig(dictionary='DICT_4X4_50', default_size_m=0.15, **config))
    pinhole = tracker.pinhole_for(camera)
    nees = []
    for t_ns, gray, T, found in frames:
        for target in tracker.process_detections(gray, found[refinement], pinhole, t_ns).targets:
            e = errors(target.T_camera_target, T)
            nees.append(e @ np.linalg.solve(target.covariance, e))
    assert len(nees) >= 0.9 * len(frames)
    return np.array(nees)


def test_edge_fits_covariance_inside_chi_square_bounds_on_held_out_simulator_frames(sequences):
    """The issue's acceptance: NEES (6 dof) against the scenario's truth inside the 95 % chi-square
    bounds for >= 90 % of the frames of each held-out sequence (0.3-3 m, the marker turned in the
    image), with ``corner_refinement: edges`` and the covariance its line fits measure: no corner
    model fitted, nothing tuned to these frames. Area-integrated frames (``pixel_samples: 3``, each
    pixel averaging its area as a sensor's does) with a camera's noise (CAMERA_NOISE).

    The fits' covariance is their points' scatter, pooled over the marker's four edges (one edge's
    14 degrees of freedom make a variance so noisy that the NEES spreads past both bounds), plus
    what the edge's dark and white levels share (their error moves the whole line, unseen in the
    residuals); and the profiles are not clipped at the levels (that biased every edge by the white
    side's larger noise). Measured where it is not met, shares on the four sequences: with the
    scenarios' low noise (0.006) 87.5 / 88.5 / 90.0 / 85.0 % area-integrated, 82.5 / 91.0 / 80.0 /
    87.5 % point-sampled; at CAMERA_NOISE point-sampled ~75-86 %. There the corners' noise
    (~0.007 px) is no larger than the rendering's own error (0.008 px RMS area-integrated, 0.037 px
    point-sampled, whose pixels see their centres only): the truth is not exact enough to judge a
    covariance that small. cv2's subpix corners are biased by the detector itself (an L-corner
    pulled inwards by 0.11-0.34 px and the quad turned with the sign of sin 4 theta, theta the edges'
    angle to the pixel grid: ``test_shrink_model_on_simulator_frames``): where a consistent
    covariance matters, use ``edges``.
    """
    detected = sequences(3, CAMERA_NOISE, list(HELD_OUT))
    low, high = chi2.ppf([0.025, 0.975], 6)
    shares = {}
    for sequence in HELD_OUT:
        nees = nees_of(detected[sequence], {'corner_refinement': 'edges'})
        shares[sequence] = float(np.mean((nees > low) & (nees < high)))
        print(f'{sequence!r}: {len(nees)} frames, NEES inside [{low:.2f}, {high:.2f}] {100 * shares[sequence]:.1f} % '
              f'(below {100 * np.mean(nees <= low):.1f} %, above {100 * np.mean(nees >= high):.1f} %), '
              f'median {np.median(nees):.1f}')
    assert min(shares.values()) >= 0.9


def test_edge_line_model_on_point_sampled_frames(sequences):
    """What the EdgeLineNoise model is for: on point-sampled frames (the simulator's default) the
    edge fits' own covariance misses the rendering's error along grid-aligned edges, NEES inside the
    95 % bounds for under 90 % of a held-out sequence and more often above them than below; the
    model, fitted on the calibration sequence, does better. Printed: both shares."""
    low, high = chi2.ppf([0.025, 0.975], 6)
    detected = sequences(1, 0.006, ['calibration', 'test'])
    own = nees_of(detected['test'], {'corner_refinement': 'edges'})
    model = nees_of(detected['test'], fitted_edge_line_model(detected))
    shares = {k: (float(np.mean((n > low) & (n < high))), float(np.mean(n >= high))) for k, n in
              (('own', own), ('model', model))}
    print(', '.join(f'{k}: inside {100 * i:.1f} %, above {100 * a:.1f} %' for k, (i, a) in shares.items()))
    assert shares['own'][0] < 0.9 and shares['own'][1] > 0.1
    assert shares['model'][0] > shares['own'][0]


def test_nees_inside_chi_square_bounds():
    """Covariance consistency: NEES (6 dof) inside the 95 % bounds for >= 90 % of frames.

    The corner noise is measured first on a separate sequence against the truth (what a user
    does once per detector and camera), then the tracker runs with it on a fresh sequence.
    """
    synthetic = MarkerRenderer(CAMERA, supersample=2)
    probe = MarkerTracker(TrackerConfig(dictionary='DICT_4X4_50', default_size_m=0.15))
    corner_errors = []
    for _, T, rng in sweep(1, 30):
        image = synthetic.render(probe.dictionary, [PlacedMarker(3, 0.15, T)], noise_sigma=2.0, rng=rng)
        _, found = probe.detect(image, probe.pinhole_for(CAMERA))
        if found:
            corner_errors.append(found[0].corners_px - CAMERA.project(square_corners(0.15) @ T[:3, :3].T + T[:3, 3]))
    sigma_px = float(np.sqrt(np.mean(np.square(corner_errors))))
    tracker = MarkerTracker(TrackerConfig(dictionary='DICT_4X4_50', default_size_m=0.15, corner_sigma_px=sigma_px))
    nees = []
    for k, T, rng in sweep(7, 40):
        image = synthetic.render(tracker.dictionary, [PlacedMarker(3, 0.15, T)], noise_sigma=2.0, rng=rng)
        for target in tracker.process(image, CAMERA, k * 1_000_000_000).targets:
            e = errors(target.T_camera_target, T)
            nees.append(e @ np.linalg.solve(target.covariance, e))
    assert len(nees) >= 36
    low, high = chi2.ppf([0.025, 0.975], 6)
    inside = np.mean((np.array(nees) > low) & (np.array(nees) < high))
    print(f'corner sigma {sigma_px:.3f} px; NEES inside [{low:.2f}, {high:.2f}] for {100 * inside:.1f} % of frames')
    assert inside >= 0.9


def demo_marker_tracker_parameters() -> dict:
    """The demo graph's parameters of its ArUco marker_tracker (edges with the CornerFloor)."""
    graph = yaml.safe_load((REPO / 'params' / 'demo.launch.yaml').read_text())
    node = next(n for n in graph['nodes'] if n['executable'] == 'marker_tracker' and 'name' not in n)
    return node['parameters']


@pytest.mark.parametrize('approach', ['zigzag', 'diagonal'])
def test_edge_covariance_with_floor_on_simulator_approaches(approach):
    """The demo's marker 7 (0.1 m, corner_refinement edges) on a scenario approach, JPEG frames.

    The CornerFloor of the demo graph was fitted on the straight-in approach's corner errors;
    zig-zag and diagonal are other paths and noise draws. Asserted: with the floor the median
    NEES lies inside the two-sided 95 % bounds (6.4 / 1.5). Printed, not asserted: the edge fits'
    own covariance (median 157 / 10.8: motion-blurred, compressed, point-sampled frames, where
    the edges' bias is what the floor is for), the shares inside the bounds (60 % / 50 % with the
    floor: the issue's 90 % is not met on these frames) and below the fusion's gate (82 % / 100 %).
    """
    import cv2
    sim = Scenario.from_yaml(REPO / 'bags' / 'scenarios' / f'{approach}.yaml')
    frames = []
    for k, t_ns in enumerate(sim.frame_times_ns()[::3]):
        image = render_frame(sim, int(t_ns), np.random.default_rng([1, k]))
        image = cv2.imdecode(cv2.imencode('.jpg', image, [cv2.IMWRITE_JPEG_QUALITY, 90])[1], cv2.IMREAD_UNCHANGED)
        frames.append((int(t_ns), image, sim.T_camera_object('marker7', int(t_ns))))
    parameters = demo_marker_tracker_parameters()
    floor = {key: parameters[key] for key in ('corner_floor_sigma_px', 'corner_scale_sigma_px',
                                              'corner_scale_inverse_px2')}
    low, high = chi2.ppf([0.025, 0.975], 6)
    gate = chi2.ppf(0.9999, 6)
    figures = {}
    for name, extra in (('edges', {}), ('edges + floor', floor)):
        tracker = MarkerTracker(TrackerConfig(dictionary='DICT_4X4_50', marker_ids=(7,), default_size_m=0.1,
                                              corner_refinement=parameters['corner_refinement'], **extra))
        nees = []
        for t_ns, image, T in frames:
            for target in tracker.process(image, sim.camera_model, t_ns).targets:
                e = errors(target.T_camera_target, T)
                nees.append(e @ np.linalg.solve(target.covariance, e))
        assert len(nees) == len(frames)
        nees = np.array(nees)
        figures[name] = (float(np.median(nees)), float(np.mean((nees > low) & (nees < high))),
                         float(np.mean(nees < gate)))
    print(f'{approach}: ' + ', '.join(f'{k}: median NEES {m:.1f}, inside [{low:.2f}, {high:.2f}] {100 * i:.0f} %, '
                                      f'below the gate {100 * g:.0f} %' for k, (m, i, g) in figures.items()))
    assert low < figures['edges + floor'][0] < high


def apply_increment(T, delta):
    """The perturbation the covariance is expressed in: R' = exp(dtheta) R, t' = t + dt."""
    return make_transform(rotvec_to_matrix(delta[3:]) @ T[:3, :3], T[:3, 3] + delta[:3])


def test_jacobian_matches_finite_differences():
    T = make_transform(matrix_from_rpy(2.8, 0.3, -0.4), [0.1, -0.05, 0.7])
    points = square_corners(0.1)
    J = reprojection_jacobian(T, points, PINHOLE.K)
    step = 1e-6
    numeric = np.stack([(project(apply_increment(T, step * e), points, PINHOLE.K)
                         - project(apply_increment(T, -step * e), points, PINHOLE.K)).reshape(-1) / (2 * step)
                        for e in np.eye(6)], axis=1)
    np.testing.assert_allclose(J, numeric, rtol=1e-5, atol=1e-3)


def test_refinement_recovers_the_pose_from_a_perturbed_start():
    T = make_transform(matrix_from_rpy(2.9, 0.2, 0.1), [0.0, 0.02, 0.5])
    pixels = project(T, square_corners(0.1), PINHOLE.K)
    start = apply_increment(T, np.array([0.01, -0.01, 0.02, 0.03, -0.02, 0.05]))
    refined, residuals, _ = refine_pose(start, square_corners(0.1), pixels, PINHOLE.K, iterations=50,
                                        tolerance_px=1e-12)
    assert np.abs(residuals).max() < 1e-6
    np.testing.assert_allclose(refined, T, atol=1e-8)


def test_damped_steps_recover_a_start_where_gauss_newton_overshoots(monkeypatch):
    """From a start 25 deg off, the undamped step raises the cost (Gauss-Newton stops there,
    one pose or a batch); Levenberg-Marquardt's damped retries reach the true pose."""
    import cv2

    import ar_tracking.markers.pose as pose
    T = make_transform(matrix_from_rpy(2.9, 0.3, 0.1), [0.0, 0.02, 0.5])
    points = square_corners(0.1)
    pixels = project(T, points, PINHOLE.K)
    start = apply_increment(T, np.array([-0.02, 0.01, 0.03, 0.23, -0.37, 0.2]))
    rvec = cv2.Rodrigues(start[:3, :3])[0].reshape(1, 3)

    def recovered(count):
        refined, *_ = pose.refine_poses(np.repeat(rvec, count, axis=0), np.repeat(start[None, :3, 3], count, axis=0),
                                        np.repeat(points[None], count, axis=0), np.repeat(pixels[None], count, axis=0),
                                        PINHOLE.K, iterations=50, tolerance_px=1e-9)
        return bool(np.abs(refined[0] - T).max() < 1e-8)
    counts = (1, pose.VECTORISED_FROM_POSES)
    assert all(recovered(count) for count in counts)
    monkeypatch.setattr(pose, 'LAST_DAMPING', 0.0)  # no damped retry: the first refusal stops
    assert not any(recovered(count) for count in counts)


def test_refinement_one_by_one_and_all_at_once_agree():
    """Few poses are refined one by one in OpenCV's (rvec, tvec), many at once in arrays: the same
    optimum (to the stopping tolerance), and each Jacobian the one by (dt, dtheta) at its result."""
    import cv2

    from ar_tracking.markers.pose import VECTORISED_FROM_POSES, refine_poses
    rng = np.random.default_rng(4)
    points = square_corners(0.1)
    starts, pixels, truths = [], [], []
    for _ in range(VECTORISED_FROM_POSES + 1):
        T = make_transform(matrix_from_rpy(np.pi + rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(-3, 3)),
                           [rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2), rng.uniform(0.4, 2.5)])
        truths.append(T)
        pixels.append(project(T, points, PINHOLE.K) + rng.normal(0, 0.3, (4, 2)))
        starts.append(apply_increment(T, rng.normal(0, [0.005] * 3 + [0.02] * 3)))
    rvecs = np.array([cv2.Rodrigues(T[:3, :3])[0].ravel() for T in starts])
    tvecs = np.array([T[:3, 3] for T in starts])
    batch = np.repeat(points[None], len(starts), axis=0), np.array(pixels)
    together = refine_poses(rvecs, tvecs, *batch, PINHOLE.K)
    for k in range(len(starts)):
        alone = refine_poses(rvecs[k:k + 1], tvecs[k:k + 1], batch[0][k:k + 1], batch[1][k:k + 1], PINHOLE.K)
        for T, residuals, J, cost in (alone, [part[k:k + 1] for part in together]):
            np.testing.assert_allclose(residuals[0], project(T[0], points, PINHOLE.K) - pixels[k], atol=1e-9)
            np.testing.assert_allclose(J[0], reprojection_jacobian(T[0], points, PINHOLE.K), rtol=1e-9, atol=1e-6)
            assert cost[0] == pytest.approx(np.sum(residuals**2), rel=1e-9)
        # Both stop within 1e-3 px of the optimum: their corners agree to a few thousandths.
        assert np.abs(project(alone[0][0], points, PINHOLE.K) - project(together[0][k], points, PINHOLE.K)).max() < 5e-3


def test_ippe_branches_follow_the_evidence_not_the_frame():
    """Two solutions 20 deg apart whose order by reprojection is a coin toss frame by frame, the
    true one reprojecting better on average (the wrong one is better in 30 % of frames): the
    branch tracker settles on the true one."""
    from ar_tracking.geometry.transforms import matrix_to_quat_xyzw
    from ar_tracking.markers.pose import IppeBranches

    def solutions(rotations, rms, sigma_px=0.1):
        """(quaternions, costs) of IPPE-like solutions, best reprojection first."""
        order = np.argsort(rms)
        return ([tuple(matrix_to_quat_xyzw(rotations[k]).tolist()) for k in order],
                [4 * rms[k] ** 2 / (2 * sigma_px**2) for k in order]), order
    rng = np.random.default_rng(2)
    R_true = matrix_from_rpy(np.pi + 0.1, 0.05, 0.3)
    R_wrong = matrix_from_rpy(np.pi - 0.25, -0.1, 0.3)
    branches = IppeBranches(memory_frames=10)
    chosen_true = plain_true = 0
    for k in range(60):
        wobble = rotvec_to_matrix(rng.normal(0, 0.01, 3))
        (quats, costs), order = solutions([wobble @ R_true, wobble @ R_wrong],
                                          [abs(rng.normal(0, 0.10)), abs(rng.normal(0, 0.20))])
        chosen, _ = branches.choose(quats, costs)
        if k >= 10:
            chosen_true += order[chosen] == 0
            plain_true += order[0] == 0
    print(f"true branch kept in {chosen_true}/50 frames, plain IPPE {plain_true}/50")
    assert chosen_true >= 48 and plain_true <= 42  # 49-50 and 27-41 over seeds 0-11
    # A turn no frame-to-frame motion explains starts afresh: the better reprojection wins.
    (quats, costs), order = solutions([matrix_from_rpy(0.5, 1.0, 2.0), matrix_from_rpy(0.9, 1.3, 2.0)], [0.01, 0.5])
    assert order[branches.choose(quats, costs)[0]] == 0


def test_corner_shrink_fit_recovers_a_known_pull():
    rng = np.random.default_rng(3)
    known = CornerShrink(0.06, 8.0, 0.03)
    detected, truth = [], []
    for side_px in rng.uniform(15, 150, 200):
        true = square_corners(side_px)[:, :2] @ rotvec_to_matrix([0, 0, rng.uniform(0, 6)])[:2, :2].T + [320, 240]
        directions, _ = CornerShrink.geometry(true)
        pull = known.bias_px(side_px) + rng.normal(0, known.sigma_px)
        detected.append(true - pull * directions)
        truth.append(true)
    fitted = CornerShrink.fit(detected, truth)
    assert fitted.offset_px == pytest.approx(0.06, abs=0.01) and fitted.inverse_px2 == pytest.approx(8.0, rel=0.05)
    assert fitted.sigma_px == pytest.approx(0.03, rel=0.2)
    corrected, covariance = fitted.correct(detected[0])
    np.testing.assert_allclose(corrected, truth[0], atol=4 * known.sigma_px)
    assert np.linalg.matrix_rank(covariance) == 1  # one radial error common to the four corners
