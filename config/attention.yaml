# attention node (paper section 2.1): face, relevant disparities, silhouette, skin, hands, 3D.
# Sizes are relative to the face or the image so the same values fit 320x240 and 640x480.
/**/attention:
  ros__parameters:
    # Face: OpenCV's haarcascade_frontalface_default.xml
    face_scale_factor: 1.1          # cascade pyramid step
    face_min_neighbors: 4           # detections needed to accept a face
    face_tracked_min_neighbors: 2   # ... near the tracked face (JPEG bags lost 3 frames in 26
                                    # with 4: the count dips as the hand waves by)
    face_min_width_frac: 0.075      # smallest face searched while lost / image width
    face_max_distance_m: 4.0        # ... or the size of a face this far, if smaller (the
                                    # fraction is 144 px at 1920 wide; a face 2 m away ~100)
    face_max_width_frac: 0.5        # largest face searched while lost / image width
    face_full_search_every: 10      # while lost, whole-image search every N frames
    face_skin_candidates: 3         # while lost, skin blobs searched for a face each frame
    face_candidate_tolerance: 1.6   # size tolerance of a search around a skin blob
    face_roi_margin: 2.0            # tracked search window = predicted face x this
    face_roi_face_px: 36.0          # tracked window resized so the face is about this wide
    face_size_tolerance: 1.5        # tracked face may shrink/grow by this factor per search
    face_redetect_every: 3          # while tracked, cascade every N frames, template between
    head_max_unconfirmed: 10        # frames followed by template only before the head is lost
    face_min_width_m: 0.05          # a face box narrower at its depth is no face (about 0.15 m;
                                    # a 0.9 m child's 6-7 cm)
    face_max_width_m: 0.30          # ... or wider (a textured wall); both 0: no check
    head_depth_offset_m: 0.08       # head centre behind the face surface (body model head_center)
    hand_depth_offset_m: 0.02       # hand centre behind its visible surface
    template_min_score: 0.6         # least normalised correlation of the head template
    head_max_motion_face_widths: 0.5 # head template search radius per frame, face widths
    # Relevant disparities and silhouette
    reach_m: 1.0                    # band = face depth -/+ this (arm reach)
    band_min_depth_m: 0.3           # the band never reaches nearer than this
    valid_min_disparity: 0.5        # smaller (or non-finite) disparities are invalid, px
    min_confidence: 0.3             # less confident pixels give no disparity (0..1)
    face_depth_core: 0.6            # central fraction of the face box giving its disparity
    silhouette_downsample_levels: 2 # connected components at 1/2^N resolution, N at most this
    silhouette_coarse_face_px: 12.0 # ...and the face at least this wide there
    silhouette_close_px: 3          # closing kernel at that resolution (<= 1: none)
    silhouette_attach_gap_face_widths: 1.5 # a band region this near the silhouette joins it...
    silhouette_attach_max_area_faces: 3.0  # ...if at most this many face boxes and 10 % nearer
                                    # than the face (a hand cut off by its unmatched forearm
                                    # pointing at the camera)
    # Skin colour model (CrCb Gaussian learned from the face)
    skin_learning_rate: 0.1
    skin_max_sigma: 3.0             # Mahalanobis distance of skin in CrCb
    skin_min_luma: 40               # darker pixels are never skin (0..255)
    skin_min_std: 4.0               # floor of the model's std per chroma axis
    skin_max_std_of_prior: 1.0      # ceiling of the learned std per axis, times the prior's
                                    # (sensor noise, Bayer demosaicing); 0: none
    skin_chroma_blur_px: 3          # odd Gaussian window smoothing the colour read as skin
                                    # (noise made clothing skin in specks); 0: none
    # Hands
    hand_min_area_face_frac: 0.05   # smallest hand blob / face box area
    hand_max_motion_face_widths: 1.5 # search radius per frame, face widths
    hand_face_exclusion: 1.8        # face box grown this much in width is not a hand
    hand_hair_exclusion: 0.6        # nor this many face heights above it
    hand_neck_exclusion: 0.6        # nor this many below it
    hand_max_misses: 5              # unmatched frames before a hand is dropped
    hand_max_merged_frames: 15      # frames a hand may share the other hand's blob
    # Region depth
    depth_method: robust            # robust | most_confident (the paper's)
    depth_full_support_px: 20       # valid pixels at which a region's depth is fully trusted
    depth_gate_px: 2.0              # weakly supported jumps larger than this are rejected
    # Node
    queue_size: 30                  # stamps waiting for all their inputs; camera_info comes
                                    # straight from the driver, ahead of the disparity outputs
                                    # by the disparity node's lag (frames): no shorter than that
    use_confidence: true            # false: a disparity source without /stereo/confidence
                                    # (stereo_image_proc, GPU matchers): valid = confident
    attention_image_max_rate_hz: 10.0 # /mocap/attention/image, only with subscribers (0: off)
    diagnostics_period_s: 1.0
    opencv_threads: 1               # OpenCV threads of this process (0: OpenCV default)
    # Set by mocap_graph for replays: "TOPIC=N,..." matched subscribers each output needs
    # before this node takes input (empty: at once); see mocap_ros/ros/subscriber_gate.py.
    wait_for_subscribers: ''
    wait_timeout_s: 30.0
