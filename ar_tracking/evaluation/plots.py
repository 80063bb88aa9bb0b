"""PNG figures of an evaluation: per-axis errors over time (as in the study's figures) and histograms."""
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

from ar_tracking.evaluation.metrics import Evaluation  # noqa: E402


def plot_evaluation(evaluation: Evaluation, out_dir, title: str = '') -> list:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t = evaluation.stamps_s - evaluation.stamps_s[0]
    written = []

    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for k, name in enumerate('xyz'):
        axes[0].plot(t, evaluation.translation_error[:, k] * 1000, label=name)
    axes[0].set_ylabel('translation error [mm]')
    axes[0].legend(loc='upper right')
    for k, name in enumerate(('roll', 'pitch', 'yaw')):
        axes[1].plot(t, evaluation.rpy_error_deg[:, k], label=name)
    axes[1].set_ylabel('rotation error [deg]')
    axes[1].set_xlabel('time [s]')
    axes[1].legend(loc='upper right')
    fig.suptitle(f'{title}  ATE rmse {evaluation.ate["rmse"] * 1000:.2f} mm'.strip())
    fig.tight_layout()
    written.append(out_dir / 'errors_over_time.png')
    fig.savefig(written[-1], dpi=100)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
    axes[0].hist(np.linalg.norm(evaluation.translation_error, axis=1) * 1000, bins=40)
    axes[0].set_xlabel('translation error [mm]')
    axes[1].hist(np.linalg.norm(evaluation.rpy_error_deg, axis=1), bins=40)
    axes[1].set_xlabel('rotation error [deg]')
    fig.suptitle(title)
    fig.tight_layout()
    written.append(out_dir / 'error_histograms.png')
    fig.savefig(written[-1], dpi=100)
    plt.close(fig)
    return written
