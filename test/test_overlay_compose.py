"""What compose() draws, checked against the projection of the poses it was given."""
import numpy as np
import pytest

from ar_tracking.camera import CameraModel
from ar_tracking.geometry import make_transform, matrix_from_rpy
from ar_tracking.overlay.compose import OverlayFrame, compose, marker_corners_camera
from ar_tracking.overlay.draw import AMBER, GREEN
from ar_tracking.targets import TrackedTarget

CAMERA = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 320.0, 240.0, D=[-0.1, 0.01, 0, 0, 0])
T = make_transform(matrix_from_rpy(0.2, -0.1, 0.3), [0.05, 0.02, 0.9])


def _near_outline(image, colour, target):
    """Of the pixels of ``colour`` (exact) in a 4 px band around the projected outline, the share
    within 1.5 px of it, and their count. The band leaves out the label and axes inside the square;
    the dot on the first corner is left out too."""
    ys, xs = np.nonzero(np.all(image == colour, axis=2))
    p = np.column_stack([xs, ys]).astype(float)
    corners = CAMERA.project(marker_corners_camera(target.T_camera_target, target.size_m))
    best = np.full(len(p), np.inf)
    for a, b in zip(corners, np.roll(corners, -1, axis=0)):
        d = b - a
        s = np.clip(((p - a) @ d) / (d @ d), 0, 1)
        best = np.minimum(best, np.linalg.norm(p - (a + s[:, None] * d), axis=1))
    band = (best <= 4.0) & (np.linalg.norm(p - corners[0], axis=1) > 6.0)
    return float(np.mean(best[band] <= 1.5)), int(band.sum())


@pytest.mark.parametrize('kind,colour', [('tracked', GREEN), ('predicted', AMBER)])
def test_outline_is_drawn_where_the_pose_projects(kind, colour):
    target = TrackedTarget('', 0, T, size_m=0.1, source='fused pose')   # no name: no label text in the box
    frame = OverlayFrame(image=np.zeros((480, 640, 3), np.uint8), camera=CAMERA,
                         **{'targets' if kind == 'tracked' else 'predicted': [target]})
    image = compose(frame)
    share, count = _near_outline(image, np.array(colour, np.uint8), target)
    assert count > 100 and share > 0.97


def test_predicted_outline_is_dashed_and_tracked_is_not():
    target = TrackedTarget('m', 0, T, size_m=0.1)
    solid = compose(OverlayFrame(image=np.zeros((480, 640, 3), np.uint8), camera=CAMERA, targets=[target]))
    dashed = compose(OverlayFrame(image=np.zeros((480, 640, 3), np.uint8), camera=CAMERA, predicted=[target]))
    _, n_solid = _near_outline(solid, np.array(GREEN, np.uint8), target)
    _, n_dashed = _near_outline(dashed, np.array(AMBER, np.uint8), target)
    assert 0.3 * n_solid < n_dashed < 0.8 * n_solid


def test_without_camera_info_the_frame_says_so():
    image = compose(OverlayFrame(image=np.full((480, 640, 3), 90, np.uint8), camera=None,
                                 targets=[TrackedTarget('m', 0, T, size_m=0.1)]))
    assert (image[:40, :300] != 90).any()           # the alert line at the top
