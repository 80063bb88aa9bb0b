"""`ar-tracking calibrate imu-camera BAG`: the IMU -> camera rotation R_CI from paired rotations.

The raw IMU runs through the imu_ekf core (orientation R_GI and gyro bias); each camera
pose (a tracker's target pose in the camera, or the camera's pose in a fixed frame, e.g.
motion capture) is paired with the IMU sample nearest its stamp. Relative rotations between
poses --step-s apart share their axis up to R_CI; the IMU's come from the bias-corrected
gyro. R_GW follows, so that R_CW = R_CI R_IG R_GW gives the camera orientation from the
IMU alone.
"""
import sys

import numpy as np
from tqdm import tqdm

from ar_tracking.bag import open_bag
from ar_tracking.cli.main import number, print_json, warn
from ar_tracking.errors import ArTrackingError
from ar_tracking.fusion.alignment import POSE_CONVENTIONS, align_imu_camera_poses
from ar_tracking.fusion.imu_ekf import ImuEkf, ImuEkfConfig
from ar_tracking.geometry.transforms import matrix_to_quat_xyzw, quat_xyzw_to_matrix, rpy_from_matrix
from msg_adapters.imu import imu_to_sample
from msg_adapters.pose import pose_stamped_to_pose, pose_with_covariance_to_pose

POSE_READERS = {'geometry_msgs/msg/PoseStamped': pose_stamped_to_pose,
                'geometry_msgs/msg/PoseWithCovarianceStamped': pose_with_covariance_to_pose}


# Above this RMS the poses do not fit one R_CI. On the 20 s simulator walk a consistent fit leaves
# 0.07 deg (mocap) and 0.51 deg (15 Hz poses with 0.2 deg noise per axis); the same poses read in the
# wrong convention leave 2.2-2.3 deg.
CONSISTENT_RESIDUAL_DEG = 1.0


def add_arguments(parser) -> None:
    parser.add_argument('bag', help='bag with a raw IMU and camera poses')
    parser.add_argument('--imu-topic', default='/imu/data_raw', help='sensor_msgs/Imu (default /imu/data_raw)')
    parser.add_argument('--pose-topic', required=True,
                        help='PoseStamped or PoseWithCovarianceStamped: a target in the camera, or the camera '
                             'in a fixed frame (see --convention)')
    parser.add_argument('--convention', choices=POSE_CONVENTIONS, default='target-in-camera',
                        help='what the pose topic gives (default target-in-camera, as the trackers publish)')
    parser.add_argument('--step-s', type=number(0, low_open=True), default=0.3,
                        help='time between the two poses of a relative rotation, s (default 0.3)')
    parser.add_argument('--rate-hz', type=number(0, low_open=True), default=200.0, help='configured IMU rate (default 200)')
    parser.add_argument('--json', action='store_true', help='print one JSON document on stdout')


def read_streams(path, imu_topic: str, pose_topic: str, rate_hz: float):
    """(imu stamps, gyro, orientations R_GI, final gyro bias, pose stamps, camera poses as read)."""
    ekf = ImuEkf(ImuEkfConfig(rate_hz=rate_hz))
    imu_stamps, gyro, R_GI, pose_stamps, poses = [], [], [], [], []
    rejected = 0
    with open_bag(path) as bag:
        types = {t.name: t.msgtype for t in bag.topics}
        for topic in (imu_topic, pose_topic):
            if topic not in types:
                raise ArTrackingError(f'{path}: topic {topic!r} not in the bag (it has {sorted(types)})')
        if types[imu_topic] != 'sensor_msgs/msg/Imu':
            raise ArTrackingError(f'{imu_topic}: {types[imu_topic]} is not a sensor_msgs/Imu')
        if types[pose_topic] not in POSE_READERS:
            raise ArTrackingError(f'{pose_topic}: {types[pose_topic]} is not a PoseStamped or '
                                  'PoseWithCovarianceStamped')
        total = sum(t.count for t in bag.topics if t.name in (imu_topic, pose_topic))
        for record in tqdm(bag.messages(topics=[imu_topic, pose_topic]), total=total, desc='imu-camera',
                           unit='msg', file=sys.stderr):
            try:
                if record.topic == imu_topic:
                    sample = imu_to_sample(record.message)
                    if sample.angular_velocity is None or sample.linear_acceleration is None:
                        raise ArTrackingError('Imu without rates or accelerations')
                    out = ekf.add_imu(sample.stamp_ns, sample.angular_velocity, sample.linear_acceleration)
                    imu_stamps.append(sample.stamp_ns)
                    gyro.append(sample.angular_velocity)
                    R_GI.append(quat_xyzw_to_matrix(out.orientation_xyzw))
                else:
                    pose = POSE_READERS[types[pose_topic]](record.message)
                    pose_stamps.append(pose.stamp_ns)
                    poses.append(pose.T)
            except ArTrackingError:
                rejected += 1
    if len(imu_stamps) < 2 or len(pose_stamps) < 3:
        raise ArTrackingError(f'{path}: {len(imu_stamps)} IMU samples and {len(pose_stamps)} poses, too few')
    return (np.array(imu_stamps), np.array(gyro), np.array(R_GI), ekf.orientation.bias.copy(),
            np.array(pose_stamps), np.array(poses), rejected)


def run(args) -> int:
    imu_stamps, gyro, R_GI, bias, pose_stamps, poses, rejected = read_streams(
        args.bag, args.imu_topic, args.pose_topic, args.rate_hz)
    order = np.argsort(imu_stamps)
    imu_stamps, gyro, R_GI = imu_stamps[order], gyro[order], R_GI[order]
    inside = (pose_stamps >= imu_stamps[0]) & (pose_stamps <= imu_stamps[-1])
    streams = (imu_stamps, gyro, R_GI, bias, pose_stamps[inside], poses[inside])
    result = align_imu_camera_poses(*streams, args.convention, args.step_s)
    document = {
        'R_CI': result.R_CI.round(9).tolist(),
        'R_CI_quat_xyzw': matrix_to_quat_xyzw(result.R_CI).round(9).tolist(),
        'R_CI_rpy_deg': np.degrees(rpy_from_matrix(result.R_CI)).round(4).tolist(),
        'R_GW': result.R_GW.round(9).tolist(),
        'residual_rms_deg': round(result.rms_deg, 4),
        'pairs': result.n_pairs,
        'poses': int(np.count_nonzero(inside)),
        'imu_samples': int(len(imu_stamps)),
        'rejected_messages': rejected,
        'gyro_bias_rad_s': bias.round(6).tolist(),
    }
    if result.rms_deg > CONSISTENT_RESIDUAL_DEG:
        other = next(c for c in POSE_CONVENTIONS if c != args.convention)
        other_rms = align_imu_camera_poses(*streams, other, args.step_s).rms_deg
        cause = (f'--convention {other} gives {other_rms:.2f} deg: is {args.pose_topic} {other}?'
                 if other_rms < result.rms_deg else
                 f'--convention {other} gives {other_rms:.2f} deg, no better: noisy poses or mismatched stamps?')
        document['warning'] = (f'residual {result.rms_deg:.2f} deg RMS, far above a consistent fit '
                               f'(< {CONSISTENT_RESIDUAL_DEG:g} deg); {cause}')
        warn(args, document['warning'])
    if args.json:
        print_json(document)
    else:
        print(f'R_CI rpy {document["R_CI_rpy_deg"]} deg  (quat xyzw {document["R_CI_quat_xyzw"]})')
        print(f'residual {result.rms_deg:.4f} deg RMS over {result.n_pairs} pairs')
    return 0
