# The timing test of the aerial-refuelling study: a tracked board moved up and down, seen by two
# streams of which one lags by 40 ms. The simulator's mocap offset (mocap.time_offset_s) shifts every
# body alike, so the lag is in the motion: `lagging` follows `board`'s waypoints 0.040 s later, i.e.
# T_lagging(t) = T_board(t - 0.040 s), and on the same mocap stamps
# `timing-offset --truth-topic /mocap/board/pose --estimate-topic /mocap/lagging/pose` must find +40 ms
# (estimate(t + offset) matches truth(t)). 120 Hz mocap puts the lag between samples (4.8 periods).
name: timing_offset
duration_s: 8
seed: 21
camera:
  info: ../cameras/sim_640x480_pinhole.yaml
  resolution: [160, 120]
  rate_hz: 2
  noise: {gaussian_sigma: 0.004}
  pose: {position: [0.0, -2.0, 0.1], look_at: [0, 0, 0.1], up: [0, 0, 1]}   # from the side; images are not used
objects:
  - name: board
    type: mesh
    shape: {type: box, size_m: [0.3, 0.2, 0.2]}
    color: [0.2, 0.4, 0.8]
    trajectory:
      waypoints:
        - {t_s: 0.0, position: [0.0, 0.0, 0.00]}
        - {t_s: 1.0, position: [0.0, 0.02, 0.30]}
        - {t_s: 2.0, position: [0.0, 0.00, -0.10]}
        - {t_s: 3.0, position: [0.0, 0.03, 0.45]}
        - {t_s: 4.5, position: [0.0, 0.00, 0.00]}
        - {t_s: 5.5, position: [0.0, 0.01, 0.20]}
        - {t_s: 7.0, position: [0.0, 0.00, -0.20]}
        - {t_s: 8.0, position: [0.0, 0.02, 0.10]}
  - name: lagging                  # the same block, 40 ms late: the two overlap in the images
    type: mesh
    shape: {type: box, size_m: [0.3, 0.2, 0.2]}
    color: [0.8, 0.5, 0.2]
    trajectory:
      waypoints:
        - {t_s: 0.04, position: [0.0, 0.0, 0.00]}
        - {t_s: 1.04, position: [0.0, 0.02, 0.30]}
        - {t_s: 2.04, position: [0.0, 0.00, -0.10]}
        - {t_s: 3.04, position: [0.0, 0.03, 0.45]}
        - {t_s: 4.54, position: [0.0, 0.00, 0.00]}
        - {t_s: 5.54, position: [0.0, 0.01, 0.20]}
        - {t_s: 7.04, position: [0.0, 0.00, -0.20]}
        - {t_s: 8.04, position: [0.0, 0.02, 0.10]}
mocap: {rate_hz: 120, bodies: [board, lagging]}
