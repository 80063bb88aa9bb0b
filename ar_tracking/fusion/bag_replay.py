"""Fuse a recorded bag: its messages through the fusion node's adapters and feeder, in the bag's log order.

Late messages are thus re-filtered exactly as they would be live. ``ar-tracking fuse-bag`` reports the result;
``calibrate gps-camera`` aligns the fixes it collects with the fused trajectory.
"""
import sys
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from ar_tracking.bag import open_bag
from ar_tracking.errors import ArTrackingError
from ar_tracking.fusion.engine import FusionEngine
from ar_tracking.fusion.feed import FusionFeeder
from ar_tracking.fusion.params import engine_config, vision_target_poses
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


def fuse_bag(path, params: dict, progress: bool = True, collect_gps_topic: str = '',
             desc: str = 'fuse-bag') -> FuseResult:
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
        for record in tqdm(bag.messages(topics=list(handlers)), total=total, desc=desc, unit='msg',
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
