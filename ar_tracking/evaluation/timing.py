"""Time offset between two streams observing the same motion.

Coarse: cross-correlation of the velocities (sharper than positions) on a uniform grid.
Fine: least squares of one stream against the other, interpolated, over the offset alone.
Uncertainty: the Gauss-Newton standard error sigma_residual / sqrt(sum(velocity^2)).
"""
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from ar_tracking.evaluation.trajectory import TrajectoryError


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
    fine = minimize_scalar(cost, bounds=(coarse_s - half_window_s, coarse_s + half_window_s),
                           method='bounded', options={'xatol': 1e-7})
    offset_s = float(fine.x)
    residual = np.interp(t_eval + offset_s, est_s, est_x) - x_eval
    residual -= residual.mean()
    velocity = np.gradient(np.interp(t_eval + offset_s, est_s, est_x), t_eval)
    dof = max(len(residual) - 2, 1)
    sigma_s = np.sqrt((residual @ residual) / dof / max(velocity @ velocity, 1e-300))
    return TimingOffset(offset_ms=offset_s * 1e3, sigma_ms=float(sigma_s * 1e3), axis=axis,
                        correlation=float(min(corr.max(), 1.0)), samples=int(len(t_eval)))
