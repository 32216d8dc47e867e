# pose_generator: head and hand points -> upper-body joint states (paper section 3).
# Descriptions and ranges: mocap_ros/nodes/pose_generator.py (PARAMS).
/**/pose_generator:
  ros__parameters:
    alternatives: 20               # N of paper equation (1)
    prefer_lower_elbow: true       # the paper's preference; applies with elbow_prior none only
    # Where the elbow settles on its circle. none: the paper (continuity, lower-elbow
    # preference). head: each frame the elbow turns towards the swivel whose flexion brings the
    # hand to the head (Kim et al. 2012, mocap_ros/core/swivel.py), combined with the elbow's
    # height at equal weight; the paper's validity search still applies.
    elbow_prior: head
    swivel_time_constant_s: 0.2
    swivel_gravity_weight: 1.0
    # The paper jumps to the nearest valid alternative however far round the elbow circle it
    # is; a robot that imitates must not see its elbow swing 100 degrees in one frame. Faster
    # swings (over the time between stamps) are only taken to re-acquire an arm held this long,
    # or an arm with no valid pose yet (it holds the rest pose, which was never seen).
    max_elbow_swing_rate_rad_s: 15.0
    reacquire_after_s: 0.25
    # A hand this far beyond the arm's reach (at scale 1) is no hand of this body: a false
    # depth or another person's. The arm holds (status unreachable) instead of snapping
    # straight towards it. On CMU clips true hands overreach the model by at most 7 cm.
    max_hand_overreach_m: 0.35
    # A hand resting on the belly or touching the face often lies in the model's boxes (placed
    # from the head alone), where no pose reaches it. true: the hand goes to the nearest point
    # from which the model's hand touches the body (arm_status hand_on_body). false: the arm
    # holds its last valid pose, as in the paper.
    move_hands_out_of_body: true
    camera_pitch_rad: 0.0          # camera pitched down by this angle (0 = level)
    root_smoothing: 0.5            # exponential smoothing of the head for the root pose
    root_facing: optical_axis      # optical_axis: square to the camera | camera: turned to it
    root_reset_distance_m: 0.5     # head jump that restarts the smoothing
    # A head waits this long for its hands. attention publishes them before the head, so
    # they are normally there already and a hand still missing was not found; the wait only
    # covers topics overtaking each other on the way (raise it when the points cross a
    # network).
    pairing_timeout_s: 0.003
    markers_rate_hz: 10.0
    diagnostics_period_s: 0.5
    max_point_distance_m: 8.0
    scale_change_threshold: 0.005  # relative; the URDF is republished above it
    initial_scale: 1.0             # until /mocap/model_scale arrives
    max_scale_rate_per_s: 0.25     # a new scale is reached gradually (1.0 -> 1.12 in 0.5 s):
                                   # arrived whole, it had bent a straight elbow 1 rad at once
    # Set by mocap_graph for replays: "TOPIC=N,..." matched subscribers each output needs
    # before this node takes input (empty: at once); see mocap_ros/ros/subscriber_gate.py.
    wait_for_subscribers: ''
    wait_timeout_s: 30.0
