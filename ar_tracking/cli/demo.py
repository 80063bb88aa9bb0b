"""`ar-tracking demo`: the bundled demo bag through the whole stack, judged against its mocap truth.

Writes overlay.mp4, contact_sheet.png, errors.png, report.md and report.json to --out.
"""
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from ar_tracking.bag import open_bag
from ar_tracking.cli.main import print_json
from ar_tracking.demo import report
from ar_tracking.demo.run import run_graph_over_bag
from ar_tracking.errors import ArTrackingError, read_yaml
from ar_tracking.resources import data_path
from ar_tracking.sim.bag_output import scenario_from_bag
from msg_adapters.image import compressed_to_bgr
from msg_adapters.time import header_fields

OUTPUTS = {'/overlay/image/compressed': 'sensor_msgs/msg/CompressedImage', '/fusion/odom': 'nav_msgs/msg/Odometry'}


def add_arguments(parser) -> None:
    parser.add_argument('--out', default='out', help='output folder (default: out/)')
    parser.add_argument('--config', help='demo configuration YAML (default: the bundled params/demo/demo.yaml)')
    parser.add_argument('--bag', help='bag to replay instead of the configured one')
    parser.add_argument('--json', action='store_true', help='print report.json on stdout')


def _load_config(args) -> dict:
    path = Path(args.config) if args.config else data_path('params/demo/demo.yaml')
    config = read_yaml(path, what='demo configuration')
    for key in ('bag', 'graph', 'targets', 'inputs', 'target_topics'):
        if key not in config:
            raise ArTrackingError(f'{path}: missing key {key!r}')
    config['bag'] = Path(args.bag) if args.bag else path.parent / config['bag']
    config['graph'] = path.parent / config['graph']
    return config


def run(args) -> int:
    config = _load_config(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    bag = open_bag(config['bag'])
    scenario = scenario_from_bag(bag)
    started = time.perf_counter()
    print(f'demo: replaying {config["bag"]} through {config["graph"]}', file=sys.stderr)
    outputs = dict(OUTPUTS, **{t: 'visualization_msgs/msg/MarkerArray' for t in config['target_topics']})
    result = run_graph_over_bag(config['graph'], config['bag'], outputs, topics=config['inputs'],
                                header_stamp_of=lambda record: header_fields(record.message)[0])

    judged = report.evaluate_run(config['bag'], scenario, result.tracker_trajectories(config['target_topics']),
                                 result.odometry_trajectory('/fusion/odom'), config['targets'])
    if judged.fused is None:
        raise ArTrackingError('the fusion published no pose: nothing to judge the fused camera pose against')
    trackers, fused_doc, fused_eval = judged.trackers, judged.fused, judged.fused_evaluation
    outages_s = judged.outages_s
    frame_stamps = scenario.frame_times_ns()

    overlays = result.messages.get('/overlay/image/compressed', [])
    arrivals = [(header_fields(msg)[0], arrived) for arrived, msg in overlays]
    latency = report.latency_stats(result.image_published_ns, arrivals)
    frames = report.write_video(out / 'overlay.mp4', (compressed_to_bgr(msg) for _, msg in overlays),
                                scenario.imaging.rate_hz)
    by_stamp = {stamp: msg for (stamp, _), (_, msg) in zip(arrivals, overlays)}
    panels = []
    for label, t_s in _sheet_times(outages_s, scenario.duration_s):
        stamp = int(frame_stamps[np.argmin(np.abs(frame_stamps * 1e-9 - t_s))])
        if stamp in by_stamp:
            panels.append((f'{label}  t = {stamp * 1e-9:.1f} s', compressed_to_bgr(by_stamp[stamp])))
    if panels:
        cv2.imwrite(str(out / 'contact_sheet.png'), report.contact_sheet(panels))
    report.plot_errors(trackers, fused_eval, outages_s, out / 'errors.png')

    document = {'bag': str(config['bag']), 'frames': frames,
                'trackers': {t.name: t.to_json() for t in trackers}, 'fused': fused_doc, 'latency_ms': latency,
                'wall_s': time.perf_counter() - started, 'diagnostics': result.diagnostics}
    report.write_report(out, document, trackers)
    if args.json:
        print_json(document)
    else:
        print(f'{"tracker":<14} {"ATE mm":>9} {"err %dist":>9} {"rot deg":>8} {"tracked":>8}')
        for t in trackers:
            ate = '-' if t.ate_m is None else f'{t.ate_m * 1000:9.2f}'
            pct = '-' if t.median_err_pct_of_distance is None else f'{t.median_err_pct_of_distance:9.3f}'
            rot = '-' if t.median_rot_deg is None else f'{t.median_rot_deg:8.3f}'
            print(f'{t.name:<14} {ate:>9} {pct:>9} {rot:>8} {t.tracked_fraction * 100:7.1f}%')
        outage = fused_doc['max_err_m_during_outage']
        print(f'{"fused":<14} {fused_doc["ate_m"] * 1000:9.2f} {"":>9} {fused_doc["median_rot_deg"]:8.3f}   '
              f'outage max {"-" if outage is None else f"{outage * 1000:.1f} mm"}')
        print(f'latency p50 {latency["p50"]:.1f} ms, p95 {latency["p95"]:.1f} ms; {frames} frames in '
              f'{document["wall_s"]:.0f} s; wrote {out}/overlay.mp4, contact_sheet.png, errors.png, report.md')
    return 0


def _sheet_times(outages_s, duration_s):
    """Plain tracking, occlusion starting, deep in the outage, recovery (or evenly spaced without outage)."""
    if not outages_s:
        return [(f'frame {k}', duration_s * (k + 0.5) / 4) for k in range(4)]
    start, end = outages_s[0]
    return [('tracking', start / 2), ('occlusion begins', start + 0.3), ('outage', (start + end) / 2),
            ('recovery', min(end + 1.0, duration_s - 0.1))]
