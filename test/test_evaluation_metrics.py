"""ATE/RPE against values computed independently of the evaluator.

The estimate is built as S^-1 applied to truth + e, with e projected so that the optimal
SE(3) alignment is exactly S (zero mean, symmetric cross-covariance with the truth). The
ATE after alignment is then, by construction, the RMS of |e|: a figure the evaluator does
not compute itself.
"""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ar_tracking.evaluation.metrics import associate, evaluate, umeyama
from ar_tracking.evaluation.trajectory import Trajectory, TrajectoryError, read_euroc, read_tum, write_tum


def _truth(n=400, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 20, n)
    positions = np.column_stack([2 * np.cos(0.3 * t), np.sin(0.5 * t), 0.1 * t]) + 0.01 * rng.normal(size=(n, 3))
    quats = Rotation.from_rotvec(np.column_stack([0.1 * np.sin(t), 0.2 * t, 0.05 * t])).as_quat()
    return Trajectory(np.round(t * 1e9).astype(np.int64), positions, quats, name='truth')


def _noise_with_exact_alignment(y, sigma, rng):
    """Noise e (N, 3) with mean 0 and sum(y'_i e_i^T) symmetric: Umeyama's optimum is then unchanged."""
    n = len(y)
    yc = y - y.mean(axis=0)
    rows = []
    for a in range(3):                      # mean zero
        r = np.zeros((n, 3)); r[:, a] = 1; rows.append(r.ravel())
    for a, b in ((0, 1), (0, 2), (1, 2)):   # (sum y' e^T)_ab == (sum y' e^T)_ba
        r = np.zeros((n, 3)); r[:, b] += yc[:, a]; r[:, a] -= yc[:, b]; rows.append(r.ravel())
    A = np.array(rows)
    e = rng.normal(scale=sigma, size=3 * n)
    e -= A.T @ np.linalg.solve(A @ A.T, A @ e)
    return e.reshape(n, 3)


@pytest.mark.parametrize('sigma', [0.001, 0.05, 0.3])
def test_ate_after_se3_alignment_equals_independent_rms(sigma):
    rng = np.random.default_rng(int(sigma * 1000))
    truth = _truth()
    e = _noise_with_exact_alignment(truth.positions, sigma, rng)
    R0 = Rotation.from_rotvec([0.3, -0.2, 1.1]).as_matrix()
    t0 = np.array([5.0, -3.0, 0.7])
    est_positions = (truth.positions + e - t0) @ R0          # R0^T (y + e - t0)
    est_rot = Rotation.from_matrix(R0.T) * Rotation.from_quat(truth.quats_xyzw)
    estimate = Trajectory(truth.stamps_ns, est_positions, est_rot.as_quat(), name='est')
    result = evaluate(estimate, truth, align='se3')
    expected_rmse = np.sqrt(np.mean(np.sum(e ** 2, axis=1)))
    assert result.ate['rmse'] == pytest.approx(expected_rmse, abs=1e-9)
    assert result.ate['max'] == pytest.approx(np.max(np.linalg.norm(e, axis=1)), abs=1e-9)
    assert result.ate['pairs'] == len(truth)
    np.testing.assert_allclose(result.alignment['rotation'], R0, atol=1e-9)
    np.testing.assert_allclose(result.alignment['translation'], t0, atol=1e-9)
    assert result.rotation_deg['max'] < 1e-6


def test_sim3_recovers_scale_and_no_alignment_sees_the_offset():
    truth = _truth()
    R0 = Rotation.from_rotvec([0.0, 0.0, 0.5]).as_matrix()
    est_positions = ((truth.positions - [1, 2, 3]) @ R0) / 2.5
    estimate = Trajectory(truth.stamps_ns, est_positions, truth.quats_xyzw)
    result = evaluate(estimate, truth, align='sim3')
    assert result.alignment['scale'] == pytest.approx(2.5, rel=1e-12)
    assert result.ate['rmse'] < 1e-9
    raw = evaluate(estimate, truth, align='none')
    expected = np.linalg.norm(est_positions - truth.positions, axis=1)
    assert raw.ate['rmse'] == pytest.approx(np.sqrt(np.mean(expected ** 2)), rel=1e-12)


def test_rpe_of_a_constant_drift_is_the_drift_per_step():
    truth = _truth(n=200)
    # A constant extra body-frame step of 1 cm per frame: every relative error is exactly 1 cm.
    T_truth = truth.matrices()
    T_est = T_truth.copy()
    for i in range(1, len(T_est)):
        step = np.linalg.inv(T_truth[i - 1]) @ T_truth[i]
        step[:3, 3] += [0.01, 0, 0]
        T_est[i] = T_est[i - 1] @ step
    estimate = Trajectory.from_matrices(truth.stamps_ns, T_est)
    result = evaluate(estimate, truth, align='none', rpe_delta=1, rpe_unit='frames')
    assert result.rpe['mean'] == pytest.approx(0.01, abs=1e-9)
    assert result.rpe['std'] == pytest.approx(0.0, abs=1e-9)


