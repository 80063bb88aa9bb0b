# A tool entering the slot it must go into, both CAD objects, seen by a camera moving slowly; two markers on the slot plate.
name: two_objects
duration_s: 8
seed: 9
camera:
  info: ../cameras/sim_640x480.yaml
  rate_hz: 15
  noise: {gaussian_sigma: 0.005}
  trajectory:
    waypoints:
      - {t_s: 0, position: [0.5, -0.6, 0.9], look_at: [0, 0, 0.05]}
      - {t_s: 8, position: [0.3, -0.7, 0.7], look_at: [0, 0, 0.05]}
objects:
  - name: slot
    type: mesh
    mesh: ../meshes/slot.ply
    color: [0.55, 0.55, 0.5]
    texture: {cell_m: 0.02, contrast: 0.4}
    pose: {position: [0, 0, 0.025]}
  - name: tool
    type: mesh
    mesh: ../meshes/tool.stl
    color: [0.75, 0.45, 0.25]
    texture: {cell_m: 0.015, contrast: 0.5}
    trajectory:
      waypoints:
        # The tool hangs shaft-down (rolled 180 deg) and descends into the opening.
        - {t_s: 0, position: [0.1, 0.05, 0.45], rpy_deg: [180, 0, 20]}
        - {t_s: 5, position: [0.0, 0.0, 0.3], rpy_deg: [180, 0, 0]}
        - {t_s: 8, position: [0.0, 0.0, 0.26], rpy_deg: [180, 0, 0]}
  - {name: marker1, type: marker, dictionary: DICT_4X4_50, id: 1, size_m: 0.06, pose: {position: [0.16, 0.0, 0.0]}}
  - {name: marker2, type: marker, dictionary: DICT_4X4_50, id: 2, size_m: 0.06, pose: {position: [-0.16, 0.0, 0.0]}}
mocap: {rate_hz: 100}
