"""std_msgs/Float64 and std_msgs/Bool <-> Python float and bool (tool readings of the trackers)."""
import math

from msg_adapters.errors import MessageError, reads
from msg_adapters.factory import RCLPY


def float_to_float64(value: float, factory=RCLPY, what: str = 'cannot write Float64'):
    value = float(value)
    if not math.isfinite(value):
        raise MessageError(f'{what}: data {value} is not finite')
    return factory.new('std_msgs/msg/Float64', data=value)


@reads('std_msgs/msg/Float64')
def float64_to_float(msg) -> float:
    value = float(msg.data)
    if not math.isfinite(value):
        raise MessageError(f'Float64: data {value} is not finite')
    return value


def bool_to_msg(value: bool, factory=RCLPY):
    return factory.new('std_msgs/msg/Bool', data=bool(value))


@reads('std_msgs/msg/Bool')
def msg_to_bool(msg) -> bool:
    return bool(msg.data)
