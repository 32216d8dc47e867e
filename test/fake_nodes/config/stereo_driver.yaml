stereo_driver:
  ros__parameters:
    fail_at_start: false
    source: synthetic
    fps: 30.0
    max_frames: 0
    bag_path: ''
    video_path: ''
    images_path: ''
    gesture: wave
    rate: 1.0
    loop: false
