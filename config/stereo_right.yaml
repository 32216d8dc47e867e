# Default calibration (right camera): the synthetic rig, rectified and distortion-free.
# 320x240, fx = fy = 300 px, principal point at the image centre, baseline 0.12 m
# (right P[0,3] = -fx * 0.12). Replace with mocap_calibrate's output for a real camera.
image_width: 320
image_height: 240
camera_name: stereo_right
camera_matrix:
  rows: 3
  cols: 3
  data: [300.0, 0.0, 159.5, 0.0, 300.0, 119.5, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [300.0, 0.0, 159.5, -36.0, 0.0, 300.0, 119.5, 0.0, 0.0, 0.0, 1.0, 0.0]
