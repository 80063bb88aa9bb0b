"""DLT: exact recovery from synthetic points, refusal of degenerate sets, refinement with distortion, CLI."""
import json

import numpy as np
import pytest

from ar_tracking.calibration import CalibrationError
from ar_tracking.calibration.dlt import calibrate_dlt
from ar_tracking.camera.model import load_camera_yaml
from ar_tracking.cli.main import main
from ar_tracking.geometry.transforms import matrix_from_rpy

K_TRUE = np.array([[812.5, 0.8, 331.2], [0.0, 790.25, 251.7], [0.0, 0.0, 1.0]])
R_TRUE = matrix_from_rpy(0.15, -0.3, 2.2)
T_TRUE = np.array([0.12, -0.25, 2.8])


def project(points, k1=0.0, k2=0.0):
    """Independent of the core: pinhole with skew and radial distortion, written out."""
    p = points @ R_TRUE.T + T_TRUE
    x, y = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]
    r2 = x * x + y * y
    f = 1 + k1 * r2 + k2 * r2 * r2
    x, y = x * f, y * f
    return np.column_stack([K_TRUE[0, 0] * x + K_TRUE[0, 1] * y + K_TRUE[0, 2], K_TRUE[1, 1] * y + K_TRUE[1, 2]])


def cube_points(n, seed=0, half_size_m=0.5):
    return np.random.default_rng(seed).uniform(-half_size_m, half_size_m, (n, 3))


@pytest.mark.parametrize('n', [6, 12, 60])
def test_noiseless_points_recover_K_R_t(n):
    X = cube_points(n, seed=n)
    result = calibrate_dlt(X, project(X))
    assert np.abs(result.K - K_TRUE).max() / np.abs(K_TRUE).max() < 1e-6
    assert np.abs(result.R - R_TRUE).max() < 1e-6
    assert np.linalg.norm(result.t - T_TRUE) / np.linalg.norm(T_TRUE) < 1e-6
    assert result.residual_rms_px < 1e-6
    assert result.intrinsics['skew'] == pytest.approx(0.8, rel=1e-6)


def test_refinement_adds_radial_distortion():
    X = cube_points(80, seed=3, half_size_m=1.2)
    rng = np.random.default_rng(4)
    uv = project(X, k1=-0.25, k2=0.08) + rng.normal(0, 0.05, (80, 2))
    linear = calibrate_dlt(X, uv)
    refined = calibrate_dlt(X, uv, refine=True)
    assert linear.residual_rms_px > 1.0           # a distorted wide view is not an 11-parameter DLT ...
    assert refined.residual_rms_px < 0.07         # ... but the refined model fits down to the noise
    assert refined.D[0] == pytest.approx(-0.25, abs=0.02)
    np.testing.assert_allclose(refined.K[:2, :], K_TRUE[:2, :], rtol=0.01, atol=1.0)


@pytest.mark.parametrize('points, match', [
    (cube_points(5), 'at least 6 points, got 5'),
    (np.column_stack([cube_points(20)[:, :2], np.zeros(20)]), 'coplanar'),
    (np.column_stack([np.linspace(0, 1, 10)] * 3), 'coplanar'),
])
def test_degenerate_point_sets_are_refused(points, match):
    with pytest.raises(CalibrationError, match=match):
        calibrate_dlt(points, np.zeros((len(points), 2)) + 100.0)


def test_tilted_plane_is_coplanar_too():
    X = cube_points(30)
    X[:, 2] = 0.3 * X[:, 0] - 0.2 * X[:, 1] + 1.0
    with pytest.raises(CalibrationError, match='coplanar'):
        calibrate_dlt(X, project(X))


def test_cli_writes_yaml_and_json(tmp_path, capsys):
    X = cube_points(15, seed=7)
    uv = project(X)
    csv = tmp_path / 'points.csv'
    np.savetxt(csv, np.hstack([X, uv]), delimiter=',', header='X,Y,Z,u,v', comments='', fmt='%.17g')
    out = tmp_path / 'cam.yaml'
    assert main(['calibrate', 'dlt', '--points', str(csv), '--width', '660', '--height', '500',
                 '--out', str(out), '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['residual_px'] < 1e-6 and doc['points'] == 15
    assert doc['alpha_u'] == pytest.approx(812.5, rel=1e-6) and doc['v0'] == pytest.approx(251.7, rel=1e-6)
    model = load_camera_yaml(out)
    np.testing.assert_allclose(model.K, K_TRUE, rtol=1e-6)
    assert (model.width, model.height) == (660, 500)


@pytest.mark.parametrize('content, extra, message', [
    ('X,Y,Z,u,v\n1,2,3,4\n', [], 'points.csv: line 2: 4 columns, need the 5 columns X,Y,Z,u,v'),
    # A header of other names, or of four columns, was taken for a row of numbers: "could not convert 'X'".
    ('X,Y,Z,u\n1,2,3,4\n', [], 'points.csv: line 1: the header has 4 columns (X,Y,Z,u), need the 5 columns'),
    ('x_m,y_m,z_m,u_px,v_px\n1,2,3,4,5\n1,2,3,4\n', [], 'points.csv: line 3: 4 columns'),
    ('X,Y,Z,u,v\n1,2,3,4,5\n1,2,nan,4,5\n', [], 'points.csv: line 3: 1,2,nan,4,5 is not 5 finite numbers'),
    ('1,2,3,4,5\n1,2,3,four,5\n', [], 'points.csv: line 2: 1,2,3,four,5 is not 5 finite numbers'),
    (b'\x89PNG\r\n\x1a\n\xff\xd8', [], 'points.csv: not a text file, so not CSV'),
    ('X,Y,Z,u,v\n1,2,3,4,5\n', ['--width', '-640'], 'argument --width: -640 is not in [1, inf)'),
])
def test_cli_rejects_bad_input_with_one_line(tmp_path, capsys, content, extra, message):
    csv = tmp_path / 'points.csv'
    if isinstance(content, bytes):
        csv.write_bytes(content)
    else:
        csv.write_text(content)
    try:
        code = main(['calibrate', 'dlt', '--points', str(csv), '--out', str(tmp_path / 'c.yaml')] + extra)
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    assert message in capsys.readouterr().err.strip().splitlines()[-1]
    assert not (tmp_path / 'c.yaml').exists()


def test_decomposition_matches_the_closed_form_of_the_course():
    """Zero skew: lambda = 1/|m3|, u0 = lambda^2 m1.m3, alpha_u = lambda^2 |m1 x m3|, r3 = lambda m3."""
    X = cube_points(20, seed=11)
    K = K_TRUE.copy()
    K[0, 1] = 0.0
    p = X @ R_TRUE.T + T_TRUE
    uv = (p @ K.T)[:, :2] / p[:, 2:]
    result = calibrate_dlt(X, uv)
    m1, m2, m3 = result.M[:, :3]
    lam = 1.0 / np.linalg.norm(m3)
    closed = {'u0': lam ** 2 * m1 @ m3, 'v0': lam ** 2 * m2 @ m3,
              'alpha_u': lam ** 2 * np.linalg.norm(np.cross(m1, m3)),
              'alpha_v': lam ** 2 * np.linalg.norm(np.cross(m2, m3))}
    for name, value in closed.items():
        assert result.intrinsics[name] == pytest.approx(value, rel=1e-9)
    assert result.intrinsics['skew'] == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(result.R[2], lam * m3 * np.sign(np.linalg.det(result.M[:, :3])), atol=1e-9)
