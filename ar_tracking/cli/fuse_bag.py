"""`ar-tracking fuse-bag BAG --params FILE`: run the fusion filter over a bag and report the result.

The bag's messages go through the same adapters and feeder as the fusion node's, in the
bag's log order, so late messages are re-filtered exactly as they would be live.
"""
import sys
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from ar_tracking.bag import open_bag
from ar_tracking.cli.main import png_path, print_json
from ar_tracking.errors import ArTrackingError
from ar_tracking.fusion.engine import FusionEngine
from ar_tracking.fusion.feed import FusionFeeder
from ar_tracking.fusion.params import engine_config, load_params, vision_target_poses
from ar_tracking.geometry.transforms import matrix_to_quat_xyzw
from msg_adapters.imu import imu_to_sample
from msg_adapters.navsat import navsat_to_fix
from msg_adapters.pose import odometry_to_state, pose_with_covariance_to_pose


# The message type each input role reads.
ROLE_TYPES = {'imu': 'sensor_msgs/msg/Imu', 'odom': 'nav_msgs/msg/Odometry', 'gps': 'sensor_msgs/msg/NavSatFix',
              'vision': 'geometry_msgs/msg/PoseWithCovarianceStamped'}


@dataclass
class FuseResult:
    outputs: list = field(default_factory=list)        # FusedOutput at IMU rate
    gps_fixes: list = field(default_factory=list)      # every GnssFix read (used or not)
    counts: dict = field(default_factory=dict)
    rejected: Counter = field(default_factory=Counter)
    errors: dict = field(default_factory=dict)         # kind -> last reason

    def positions(self) -> tuple[np.ndarray, np.ndarray]:
        stamps = np.array([o.stamp_ns for o in self.outputs], dtype=np.int64)
        return stamps, np.array([o.T_world_output[:3, 3] for o in self.outputs]).reshape(-1, 3)


def fuse_bag(path, params: dict, progress: bool = True, collect_gps_topic: str = '') -> FuseResult:
    """Fuse a bag; ``collect_gps_topic`` also keeps that topic's fixes (fused only if it is gps_topic)."""
    engine = FusionEngine(engine_config(params))
    feeder = FusionFeeder(engine, use_imu_orientation=bool(params['use_imu_orientation']),
                          world_frame=str(params['world_frame']), vision_target_poses=vision_target_poses(params))
    handlers = {}

    def role(topic: str, kind: str, handle) -> None:
        if topic in handlers and handlers[topic][0] != kind:
            raise ArTrackingError(f'topic {topic!r} is given two roles, {handlers[topic][0]} and {kind}')
        handlers[topic] = (kind, handle)

    if params['imu_topic']:
        role(params['imu_topic'], 'imu', lambda r: feeder.imu(imu_to_sample(r.message)))
    if params['odom_topic']:
        role(params['odom_topic'], 'odom', lambda r: feeder.odometry(odometry_to_state(r.message)))
    result = FuseResult()

    def gps(record, fused: bool):
        fix = navsat_to_fix(record.message)
        result.gps_fixes.append(fix)
        return feeder.gps(fix) if fused else None

    for topic in {params['gps_topic'], collect_gps_topic} - {''}:
        role(topic, 'gps', lambda r, f=topic == params['gps_topic']: gps(r, f))
    for topic in params['vision_topics']:
        if topic:
            role(topic, 'vision', lambda r, t=topic: feeder.vision(t, pose_with_covariance_to_pose(r.message)))
    with open_bag(path) as bag:
        present = {t.name: t.msgtype for t in bag.topics}
        missing = sorted(t for t in handlers if t not in present)
        if missing:
            raise ArTrackingError(f'{path}: topic(s) {missing} not in the bag (it has {sorted(present)})')
        for topic, (kind, _) in handlers.items():
            if present[topic] != ROLE_TYPES[kind]:
                raise ArTrackingError(f'{path}: topic {topic!r} holds {present[topic]}, not the {ROLE_TYPES[kind]} '
                                      f'a {kind} input needs')
        total = sum(t.count for t in bag.topics if t.name in handlers)
        for record in tqdm(bag.messages(topics=list(handlers)), total=total, desc='fuse-bag', unit='msg',
                           file=sys.stderr, disable=not progress):
            kind, handle = handlers[record.topic]
            try:
                out = handle(record)
            except ArTrackingError as exc:
                result.rejected[kind] += 1
                result.errors[kind] = str(exc)
                continue
            if out is not None:
                result.outputs.append(out)
    result.counts = dict(engine.counts)
    return result


def add_arguments(parser) -> None:
    parser.add_argument('bag', help='bag: rosbag2 folder, .db3/.mcap file or ROS 1 .bag')
    parser.add_argument('--params', required=True, help='ROS 2 params file with a "fusion:" section')
    parser.add_argument('--plot', type=png_path, metavar='PNG',
                        help='write the fused trajectory (and GPS, if any) here')
    parser.add_argument('--json', action='store_true', help='print one JSON document on stdout')


def _plot(result: FuseResult, path: str) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    _, p = result.positions()
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.plot(p[:, 0], p[:, 1], label='fused')
    ax.plot(p[-1, 0], p[-1, 1], 'o', label='last')
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_aspect('equal')
    ax.legend()
    ax.grid(True)
    fig.savefig(path, dpi=100, bbox_inches='tight')
    plt.close(fig)


def run(args) -> int:
    params = load_params(args.params)
    result = fuse_bag(args.bag, params)
    if not result.outputs:
        raise ArTrackingError(f'{args.bag}: no fused output (no usable {params["imu_topic"]!r} samples?)')
    last = result.outputs[-1]
    counts = result.counts
    document = {
        'final': {'stamp': last.stamp_ns * 1e-9, 'stamp_ns': int(last.stamp_ns),
                  'position': [round(float(x), 6) for x in last.T_world_output[:3, 3]],
                  'orientation_xyzw': [round(float(x), 9) for x in matrix_to_quat_xyzw(last.T_world_output[:3, :3])],
                  'source': last.source},
        'updates': {k: v for k, v in sorted(counts.items()) if not k.startswith('gated_')},
        'rejected': {**{k: v for k, v in sorted(counts.items()) if k.startswith('gated_')},
                     **{f'invalid_{k}': v for k, v in sorted(result.rejected.items())}},
        'rejected_reasons': result.errors,
        'outputs': len(result.outputs),
    }
    if args.plot:
        _plot(result, args.plot)
        document['plot'] = args.plot
    if args.json:
        print_json(document)
    else:
        f = document['final']
        print(f'final {f["stamp"]:.3f} s  position {f["position"]}  orientation_xyzw {f["orientation_xyzw"]}')
        print(f'updates {document["updates"]}')
        print(f'rejected {document["rejected"]}')
    return 0
