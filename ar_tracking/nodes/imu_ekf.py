"""imu_ekf: orientation (quaternion EKF with gyro biases) and inertial position/velocity from a raw IMU.

Subscribes ``imu/data_raw`` (sensor_msgs/Imu, gyro + accelerometer), optionally ``imu/mag``
(sensor_msgs/MagneticField) and a vision pose topic (PoseWithCovarianceStamped of the IMU
in the world, e.g. from the fusion of a tracker); publishes ``imu/data`` (the same Imu with
orientation and its covariance; rates as measured unless ``publish_bias_corrected_rates``)
and ``imu_ekf/odom`` (Odometry: the inertial position/velocity, only meaningful while vision
bounds its drift).
"""
import numpy as np
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Imu, MagneticField

from ar_tracking.errors import ArTrackingError
from ar_tracking.fusion.imu_ekf import ImuEkf, ImuEkfConfig
from ar_tracking.geometry.transforms import make_transform, quat_xyzw_to_matrix
from ar_tracking.nodes.common import DiagnosedNode, declare, run_node
from msg_adapters.imu import ImuSample, imu_to_sample, sample_to_imu
from msg_adapters.pose import OdometryState, pose_with_covariance_to_pose, state_to_odometry
from msg_adapters.time import header_fields

SENSOR_QOS = QoSProfile(depth=100)


