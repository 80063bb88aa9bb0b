"""Rigid-body geometry shared by every core.

Naming: ``T_a_b`` is the 4x4 pose of frame b expressed in frame a, so that
``p_a = T_a_b @ p_b``; ``R_a_b`` is its rotation. Quaternions are (x, y, z, w), as in
ROS messages. Roll, pitch, yaw follow REP 103: R = Rz(yaw) @ Ry(pitch) @ Rx(roll).
"""
from ar_tracking.geometry.transforms import (  # noqa: F401
    compose,
    invert_transform,
    make_transform,
    matrix_from_rpy,
    matrix_to_quat_xyzw,
    matrix_to_rotvec,
    quat_xyzw_to_matrix,
    rotation_angle_deg,
    rotation_defect,
    rotvec_to_matrix,
    rpy_from_matrix,
    skew,
    transform_points,
)
