# model_scaler: person height from the head point -> /mocap/model_scale (paper section 3.4).
# Descriptions and ranges: mocap_ros/nodes/model_scaler.py (PARAMS).
/**/model_scaler:
  ros__parameters:
    # The pose generator models a seated person (paper section 3.1); so does the built-in
    # synthetic scene, whose camera is 1.0 m above the floor. Set these to your rig.
    camera_height_m: 1.0           # optical centre above the floor
    camera_pitch_rad: 0.0          # camera pitched down by this angle (0 = level)
    posture: seated                # standing | seated
    seat_height_m: 0.45            # seated posture only
    window: 60                     # head samples in the robust estimate
    min_samples: 15                # samples before the first estimate
    outlier_mads: 3.0              # MAD rejection threshold
    min_height_m: 1.0
    max_height_m: 2.2
    max_point_distance_m: 8.0      # farther head points are rejected (as pose_generator's)
    scale_change_threshold: 0.01   # relative ratio change that triggers a publication
    republish_period_s: 5.0        # otherwise republish with a head point once this long has
                                   # passed (0 = only on change; the topic is latched)
    diagnostics_period_s: 1.0      # /diagnostics: the estimate, its samples, rejected points
    # Set by mocap_graph for replays: "TOPIC=N,..." matched subscribers each output needs
    # before this node takes input (empty: at once); see mocap_ros/ros/subscriber_gate.py.
    wait_for_subscribers: ''
    wait_timeout_s: 30.0
