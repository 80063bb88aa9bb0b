"""builtin_interfaces/Time <-> integer nanoseconds (the one time unit inside cores)."""
from msg_adapters.factory import RCLPY


def stamp_to_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int, factory=RCLPY):
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return factory.new('builtin_interfaces/msg/Time', sec=sec, nanosec=nanosec)


def make_header(stamp_ns: int, frame_id: str, factory=RCLPY):
    return factory.new('std_msgs/msg/Header', stamp=ns_to_stamp(stamp_ns, factory), frame_id=frame_id)


def ns_to_duration(ns: int, factory=RCLPY):
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return factory.new('builtin_interfaces/msg/Duration', sec=sec, nanosec=nanosec)


def header_fields(msg) -> tuple[int, str]:
    """(stamp_ns, frame_id) of a message with a std_msgs/Header."""
    return stamp_to_ns(msg.header.stamp), str(msg.header.frame_id)


def ns_to_clock(ns: int, factory=RCLPY):
    """rosgraph_msgs/Clock at ``ns``: what a player publishes for nodes with use_sim_time."""
    return factory.new('rosgraph_msgs/msg/Clock', clock=ns_to_stamp(ns, factory))
