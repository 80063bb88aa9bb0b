# The camera sweeps around a 7x5-square ChArUco board (DICT_5X5_100, 30 mm squares, 22 mm markers).
name: calib_charuco
duration_s: 6
seed: 10
camera:
  info: ../cameras/sim_640x480.yaml
  rate_hz: 5
  noise: {gaussian_sigma: 0.004}
  trajectory:
    waypoints:
      - {t_s: 0, position: [0.12, 0.09, -0.45], look_at: [0.105, 0.075, 0], up: [0, -1, 0]}
      - {t_s: 2, position: [0.35, 0.0, -0.4], look_at: [0.105, 0.075, 0], up: [0, -1, 0]}
      - {t_s: 4, position: [-0.1, 0.2, -0.38], look_at: [0.105, 0.075, 0], up: [0, -1, 0]}
      - {t_s: 6, position: [0.1, -0.1, -0.5], look_at: [0.105, 0.075, 0], up: [0, -1, 0]}
objects:
  # OpenCV board frame: origin at the top-left corner of the squares, x right, y down, z into the board.
  - {name: board, type: charuco, cols: 7, rows: 5, square_m: 0.03, marker_m: 0.022, dictionary: DICT_5X5_100}
