# imu_ekf for a MEMS IMU at 200 Hz (noise densities as Kalibr gives them).
imu_ekf:
  ros__parameters:
    rate_hz: 200.0
    world_frame: world
    gyro_noise: 0.0002
    gyro_bias_walk: 3.0e-5
    accel_noise: 0.002
    accel_gravity_sigma_mps2: 0.5
    accel_gate_mps2: 0.8
    use_mag: false
    mag_sigma_rad: 0.05
    declination_rad: 0.0
    vision_topic: ''
    max_gap_s: 0.5
    # The fusion node estimates its own gyro bias: give it the rates as measured.
    publish_bias_corrected_rates: false
    diagnostics_period_s: 1.0
