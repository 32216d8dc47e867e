# disparity: rectified left image, disparity and confidence from the raw stereo pair.
# Descriptions and ranges: mocap_ros/nodes/disparity.py (PARAMS); the matcher and the
# confidence are documented in mocap_ros/core/disparity.py.
/**/disparity:
  ros__parameters:
    algorithm: bm                  # bm (block matching, as the paper's SVS) | sgbm
    min_disparity: 0
    num_disparities: 64            # used only when min_depth_m is 0
    min_depth_m: 1.0               # nearest depth matched: the range reaches f*T/1.0 m
    max_depth_m: 6.0               # farthest depth matched (a person 5 m away, plus arm reach;
                                   # farther pixels are invalid): the range starts at f*T/6 m.
                                   # The default rig (f 300 px, T 0.12 m at 320x240) searches
                                   # 32 disparities from 6 px; 48 from 0 with max_depth_m 0
    block_size: 9
    texture_threshold: 10          # bm only
    uniqueness_ratio: 10           # %
    speckle_window_size: 100       # px; 0 = no speckle filter
    speckle_range: 4               # px
    prefilter_type: xsobel         # bm only: xsobel | normalized_response
    prefilter_size: 9              # bm normalized_response window
    prefilter_cap: 31
    lr_check: internal             # none | internal (cheap gate) | mirrored (2x work, graded)
    lr_max_diff: 1                 # px
    confidence_texture: 0.5        # RMS gradient, grey levels/px, at texture confidence 0.5
    confidence_disparity_std: 0.5  # local disparity std, px, at smoothness confidence 0.5
    max_match_width: 320           # wider images matched at 1/2 or 1/4 size (640x480 -> 320x240,
                                   # about 4x faster); 0 = always full size
    match_threads: 0               # 0: auto, two threads only while frames come nearly back
                                   # to back; 1: the node's thread only, the least CPU at a
                                   # camera's rate; 2: always two halves at once
    background_match: auto         # match on a worker thread so that the executor thread goes
                                   # on with other work. auto: while the node shares its
                                   # executor with other nodes (mocap_container) and frames
                                   # come nearly back to back; always; never
    queue_size: 10                 # incomplete stamps kept while pairing
    approximate_sync: false        # true: pair the cameras by nearest stamp (cameras that stamp
                                   # their frames independently, as stereo_image_proc's option)
    approximate_sync_tolerance_seconds: 0.0  # largest stamp difference paired (0: no limit);
                                   # stereo_image_proc's name, hence not ..._s
    diagnostics_period_s: 1.0
    # Set by mocap_graph for replays: "TOPIC=N,..." matched subscribers each output needs
    # before this node takes input (empty: at once); see mocap_ros/ros/subscriber_gate.py.
    wait_for_subscribers: ''
    wait_timeout_s: 30.0