class ImuEkfNode(DiagnosedNode):

    def __init__(self, **kwargs):
        super().__init__('imu_ekf', **kwargs)
        defaults = ImuEkfConfig()
        config = ImuEkfConfig(
            rate_hz=declare(self, 'rate_hz', defaults.rate_hz, 'Configured IMU rate (others are handled, counted)',
                            low=1.0, high=10000.0),
            gyro_noise=declare(self, 'gyro_noise', defaults.gyro_noise, 'Gyro noise density, rad/s/sqrt(Hz)',
                               low=1e-7, high=10.0),
            gyro_bias_walk=declare(self, 'gyro_bias_walk', defaults.gyro_bias_walk,
                                   'Gyro bias random walk, rad/s^2/sqrt(Hz)', low=1e-10, high=1.0),
            accel_noise=declare(self, 'accel_noise', defaults.accel_noise,
                                'Accelerometer noise density driving the position KF, m/s^2/sqrt(Hz)',
                                low=1e-7, high=100.0),
            accel_gravity_sigma_mps2=declare(self, 'accel_gravity_sigma_mps2', defaults.accel_gravity_sigma_mps2,
                                             'Sigma of the accelerometer as a gravity measurement, m/s^2',
                                             low=1e-4, high=100.0),
            accel_gate_mps2=declare(self, 'accel_gate_mps2', defaults.accel_gate_mps2,
                                    'No gravity correction while | |f| - g | exceeds this, m/s^2',
                                    low=1e-3, high=100.0),
            mag_sigma_rad=declare(self, 'mag_sigma_rad', defaults.mag_sigma_rad, 'Sigma of the magnetometer yaw, rad',
                                  low=1e-4, high=3.2),
            declination_rad=declare(self, 'declination_rad', defaults.declination_rad,
                                    'Magnetic declination (east positive), rad', low=-3.2, high=3.2),
            max_gap_s=declare(self, 'max_gap_s', defaults.max_gap_s,
                              'A longer IMU silence, or a jump back in time (a bag played again), re-initialises',
                              low=1e-3, high=60.0))
        self.world_frame = declare(self, 'world_frame', 'world', 'ENU frame of the orientation and odometry')
        use_mag = declare(self, 'use_mag', False, 'Correct yaw with imu/mag (sensor_msgs/MagneticField)')
        # Downstream filters with bias states of their own (fusion) need the raw rates: a bias
        # estimate that moves under them would look like rotation.
        self.corrected_rates = declare(self, 'publish_bias_corrected_rates', False,
                                       'imu/data carries gyro rates minus the estimated bias (else as measured)')
        vision_topic = declare(self, 'vision_topic', '',
                               'PoseWithCovarianceStamped of the IMU in world_frame that bounds the drift; empty: none')
        self.ekf = ImuEkf(config)
        self._imu_pub = self.create_publisher(Imu, 'imu/data', SENSOR_QOS)
        self._odom_pub = self.create_publisher(Odometry, 'imu_ekf/odom', SENSOR_QOS)
        self.create_subscription(Imu, 'imu/data_raw', self._on_imu, SENSOR_QOS)
        if use_mag:
            self.create_subscription(MagneticField, 'imu/mag', self._on_mag, SENSOR_QOS)
        if vision_topic:
            self.create_subscription(PoseWithCovarianceStamped, vision_topic, self._on_vision, 10)

    def _on_imu(self, msg) -> None:
        try:
            sample = imu_to_sample(msg)
            if sample.angular_velocity is None or sample.linear_acceleration is None:
                raise ArTrackingError(f'Imu from {sample.frame_id!r}: a raw IMU needs angular velocity and '
                                      'linear acceleration')
            out = self.ekf.add_imu(sample.stamp_ns, sample.angular_velocity, sample.linear_acceleration)
        except ArTrackingError as exc:
            self.reject('imu', exc)
            return
        self._imu_pub.publish(sample_to_imu(ImuSample(
            stamp_ns=out.stamp_ns, frame_id=sample.frame_id, orientation_xyzw=out.orientation_xyzw,
            orientation_covariance=out.orientation_covariance,
            angular_velocity=out.angular_velocity if self.corrected_rates else sample.angular_velocity,
            angular_velocity_covariance=sample.angular_velocity_covariance,
            linear_acceleration=out.linear_acceleration,
            linear_acceleration_covariance=sample.linear_acceleration_covariance)))
        R = quat_xyzw_to_matrix(out.orientation_xyzw)
        pose_cov = np.zeros((6, 6))
        pose_cov[:3, :3] = out.position_covariance[:3, :3]
        pose_cov[3:, 3:] = out.orientation_covariance
        twist_cov = np.zeros((6, 6))
        twist_cov[:3, :3] = R.T @ out.position_covariance[3:, 3:] @ R
        self._odom_pub.publish(state_to_odometry(OdometryState(
            stamp_ns=out.stamp_ns, frame_id=self.world_frame, child_frame_id=sample.frame_id,
            T=make_transform(R, out.position), pose_covariance=pose_cov, linear_velocity=R.T @ out.velocity,
            angular_velocity=out.angular_velocity, twist_covariance=twist_cov)))
        self.counts['published'] += 1

    def _on_mag(self, msg) -> None:
        try:
            stamp_ns, _ = header_fields(msg)
            f = msg.magnetic_field
            self.ekf.add_mag(stamp_ns, [f.x, f.y, f.z])
        except ArTrackingError as exc:
            self.reject('mag', exc)

    def _on_vision(self, msg) -> None:
        try:
            pose = pose_with_covariance_to_pose(msg)
            if pose.frame_id != self.world_frame or pose.covariance is None:
                raise ArTrackingError(f'vision pose in {pose.frame_id!r} (covariance '
                                      f'{"missing" if pose.covariance is None else "given"}); '
                                      f'expected the IMU in {self.world_frame!r} with a covariance')
            self.ekf.add_vision(pose.stamp_ns, pose.T, pose.covariance)
        except ArTrackingError as exc:
            self.reject('vision', exc)

    def diagnostic_values(self) -> dict:
        rate = self.ekf.measured_rate_hz
        values = {f'ekf_{k}': v for k, v in self.ekf.counts.items()}
        values['measured_rate_hz'] = round(rate, 2) if rate else 0.0
        values['gyro_bias_rad_s'] = np.round(self.ekf.orientation.bias, 6).tolist()
        return values

    def diagnostic_level(self) -> str:
        return 'WARN' if self.ekf.counts['rate_mismatch'] else super().diagnostic_level()


def main(args=None) -> int:
    return run_node(ImuEkfNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
