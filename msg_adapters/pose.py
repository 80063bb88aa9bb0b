"""PoseStamped / PoseWithCovarianceStamped / Odometry / TransformStamped <-> 4x4 matrices.

A pose message in frame ``frame_id`` gives ``T_frame_child`` (the child's pose in that
frame). Covariances are 6x6 in ROS order (x, y, z, rot_x, rot_y, rot_z); an all-zero
covariance in a message means "unknown" and reads as None (None writes as zeros).
"""
import math
import struct
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ar_tracking.geometry.transforms import make_transform, matrix_to_quat_xyzw, quat_xyzw_to_matrix, rows_to_quat_xyzw
from msg_adapters.errors import MessageError, reads
from msg_adapters.factory import RCLPY
from msg_adapters.time import header_fields, make_header

# How far from 1 a quaternion's norm may be before it is an error rather than rounding (tf2's tolerance).
QUATERNION_NORM_TOLERANCE = 1e-2
# How far R^T R may be from identity in a matrix written as a pose.
ROTATION_TOLERANCE = 1e-6


@dataclass
class StampedPose:
    stamp_ns: int
    frame_id: str
    T: np.ndarray                          # 4x4, the pose of child_frame_id in frame_id
    covariance: np.ndarray | None = None   # 6x6 or None (unknown)
    child_frame_id: str = ''


@dataclass
class OdometryState:
    stamp_ns: int
    frame_id: str
    child_frame_id: str
    T: np.ndarray                                   # 4x4, T_frame_child
    pose_covariance: np.ndarray | None = None
    linear_velocity: np.ndarray | None = None       # m/s in child_frame_id
    angular_velocity: np.ndarray | None = None      # rad/s in child_frame_id
    twist_covariance: np.ndarray | None = None

    @property
    def pose(self) -> StampedPose:
        return StampedPose(self.stamp_ns, self.frame_id, self.T, self.pose_covariance, self.child_frame_id)


def read_quaternion(q, what: str, field: str = 'orientation') -> np.ndarray:
    """A geometry_msgs/Quaternion -> unit (x, y, z, w); MessageError if far from unit norm."""
    xyzw = np.array([float(q.x), float(q.y), float(q.z), float(q.w)])
    norm = float(np.linalg.norm(xyzw))
    if not np.isfinite(norm) or abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise MessageError(f'{what}: {field} quaternion {np.round(xyzw, 6).tolist()} has norm {norm:.4g}, expected 1')
    return xyzw / norm


def _vector(v, what: str, field: str) -> np.ndarray:
    xyz = np.array([float(v.x), float(v.y), float(v.z)])
    if not np.all(np.isfinite(xyz)):
        raise MessageError(f'{what}: {field} holds NaN or Inf {xyz.tolist()}')
    return xyz


def _read_covariance(values, what: str, field: str) -> np.ndarray | None:
    cov = np.asarray(values, dtype=float).reshape(-1)
    if cov.size != 36:
        raise MessageError(f'{what}: {field} needs 36 values (6x6), got {cov.size}')
    if not np.all(np.isfinite(cov)):
        raise MessageError(f'{what}: {field} holds NaN or Inf')
    return cov.reshape(6, 6) if cov.any() else None


def _checked_covariance(cov, what: str) -> np.ndarray:
    """36 finite values (in any shape), or MessageError; the caller's array itself where it is one."""
    cov = np.asarray(cov, dtype=float)
    # The sum of Python floats is finite exactly when every value is (or they overflow it, which
    # np.isfinite settles): a fast test for a pose's covariance, which passes here every frame.
    if cov.size != 36 or not (math.isfinite(sum(cov.ravel().tolist())) or np.isfinite(cov).all()):
        raise MessageError(f'{what}: covariance needs 6x6 finite values, got shape {cov.shape}')
    return cov


def _write_covariance(cov, what: str) -> np.ndarray:
    # A copy: the message must not share the caller's array.
    return np.zeros(36) if cov is None else _checked_covariance(cov, what).reshape(-1).copy()


def _check_transform(T, what: str) -> np.ndarray:
    """T as a float 4x4 if it is rigid, else MessageError."""
    return _rigid_rows(T, what)[0]


