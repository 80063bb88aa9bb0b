# The demo: 30 s approach to a marker map, a single marker and a CAD tool, with IMU, RTK GPS and mocap truth.
# Every target is totally occluded from 14 s to 19 s, so trackers must lose and re-acquire, and fusion must coast.
name: demo
duration_s: 30
seed: 42
camera:
  info: ../cameras/sim_640x480.yaml
  rate_hz: 15
  jpeg_quality: 80
  noise: {gaussian_sigma: 0.005, shot_full_well: 6000}
  lighting: {direction: [0.3, -0.4, -1.0]}
  trajectory:
    waypoints:
      - {t_s: 0, position: [0.45, -0.3, 1.6], look_at: [0, 0, 0], up: [0, 1, 0]}
      - {t_s: 5, position: [-0.35, -0.15, 1.3], look_at: [0, 0, 0], up: [0, 1, 0]}
      - {t_s: 10, position: [0.3, 0.25, 1.1], look_at: [0.05, 0, 0], up: [0.2, 1, 0]}
      - {t_s: 15, position: [-0.2, 0.3, 0.9], look_at: [0, 0, 0], up: [0, 1, 0]}
      - {t_s: 20, position: [0.2, -0.1, 0.75], look_at: [-0.05, 0, 0], up: [-0.2, 1, 0]}
      - {t_s: 25, position: [-0.1, -0.2, 0.6], look_at: [0, 0, 0], up: [0, 1, 0]}
      - {t_s: 30, position: [0.0, 0.0, 0.5], look_at: [0, 0, 0], up: [0, 1, 0]}
objects:
  - name: map
    type: marker_map
    dictionary: DICT_APRILTAG_36h11
    grid: {cols: 2, rows: 2, size_m: 0.08, gap_m: 0.02}
  - {name: marker7, type: marker, dictionary: DICT_4X4_50, id: 7, size_m: 0.1, pose: {position: [0.2, 0.0, 0.0]}}
  - name: tool
    type: mesh
    mesh: ../meshes/tool.stl
    color: [0.75, 0.45, 0.25]
    texture: {cell_m: 0.015, contrast: 0.5}
    pose: {position: [-0.22, 0.0, 0.0]}
occluders:
  - {type: patches, targets: all, fraction: 1.0, count: 4, start_s: 14.0, end_s: 19.0}
imu: {rate_hz: 200, T_CI_m: [0.03, 0.0, -0.02], R_CI_rpy_deg: [0, 0, 90], time_offset_s: 0.0,
      gyro_noise_density: 1.7e-4, gyro_random_walk: 2.0e-5, accel_noise_density: 2.0e-3, accel_random_walk: 3.0e-3,
      gyro_bias: [0.002, -0.001, 0.0015], accel_bias: [0.02, -0.03, 0.01]}
gps:
  rate_hz: 5
  datum: [46.2331, 6.0557, 430.0]
  # The scene's world frame sits 25 m east, 8 m north of the datum, turned 30 deg about up.
  world_in_enu: {position: [25.0, 8.0, 0.5], rpy_deg: [0, 0, 30]}
  lever_arm_m: [0.0, -0.05, 0.1]
  sigma_h_m: 0.02
  sigma_v_m: 0.04
  outlier_probability: 0.01
  outlier_m: 3.0
mocap: {rate_hz: 100, world_in_mocap: {position: [1.5, -0.5, 0.0], rpy_deg: [0, 0, -90]}, time_offset_s: 0.0}
