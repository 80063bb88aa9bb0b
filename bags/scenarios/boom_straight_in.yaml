# Approach 4: straight in with a refuelling boom fixed in the camera frame, reaching up from the bottom of the view to just below its centre.
name: boom_straight_in
duration_s: 10
seed: 4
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
occluders:
  # World position = R_world_camera * offset_m + p_camera: the boom covers the same pixels all along.
  - {type: boom, mesh: ../meshes/boom.obj, offset_m: [0.0, 0.23, 0.54], rpy_deg: [30, 0, 0], color: [0.12, 0.12, 0.14]}
