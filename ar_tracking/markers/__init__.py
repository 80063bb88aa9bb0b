"""Square coded markers: detection (cv2.aruco, AprilTag 3), pose, marker maps, tangible tools.

Pure cores: numpy arrays and dataclasses in, numpy arrays and dataclasses out; no rclpy.
"""
from ar_tracking.errors import ArTrackingError


class MarkerConfigError(ArTrackingError):
    """A dictionary, marker map, tool or detector setting that cannot be used, with the reason."""
