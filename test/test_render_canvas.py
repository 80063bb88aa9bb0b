"""Canvas.integrate: a camera pixel averages its area of a supersampled canvas, so an edge's
located position does not depend on where it crosses the pixel grid; to_camera point-samples."""
import numpy as np
import pytest

from ar_tracking.camera.model import CameraModel
from ar_tracking.render.canvas import canvas_for

CAMERAS = {'pinhole': CameraModel.from_intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5),
           'distorted': CameraModel.from_intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5,
                                                    D=(-0.12, 0.05, 0.0005, -0.0003, 0))}
PHASES = np.linspace(0.0, 1.0, 8, endpoint=False)
ROWS = (60, 240, 420)


def located_edges(camera, samples, x_normalized, resample):
    """Per row of ROWS, where a vertical edge (dark left of x/z = ``x_normalized``, bright right)
    is in the camera image, by the area under its profile over the 9 px about the truth: exact
    when each pixel holds its covered share. Truth from camera.project of the 3D edge."""
    canvas = canvas_for(camera, samples)
    # Every canvas pixel holds its exact covered share (a unit square about its centre).
    edge = x_normalized * canvas.K[0, 0] + canvas.K[0, 2]
    column = np.clip(np.arange(canvas.width, dtype=np.float32) + 0.5 - edge, 0.0, 1.0)
    image = resample(canvas, np.ascontiguousarray(np.broadcast_to(column, (canvas.height, canvas.width))))
    y = np.linspace(-0.6, 0.6, 2001)
    curve = camera.project(np.stack([np.full_like(y, x_normalized), y, np.ones_like(y)], axis=1))
    errors = []
    for row in ROWS:
        truth = np.interp(row, curve[:, 1], curve[:, 0])
        first = int(round(truth)) - 4
        errors.append(first - 0.5 + np.sum(1.0 - image[row, first:first + 9]) - truth)
    return np.array(errors)


@pytest.mark.parametrize('name', list(CAMERAS))
def test_area_integrated_edge_position_does_not_depend_on_its_phase(name):
    """An edge at u ~ 330 and ~ 590 px (near the centre and where the lens scales a pixel by
    0.93), 8 sub-pixel phases, 1 to 4 samples per pixel side, on a canvas holding each pixel's
    exact covered share. Without distortion the integrated edge is exact (float rounding);
    to_camera's point sample of the same canvas is off by 0.25 px from 3 samples on.
    With distortion a pixel averages one ideal pixel about its centre, not its true footprint:
    0.008-0.016 px near the centre, up to 0.044 px at the border (bounded at 0.05 px; averaging
    s x s undistorted sub-pixel points instead gives 0.0125 px there at 3, for 60 % more cost);
    a wrong half-canvas-pixel centring for even s would show as 0.25 px at 2."""
    camera = CAMERAS[name]
    tolerance = 1e-4 if name == 'pinhole' else 0.05
    for samples in (1, 2, 3, 4):
        integrated, point = [], []
        for u in (330.0, 590.0):
            for phase in PHASES:
                x = (u + phase - 319.5) / 525.0
                integrated.append(located_edges(camera, samples, x, lambda c, im: c.integrate(im)))
                point.append(located_edges(camera, samples, x, lambda c, im: c.to_camera(im)))
        integrated, point = np.abs(integrated), np.abs(point)
        print(f'{name}, {samples} per side: integrated max {integrated.max():.4f} px, point-sampled '
              f'{point.max():.4f} px')
        assert integrated.max() < tolerance
        if samples >= 3:
            assert point.max() > 0.2