ASSOCIATION_CASES = [
    # (estimate stamps ms, truth stamps ms, max_dt ms, expected (est_ms, truth_ms) pairs)
    ([0, 100, 200], [1, 99, 250], 10, [(0, 1), (100, 99)]),
    ([0, 5, 10, 15, 20], [4, 16], 3, [(5, 4), (15, 16)]),    # truth shorter: each truth pose takes its nearest
    ([0, 10, 20], [0, 10, 20], 0, [(0, 0), (10, 10), (20, 20)]),
]


@pytest.mark.parametrize('est_ms,truth_ms,max_dt_ms,expected', ASSOCIATION_CASES)
def test_association_nearest_within_window(est_ms, truth_ms, max_dt_ms, expected):
    def traj(ms):
        n = len(ms)
        return Trajectory(np.array(ms) * 1_000_000, np.zeros((n, 3)), np.tile([0, 0, 0, 1.0], (n, 1)))
    pairs = associate(traj(est_ms), traj(truth_ms), max_dt_ns=max_dt_ms * 1_000_000)
    got = list(zip((pairs.estimate.stamps_ns // 1_000_000).tolist(), (pairs.truth.stamps_ns // 1_000_000).tolist()))
    assert got == expected
    assert pairs.excluded == len(est_ms) - len(expected)


def test_no_overlap_is_an_error_not_a_zero():
    a = Trajectory([0, 1_000_000], np.zeros((2, 3)), np.tile([0, 0, 0, 1.0], (2, 1)))
    b = Trajectory([10**10, 10**10 + 1], np.zeros((2, 3)), np.tile([0, 0, 0, 1.0], (2, 1)))
    with pytest.raises(TrajectoryError, match='no stamps overlap'):
        associate(a, b)


def test_non_finite_poses_are_excluded_and_counted():
    t = Trajectory([0, 1, 2], [[0, 0, 0], [np.nan, 0, 0], [1, 1, 1]], np.tile([0, 0, 0, 1.0], (3, 1)))
    assert len(t) == 2 and t.excluded_nonfinite == 1


def test_tum_round_trip_and_euroc_integer_stamps(tmp_path):
    truth = _truth(n=20)
    write_tum(truth, tmp_path / 'a.txt')
    back = read_tum(tmp_path / 'a.txt')
    np.testing.assert_allclose(back.positions, truth.positions, atol=1e-9)
    assert np.all(np.abs(back.stamps_ns - truth.stamps_ns) <= 1)
    csv = tmp_path / 'gt.csv'
    csv.write_text('#timestamp [ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z\n'
                   '1403636579758555392,1,2,3,1,0,0,0\n1403636579763555584,1,2,3.5,0,1,0,0\n')
    euroc = read_euroc(csv)
    assert euroc.stamps_ns.tolist() == [1403636579758555392, 1403636579763555584]
    np.testing.assert_allclose(euroc.quats_xyzw[1], [1, 0, 0, 0])


EUROC_HEADER = '#timestamp [ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z\n'


def test_a_non_finite_euroc_stamp_drops_its_row_as_in_tum(tmp_path):
    csv = tmp_path / 'gt.csv'
    csv.write_text(EUROC_HEADER + '1403636579758555392,1,2,3,1,0,0,0\nnan,1,2,3.5,0,1,0,0\n'
                   '1403636579768555520,1,2,4,1,0,0,0\n')
    euroc = read_euroc(csv)
    assert euroc.stamps_ns.tolist() == [1403636579758555392, 1403636579768555520]
    assert euroc.excluded_nonfinite == 1
    np.testing.assert_allclose(euroc.positions[:, 2], [3, 4])


def test_a_euroc_stamp_in_float_notation_is_one_error(tmp_path):
    """1.4e18 ns as a float is off by up to 128 ns: the format's stamps are integers."""
    csv = tmp_path / 'gt.csv'
    csv.write_text(EUROC_HEADER + '1.403636579758555392e18,1,2,3,1,0,0,0\n')
    with pytest.raises(TrajectoryError, match=r"stamp '1.403636579758555392e18' is not an integer number of nano"):
        read_euroc(csv)


def test_umeyama_rejects_too_few_pairs():
    with pytest.raises(TrajectoryError, match='at least 3'):
        umeyama(np.zeros((2, 3)), np.zeros((2, 3)), with_scale=False)
