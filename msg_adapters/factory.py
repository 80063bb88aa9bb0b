"""Build messages by type name, as rclpy classes (default) or rosbags dataclasses."""
import importlib
from functools import lru_cache


@lru_cache(maxsize=None)
def rclpy_class(typename: str):
    """'sensor_msgs/msg/Image' -> the rclpy message class."""
    package, kind, name = typename.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


class RclpyFactory:
    """Messages as rclpy classes: what nodes publish and rclpy.serialization writes."""

    def new(self, typename: str, **fields):
        return rclpy_class(typename)(**fields)


RCLPY = RclpyFactory()
