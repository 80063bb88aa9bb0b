"""Detection backends: the real AprilTag photos, and one corner convention for both backends."""
import re

import numpy as np
import pytest

from ar_tracking.camera.model import CameraModel
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy
from ar_tracking.markers import MarkerConfigError
from ar_tracking.markers.detect import apriltag_to_opencv_corners, make_backend, opencv_to_apriltag_corners
from ar_tracking.markers.dictionaries import get_dictionary
from ar_tracking.markers.pose import square_corners
from ar_tracking.render.markers import MarkerRenderer, PlacedMarker

MATCH_PX = 3.0


def reference_tags(txt_path):
    """AprilTag 3's corners (its convention), mapped to OpenCV's with the documented mapping."""
    tags = []
    for line in txt_path.read_text().splitlines():
        if line.strip():
            values = [float(v) for v in re.findall(r'-?\d+(?:\.\d+)?', line)]
            tags.append((int(values[0]), apriltag_to_opencv_corners(np.reshape(values[1:], (4, 2)))))
    return tags


def score(backend, folder):
    import cv2
    found, errors, total = 0, [], 0
    for image_path in sorted(folder.glob('*.jpg')):
        gray = cv2.imread(str(image_path), cv2.IMREAD_GRAYSCALE)
        detections = backend.detect(gray)
        for tag_id, reference in reference_tags(image_path.with_suffix('.txt')):
            total += 1
            candidates = [d for d in detections if d.marker_id == tag_id]
            if not candidates:
                continue
            best = min(candidates, key=lambda d: np.max(np.linalg.norm(d.corners_px - reference, axis=1)))
            distances = np.linalg.norm(best.corners_px - reference, axis=1)
            if distances.max() < MATCH_PX:
                found += 1
                errors.append(distances.mean())
    return found, total, float(np.mean(errors))


@pytest.mark.shared_data
def test_real_apriltag_photos(shared_data):
    folder = shared_data / 'apriltag'
    dictionary = get_dictionary('DICT_APRILTAG_36h11')
    # The reference was made with refine_edges off and no decimation: the same settings here.
    found, total, error_px = score(make_backend(dictionary, 'apriltag', refine_edges=False), folder)
    cv_found, _, cv_error_px = score(make_backend(dictionary, 'aruco'), folder)
    print(f'apriltag {found}/{total} at {error_px:.4f} px; aruco {cv_found}/{total} at {cv_error_px:.3f} px')
    assert total == 47
    assert found >= 46 and error_px <= 0.1
    # The README's figure for cv2.aruco (36/47 at ~1 px): fewer found and coarser, as documented.
    assert 30 <= cv_found < found and 0.3 < cv_error_px < 1.5


def test_apriltag_mapping_round_trip():
    corners = np.array([[10.0, 5.0], [2.0, 5.0], [2.0, 13.0], [10.0, 13.0]])
    mapped = apriltag_to_opencv_corners(corners)
    np.testing.assert_allclose(mapped[0], [1.5, 4.5])  # AprilTag's c1, shifted by half a pixel
    np.testing.assert_allclose(opencv_to_apriltag_corners(mapped), corners)


@pytest.mark.parametrize('backend', ['aruco', 'apriltag'])
def test_both_backends_give_opencv_corners(backend):
    """A rendered tag with exact corners: both backends agree with the truth in order and position."""
    camera = CameraModel.from_intrinsics(640, 480, 500.0, 500.0, 319.5, 239.5)
    T = make_transform(matrix_from_rpy(np.pi + 0.25, -0.2, 0.4), [0.03, -0.02, 0.6])
    dictionary = get_dictionary('DICT_APRILTAG_36h11')
    # cv2's subpix corner here is off by 0.29-0.30 px on the box-filtered image (either renderer,
    # supersample 4 and finer): its own bias, 0.01 px under the bound, which coarser sampling eats.
    image = MarkerRenderer(camera, supersample=6).render(dictionary, [PlacedMarker(7, 0.12, T)])
    truth = camera.project(square_corners(0.12) @ T[:3, :3].T + T[:3, 3])
    (detection,) = make_backend(dictionary, backend).detect(image)
    assert detection.marker_id == 7
    assert np.max(np.linalg.norm(detection.corners_px - truth, axis=1)) < 0.3


def test_apriltag_backend_refuses_aruco_dictionaries():
    with pytest.raises(MarkerConfigError, match='aruco backend'):
        make_backend(get_dictionary('DICT_4X4_50'), 'apriltag')
    with pytest.raises(MarkerConfigError, match='backend'):
        make_backend(get_dictionary('DICT_4X4_50'), 'zbar')


@pytest.mark.parametrize('backend', ['apriltag', 'aruco'])
@pytest.mark.parametrize('shape', [(1, 1), (2, 2), (1, 640), (640, 2), (7, 7)])
def test_an_image_too_small_for_any_marker_finds_none(backend, shape):
    """pupil_apriltags segfaulted on images under 3 px a side."""
    dictionary = get_dictionary('DICT_APRILTAG_36h11')
    assert make_backend(dictionary, backend).detect(np.full(shape, 128, np.uint8)) == []


@pytest.mark.parametrize('distance_m', [0.4, 1.0, 2.0])  # a 6 cm marker 79, 31 and 15 px wide
def test_edge_refinement_removes_the_subpix_bias(distance_m):
    """cornerSubPix pulls the L-corners of a marker inwards; fitting the edges does not.

    Frames from the simulator (lens distortion, sensor noise), truth from the scenario."""
    from pathlib import Path

    from ar_tracking.markers.pose import IdealPinhole
    from ar_tracking.sim import Scenario, render_frame
    sim = Scenario.from_text(f'''
name: corner_probe
duration_s: 1
camera:
  info: bags/cameras/sim_640x480.yaml
  rate_hz: 2
  noise: {{gaussian_sigma: 0.006}}
  pose: {{position: [0.02, 0.01, {distance_m}], look_at: [0, 0, 0], up: [0, 1, 0]}}
objects:
  - {{name: m, type: marker, dictionary: DICT_4X4_50, id: 7, size_m: 0.06,
     pose: {{position: [0, 0, 0], rpy_deg: [20, 15, 5]}}}}
''', base_dir=Path(__file__).resolve().parents[1])
    gray = render_frame(sim, 0, np.random.default_rng(1))[..., 0]
    truth = sim.marker_corners_px(0)[('m', 7)]
    dictionary = get_dictionary('DICT_4X4_50')
    geometry = IdealPinhole(sim.camera_model)
    (subpix,) = make_backend(dictionary, 'aruco', corner_refinement='subpix').detect(gray)
    (edges,) = make_backend(dictionary, 'aruco', corner_refinement='edges').detect(gray, geometry)
    subpix_px = np.linalg.norm(subpix.corners_px - truth, axis=1).mean()
    edges_px = np.linalg.norm(edges.corners_px - truth, axis=1).mean()
    print(f'{distance_m} m: corner error subpix {subpix_px:.3f} px, edges {edges_px:.3f} px')
    assert edges_px <= 0.08 and edges_px < subpix_px / 3
    assert edges.corner_covariance.shape == (8, 8) and np.all(np.linalg.eigvalsh(edges.corner_covariance) > 0)
