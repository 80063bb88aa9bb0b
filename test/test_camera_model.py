"""CameraModel's unit-plane helpers (line-of-sight directions), IFoV, and what validate() refuses."""
import re

import numpy as np
import pytest

from ar_tracking.camera.model import CameraModel


@pytest.mark.parametrize('model', [
    CameraModel.from_intrinsics(640, 480, 500.0, 510.0, 320.0, 240.0, D=(-0.2, 0.05, 0.001, -0.002, 0.0)),
    CameraModel(width=640, height=480, K=[[300, 0, 320], [0, 300, 240], [0, 0, 1]], D=[0.1, -0.02, 0.003, 0.0],
                distortion_model='equidistant'),
])
def test_unit_plane_round_trip(model):
    xy = np.random.default_rng(0).uniform(-0.4, 0.4, (50, 2))
    pixels = model.unit_plane_to_pixels(xy)
    np.testing.assert_allclose(pixels, model.project(np.column_stack([xy, np.ones(50)])))
    np.testing.assert_allclose(model.pixels_to_unit_plane(pixels), xy, atol=1e-6)


def test_pinhole_unit_plane_is_k_inverse():
    model = CameraModel.from_intrinsics(640, 480, 500.0, 400.0, 300.0, 200.0)
    np.testing.assert_allclose(model.pixels_to_unit_plane([[800.0, 600.0]]), [[1.0, 1.0]])
    assert model.ifov_rad == pytest.approx(1 / 400.0)


def test_project_ideal_is_the_projection_with_its_distortion_undone():
    points = np.array([[0.1, -0.05, 1.0], [-0.3, 0.2, 2.0], [0.0, 0.0, 0.5]])
    plain = CameraModel.from_intrinsics(640, 480, 600.0, 610.0, 320.5, 240.5)
    assert np.allclose(plain.project_ideal(points), plain.project(points), atol=1e-9)
    distorted = CameraModel.from_intrinsics(640, 480, 600.0, 610.0, 320.5, 240.5, D=(-0.2, 0.05, 0.001, -0.001, 0))
    assert np.allclose(distorted.project_ideal(points), distorted.undistort_pixels(distorted.project(points)),
                       atol=1e-3)
    assert not np.allclose(distorted.project_ideal(points), distorted.project(points), atol=0.5)


def _camera(**fields):
    model = dict(width=640, height=480, K=[[500, 0, 320], [0, 500, 240], [0, 0, 1]], D=[0.0] * 5)
    model.update(fields)
    return CameraModel(**{k: np.asarray(v, float) if k in ('K', 'D') else v for k, v in model.items()})


@pytest.mark.parametrize('fields, message', [
    ({'D': [0.1, 0.0]}, 'plumb_bob needs 5 coefficients, got 2'),
    ({'D': [0.0] * 6}, 'plumb_bob needs 5 coefficients, got 6'),
    ({'D': [0.0] * 9, 'distortion_model': 'rational_polynomial'}, 'rational_polynomial needs 8 or 12 or 14'),
    ({'distortion_model': 'equidistant'}, 'equidistant needs 4 coefficients, got 5'),
    ({'distortion_model': 'fisheye'}, "distortion model 'fisheye' is not one of"),
    ({'K': [[0, 0, 320], [0, 0, 240], [0, 0, 1]]}, 'focal length fx=0, fy=0 is not positive'),
    ({'D': [np.nan, 0, 0, 0, 0]}, 'K or D holds NaN or Inf'),
    ({'width': 0}, 'image size 0x480 is not positive'),
])
def test_an_unusable_camera_model_is_refused_with_the_reason(fields, message):
    from ar_tracking.camera.model import CameraModelError
    with pytest.raises(CameraModelError, match=re.escape(message)):
        _camera(**fields).validate()


@pytest.mark.parametrize('fields', [{}, {'D': [0.0] * 8, 'distortion_model': 'rational_polynomial'},
                                    {'D': [0.0] * 4, 'distortion_model': 'equidistant'}])
def test_a_usable_camera_model_passes(fields):
    assert _camera(**fields).validate() is not None
