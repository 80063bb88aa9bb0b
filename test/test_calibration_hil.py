"""HIL distortion models on a simulated facility: 0.2 % radial + affine misalignment, 50 fit / 100 test patterns."""
import csv
import json

import cv2
import numpy as np
import pytest

from ar_tracking.calibration import CalibrationError
from ar_tracking.calibration.hil import HilModel, PolynomialMap, evaluate, fit_hil
from ar_tracking.calibration.hil_sim import SimulatedFacility
from ar_tracking.camera.model import save_camera_yaml
from ar_tracking.cli.main import main

IDENTITY = PolynomialMap(1, 1.0, np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]))


@pytest.fixture(scope='module')
def facility():
    return SimulatedFacility.default()


@pytest.fixture(scope='module')
def fitted(facility):
    screen_px, camera_px = facility.patterns(seed=1, count=50)
    return fit_hil(facility.camera, facility.screen, screen_px, camera_px, degree=3)


@pytest.fixture(scope='module')
def test_patterns(facility):
    return facility.patterns(seed=2, count=100)


def test_unseen_patterns_stay_below_the_screen_ifov(facility, fitted, test_patterns):
    test_screen, test_camera = test_patterns
    report = evaluate(fitted, test_screen, test_camera)
    assert report.dots == 3000
    assert report.fraction_below(report.screen_ifov_arcsec) >= 0.99
    # Residuals are the centroid noise: zero mean, covariance noise^2 I.
    assert np.all(np.abs(report.pixel_error_mean_px) < 0.01)
    np.testing.assert_allclose(np.diag(report.pixel_error_cov_px2), facility.centroid_noise_px ** 2, rtol=0.15)
    # Without the model the same dots miss: the test has teeth.
    uncorrected = evaluate(HilModel(facility.camera, facility.screen, IDENTITY, IDENTITY), test_screen, test_camera)
    assert uncorrected.fraction_below(uncorrected.screen_ifov_arcsec) < 0.9


def test_models_match_the_truth_everywhere_in_the_camera_field(facility, fitted):
    u, v = np.meshgrid(np.linspace(10, 1013, 25), np.linspace(10, 1013, 25))
    camera_px = np.column_stack([u.ravel(), v.ravel()])
    screen_px = facility.camera_px_to_screen_px(camera_px)
    assert np.abs(fitted.screen_to_camera_px(screen_px) - camera_px).max() < 0.05
    screen_los = facility.screen.pixels_to_unit_plane(screen_px)
    assert np.abs(fitted.camera_to_screen_los(camera_px) - screen_los).max() * 1800.0 < 0.05  # screen px


def gaussian_dots(shape, centres, sigma=1.6):
    image = np.zeros(shape, np.float32)
    v, u = np.mgrid[0:shape[0], 0:shape[1]]
    for cu, cv in centres:
        r = 6
        i0, i1, j0, j1 = int(cv) - r, int(cv) + r + 1, int(cu) - r, int(cu) + r + 1
        image[i0:i1, j0:j1] += 250 * np.exp(-((u[i0:i1, j0:j1] - cu) ** 2 + (v[i0:i1, j0:j1] - cv) ** 2)
                                            / (2 * sigma ** 2))
    return image


def centroids_near(image, guesses, r=6):
    out = []
    for gu, gv in np.round(guesses).astype(int):
        win = image[gv - r:gv + r + 1, gu - r:gu + r + 1].astype(float)
        v, u = np.mgrid[gv - r:gv + r + 1, gu - r:gu + r + 1]
        out.append([np.sum(u * win) / win.sum(), np.sum(v * win) / win.sum()])
    return np.array(out)


