# The fusion node on the demo graph (bags/scenarios/demo.yaml): imu_ekf's /imu/data (raw rates
# passed through), the marker tracker's pose of marker 7 (world pose from the scenario), the
# demo's RTK GPS; the camera pose in the ENU world is published.
fusion:
  ros__parameters:
    world_frame: world
    body_frame: imu_link
    output_frame: camera
    camera_frame: camera_optical_frame
    imu_topic: /imu/data
    # imu_ekf's orientation lives in its own gravity frame (yaw arbitrary), not in world.
    use_imu_orientation: false
    imu_rate_hz: 200.0
    odom_topic: ''
    gps_topic: /gps/fix
    # A pose whose frame_id is world_frame is the camera in the world; others need the
    # target's world pose here (x y z qx qy qz qw per topic).
    vision_topics: ['/markers/marker_7/pose']
    vision_target_poses: [0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    # The demo's IMU: R_CI rpy (0, 0, 90) deg, T_CI (0.03, 0, -0.02) m -> the camera in imu_link.
    T_body_imu: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    T_body_camera: [0.0, 0.03, 0.02, 0.0, 0.0, -1.5707963267948966]
    gps_lever_arm: [0.0, -0.05, 0.1]
    # Its noise (Kalibr densities).
    gyro_noise: 1.7e-4
    accel_noise: 2.0e-3
    gyro_bias_walk: 2.0e-5
    accel_bias_walk: 3.0e-3
    gate_probability: 0.9999
    history_s: 1.0
    reset_jump_s: 3.0
    vision_timeout_s: 0.25
    relock_after_s: 1.0
    gps_timeout_s: 3.0
    gps_world: align
    gps_yaw_only: true
    gps_in_main: outage
    outage_correction: true
    rejoin_time_constant_s: 1.0
    initial_position: [0.0]   # one value: unknown (first vision pose or GPS)
    datum: [0.0]              # one value: the first good fix
    diagnostics_period_s: 1.0
