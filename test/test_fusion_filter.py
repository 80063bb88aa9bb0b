"""The 15-state error-state filter: measurement Jacobians against finite differences, prediction against truth."""
import numpy as np
import pytest

from ar_tracking.fusion.filter import FilterNoise, FusionFilter
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy, matrix_to_rotvec, rotvec_to_matrix


def perturbed(f: FusionFilter, dx: np.ndarray) -> FusionFilter:
    g = FusionFilter(f.noise)
    s = f.state.copy()
    s.p, s.v = s.p + dx[0:3], s.v + dx[3:6]
    s.R = s.R @ rotvec_to_matrix(dx[6:9])
    s.bg, s.ba = s.bg + dx[9:12], s.ba + dx[12:15]
    g.state = s
    return g


LEVER = np.array([0.1, -0.2, 0.3])


def measurement_models():
    lever = LEVER
    return {
        'body velocity': (lambda f: f.state.R.T @ f.state.v, 'update_body_velocity'),
        'position with lever arm': (lambda f: f.state.p + f.state.R @ lever, 'update_position'),
    }


@pytest.mark.parametrize('name', measurement_models())
def test_update_jacobians_match_finite_differences(name):
    h, method = measurement_models()[name]
    lever = LEVER
    f = FusionFilter(FilterNoise(gate_probability=1.0))
    f.reset(p=[1.0, 2.0, 3.0], R=matrix_from_rpy(0.3, -0.2, 1.0))
    f.state.v = np.array([0.5, -0.3, 0.1])
    eps = 1e-6
    H_num = np.column_stack([(h(perturbed(f, e * eps)) - h(perturbed(f, -e * eps))) / (2 * eps) for e in np.eye(15)])
    # The H the filter uses, caught on its way into the generic update.
    captured = {}
    original = f.update

    def spy(y, H, R_meas, gate=True):
        captured['H'] = H
        return original(y, H, R_meas, gate)
    f.update = spy
    z = h(f)
    if method == 'update_position':
        f.update_position(z, np.eye(3), lever_arm_body=lever)
    else:
        f.update_body_velocity(z, np.eye(3))
    np.testing.assert_allclose(captured['H'], H_num, atol=1e-6)


def test_prediction_integrates_a_constant_turn_exactly_enough():
    """Strapdown check: a body turning at constant rate with constant body-frame acceleration."""
    f = FusionFilter()
    f.reset(p=np.zeros(3), R=np.eye(3))
    w = np.array([0.0, 0.0, 0.5])
    a_body = np.array([0.2, 0.0, 0.0])
    g = 9.80665
    dt, n = 0.005, 400
    R_true, v_true, p_true = np.eye(3), np.zeros(3), np.zeros(3)
    for _ in range(n):
        f_body = a_body + R_true.T @ np.array([0.0, 0.0, g])
        f.predict(dt, w, f_body)
        # Truth by fine sub-steps.
        for _ in range(10):
            a_w = R_true @ a_body
            p_true = p_true + v_true * dt / 10 + 0.5 * a_w * (dt / 10) ** 2
            v_true = v_true + a_w * dt / 10
            R_true = R_true @ rotvec_to_matrix(w * dt / 10)
    assert np.linalg.norm(matrix_to_rotvec(R_true.T @ f.state.R)) < 1e-9
    assert np.linalg.norm(f.state.v - v_true) < 2e-3
    assert np.linalg.norm(f.state.p - p_true) < 2e-3
    assert np.all(np.linalg.eigvalsh(f.state.P) > 0)


def test_pose_update_pulls_towards_the_measurement_by_the_kalman_weight():
    f = FusionFilter(FilterNoise(gate_probability=1.0))
    f.reset(p=np.zeros(3), R=np.eye(3), position_sigma=1.0, angle_sigma=0.1)
    T = make_transform(rotvec_to_matrix([0.0, 0.0, 0.05]), [1.0, 0.0, 0.0])
    f.update_pose(T, np.diag([1.0] * 3 + [0.01] * 3))
    # Equal prior and measurement variances: half-way.
    np.testing.assert_allclose(f.state.p, [0.5, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(matrix_to_rotvec(f.state.R), [0.0, 0.0, 0.025], atol=1e-9)