def test_downstream_compensation_puts_dots_where_an_ideal_facility_would(facility, fitted):
    rng = np.random.default_rng(7)
    camera_targets = rng.uniform(60, 960, (25, 2))
    dots_screen = facility.camera_px_to_screen_px(camera_targets)
    captured = facility.capture(gaussian_dots((1080, 1920), dots_screen))
    ideal = facility.camera.unit_plane_to_pixels(facility.screen.pixels_to_unit_plane(dots_screen))
    raw_error = np.linalg.norm(centroids_near(captured, ideal, r=9) - ideal, axis=1)
    compensated = cv2.remap(captured, *fitted.downstream_maps(), cv2.INTER_LINEAR)
    error = np.linalg.norm(centroids_near(compensated, ideal) - ideal, axis=1)
    assert raw_error.mean() > 1.0
    assert error.max() < 0.15


def test_upstream_prewarp_shows_the_rendered_scene_along_the_right_lines_of_sight(facility, fitted):
    rng = np.random.default_rng(8)
    rendered_px = rng.uniform(80, 940, (25, 2))           # pinhole camera pixels (K, no lens distortion)
    rendered = gaussian_dots((1024, 1024), rendered_px)
    shown = cv2.remap(rendered, *fitted.upstream_maps(), cv2.INTER_LINEAR)
    captured = facility.capture(shown)
    K = facility.camera.K
    los = (rendered_px - K[:2, 2]) / np.diag(K)[:2]
    expected = facility.camera.unit_plane_to_pixels(los)  # the camera's own lens still distorts
    assert np.linalg.norm(centroids_near(captured, expected) - expected, axis=1).max() < 0.2
    # The same image shown as if the facility had no distortion lands elsewhere.
    ideal = HilModel(facility.camera, facility.screen, IDENTITY, IDENTITY)
    uncompensated = facility.capture(cv2.remap(rendered, *ideal.upstream_maps(), cv2.INTER_LINEAR))
    assert np.linalg.norm(centroids_near(uncompensated, expected, r=9) - expected, axis=1).mean() > 0.8


