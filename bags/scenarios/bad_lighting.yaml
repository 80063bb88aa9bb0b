# Nonlinear illumination: low light, a strong gradient, a glare patch and a sudden drop in brightness at 4 s.
name: bad_lighting
duration_s: 8
seed: 8
camera:
  info: ../cameras/sim_640x480.yaml
  rate_hz: 15
  gamma: 2.2
  noise: {gaussian_sigma: 0.01, shot_full_well: 1500}
  lighting:
    direction: [0.4, -0.3, -1.0]
    low_light: 0.6
    gradient: {from: 1.4, to: 0.25, angle_deg: 20}
    glare: {center_px: [430, 170], radius_px: 60, strength: 0.9}
    brightness_steps: [{t_s: 4.0, factor: 0.35}, {t_s: 6.0, factor: 2.2}]
  trajectory:
    waypoints:
      - {t_s: 0, position: [0.3, 0.2, 1.6], look_at: [0, 0, 0], up: [0, 1, 0]}
      - {t_s: 4, position: [-0.3, 0.0, 1.2], look_at: [0, 0, 0], up: [0, 1, 0]}
      - {t_s: 8, position: [0.1, -0.2, 0.8], look_at: [0, 0, 0], up: [0, 1, 0]}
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
mocap: {rate_hz: 100}
