"""Pose topics of a bag as a Trajectory (PoseStamped, PoseWithCovarianceStamped, Odometry, TransformStamped)."""
import numpy as np

from ar_tracking.bag import open_bag
from ar_tracking.evaluation.trajectory import Trajectory, TrajectoryError
from msg_adapters import MessageError
from msg_adapters import pose as pose_adapters

POSE_READERS = {
    'geometry_msgs/msg/PoseStamped': pose_adapters.pose_stamped_to_pose,
    'geometry_msgs/msg/PoseWithCovarianceStamped': pose_adapters.pose_with_covariance_to_pose,
    'nav_msgs/msg/Odometry': lambda msg: pose_adapters.odometry_to_state(msg).pose,
    'geometry_msgs/msg/TransformStamped': pose_adapters.transform_stamped_to_pose,
}


def read_bag_trajectory(path, topic: str) -> Trajectory:
    """Header stamps, not log times: evaluation compares acquisition instants."""
    bag = open_bag(path)
    types = {t.name: t.msgtype for t in bag.topics}
    if topic not in types:
        raise TrajectoryError(f'{path}: no topic {topic!r} (topics: {", ".join(sorted(types))})')
    reader = POSE_READERS.get(types[topic])
    if reader is None:
        raise TrajectoryError(f'{path}: topic {topic!r} is {types[topic]}, not a pose type '
                              f'({", ".join(POSE_READERS)})')
    stamps, matrices, refused = [], [], []
    for record in bag.messages(topics=[topic]):
        try:
            pose = reader(record.message)
        except MessageError as exc:
            # One bad message (a NaN quaternion) is excluded and counted, not the end of the read.
            refused.append((record.log_time_ns, str(exc)))
            continue
        stamps.append(pose.stamp_ns)
        matrices.append(pose.T)
    if not stamps:
        why = f'; all {len(refused)} refused, first: {refused[0][1]}' if refused else ''
        raise TrajectoryError(f'{path}: topic {topic!r} holds no usable pose messages{why}')
    trajectory = Trajectory.from_matrices(np.array(stamps), np.array(matrices), name=topic)
    trajectory.excluded_nonfinite += len(refused)
    return trajectory
