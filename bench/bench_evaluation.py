"""evaluate() on 100k pose pairs (target: under 5 s)."""
import time

import numpy as np
from scipy.spatial.transform import Rotation

from ar_tracking.evaluation.metrics import evaluate
from ar_tracking.evaluation.trajectory import Trajectory


def main():
    n = 100_000
    rng = np.random.default_rng(0)
    t = np.arange(n) * 0.01
    truth = Trajectory((t * 1e9).astype(np.int64), np.column_stack([np.cos(t), np.sin(t), 0.01 * t]),
                       Rotation.from_rotvec(np.column_stack([0 * t, 0 * t, t])).as_quat())
    est = Trajectory(truth.stamps_ns + 1_000_000, truth.positions + rng.normal(scale=0.01, size=(n, 3)),
                     truth.quats_xyzw)
    start = time.perf_counter()
    result = evaluate(est, truth, align='se3')
    elapsed = time.perf_counter() - start
    print(f'evaluate: {result.ate["pairs"]} pairs in {elapsed:.2f} s (target < 5 s), ATE rmse {result.ate["rmse"]:.4f} m')


if __name__ == '__main__':
    main()
