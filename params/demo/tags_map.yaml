# The demo scene's 2x2 AprilTag map (bags/scenarios/demo.yaml, object "map"): ids 0-3, 8 cm, 2 cm apart.
maps:
  - name: map
    grid_board: {cols: 2, rows: 2, marker_size_m: 0.08, separation_m: 0.02, first_id: 0}
