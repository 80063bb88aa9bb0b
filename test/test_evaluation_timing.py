import numpy as np
import pytest

from ar_tracking.evaluation.timing import estimate_offset
from ar_tracking.evaluation.trajectory import TrajectoryError


def _motion(t):
    # An up-and-down board motion like the study's, plus a slow drift on another axis.
    return np.column_stack([0.05 * t, 0.3 * np.sin(2 * np.pi * 0.4 * t) + 0.1 * np.sin(2 * np.pi * 1.3 * t),
                            np.zeros_like(t)])


@pytest.mark.parametrize('true_offset_ms,noise_m', [(40.0, 0.0), (40.0, 0.002), (-17.5, 0.001), (0.0, 0.001)])
def test_recovers_a_known_offset(true_offset_ms, noise_m):
    rng = np.random.default_rng(1)
    t_truth = np.arange(0, 30, 0.01)                       # 100 Hz mocap
    t_est = np.arange(0.013, 30, 1 / 30)                   # 30 Hz camera, other phase
    truth = _motion(t_truth)
    # The estimate saw the motion at t but stamped it t + offset.
    est = _motion(t_est) + rng.normal(scale=noise_m, size=(len(t_est), 3))
    est_stamps = np.round((t_est + true_offset_ms * 1e-3) * 1e9).astype(np.int64)
    result = estimate_offset(np.round(t_truth * 1e9).astype(np.int64), truth, est_stamps, est)
    assert result.axis == 1
    assert result.offset_ms == pytest.approx(true_offset_ms, abs=max(1.0, 4 * result.sigma_ms))
    assert result.sigma_ms < 2.0


def test_short_overlap_is_an_error():
    t = np.arange(0, 1, 0.01)
    with pytest.raises(TrajectoryError, match='overlap'):
        estimate_offset((t * 1e9).astype(np.int64), _motion(t), (t * 1e9).astype(np.int64), _motion(t))


def _streams(true_offset_ms: float):
    t_truth = np.arange(0, 30, 0.01)
    t_est = np.arange(0.013, 30, 1 / 30)
    est_stamps = np.round((t_est + true_offset_ms * 1e-3) * 1e9).astype(np.int64)
    return np.round(t_truth * 1e9).astype(np.int64), _motion(t_truth), est_stamps, _motion(t_est)


@pytest.mark.parametrize('max_offset_ms', [45.0, 200.0, 1200.0, 1500.0, 1900.0, 3000.0])
def test_any_window_that_holds_the_offset_finds_it(max_offset_ms):
    """A wide search once landed a window or more off (37.5, 29.5, 45.5 ms for 40): the fine search now
    follows the minimum out of its first window."""
    result = estimate_offset(*_streams(40.0), max_offset_ms=max_offset_ms)
    assert result.offset_ms == pytest.approx(40.0, abs=0.05)


@pytest.mark.parametrize('max_offset_ms', [0.001, 5.0, 20.0, 39.0])
def test_a_window_too_narrow_for_the_offset_is_an_error(max_offset_ms):
    """Before, the search's edge plus the fine window came back as the offset (12.5-32.5 ms for 40)."""
    with pytest.raises(TrajectoryError, match=r'lies at or beyond the \+-.* ms searched'):
        estimate_offset(*_streams(40.0), max_offset_ms=max_offset_ms)


def test_an_axis_without_motion_is_an_error():
    with pytest.raises(TrajectoryError, match='along z do not correlate'):
        estimate_offset(*_streams(40.0), axis=2)
