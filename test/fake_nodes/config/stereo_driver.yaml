# The real driver's source parameters (mocap_graph passes them), plus max_frames of the stand-in.
stereo_driver:
  ros__parameters:
    fail_at_start: false
    source: synthetic
    rate: 0.0
    loop: false
    exit_at_end: false
    wait_for_subscribers: ''
    wait_settle_s: 0.0
    fps: 30.0
    left_video: ''
    right_video: ''
    image_folder: ''
    bag_path: ''
    rate_factor: 1.0
    synthetic_gesture: slow_wave
    max_frames: 0
