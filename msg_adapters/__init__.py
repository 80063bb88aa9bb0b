"""The one place that converts between ROS messages and numpy arrays / dataclasses.

Readers are duck-typed: they take rclpy message objects and the message objects that
`rosbags` deserializes alike. Writers build messages through a factory
(``msg_adapters.factory``), rclpy classes by default.
"""
from msg_adapters.errors import MessageError  # noqa: F401
