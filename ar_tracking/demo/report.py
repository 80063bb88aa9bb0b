"""The demo's report: tracker and fused errors against motion-capture truth, latency, pictures.

No ROS: takes trajectories, a simulated bag's scenario and its mocap, images; writes JSON,
markdown, PNG and MP4. ``ar-tracking demo`` and ``ar-tracking scenarios`` both judge with it.
"""
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ar_tracking.evaluation.bag_trajectory import read_bag_trajectory
from ar_tracking.evaluation.interpolate import relative_truth
from ar_tracking.evaluation.metrics import evaluate
from ar_tracking.evaluation.trajectory import Trajectory, TrajectoryError
from ar_tracking.sim.bag_output import mocap_topic

# Truth is interpolated between mocap samples at most this far apart.
MOCAP_MAX_GAP_NS = 25_000_000


@dataclass
class TrackerResult:
    name: str
    ate_m: float | None
    median_rot_deg: float | None
    median_err_pct_of_distance: float | None
    tracked_fraction: float
    frames_tracked: int
    frames_visible: int
    evaluation: object = None

    def to_json(self) -> dict:
        return {'ate_m': self.ate_m, 'median_rot_deg': self.median_rot_deg,
                'median_err_pct_of_distance': self.median_err_pct_of_distance,
                'tracked_fraction': self.tracked_fraction, 'frames_tracked': self.frames_tracked,
                'frames_visible': self.frames_visible}


def evaluate_tracker(name: str, estimate: Trajectory, truth_camera: Trajectory, truth_target: Trajectory,
                     visible_stamps_ns) -> TrackerResult:
    """``estimate``: T_camera_target per frame; truth from mocap (T_mocap_camera, T_mocap_target).

    ``tracked_fraction`` is over the frames where the target is in view and not fully occluded.
    """
    visible = set(int(s) for s in visible_stamps_ns)
    tracked = len(visible & set(int(s) for s in estimate.stamps_ns))
    fraction = tracked / len(visible) if visible else 0.0
    if len(estimate) == 0:
        return TrackerResult(name, None, None, None, fraction, tracked, len(visible))
    truth_rel, covered = relative_truth(truth_camera, truth_target, estimate.stamps_ns, MOCAP_MAX_GAP_NS)
    if not covered.any():
        raise TrajectoryError(f'{name}: no tracker stamp is covered by the mocap truth')
    result = evaluate(estimate.subset(covered), truth_rel, align='none', max_dt_ns=0)
    # The trackers' accuracy targets are relative: error as a share of the distance to the camera.
    relative = np.linalg.norm(result.translation_error, axis=1) / np.linalg.norm(truth_rel.positions, axis=1)
    return TrackerResult(name, result.ate['rmse'], result.rotation_deg['median'], float(np.median(relative) * 100),
                         fraction, tracked, len(visible), result)


@dataclass
class RunEvaluation:
    trackers: list            # TrackerResult per configured target
    fused: dict | None        # evaluate_fused's summary; None when the fusion published nothing
    fused_evaluation: object
    outages_s: list           # (start_s, end_s) of the scenario's total occlusions


def full_outages_s(scenario) -> list:
    """(start_s, end_s) of the scenario's occluders that hide every target completely."""
    return [(p.start_s, p.end_s) for p in scenario.patches if p.fraction >= 1.0]


def in_view(scenario, body: str, t_ns: int) -> bool:
    """The body's origin is in front of the camera and projects inside the image."""
    p = scenario.T_camera_object(body, t_ns)[:3, 3]
    if p[2] <= 0.05:
        return False
    u, v = scenario.camera_model.project(p[None])[0]
    return 0 <= u < scenario.camera_model.width and 0 <= v < scenario.camera_model.height


def evaluate_run(bag_path, scenario, estimates: dict, fused: Trajectory, targets: dict) -> RunEvaluation:
    """The trackers' ``estimates`` {name: T_camera_target Trajectory} and the ``fused`` T_world_camera
    against the mocap truth of the simulated bag at ``bag_path``; ``targets`` maps tracker target
    name -> scenario body. A target counts as visible on frames where it is in view and not in a
    total occlusion."""
    truth_camera = read_bag_trajectory(bag_path, mocap_topic('camera'))
    frame_stamps = scenario.frame_times_ns()
    outages_s = full_outages_s(scenario)
    in_outage = np.zeros(len(frame_stamps), bool)
    for start_s, end_s in outages_s:
        in_outage |= (frame_stamps * 1e-9 >= start_s) & (frame_stamps * 1e-9 < end_s)
    trackers = []
    for name, body in targets.items():
        visible = np.array([in_view(scenario, body, int(t)) for t in frame_stamps]) & ~in_outage
        estimate = estimates.get(name, Trajectory([], np.zeros((0, 3)), np.zeros((0, 4)), name=name))
        truth_body = read_bag_trajectory(bag_path, mocap_topic(body))
        trackers.append(evaluate_tracker(name, estimate, truth_camera, truth_body, frame_stamps[visible]))
    if len(fused) == 0:
        return RunEvaluation(trackers, None, None, outages_s)
    T_world_mocap = np.linalg.inv(scenario.mocap.T_mocap_world)
    truth_world = Trajectory.from_matrices(truth_camera.stamps_ns, T_world_mocap @ truth_camera.matrices(),
                                           name='camera in world')
    fused_doc, fused_eval = evaluate_fused(fused, truth_world, outages_s)
    return RunEvaluation(trackers, fused_doc, fused_eval, outages_s)


