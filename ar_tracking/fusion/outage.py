"""Vision-outage fallback: predict the offset between the aid (aligned GPS) and the vision pose.

While vision is good, each GPS fix is recorded with the vision-tracked position at its
stamp. When vision goes, a Gaussian process fitted on the recent offsets
p_vision - aligned(p_gps) predicts the offset forward, and the GPS fixes that carry the
pose through the outage are corrected by it. The GP's white-noise term absorbs the GPS
noise, its RBF term the slowly varying part (alignment residual, multipath, lever-arm
error); far from the data the prediction falls back to the mean offset rather than
extrapolating a trend. The raw pairs are kept (not offsets) so that a refitted alignment
applies to all of them.
"""
import warnings
from collections import deque

import numpy as np
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process.kernels import ConstantKernel, RBF, WhiteKernel
from threadpoolctl import threadpool_limits

# Predictions are made for this span at once and interpolated: one GP call per chunk
# instead of one per IMU-rate output.
CHUNK_S = 1.0
CHUNK_POINTS = 51


class OffsetPredictor:
    def __init__(self, window_s: float = 20.0, max_points: int = 60, length_scale_s: float = 5.0):
        self.window_s = window_s
        self.max_points = max_points
        self.length_scale_s = length_scale_s
        self._samples = deque()
        self._gp = None
        self._mean = np.zeros(3)

    def record(self, t_s: float, p_aid_raw, p_vision) -> None:
        self._samples.append((t_s, np.asarray(p_aid_raw, float), np.asarray(p_vision, float)))
        while self._samples and self._samples[0][0] < t_s - self.window_s:
            self._samples.popleft()
        self._gp = None

    def clear(self) -> None:
        self._samples.clear()
        self._gp = None

    @property
    def ready(self) -> bool:
        return len(self._samples) >= 5

    @property
    def fitted(self) -> bool:
        return self._gp is not None

    def fit(self, to_world) -> None:
        """Fit once at the start of an outage (ms), then predict cheaply during it.

        ``to_world`` maps raw aid positions (N, 3) into the vision world (the current alignment).
        """
        data = list(self._samples)
        if len(data) > self.max_points:
            data = [data[i] for i in np.linspace(0, len(data) - 1, self.max_points).astype(int)]
        t = np.array([d[0] for d in data])[:, None]
        y = np.array([d[2] for d in data]) - to_world(np.array([d[1] for d in data]))
        # GPS outliers (multipath jumps) must not bend the fit: drop offsets far from the
        # median by more than 5 robust sigmas (MAD), per axis.
        deviation = np.abs(y - np.median(y, axis=0))
        mad_sigma = 1.4826 * np.median(deviation, axis=0) + 1e-6
        keep = np.all(deviation <= 5 * mad_sigma, axis=1)
        if np.count_nonzero(keep) >= 5:
            t, y = t[keep], y[keep]
        self._t0 = t[-1, 0]
        self._mean = y.mean(axis=0)
        kernel = (ConstantKernel(1e-2, (1e-8, 1e3)) * RBF(self.length_scale_s, (0.1, 1e3))
                  + WhiteKernel(1e-3, (1e-10, 1e2)))
        self._gp = GaussianProcessRegressor(kernel=kernel, normalize_y=False, n_restarts_optimizer=0,
                                            random_state=0)
        # One BLAS thread: on matrices this small, threads contending for a busy machine made
        # the fit ten times slower (0.3 s instead of 0.03 s CPU), long enough to back up a 200 Hz IMU.
        with warnings.catch_warnings(), threadpool_limits(1):
            # A length scale at its bound is a legitimate answer (white offsets), not a failure.
            warnings.simplefilter('ignore', ConvergenceWarning)
            self._gp.fit(t - self._t0, y - self._mean)
        self._chunk_t = np.array([np.inf])
        self._chunk_y = None

    def predict(self, t_s: float) -> np.ndarray:
        t = t_s - self._t0
        if not (self._chunk_t[0] <= t <= self._chunk_t[-1]):
            self._chunk_t = np.linspace(t, t + CHUNK_S, CHUNK_POINTS)
            with threadpool_limits(1):
                self._chunk_y = self._gp.predict(self._chunk_t[:, None])
        return self._mean + np.array([np.interp(t, self._chunk_t, self._chunk_y[:, k]) for k in range(3)])
