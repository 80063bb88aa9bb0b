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