def evaluate_fused(fused: Trajectory, truth_camera_world: Trajectory, outages_s) -> dict:
    """Fused T_world_camera against truth in the same world; the largest error inside each outage."""
    result = evaluate(fused, truth_camera_world, align='none', max_dt_ns=MOCAP_MAX_GAP_NS, interpolate=True)
    errors = np.linalg.norm(result.translation_error, axis=1)
    during = np.zeros(len(errors), bool)
    for start_s, end_s in outages_s:
        during |= (result.stamps_s >= start_s) & (result.stamps_s < end_s)
    return {'ate_m': result.ate['rmse'], 'median_rot_deg': result.rotation_deg['median'],
            'max_err_m_during_outage': float(errors[during].max()) if during.any() else None,
            'pairs': result.ate['pairs']}, result


def latency_stats(published_ns: dict, arrivals: list) -> dict:
    """p50/p95 in ms from each frame's publication to the arrival of its overlay; ``arrivals`` (stamp, ns)."""
    samples = [(arrived - published_ns[stamp]) * 1e-6 for stamp, arrived in arrivals if stamp in published_ns]
    if not samples:
        return {'p50': None, 'p95': None, 'samples': 0}
    return {'p50': float(np.percentile(samples, 50)), 'p95': float(np.percentile(samples, 95)),
            'samples': len(samples)}


def contact_sheet(panels: list, columns: int = 2, width: int = 640) -> np.ndarray:
    """A grid of (label, BGR image) panels, each captioned."""
    tiles = []
    for label, image in panels:
        h = int(round(image.shape[0] * width / image.shape[1]))
        tile = cv2.resize(image, (width, h), interpolation=cv2.INTER_AREA)
        caption = np.full((30, width, 3), 24, np.uint8)
        cv2.putText(caption, label, (8, 21), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(np.vstack([caption, tile]))
    while len(tiles) % columns:
        tiles.append(np.zeros_like(tiles[0]))
    rows = [np.hstack(tiles[k:k + columns]) for k in range(0, len(tiles), columns)]
    return np.vstack(rows)


def write_video(path, frames, fps: float) -> int:
    """H.264 MP4 from BGR frames through the ffmpeg that imageio-ffmpeg ships."""
    import imageio_ffmpeg

    writer = None
    count = 0
    for frame in frames:
        if writer is None:
            h, w = frame.shape[:2]
            writer = imageio_ffmpeg.write_frames(str(path), (w, h), fps=fps, codec='libx264', pix_fmt_in='bgr24',
                                                 quality=7, macro_block_size=8, ffmpeg_log_level='error')
            writer.send(None)
        writer.send(np.ascontiguousarray(frame))
        count += 1
    if writer is not None:
        writer.close()
    return count


def plot_errors(trackers: list, fused_eval, outages_s, path, title: str | None = None) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    for tr in trackers:
        if tr.evaluation is None:
            continue
        e = tr.evaluation
        axes[0].plot(e.stamps_s, np.linalg.norm(e.translation_error, axis=1) * 1000, '.', ms=3, label=tr.name)
        axes[1].plot(e.stamps_s, np.linalg.norm(e.rpy_error_deg, axis=1), '.', ms=3, label=tr.name)
    if fused_eval is not None:
        axes[0].plot(fused_eval.stamps_s, np.linalg.norm(fused_eval.translation_error, axis=1) * 1000, '-', lw=1,
                     label='fused (camera in world)')
        axes[1].plot(fused_eval.stamps_s, np.linalg.norm(fused_eval.rpy_error_deg, axis=1), '-', lw=1, label='fused')
    for ax in axes:
        for start, end in outages_s:
            ax.axvspan(start, end, color='0.85', zorder=0)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel('position error [mm]')
    axes[0].set_yscale('log')
    axes[1].set_ylabel('rotation error [deg]')
    axes[1].set_yscale('log')
    axes[1].set_xlabel('time [s] (grey: every target occluded)')
    axes[0].legend(loc='best', fontsize=8, framealpha=0.6)
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_report(out_dir: Path, document: dict, trackers: list) -> None:
    (out_dir / 'report.json').write_text(json.dumps(document, indent=2, allow_nan=False) + '\n')
    lines = ['# ar_tracking demo report', '',
             f'Bag: `{document["bag"]}`, {document["frames"]} frames; truth: the bag\'s motion capture.', '',
             '| tracker | ATE [mm] | median error [% of distance] | median rotation error [deg] | '
             'tracked (of visible frames) |',
             '|---|---|---|---|---|']
    for tr in trackers:
        ate = '-' if tr.ate_m is None else f'{tr.ate_m * 1000:.2f}'
        rot = '-' if tr.median_rot_deg is None else f'{tr.median_rot_deg:.3f}'
        pct = '-' if tr.median_err_pct_of_distance is None else f'{tr.median_err_pct_of_distance:.2f}'
        lines.append(f'| {tr.name} | {ate} | {pct} | {rot} | {tr.tracked_fraction * 100:.1f} % '
                     f'({tr.frames_tracked}/{tr.frames_visible}) |')
    fused = document['fused']
    outage = fused.get('max_err_m_during_outage')
    lines += ['', f'Fused camera pose: ATE {fused["ate_m"] * 1000:.2f} mm, median rotation error '
                  f'{fused["median_rot_deg"]:.3f} deg, largest error during the outage '
                  f'{"-" if outage is None else f"{outage * 1000:.1f} mm"}.',
              f'Latency (frame published -> overlay received, one process): p50 '
              f'{document["latency_ms"]["p50"]:.1f} ms, p95 {document["latency_ms"]["p95"]:.1f} ms.', '',
              '![errors](errors.png)', '', '![contact sheet](contact_sheet.png)', '']
    (out_dir / 'report.md').write_text('\n'.join(lines))
