"""Camera calibration cores: Zhang (chessboard/ChArUco/circles), DLT, HALCON import, HIL distortion models.

Pure: numpy arrays, OpenCV and dataclasses in, CameraModel / reports out; no ROS.
"""
from ar_tracking.errors import ArTrackingError


class CalibrationError(ArTrackingError):
    """Calibration input that cannot give a camera model (the message says why)."""
