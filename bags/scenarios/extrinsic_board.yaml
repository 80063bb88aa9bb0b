# Camera pose in the mocap frame (the study's 12-parameter calibration): a static camera watches a
# 9x6-inner-corner chessboard carried by a mocap body that tilts it by up to 30 degrees about two axes.
# 40 mm squares at 0.8 m stay wider than cv2.cornerSubPix's 23 px window when tilted (25 mm ones
# bias the corners by several px). The mocap frame is deliberately far from the world
# (world_in_mocap), so T_camera_mocap is a non-trivial pose.
# The simulator's mocap body IS the board frame (no board-to-body offset option), so the truth is
# T_body_board = identity and T_camera_mocap = (T_mocap_world T_world_camera)^-1; /mocap/camera/pose
# carries the camera's truth for comparison.
name: extrinsic_board
duration_s: 6
seed: 31
camera:
  info: ../cameras/sim_640x480.yaml
  rate_hz: 8
  noise: {gaussian_sigma: 0.004}
  pose: {position: [0.16, 0.1, -0.8], look_at: [0.16, 0.1, 0.0], up: [0, -1, 0]}
objects:
  # OpenCV board frame: origin at the first inner corner, x right, y down, z into the board.
  - name: board
    type: chessboard
    cols: 10
    rows: 7
    square_m: 0.04
    trajectory:
      waypoints:
        - {t_s: 0.0, position: [0.0, 0.0, 0.0], rpy_deg: [0, 0, 0]}
        - {t_s: 1.0, position: [0.05, 0.02, 0.05], rpy_deg: [30, 0, 15]}
        - {t_s: 2.0, position: [-0.03, 0.04, -0.15], rpy_deg: [0, 30, -15]}
        - {t_s: 3.0, position: [0.02, -0.03, 0.15], rpy_deg: [-30, 10, 0]}
        - {t_s: 4.0, position: [0.06, 0.0, 0.0], rpy_deg: [5, -30, 20]}
        - {t_s: 5.0, position: [-0.04, -0.02, 0.12], rpy_deg: [25, 25, -20]}
        - {t_s: 6.0, position: [0.0, 0.03, -0.1], rpy_deg: [-25, -25, 0]}
mocap:
  rate_hz: 100
  world_in_mocap: {position: [1.2, -0.4, 0.9], rpy_deg: [5, -3, 40]}
  bodies: [board, camera]
