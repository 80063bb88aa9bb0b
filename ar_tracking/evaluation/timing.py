"""Time offset between two streams observing the same motion.

Coarse: cross-correlation of the velocities (sharper than positions) on a uniform grid.
Fine: least squares of one stream against the other, interpolated, over the offset alone.
Uncertainty: the Gauss-Newton standard error sigma_residual / sqrt(sum(velocity^2)).
"""
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from ar_tracking.evaluation.trajectory import TrajectoryError


# Below this peak of the normalised velocity cross-correlation the streams do not show one motion.
MIN_CORRELATION = 0.5


@dataclass
class TimingOffset:
    offset_ms: float         # estimate stamps minus truth stamps for the same physical instant
    sigma_ms: float
    axis: int
    correlation: float       # normalised peak of the velocity cross-correlation
    samples: int

    def to_json(self) -> dict:
        return {'offset_ms': self.offset_ms, 'sigma_ms': self.sigma_ms, 'axis': 'xyz'[self.axis],
                'correlation': self.correlation, 'samples': self.samples}


def estimate_offset(truth_stamps_ns, truth_positions, estimate_stamps_ns, estimate_positions, *,
                    axis: int | None = None, max_offset_ms: float = 500.0, grid_ms: float = 1.0) -> TimingOffset:
    """Offset such that estimate(t + offset) matches truth(t); ``axis`` None picks the most moving one."""
    ts = np.asarray(truth_stamps_ns, dtype=np.int64)
    es = np.asarray(estimate_stamps_ns, dtype=np.int64)
    tp = np.asarray(truth_positions, dtype=float).reshape(len(ts), -1)
    ep = np.asarray(estimate_positions, dtype=float).reshape(len(es), -1)
    if len(ts) < 10 or len(es) < 10:
        raise TrajectoryError(f'timing needs at least 10 samples per stream, got {len(ts)} and {len(es)}')
    t0 = max(ts[0], es[0])
    t1 = min(ts[-1], es[-1])
    if t1 - t0 < 4 * max_offset_ms * 1e6:
        raise TrajectoryError(f'the streams overlap for {(t1 - t0) * 1e-9:.2f} s, too short to search '
                              f'+-{max_offset_ms:g} ms')
    if axis is None:
        axis = int(np.argmax(np.var(np.diff(tp, axis=0), axis=0)))
    truth_s, est_s = (ts - t0) * 1e-9, (es - t0) * 1e-9
    truth_x, est_x = tp[:, axis], ep[:, axis]

    grid = np.arange(0.0, (t1 - t0) * 1e-9, grid_ms * 1e-3)
    v_truth = np.gradient(np.interp(grid, truth_s, truth_x), grid)
    v_est = np.gradient(np.interp(grid, est_s, est_x), grid)
    v_truth -= v_truth.mean()
    v_est -= v_est.mean()
    max_lag = int(round(max_offset_ms / grid_ms))
    lags = np.arange(-max_lag, max_lag + 1)
    core = slice(max_lag, len(grid) - max_lag)
    norm = np.linalg.norm(v_truth[core]) * np.linalg.norm(v_est[core]) or 1.0
    corr = np.array([np.dot(v_truth[core], np.roll(v_est, -lag)[core]) for lag in lags]) / norm
    coarse_s = lags[int(np.argmax(corr))] * grid_ms * 1e-3

    inner = (truth_s > truth_s[0] + max_offset_ms * 1e-3) & (truth_s < truth_s[-1] - max_offset_ms * 1e-3)
    t_eval, x_eval = truth_s[inner], truth_x[inner]

    def cost(offset_s):
        r = np.interp(t_eval + offset_s, est_s, est_x) - x_eval
        r -= r.mean()   # a constant position bias between the streams is not a time offset
        return float(r @ r)

    # Linear interpolation makes the grid velocities staircases of the sample period, whose
    # correlation is flat over about one period: the fine search must reach that far.
    period_s = max(np.median(np.diff(truth_s)), np.median(np.diff(est_s)))
    half_window_s = max(2 * grid_ms * 1e-3, 1.5 * period_s)
    peak = float(min(corr.max(), 1.0))
    if peak < MIN_CORRELATION:
        raise TrajectoryError(f'the streams\' velocities along {"xyz"[axis]} do not correlate (peak {peak:.2f}): '
                              'that axis hardly moves, or the streams do not see the same motion')
    offset_s = _fine_offset(cost, coarse_s, half_window_s, max_offset_ms * 1e-3)
    residual = np.interp(t_eval + offset_s, est_s, est_x) - x_eval
    residual -= residual.mean()
    velocity = np.gradient(np.interp(t_eval + offset_s, est_s, est_x), t_eval)
    dof = max(len(residual) - 2, 1)
    sigma_s = np.sqrt((residual @ residual) / dof / max(velocity @ velocity, 1e-300))
    return TimingOffset(offset_ms=offset_s * 1e3, sigma_ms=float(sigma_s * 1e3), axis=axis,
                        correlation=peak, samples=int(len(t_eval)))


def _fine_offset(cost, start_s: float, half_window_s: float, max_offset_s: float) -> float:
    """The offset minimising ``cost``, searched in windows of +-half_window_s from ``start_s``.

    The coarse peak of staircase velocities can sit a window or more off the minimum (over a long search
    the correlation's flat top shifts it): while the minimum lies on a window's edge, the window moves
    on to it. An offset at or past +-max_offset_s is refused: there the cost interpolates past the ends
    of the estimate stream, and a larger offset may be the true one.
    """
    centre_s = start_s
    for _ in range(int(np.ceil(2 * max_offset_s / half_window_s)) + 2):
        low, high = centre_s - half_window_s, centre_s + half_window_s
        offset_s = float(minimize_scalar(cost, bounds=(low, high), method='bounded', options={'xatol': 1e-7}).x)
        if abs(offset_s) >= max_offset_s:
            break
        if min(offset_s - low, high - offset_s) > 1e-5:
            return offset_s
        centre_s = offset_s
    raise TrajectoryError(f'the best offset lies at or beyond the +-{max_offset_s * 1e3:g} ms searched: '
                          'search wider (max_offset_ms)')
