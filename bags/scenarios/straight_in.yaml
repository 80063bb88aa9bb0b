# Approach 1 of the aerial-refuelling study: straight in along the target's normal, 3 m -> 0.6 m.
name: straight_in
duration_s: 10
seed: 1
camera:
  info: ../cameras/sim_640x480.yaml
  rate_hz: 15
  noise: {gaussian_sigma: 0.006, shot_full_well: 4000}
  trajectory:
    waypoints:
      - {t_s: 0, position: [0.0, 0.0, 3.0], look_at: [0, 0, 0], up: [0, 1, 0]}
      - {t_s: 10, position: [0.0, 0.0, 0.6], look_at: [0, 0, 0], up: [0, 1, 0]}
objects: &targets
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
imu: {rate_hz: 200, T_CI_m: [0.03, 0.0, -0.02], R_CI_rpy_deg: [0, 0, 90],
      gyro_noise_density: 1.7e-4, gyro_random_walk: 2.0e-5, accel_noise_density: 2.0e-3, accel_random_walk: 3.0e-3}
mocap: {rate_hz: 100}