def write_pairs(path, screen_px, camera_px):
    with open(path, 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(['pattern', 'screen_u', 'screen_v', 'camera_u', 'camera_v'])
        for k, (s, c) in enumerate(zip(screen_px, camera_px)):
            writer.writerow([k // 30, *s, *c])


def test_cli_fits_reports_plots_and_writes_a_model(facility, tmp_path, capsys):
    save_camera_yaml(facility.camera, tmp_path / 'camera.yaml')
    save_camera_yaml(facility.screen, tmp_path / 'screen.yaml')
    write_pairs(tmp_path / 'fit.csv', *facility.patterns(seed=1, count=50))
    write_pairs(tmp_path / 'test.csv', *facility.patterns(seed=2, count=100))
    argv = ['calibrate', 'hil', '--pairs', str(tmp_path / 'fit.csv'), '--test-pairs', str(tmp_path / 'test.csv'),
            '--camera', str(tmp_path / 'camera.yaml'), '--screen', str(tmp_path / 'screen.yaml'), '--degree', '3',
            '--plot', str(tmp_path / 'cdf.png'), '--out', str(tmp_path / 'hil.yaml'), '--json']
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['test']['dots'] == 3000 and doc['test']['below_screen_ifov'] >= 0.99
    assert doc['test']['screen_ifov_arcsec'] == pytest.approx(206264.806 / 1800, rel=1e-6)
    assert cv2.imread(str(tmp_path / 'cdf.png')).shape[2] == 3
    model = HilModel.load(tmp_path / 'hil.yaml')
    probe = np.array([[900.0, 500.0], [1100.0, 620.0]])
    np.testing.assert_allclose(model.screen_to_camera_px(probe),
                               fit_hil(facility.camera, facility.screen, *facility.patterns(1, 50), 3)
                               .screen_to_camera_px(probe), atol=1e-9)


@pytest.mark.parametrize('n_dots, degree, match', [(5, 3, 'at least 10 dots'), (100, 0, 'degree 0')])
def test_too_few_dots_or_degree_refused(facility, n_dots, degree, match):
    screen_px, camera_px = facility.patterns(seed=3, count=4)
    with pytest.raises(CalibrationError, match=match):
        fit_hil(facility.camera, facility.screen, screen_px[:n_dots], camera_px[:n_dots], degree)


def test_bad_model_file(tmp_path):
    (tmp_path / 'hil.yaml').write_text('degree: 3\nforward: {scale: 1.0, coeffs: [[1, 2]]}\n')
    with pytest.raises(CalibrationError, match='hil.yaml'):
        HilModel.load(tmp_path / 'hil.yaml')


def test_cli_refuses_a_partial_intrinsics_yaml(facility, tmp_path, capsys):
    (tmp_path / 'camera.yaml').write_text('image_width: 1024\nimage_height: 1024\n')
    save_camera_yaml(facility.screen, tmp_path / 'screen.yaml')
    write_pairs(tmp_path / 'fit.csv', *facility.patterns(seed=1, count=2))
    assert main(['calibrate', 'hil', '--pairs', str(tmp_path / 'fit.csv'), '--camera', str(tmp_path / 'camera.yaml'),
                 '--screen', str(tmp_path / 'screen.yaml'), '--out', str(tmp_path / 'hil.yaml')]) == 2
    assert "missing key 'camera_matrix'" in capsys.readouterr().err
    assert not (tmp_path / 'hil.yaml').exists()


@pytest.mark.parametrize('name, corrupt, message', [
    ('fit.csv', lambda path: path.write_bytes(b'\x89PNG\r\n\x1a\n\xff\xd8'), 'fit.csv: not a text file, so not CSV'),
    ('fit.csv', lambda path: path.write_text(path.read_text().replace('\n', '\n0,nan,1.0,2.0,3.0\n', 1)),
     'fit.csv: dot coordinates must be finite numbers'),
    # The test set is read after the fit; the model was written before it was found bad.
    ('test.csv', lambda path: path.unlink(), 'No such file or directory: '),
    ('test.csv', lambda path: path.write_text('screen_u,screen_v,camera_u\n1,2,3\n'),
     'test.csv: missing column(s) camera_v'),
])
def test_cli_refuses_unreadable_or_non_finite_dots(facility, tmp_path, capsys, name, corrupt, message):
    save_camera_yaml(facility.camera, tmp_path / 'camera.yaml')
    save_camera_yaml(facility.screen, tmp_path / 'screen.yaml')
    write_pairs(tmp_path / 'fit.csv', *facility.patterns(seed=1, count=50))
    write_pairs(tmp_path / 'test.csv', *facility.patterns(seed=2, count=2))
    corrupt(tmp_path / name)
    assert main(['calibrate', 'hil', '--pairs', str(tmp_path / 'fit.csv'), '--camera', str(tmp_path / 'camera.yaml'),
                 '--screen', str(tmp_path / 'screen.yaml'), '--test-pairs', str(tmp_path / 'test.csv'),
                 '--plot', str(tmp_path / 'cdf.png'), '--out', str(tmp_path / 'hil.yaml')]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / 'hil.yaml').exists() and not (tmp_path / 'cdf.png').exists()


@pytest.mark.parametrize('plot, message', [('cdf.txt', 'cdf.txt: give the name of a .png file'),
                                           ('.', '.: give the name of a .png file')])
def test_a_plot_that_is_no_png_file_is_refused_before_the_fit(facility, tmp_path, capsys, monkeypatch, plot, message):
    """matplotlib picks the format from the name (a .txt failed after the fit), and a folder became folder.png."""
    monkeypatch.chdir(tmp_path)
    save_camera_yaml(facility.camera, tmp_path / 'camera.yaml')
    save_camera_yaml(facility.screen, tmp_path / 'screen.yaml')
    write_pairs(tmp_path / 'fit.csv', *facility.patterns(seed=1, count=50))
    with pytest.raises(SystemExit) as info:
        main(['calibrate', 'hil', '--pairs', 'fit.csv', '--camera', 'camera.yaml', '--screen', 'screen.yaml',
              '--plot', plot, '--out', 'hil.yaml'])
    assert info.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / 'hil.yaml').exists()