def _rigid_rows(T, what: str) -> tuple[np.ndarray, list]:
    """T as a float 4x4 and its rows as Python floats if it is rigid, else MessageError.

    Every pose a tracker publishes passes here, so the check is written out on Python floats
    (R^T R against I, det R > 0, last row 0 0 0 1): numpy's per-call cost made it the
    most expensive part of writing a pose.
    """
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise MessageError(f'{what}: T needs a finite 4x4 matrix, got shape {T.shape}')
    rows = T.tolist()
    (a, b, c, x), (d, e, f, y), (g, h, i, z), last = rows
    if not math.isfinite(a + b + c + d + e + f + g + h + i + x + y + z + sum(last)):
        raise MessageError(f'{what}: T needs a finite 4x4 matrix, got NaN or Inf')
    # Columns of R: (a, d, g), (b, e, h), (c, f, i).
    gram_error = max(abs(a * a + d * d + g * g - 1.0), abs(b * b + e * e + h * h - 1.0),
                     abs(c * c + f * f + i * i - 1.0), abs(a * b + d * e + g * h), abs(a * c + d * f + g * i),
                     abs(b * c + e * f + h * i))
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if (gram_error > ROTATION_TOLERANCE or det <= 0
            or max(abs(last[0]), abs(last[1]), abs(last[2]), abs(last[3] - 1.0)) > ROTATION_TOLERANCE):
        raise MessageError(f'{what}: T is not a rigid transform (rotation not orthonormal or last row not 0 0 0 1)')
    return T, rows


@reads('geometry_msgs/msg/Pose')
def pose_msg_to_matrix(pose, what: str = 'Pose') -> np.ndarray:
    """geometry_msgs/Pose -> 4x4."""
    return make_transform(quat_xyzw_to_matrix(read_quaternion(pose.orientation, what)),
                          _vector(pose.position, what, 'position'))


def set_pose_msg(pose, T, what: str = 'cannot write Pose'):
    """Write 4x4 T into an existing geometry_msgs/Pose (quaternion with w >= 0), field by field.

    Field by field on the message's own sub-messages: an rclpy constructor given a nested
    message builds its default first and throws it away (four Quaternions per
    PoseWithCovarianceStamped), which made writing a pose cost three times as much.
    """
    _, rows = _rigid_rows(T, what)
    qx, qy, qz, qw = rows_to_quat_xyzw(rows)
    position, orientation = pose.position, pose.orientation
    position.x, position.y, position.z = rows[0][3], rows[1][3], rows[2][3]
    orientation.x, orientation.y, orientation.z, orientation.w = qx, qy, qz, qw
    return pose


def matrix_to_pose_msg(T, factory=RCLPY, what: str = 'cannot write Pose'):
    """4x4 -> geometry_msgs/Pose (quaternion with w >= 0)."""
    return set_pose_msg(factory.new('geometry_msgs/msg/Pose'), T, what)


@reads('geometry_msgs/msg/PoseStamped')
def pose_stamped_to_pose(msg) -> StampedPose:
    stamp_ns, frame_id = header_fields(msg)
    return StampedPose(stamp_ns, frame_id, pose_msg_to_matrix(msg.pose, f'PoseStamped in {frame_id!r}'))


def pose_to_pose_stamped(pose: StampedPose, factory=RCLPY):
    msg = factory.new('geometry_msgs/msg/PoseStamped')
    msg.header = make_header(pose.stamp_ns, pose.frame_id, factory)
    set_pose_msg(msg.pose, pose.T, 'cannot write PoseStamped')
    return msg


@reads('geometry_msgs/msg/PoseWithCovarianceStamped')
def pose_with_covariance_to_pose(msg) -> StampedPose:
    stamp_ns, frame_id = header_fields(msg)
    what = f'PoseWithCovarianceStamped in {frame_id!r}'
    return StampedPose(stamp_ns, frame_id, pose_msg_to_matrix(msg.pose.pose, what),
                       _read_covariance(msg.pose.covariance, what, 'pose.covariance'))


def pose_to_pose_with_covariance(pose: StampedPose, factory=RCLPY):
    what = 'cannot write PoseWithCovarianceStamped'
    msg = factory.new('geometry_msgs/msg/PoseWithCovarianceStamped')
    msg.header = make_header(pose.stamp_ns, pose.frame_id, factory)
    set_pose_msg(msg.pose.pose, pose.T, what)
    msg.pose.covariance = _write_covariance(pose.covariance, what)
    return msg


# Encapsulation (CDR, little endian), then the stamp's sec and nanosec.
_CDR_STAMP = struct.Struct('<4siI')
_CDR_LITTLE_ENDIAN = b'\x00\x01\x00\x00'
_CDR_POSE = struct.Struct('<7d')
_ZERO_COVARIANCE_CDR = bytes(36 * 8)


@lru_cache(maxsize=64)
def _cdr_frame_id(frame_id: str) -> bytes:
    """frame_id as CDR writes it after the stamp: length with its NUL, the bytes, the NUL, and
    the padding that starts the doubles 8-aligned (counted from after the encapsulation)."""
    text = frame_id.encode() + b'\x00'
    return struct.pack('<I', len(text)) + text + bytes(-(12 + len(text)) % 8)


