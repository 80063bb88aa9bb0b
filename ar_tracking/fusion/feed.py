"""From adapter dataclasses (ImuSample, OdometryState, GnssFix, StampedPose) into the engine.

The fusion node and ``ar-tracking fuse-bag`` share this, so a bag and a live graph are
fused the same way. Duck-typed on the dataclasses' fields: no message ever gets here.
"""
from ar_tracking.fusion import FusionInputError
from ar_tracking.fusion.engine import FusionEngine
from ar_tracking.geometry.transforms import quat_xyzw_to_matrix


class FusionFeeder:
    def __init__(self, engine: FusionEngine, *, use_imu_orientation: bool, world_frame: str,
                 vision_target_poses: dict):
        self.engine = engine
        self.use_imu_orientation = use_imu_orientation
        self.world_frame = world_frame
        self.vision_target_poses = vision_target_poses

    def imu(self, sample):
        """One Imu sample; returns the FusedOutput (IMU rate) or None."""
        if sample.angular_velocity is None or sample.linear_acceleration is None:
            raise FusionInputError(f'Imu from {sample.frame_id!r}: angular velocity or acceleration absent')
        if self.use_imu_orientation and sample.orientation_xyzw is not None:
            if sample.orientation_covariance is None:
                raise FusionInputError(f'Imu from {sample.frame_id!r}: orientation without a covariance')
            self.engine.add_imu_orientation(sample.stamp_ns, quat_xyzw_to_matrix(sample.orientation_xyzw),
                                            sample.orientation_covariance)
        return self.engine.add_imu(sample.stamp_ns, sample.angular_velocity, sample.linear_acceleration)

    def odometry(self, state):
        if state.linear_velocity is None or state.twist_covariance is None:
            raise FusionInputError(f'Odometry in {state.frame_id!r}: twist without a covariance')
        return self.engine.add_body_velocity(state.stamp_ns, state.linear_velocity, state.twist_covariance[:3, :3])

    def gps(self, fix):
        if fix.covariance is None:
            raise FusionInputError(f'NavSatFix from {fix.frame_id!r}: covariance type UNKNOWN')
        return self.engine.add_gps(fix.stamp_ns, fix.status, fix.latitude_deg, fix.longitude_deg, fix.altitude_m,
                                   fix.covariance)

    def vision(self, topic: str, pose):
        if pose.covariance is None:
            raise FusionInputError(f'{topic}: pose without a covariance')
        if pose.frame_id == self.world_frame:
            return self.engine.add_vision_camera(pose.stamp_ns, pose.T, pose.covariance)
        T_world_target = self.vision_target_poses.get(topic)
        if T_world_target is None:
            raise FusionInputError(f'{topic}: pose in {pose.frame_id!r} but no world pose configured for its target '
                                   f'(vision_target_poses), and {pose.frame_id!r} is not {self.world_frame!r}')
        return self.engine.add_vision_target(pose.stamp_ns, T_world_target, pose.T, pose.covariance)
