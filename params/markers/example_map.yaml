# Marker maps, boards and tangible tools of the marker_tracker (format: ar_tracking/markers/maps.py).
# Dictionary: DICT_4X4_50. Ids of maps are not tracked as single markers.
maps:
  - name: site                 # a site map: 4 markers on a wall, target frame at the first one
    markers:
      - {id: 10, size_m: 0.10, xyz: [0.0, 0.0, 0.0], rpy_deg: [0, 0, 0]}
      - {id: 11, size_m: 0.10, xyz: [0.40, 0.0, 0.0], rpy_deg: [0, 0, 0]}
      - {id: 12, size_m: 0.10, xyz: [0.0, 0.30, 0.0], rpy_deg: [0, 0, 0]}
      - {id: 13, size_m: 0.10, xyz: [0.40, 0.30, 0.05], rpy_deg: [0, 20, 0]}
  - name: board
    grid_board: {cols: 3, rows: 2, marker_size_m: 0.04, separation_m: 0.01, first_id: 20}
pairs:
  - {name: ruler, from: marker_1, to: marker_2}     # distance between two hand-held markers
tools:
  - {name: pointer, target: marker_5, hold_frames: 2}
