# A still camera over still targets for 5 s: noise statistics, jitter and filter convergence.
name: stationary
duration_s: 5
seed: 7
camera:
  info: ../cameras/sim_640x480.yaml
  rate_hz: 15
  noise: {gaussian_sigma: 0.008, shot_full_well: 3000}
  pose: {position: [0.05, -0.1, 1.0], look_at: [0, 0, 0], up: [0, 1, 0]}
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
imu: {rate_hz: 200, gyro_noise_density: 1.7e-4, gyro_random_walk: 2.0e-5, accel_noise_density: 2.0e-3, accel_random_walk: 3.0e-3}
gps: {rate_hz: 5, datum: [46.2044, 6.1432, 375.0], sigma_h_m: 0.02, sigma_v_m: 0.04}
mocap: {rate_hz: 100}
