"""Optical-flow corner carry: bounded, flagged, and close to the truth."""
import numpy as np

from ar_tracking.camera.model import CameraModel
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy
from ar_tracking.markers.dictionaries import get_dictionary
from ar_tracking.markers.flow import CornerCarrier
from ar_tracking.markers.pose import square_corners
from ar_tracking.render.markers import MarkerRenderer, PlacedMarker
from ar_tracking.markers.tracker import MarkerTracker, TrackerConfig

CAMERA = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)


def test_lost_marker_is_carried_for_max_frames_then_dropped():
    dictionary = get_dictionary('DICT_4X4_50')
    synthetic = MarkerRenderer(CAMERA, supersample=2)
    tracker = MarkerTracker(TrackerConfig(dictionary='DICT_4X4_50', flow_max_frames=2))
    rng = np.random.default_rng(0)
    poses = [make_transform(matrix_from_rpy(np.pi + 0.2, 0.1, 0.02 * k), [0.004 * k, 0.0, 0.7]) for k in range(5)]
    images = [synthetic.render(dictionary, [PlacedMarker(4, 0.1, T)], noise_sigma=1.0, rng=rng) for T in poses]
    sources = []
    for k, (T, image) in enumerate(zip(poses, images)):
        gray, detections = tracker.detect(image)
        if k > 0:
            detections = []  # decoding fails from frame 1 on (as under a finger or motion blur)
        pinhole = tracker.pinhole_for(CAMERA)
        result = tracker.process_detections(gray, detections, pinhole, k * 33_000_000)
        sources.append([(d.source, d.carried_frames) for d in result.detections])
        if result.targets:
            truth = CAMERA.project(square_corners(0.1) @ T[:3, :3].T + T[:3, 3])
            assert np.max(np.linalg.norm(result.detections[0].corners_px - truth, axis=1)) < 0.5
            assert result.targets[0].extra['carried_ids'] == ([4] if k else [])
    assert sources == [[('detected', 0)], [('flow', 1)], [('flow', 2)], [], []]


def test_carrier_off_carries_nothing():
    carrier = CornerCarrier(max_frames=0)
    gray = np.zeros((48, 64), np.uint8)
    assert carrier.carry(gray, []) == [] and carrier.carry(gray, []) == []
