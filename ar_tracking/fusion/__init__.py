"""Inertial, vision, GPS and odometry fusion: pure cores, no ROS.

- ``imu_ekf``: quaternion orientation EKF with gyro-bias states + linear KF for position/velocity.
- ``filter``: the 15-state error-state fusion filter (position, velocity, orientation, biases).
- ``engine``: stamp-ordered measurement handling around it (buffer, re-filtering, gating, resets,
  GPS alignment online, vision-outage fallback).
- ``gps``: NavSatFix fixes to a local ENU frame through a datum.
- ``alignment``: GPS -> camera world (Umeyama + RANSAC, heading-drift check), IMU -> camera rotation.
- ``outage``: Gaussian-process prediction of the aid-vs-vision offset during a vision outage.
"""
from ar_tracking.errors import ArTrackingError


class FusionInputError(ArTrackingError):
    """A sample the filters refuse: non-finite values, bad covariance, stamps out of order."""
