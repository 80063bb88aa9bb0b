"""Printed targets land where the camera model projects them."""
from pathlib import Path

import cv2
import numpy as np
import pytest

from ar_tracking.sim import Scenario, ScenarioError, render_frame

REPO = Path(__file__).resolve().parents[1]

SCENE = """
name: markers
duration_s: 4
camera:
  info: {camera}
  rate_hz: 2
  trajectory:
    waypoints:
      - {{t_s: 0, position: [0.25, -0.15, 0.9], look_at: [0, 0, 0], up: [0, 1, 0]}}
      - {{t_s: 2, position: [-0.2, 0.2, 0.75], look_at: [0.05, 0, 0], up: [0, 1, 0]}}
      - {{t_s: 4, position: [0.05, 0.3, 1.0], look_at: [0, 0.05, 0], up: [0.3, 1, 0]}}
objects:
  - {{name: single, type: marker, dictionary: {dictionary}, id: 3, size_m: 0.14, pose: {{position: [-0.12, 0.0, 0.0]}}}}
  - name: map
    type: marker_map
    dictionary: {dictionary}
    pose: {{position: [0.14, 0.0, 0.0], rpy_deg: [0, 0, 10]}}
    grid: {{cols: 2, rows: 2, size_m: 0.085, gap_m: 0.025, first_id: 10}}
"""


def detector(dictionary):
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 5
    params.cornerRefinementMinAccuracy = 0.001
    params.cornerRefinementMaxIterations = 100
    return cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary)), params)


@pytest.mark.parametrize('camera', ['sim_640x480.yaml', 'sim_720x576.yaml'])
@pytest.mark.parametrize('dictionary', ['DICT_4X4_50', 'DICT_APRILTAG_36h11'])
def test_detected_marker_corners_match_projected_truth(camera, dictionary):
    s = Scenario.from_text(SCENE.format(camera=REPO / 'bags/cameras' / camera, dictionary=dictionary), source='m.yaml')
    errors = []
    for t_ns in s.frame_times_ns():
        image = render_frame(s, int(t_ns), None)
        truth = s.marker_corners_px(int(t_ns))
        corners, ids, _ = detector(dictionary).detectMarkers(image)
        found = {int(i): c.reshape(4, 2) for c, i in zip(corners, ids.ravel())} if ids is not None else {}
        for (name, mid), uv in truth.items():
            assert mid in found, f'marker {mid} of {name} not detected at t={t_ns / 1e9} s'
            errors.append(found[mid] - uv)
    errors = np.concatenate(errors)
    assert len(errors) == 8 * 5 * 4
    rms = np.sqrt(np.mean(np.sum(errors ** 2, axis=1)))
    print(f"corner RMS {rms:.3f} px")
    assert rms <= 0.3, rms


def test_fronto_parallel_edge_crosses_half_grey_at_the_projected_edge():
    s = Scenario.from_text(f"""
name: edge
duration_s: 1
camera:
  info: {REPO / 'bags/cameras/sim_640x480_pinhole.yaml'}
  pose: {{position: [0.0123, 0.0, 1.0], look_at: [0.0123, 0.0, 0.0], up: [0, 1, 0]}}
  lighting: {{ambient: 1.0, diffuse: 0.0, background: 1.0}}
objects:
  - {{name: m, type: marker, dictionary: DICT_4X4_50, id: 0, size_m: 0.2}}
""", source='edge.yaml')
    image = cv2.cvtColor(render_frame(s, 0, None), cv2.COLOR_BGR2GRAY).astype(float) / 255
    left_edge_u = s.marker_corners_px(0)[('m', 0)][0, 0]
    row = image[240, int(left_edge_u) - 3:int(left_edge_u) + 4]
    # The white margin -> black border step: where the profile crosses 0.5.
    k = np.nonzero((row[:-1] >= 0.5) & (row[1:] < 0.5))[0][0]
    crossing = int(left_edge_u) - 3 + k + (row[k] - 0.5) / (row[k] - row[k + 1])
    assert crossing == pytest.approx(left_edge_u, abs=0.05)


def test_chessboard_corners_found_where_projected():
    """X-corners are what corner refinement measures without bias: the tightest check of the renderer."""
    s = Scenario.from_yaml(REPO / 'bags/scenarios/calib_chessboard.yaml')
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-4)
    errors = []
    for t_ns in s.frame_times_ns()[::6]:
        gray = cv2.cvtColor(render_frame(s, int(t_ns), None), cv2.COLOR_BGR2GRAY)
        ok, corners = cv2.findChessboardCorners(gray, (9, 6))
        assert ok
        found = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), criteria).reshape(-1, 2)
        truth = s.marker_corners_px(int(t_ns), in_view_only=False)[('board', 'corners')]
        # OpenCV may start from either end of a symmetric board.
        errors.append(min(found - truth, found[::-1] - truth, key=lambda e: np.abs(e).max()))
    errors = np.concatenate(errors)
    assert len(errors) == 5 * 54
    assert np.sqrt(np.mean(np.sum(errors ** 2, axis=1))) < 0.1


@pytest.mark.parametrize('dictionary', ['DICT_4X4_51', 'NOT_A_DICT'])
def test_unknown_dictionary_names_the_key(dictionary):
    with pytest.raises(ScenarioError, match=r'objects\[0\]\.dictionary.*unknown marker dictionary'):
        Scenario.from_text(SCENE.format(camera=REPO / 'bags/cameras/sim_640x480.yaml', dictionary=dictionary),
                           source='m.yaml')


def test_charuco_corners_found_where_projected():
    s = Scenario.from_yaml(REPO / 'bags/scenarios/calib_charuco.yaml')
    board = s.object('board').board
    detector = cv2.aruco.CharucoDetector(board)
    errors = []
    for t_ns in s.frame_times_ns()[::6]:
        gray = cv2.cvtColor(render_frame(s, int(t_ns), None), cv2.COLOR_BGR2GRAY)
        corners, ids, _, _ = detector.detectBoard(gray)
        assert ids is not None and len(ids) >= 12
        truth = s.marker_corners_px(int(t_ns), in_view_only=False)[('board', 'corners')]
        errors.append(corners.reshape(-1, 2) - truth[ids.ravel()])
    errors = np.concatenate(errors)
    # A wrong board frame or id order would be off by whole squares.
    assert np.sqrt(np.mean(np.sum(errors ** 2, axis=1))) < 0.3
