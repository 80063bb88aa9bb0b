# robot_localization's test1.bag (Clearpath Husky) with the inputs upstream's EKF test fuses:
# wheel odometry vx, vy, vz; the IMU's roll, pitch, yaw, its rates and accelerations.
# Upstream asserts the last position lies within 1.0452 m of (-40.0454, -76.9988, -2.6974).
# The body is base_link; the IMU is mounted at xyz (0, -0.3, 0.52), roll +pi/2, pitch 0, yaw -pi/2.
fusion:
  ros__parameters:
    world_frame: odom
    body_frame: base_link
    output_frame: body
    imu_topic: /imu/data
    use_imu_orientation: true
    imu_rate_hz: 30.0
    odom_topic: /husky_velocity_controller/odom
    # /fix is not fused upstream (it is the subject of `calibrate gps-camera`).
    gps_topic: ''
    vision_topics: ['']
    T_body_imu: [0.0, -0.3, 0.52, 1.5707963267948966, 0.0, -1.5707963267948966]
    accel_noise: 0.5
    gyro_noise: 0.01
    accel_bias_walk: 0.01
    initial_position: [0.0, 0.0, 0.0]
    history_s: 1.0
