"""The one place that converts between ROS messages and numpy arrays / dataclasses.

Readers are duck-typed: they take rclpy message objects and the message objects that
`rosbags` deserializes alike. Writers build messages through a factory
(``msg_adapters.factory``): rclpy classes by default, rosbags dataclasses with
``RosbagsFactory``. Modules: image, camera_info, imu, navsat, pose, markers, diagnostics,
time, std. Every reader and writer raises ``MessageError`` naming the type and field.
"""
from msg_adapters.errors import MessageError  # noqa: F401
