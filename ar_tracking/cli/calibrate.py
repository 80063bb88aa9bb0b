"""`ar-tracking calibrate KIND ...`: one module per kind."""

SUBCOMMANDS = {
    'camera': ('ar_tracking.cli.calibrate_camera', "Zhang's method on chessboard, ChArUco or circle-grid views"),
    'dlt': ('ar_tracking.cli.calibrate_dlt', '11-parameter DLT from >= 6 non-coplanar 3D-2D points, decomposed'),
    'import-halcon': ('ar_tracking.cli.calibrate_halcon', 'HALCON division-model parameters to a ROS camera YAML'),
    'hil': ('ar_tracking.cli.calibrate_hil', 'HIL bench polynomial distortion models (upstream/downstream)'),
    'gps-camera': ('ar_tracking.cli.calibrate_gps_camera', 'GPS-to-camera-world alignment from a bag'),
    'imu-camera': ('ar_tracking.cli.calibrate_imu_camera', 'IMU-to-camera rotation R_CI from a bag'),
    'extrinsic': ('ar_tracking.cli.calibrate_extrinsic', 'camera pose in the mocap frame from board views'),
}
