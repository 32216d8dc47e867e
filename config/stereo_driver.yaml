# stereo_driver: stereo pairs + camera_info from a camera, video, image folder, bag or the
# synthetic scene. Descriptions and ranges: mocap_ros/nodes/stereo_driver.py (PARAMS).
/**/stereo_driver:
  ros__parameters:
    source: synthetic              # camera | video | images | bag | synthetic
    rate: 0.0                      # Hz; 0 = the source's own (fps, video file rate, bag timing)
    loop: false                    # restart video / images / bag at their end
    exit_at_end: false             # false: stay alive, idle, when a finite source ends
    # Set by mocap_graph for replays: "TOPIC=N,..." matched subscribers each output needs
    # before the first pair goes out (empty: at once); see mocap_ros/ros/subscriber_gate.py.
    wait_for_subscribers: ''
    wait_timeout_s: 30.0
    # The subscribers' side of a match can follow the driver's: by a few hundred ms on a loaded
    # machine, and by seconds when a discovery message was lost and waits for its writer's next
    # heartbeat (Fast DDS default: every 3 s). With 1.5 s here a regression replay lost its
    # first 14 frames at 10 fps, at attention, every match seen by the publishers. This one
    # wait gives every hop at least as long: each matched on its publisher's side before it.
    wait_settle_s: 3.5
    # camera and synthetic
    width: 320
    height: 240
    fps: 30.0                      # also the rate of the images source
    left_device: '0'               # index or /dev/videoN
    right_device: '1'              # empty: left_device delivers side-by-side frames
    camera_fourcc: ''              # e.g. MJPG: two webcams on one USB bus often need it
    # video
    left_video: ''
    right_video: ''                # empty: left_video is side by side
    # images
    image_folder: ''
    left_pattern: 'left*'          # globs inside image_folder, e.g. left/*.png; image files only,
                                   # paired by what the wildcards match (left07 with right07)
    right_pattern: 'right*'
    # bag (rosbag2, sqlite3 or MCAP)
    bag_path: ''
    left_topic: /stereo/left/image_raw    # Image or CompressedImage; when the bag lacks it,
    right_topic: /stereo/right/image_raw  # its /compressed topic (image_transport) is read
    bag_pairing: auto              # exact | approximate (nearest stamp) | auto: exact when at
                                   # least half the frames have equal stamps
    bag_pairing_tolerance_s: 0.0   # approximate: largest difference; 0 = half a frame
    left_info_topic: /stereo/left/camera_info
    right_info_topic: /stereo/right/camera_info
    rate_factor: 1.0               # playback speed relative to the recording
    # synthetic
    synthetic_gesture: slow_wave
    synthetic_seed: 0
    # calibration (empty = config/stereo_left.yaml, config/stereo_right.yaml, the synthetic
    # rig's); a bag's camera_info is used unless these are given; the synthetic scene always
    # uses its own rig
    left_camera_info_url: ''
    right_camera_info_url: ''
    publish_clock: false           # /clock with each pair's stamp (ros2 bag play --clock), for
                                   # RViz/TF users with use_sim_time on replayed stamps
    left_frame_id: stereo_left_optical_frame
    right_frame_id: stereo_right_optical_frame
    diagnostics_period_s: 1.0      # /diagnostics: pairs published and skipped, the source's state