def pose_with_covariance_to_cdr(pose: StampedPose) -> bytes:
    """PoseWithCovarianceStamped serialized as a subscriber receives it (CDR, little endian),
    for ``Publisher.publish``: a tracker publishing a pose per target every frame saves
    building the message object and rclpy's field-by-field conversion of it."""
    what = 'cannot write PoseWithCovarianceStamped'
    _, rows = _rigid_rows(pose.T, what)
    covariance = _ZERO_COVARIANCE_CDR if pose.covariance is None else _checked_covariance(pose.covariance,
                                                                                           what).tobytes()
    sec, nanosec = divmod(int(pose.stamp_ns), 1_000_000_000)
    try:
        stamp = _CDR_STAMP.pack(_CDR_LITTLE_ENDIAN, sec, nanosec)
    except struct.error:
        raise MessageError(f'{what}: stamp {pose.stamp_ns} ns is outside builtin_interfaces/Time') from None
    return b''.join((stamp, _cdr_frame_id(pose.frame_id),
                     _CDR_POSE.pack(rows[0][3], rows[1][3], rows[2][3], *rows_to_quat_xyzw(rows)),
                     covariance))


@reads('nav_msgs/msg/Odometry')
def odometry_to_state(msg) -> OdometryState:
    stamp_ns, frame_id = header_fields(msg)
    what = f'Odometry in {frame_id!r}'
    return OdometryState(
        stamp_ns=stamp_ns, frame_id=frame_id, child_frame_id=str(msg.child_frame_id),
        T=pose_msg_to_matrix(msg.pose.pose, what),
        pose_covariance=_read_covariance(msg.pose.covariance, what, 'pose.covariance'),
        linear_velocity=_vector(msg.twist.twist.linear, what, 'twist.linear'),
        angular_velocity=_vector(msg.twist.twist.angular, what, 'twist.angular'),
        twist_covariance=_read_covariance(msg.twist.covariance, what, 'twist.covariance'))


def _vector3(values, factory, what: str, field: str):
    xyz = np.zeros(3) if values is None else np.asarray(values, dtype=float).reshape(-1)
    if xyz.size != 3 or not np.all(np.isfinite(xyz)):
        raise MessageError(f'{what}: {field} needs 3 finite values, got {xyz.tolist()}')
    return factory.new('geometry_msgs/msg/Vector3', x=xyz[0], y=xyz[1], z=xyz[2])


def state_to_odometry(state: OdometryState, factory=RCLPY):
    what = 'cannot write Odometry'
    twist = factory.new('geometry_msgs/msg/Twist',
                        linear=_vector3(state.linear_velocity, factory, what, 'linear_velocity'),
                        angular=_vector3(state.angular_velocity, factory, what, 'angular_velocity'))
    return factory.new(
        'nav_msgs/msg/Odometry', header=make_header(state.stamp_ns, state.frame_id, factory),
        child_frame_id=state.child_frame_id,
        pose=factory.new('geometry_msgs/msg/PoseWithCovariance', pose=matrix_to_pose_msg(state.T, factory, what),
                         covariance=_write_covariance(state.pose_covariance, what)),
        twist=factory.new('geometry_msgs/msg/TwistWithCovariance', twist=twist,
                          covariance=_write_covariance(state.twist_covariance, what)))


@reads('geometry_msgs/msg/TransformStamped')
def transform_stamped_to_pose(msg) -> StampedPose:
    stamp_ns, frame_id = header_fields(msg)
    child = str(msg.child_frame_id)
    what = f'TransformStamped {frame_id!r} -> {child!r}'
    tf = msg.transform
    T = make_transform(quat_xyzw_to_matrix(read_quaternion(tf.rotation, what, 'rotation')),
                       _vector(tf.translation, what, 'translation'))
    return StampedPose(stamp_ns, frame_id, T, child_frame_id=child)


def pose_to_transform_stamped(pose: StampedPose, factory=RCLPY):
    T = _check_transform(pose.T, 'cannot write TransformStamped')
    x, y, z, w = matrix_to_quat_xyzw(T[:3, :3])
    transform = factory.new('geometry_msgs/msg/Transform',
                            translation=factory.new('geometry_msgs/msg/Vector3', x=T[0, 3], y=T[1, 3], z=T[2, 3]),
                            rotation=factory.new('geometry_msgs/msg/Quaternion', x=x, y=y, z=z, w=w))
    return factory.new('geometry_msgs/msg/TransformStamped', header=make_header(pose.stamp_ns, pose.frame_id, factory),
                       child_frame_id=pose.child_frame_id, transform=transform)
