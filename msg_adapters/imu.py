"""sensor_msgs/Imu <-> ImuSample, with the rules of the Imu message / REP 145:
covariance[0] == -1 means the field is absent (value and covariance None); an all-zero
covariance means "unknown" (value kept, covariance None)."""
from dataclasses import dataclass

import numpy as np

from msg_adapters.errors import MessageError, reads
from msg_adapters.factory import RCLPY
from msg_adapters.pose import read_quaternion
from msg_adapters.time import header_fields, make_header

ABSENT = -1.0


@dataclass
class ImuSample:
    stamp_ns: int
    frame_id: str
    orientation_xyzw: np.ndarray | None = None
    orientation_covariance: np.ndarray | None = None
    angular_velocity: np.ndarray | None = None           # rad/s
    angular_velocity_covariance: np.ndarray | None = None
    linear_acceleration: np.ndarray | None = None        # m/s^2
    linear_acceleration_covariance: np.ndarray | None = None


# message field -> (ImuSample field, message type of the value, its components)
FIELDS = {
    'orientation': ('orientation_xyzw', 'geometry_msgs/msg/Quaternion', 'xyzw'),
    'angular_velocity': ('angular_velocity', 'geometry_msgs/msg/Vector3', 'xyz'),
    'linear_acceleration': ('linear_acceleration', 'geometry_msgs/msg/Vector3', 'xyz'),
}


def _read(msg, name: str, what: str):
    cov = np.asarray(getattr(msg, f'{name}_covariance'), dtype=float).reshape(-1)
    if cov.size != 9:
        raise MessageError(f'{what}: {name}_covariance needs 9 values, got {cov.size}')
    if cov[0] == ABSENT:
        return None, None
    if not np.all(np.isfinite(cov)):
        raise MessageError(f'{what}: {name}_covariance holds NaN or Inf')
    vec = getattr(msg, name)
    absent_hint = f' (an absent {name} has {name}_covariance[0] = -1)'
    if name == 'orientation':
        try:
            value = read_quaternion(vec, what)
        except MessageError as exc:
            raise MessageError(f'{exc}{absent_hint}') from None
    else:
        value = np.array([float(vec.x), float(vec.y), float(vec.z)])
        if not np.all(np.isfinite(value)):
            raise MessageError(f'{what}: {name} holds NaN or Inf {value.tolist()}{absent_hint}')
    return value, (cov.reshape(3, 3) if cov.any() else None)


@reads('sensor_msgs/msg/Imu')
def imu_to_sample(msg) -> ImuSample:
    stamp_ns, frame_id = header_fields(msg)
    what = f'Imu from {frame_id!r}'
    values = {}
    for name, (attribute, _, _) in FIELDS.items():
        values[attribute], values[f'{name}_covariance'] = _read(msg, name, what)
    return ImuSample(stamp_ns=stamp_ns, frame_id=frame_id, **values)


def sample_to_imu(sample: ImuSample, factory=RCLPY):
    fields = {}
    for name, (attribute, typename, components) in FIELDS.items():
        value, cov = getattr(sample, attribute), getattr(sample, f'{name}_covariance')
        if value is None:
            value, cov = np.zeros(len(components)), np.array([ABSENT] + [0.0] * 8)
        value = np.asarray(value, dtype=float).reshape(-1)
        cov = np.zeros(9) if cov is None else np.asarray(cov, dtype=float).reshape(-1)
        if value.size != len(components) or not np.all(np.isfinite(value)):
            raise MessageError(f'cannot write Imu: {name} needs {len(components)} finite values, got {value.tolist()}')
        if cov.size != 9:
            raise MessageError(f'cannot write Imu: {name}_covariance needs 3x3 values, got {cov.size}')
        fields[name] = factory.new(typename, **{c: float(v) for c, v in zip(components, value, strict=True)})
        fields[f'{name}_covariance'] = cov
    return factory.new('sensor_msgs/msg/Imu', header=make_header(sample.stamp_ns, sample.frame_id, factory), **fields)
