image_width: 720
image_height: 576
camera_name: sim_720x576
camera_matrix:
  rows: 3
  cols: 3
  data: [700.0, 0.0, 359.5, 0.0, 700.0, 287.5, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.08, 0.02, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [700.0, 0.0, 359.5, 0.0, 0.0, 700.0, 287.5, 0.0, 0.0, 0.0, 1.0, 0.0]
