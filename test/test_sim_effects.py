"""The imaging chain: brightness, illumination defects, noise, gamma, blur, encodings, templates."""
from pathlib import Path

import cv2
import numpy as np
import pytest

from ar_tracking.sim import Scenario, render_frame

REPO = Path(__file__).resolve().parents[1]

BASE = f"""
name: fx
duration_s: 2
camera:
  info: {REPO / 'bags/cameras/sim_640x480.yaml'}
  rate_hz: 10
  lighting: {{ambient: 1.0, diffuse: 0.0, background: 0.5 LIGHT}}
  CAMERA_EXTRA
  trajectory:
    waypoints:
      - {{t_s: 0, position: [-0.3, 0.0, 1.0], look_at: [-0.3, 0, 0], up: [0, 1, 0]}}
      - {{t_s: 2, position: [0.3, 0.0, 1.0], look_at: [0.3, 0, 0], up: [0, 1, 0]}}
objects:
  - {{name: m, type: marker, dictionary: DICT_4X4_50, id: 2, size_m: 0.2}}
"""


def scene(light='', extra=''):
    return Scenario.from_text(BASE.replace(' LIGHT', light).replace('CAMERA_EXTRA', extra), source='fx.yaml')


def grey(image):
    return image.astype(float) if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).astype(float)


def test_brightness_steps_scale_the_image_from_their_time():
    s = scene(', brightness_steps: [{t_s: 1.0, factor: 0.5}]')
    before = grey(render_frame(s, 900_000_000, None))
    after = grey(render_frame(s, 1_000_000_000, None))
    assert before[0, 0] == pytest.approx(128, abs=1) and after[0, 0] == pytest.approx(64, abs=1)


def test_gradient_glare_and_low_light_shape_the_illumination():
    flat = grey(render_frame(scene(), 0, None))
    ramp = grey(render_frame(scene(', gradient: {from: 1.0, to: 0.2, angle_deg: 0}'), 0, None))
    assert ramp[240, 0] == pytest.approx(flat[240, 0], abs=2)
    assert ramp[240, 639] == pytest.approx(flat[240, 639] * 0.2, abs=2)
    glare = grey(render_frame(scene(', glare: {center_px: [100, 100], radius_px: 30, strength: 1.0}'), 0, None))
    assert glare[100, 100] == 255 and glare[100, 300] == pytest.approx(flat[100, 300], abs=1)
    dark = grey(render_frame(scene(', low_light: 0.2'), 0, None))
    assert dark[0, 0] == pytest.approx(flat[0, 0] * 0.2, abs=1)


def test_gamma_and_mono_encoding():
    image = render_frame(scene(extra='gamma: 2.2\n  encoding: mono8'), 0, None)
    assert image.ndim == 2 and image[0, 0] == pytest.approx(255 * 0.5 ** (1 / 2.2), abs=1)


@pytest.mark.parametrize('full_well, sigma', [(0, 0.02), (2000, 0.0), (2000, 0.01)])
def test_noise_has_the_configured_spread(full_well, sigma):
    s = scene(extra=f'noise: {{gaussian_sigma: {sigma}, shot_full_well: {full_well}}}')
    clean = render_frame(s, 0, None).astype(float)
    noisy = render_frame(s, 0, np.random.default_rng(0)).astype(float)
    background = (clean == clean[0, 0]).all(axis=2)
    expected = np.sqrt(sigma ** 2 + (0.5 / full_well if full_well else 0.0)) * 255
    assert np.std((noisy - clean)[background]) == pytest.approx(expected, rel=0.05)


def test_motion_blur_smears_edges_along_the_motion():
    sharp = grey(render_frame(scene(), 1_000_000_000, None))
    blurred = grey(render_frame(scene(extra='motion_blur: {exposure_s: 0.05, samples: 8}'), 1_000_000_000, None))
    # The camera moves 0.3 m/s along x: 15 mm in 50 ms, about 8 px on the marker plane at 1 m.
    def ramp(img):
        """Pixels of the middle row that are neither black, white nor background grey: edge pixels."""
        row = img[240]
        return np.count_nonzero(np.min(np.abs(row[:, None] - [0, 128, 255]), axis=1) > 3)

    # Anti-aliased edges are 1-2 px wide; 8 px of motion makes each ramp about 8 px wider.
    edges = np.count_nonzero(np.abs(np.diff(sharp[240])) > 100)
    assert edges >= 6
    assert ramp(sharp) <= 3 * edges
    assert ramp(blurred) >= ramp(sharp) + 5 * edges


def test_template_image_lands_on_its_projected_quad(tmp_path):
    rng = np.random.default_rng(0)
    picture = cv2.resize((rng.random((12, 16, 3)) * 255).astype(np.uint8), (320, 240), interpolation=cv2.INTER_NEAREST)
    cv2.imwrite(str(tmp_path / 'poster.png'), picture)
    text = BASE.replace(' LIGHT', '').replace('CAMERA_EXTRA', '').replace(
        '{name: m, type: marker, dictionary: DICT_4X4_50, id: 2, size_m: 0.2}',
        '{name: poster, type: template, image: poster.png, width_m: 0.4, pose: {rpy_deg: [20, -10, 5]}}')
    s = Scenario.from_text(text, base_dir=tmp_path, source='poster.yaml')
    _, truth = render_frame(s, 1_000_000_000, None, with_truth=True)
    corners = s.marker_corners_px(1_000_000_000)[('poster', 'corners')]
    quad = np.zeros((480, 640), np.uint8)
    cv2.fillConvexPoly(quad, np.round(corners * 256).astype(np.int32), 1, shift=8)
    seen = truth.owner == 0
    iou = (seen & (quad > 0)).sum() / (seen | (quad > 0)).sum()
    assert iou > 0.98
