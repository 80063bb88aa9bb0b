"""HALCON division model -> plumb_bob, checked against the division formula written out here."""
import json
import re

import numpy as np
import pytest

from ar_tracking.calibration import CalibrationError
from ar_tracking.calibration.halcon import HalconDivision, fit_plumb_bob
from ar_tracking.camera.model import load_camera_yaml
from ar_tracking.cli.main import main

# The remote-handling thesis' camera.
THESIS = dict(focus=0.00467588, kappa=-8479.38, sx=5.88274e-6, sy=5.5e-6, cx=381.174, cy=287.856, width=720, height=576)


def halcon_project(points, focus, kappa, sx, sy, cx, cy, **_):
    """HALCON's projection: pinhole on the image plane, then the division model's closed-form inverse."""
    u = focus * points[:, 0] / points[:, 2]
    v = focus * points[:, 1] / points[:, 2]
    scale = 2.0 / (1.0 + np.sqrt(1.0 - 4.0 * kappa * (u * u + v * v)))
    return np.column_stack([u * scale / sx + cx, v * scale / sy + cy])


def test_thesis_vector_fits_plumb_bob_to_a_small_fraction_of_a_pixel(tmp_path, capsys):
    out = tmp_path / 'cam.yaml'
    argv = ['calibrate', 'import-halcon', '--out', str(out), '--json']
    for key, value in THESIS.items():
        argv += [f'--{key}', repr(value)]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    model = load_camera_yaml(out)
    assert (model.width, model.height) == (720, 576) and model.distortion_model == 'plumb_bob'
    # Rays through the whole image, including its corners, projected both ways.
    u, v = np.meshgrid(np.linspace(0, 719, 37), np.linspace(0, 575, 29))
    xy = np.column_stack([(u.ravel() - THESIS['cx']) / 794.8, (v.ravel() - THESIS['cy']) / 850.2]) * 1.05
    points = np.column_stack([xy, np.ones(len(xy))])
    expected = halcon_project(points, **THESIS)
    inside = np.all((expected >= -0.5) & (expected <= [719.5, 575.5]), axis=1)
    worst = np.linalg.norm(model.project(points[inside]) - expected[inside], axis=1).max()
    assert worst < 0.02
    assert doc['max_residual_px'] < 0.02 and worst <= doc['max_residual_px'] + 1e-3
    # The distortion is real (barrel, kappa < 0): a pinhole with the same K is pixels off at the corners.
    pinhole = np.column_stack([model.fx * xy[:, 0] + model.cx, model.fy * xy[:, 1] + model.cy])
    assert np.linalg.norm(pinhole[inside] - expected[inside], axis=1).max() > 10.0
    assert model.fx == pytest.approx(THESIS['focus'] / THESIS['sx'], rel=1e-3)
    assert model.fy == pytest.approx(THESIS['focus'] / THESIS['sy'], rel=1e-3)


@pytest.mark.parametrize('change, match', [
    (dict(focus=0.0), 'focus_m'),
    (dict(sy=-1e-6), 'sy_m'),
    (dict(width=0), 'image size'),
    (dict(kappa=5e6), 'folds the image'),
    (dict(kappa=-5e5), 'folds the image'),
    (dict(cx=float('nan')), r'principal point \(nan, 287.856\) is not finite'),
    (dict(focus=float('inf')), 'focus, sx and sy must be finite'),
    (dict(width=1, height=1), 'image size 1x1 is smaller than 8x8 px'),
    # Units HALCON does not use: each value 1000x or 1e6x off.
    (dict(focus=4.67588), re.escape('HALCON focus 4.67588 m is no focal length (0.0001 to 2 m): HALCON gives focus '
                                    'in metres; 4.67588 mm is 0.00467588')),
    (dict(focus=4675.88), re.escape('HALCON focus 4675.88 m is no focal length (0.0001 to 2 m): HALCON gives focus '
                                    'in metres; 4675.88 um is 0.00467588')),
    (dict(sx=5.88274), re.escape('HALCON sx 5.88274 m is no pixel width (5e-07 to 0.0001 m): HALCON gives sx in '
                                 'metres; 5.88274 um is 5.88274e-06')),
    (dict(sy=0.0055), re.escape('HALCON sy 0.0055 m is no pixel height (5e-07 to 0.0001 m): HALCON gives sy in '
                                'metres; 0.0055 mm is 5.5e-06')),
    # Each value in range, the camera still absurd: a 1.5 mm lens given in mm; pixels as large as the lens is long.
    (dict(focus=1.5), re.escape('HALCON focus / sx = 1.5 / 5.88274e-06 = 2.55e+05 px is no focal length (10 to '
                                '100000 px): HALCON gives focus and sx in metres; a focus of 1.5 mm is 0.0015')),
    (dict(focus=2e-4, sx=5e-5), re.escape('HALCON focus / sx = 0.0002 / 5e-05 = 4 px is no focal length (10 to '
                                          '100000 px): HALCON gives focus and sx in metres')),
    (dict(focus=0.5, sx=1e-5, sy=1e-6), re.escape('HALCON focus / sy = 0.5 / 1e-06 = 5e+05 px is no focal length')),
])
def test_bad_parameters(change, match):
    params = {**THESIS, **change}
    division = None
    with pytest.raises(CalibrationError, match=match):
        division = HalconDivision(params['focus'], params['kappa'], params['sx'], params['sy'], params['cx'],
                                  params['cy'], params['width'], params['height'])
        fit_plumb_bob(division)


def test_a_large_image_is_sampled_on_a_coarser_grid():
    """The grid stays near MAX_SAMPLES however large the image (a 100000 px square exhausted the memory)."""
    from ar_tracking.calibration.halcon import GRID_STEP_PX, MAX_SAMPLES, image_samples
    assert len(image_samples(720, 576)) == len(image_samples(720, 576, GRID_STEP_PX, max_samples=10 ** 9))
    samples = image_samples(100_000, 100_000)
    assert len(samples) <= 1.01 * MAX_SAMPLES
    assert samples.min(axis=0).tolist() == [0, 0] and samples.max(axis=0).tolist() == [99_999, 99_999]
