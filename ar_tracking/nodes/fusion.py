"""fusion: the fused camera (or body) pose in the world at the IMU rate.

Subscribes the IMU (``imu_topic``: imu_ekf's ``/imu/data``, or any Imu with rates and
accelerations; its orientation is fused when present), vision poses (PoseWithCovarianceStamped
on ``vision_topics``: a target's pose in the camera with that target's world pose in
``vision_target_poses``, or the camera's pose in ``world_frame``), GPS (NavSatFix on
``gps_topic``) and optionally wheel odometry (``odom_topic``). Publishes ``fusion/odom``
(Odometry) and ``fusion/pose`` (PoseWithCovarianceStamped); the current source (vision /
hybrid / gps_imu / dead_reckoning), the GPS alignment and every count are in /diagnostics.
All parameters are listed in ``ar_tracking.fusion.params.FUSION_PARAMETERS``.
"""
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Imu, NavSatFix

from ar_tracking.errors import ArTrackingError
from ar_tracking.fusion.engine import SOURCES, FusionEngine
from ar_tracking.fusion.feed import FusionFeeder
from ar_tracking.fusion.params import FUSION_PARAMETERS, engine_config, vision_target_poses
from ar_tracking.nodes.common import DiagnosedNode, declare, run_node
from msg_adapters.imu import imu_to_sample
from msg_adapters.navsat import navsat_to_fix
from msg_adapters.pose import (OdometryState, StampedPose, odometry_to_state, pose_to_pose_with_covariance,
                               pose_with_covariance_to_pose, state_to_odometry)

SENSOR_QOS = QoSProfile(depth=100)


class FusionNode(DiagnosedNode):

    def __init__(self, **kwargs):
        super().__init__('fusion', **kwargs)
        params = {}
        for name, (default, description, bounds) in FUSION_PARAMETERS.items():
            low, high = bounds if bounds else (None, None)
            params[name] = declare(self, name, default, description, low=low, high=high, read_only=True)
        self.params = params
        self.engine = FusionEngine(engine_config(params))
        self.feeder = FusionFeeder(self.engine, use_imu_orientation=params['use_imu_orientation'],
                                   world_frame=params['world_frame'], vision_target_poses=vision_target_poses(params))
        for source in SOURCES:
            self.counts[f'source_{source}'] = 0
        self.child_frame = params['camera_frame'] if params['output_frame'] == 'camera' else params['body_frame']
        self._odom_pub = self.create_publisher(Odometry, 'fusion/odom', SENSOR_QOS)
        self._pose_pub = self.create_publisher(PoseWithCovarianceStamped, 'fusion/pose', SENSOR_QOS)
        self.create_subscription(Imu, params['imu_topic'], self._on_imu, SENSOR_QOS)
        if params['odom_topic']:
            self.create_subscription(Odometry, params['odom_topic'], self._on_odom, SENSOR_QOS)
        if params['gps_topic']:
            self.create_subscription(NavSatFix, params['gps_topic'], self._on_gps, SENSOR_QOS)
        for topic in params['vision_topics']:
            if topic:
                self.create_subscription(PoseWithCovarianceStamped, topic,
                                         lambda msg, t=topic: self._on_vision(t, msg), SENSOR_QOS)

    def _feed(self, kind: str, convert, feed, msg) -> None:
        try:
            out = feed(convert(msg))
        except ArTrackingError as exc:
            self.reject(kind, exc)
            return
        if out is not None:
            self._publish(out)

    def _on_imu(self, msg) -> None:
        self._feed('imu', imu_to_sample, self.feeder.imu, msg)

    def _on_odom(self, msg) -> None:
        self._feed('odom', odometry_to_state, self.feeder.odometry, msg)

    def _on_gps(self, msg) -> None:
        self._feed('gps', navsat_to_fix, self.feeder.gps, msg)

    def _on_vision(self, topic: str, msg) -> None:
        self._feed('vision', pose_with_covariance_to_pose, lambda pose: self.feeder.vision(topic, pose), msg)

    def _publish(self, out) -> None:
        world = self.params['world_frame']
        R = out.T_world_output[:3, :3]
        self._pose_pub.publish(pose_to_pose_with_covariance(
            StampedPose(out.stamp_ns, world, out.T_world_output, out.covariance, self.child_frame)))
        self._odom_pub.publish(state_to_odometry(OdometryState(
            stamp_ns=out.stamp_ns, frame_id=world, child_frame_id=self.child_frame, T=out.T_world_output,
            pose_covariance=out.covariance, linear_velocity=R.T @ out.velocity_world,
            angular_velocity=out.angular_velocity_body, twist_covariance=None)))
        self.counts['published'] += 1
        self.counts[f'source_{out.source}'] += 1

    def diagnostic_values(self) -> dict:
        e = self.engine
        values = {f'engine_{k}': v for k, v in sorted(e.counts.items())}
        values['source'] = e.source
        rate = e.measured_imu_rate_hz
        values['measured_imu_rate_hz'] = round(rate, 2) if rate else 0.0
        a = e.gps_alignment.alignment
        if a is not None:
            values['gps_alignment_yaw_deg'] = round(a.yaw_deg, 3)
            values['gps_alignment_rms_m'] = round(a.rms_m, 3)
            values['gps_alignment_pairs'] = a.n_pairs
        drift = e.gps_alignment.drift
        if drift is not None:
            values['gps_heading_drift_deg'] = round(drift.drift_deg, 2)
        return values

    def diagnostic_level(self) -> str:
        e = self.engine
        drifting = e.gps_alignment.drift is not None and e.gps_alignment.drift.drift_detected
        warn = e.counts.get('imu_rate_mismatch') or e.source == 'dead_reckoning' or drifting
        return 'WARN' if warn else super().diagnostic_level()


def main(args=None) -> int:
    return run_node(FusionNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
