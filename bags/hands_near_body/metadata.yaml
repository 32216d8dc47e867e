rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    mocap_synth.camera_height_m: '1.0'
    mocap_synth.camera_pitch_rad: '0.0'
    mocap_synth.command: mocap_synth --gesture hands_near_body --fps 30 --frames
      90 --compact --quiet -o bags/hands_near_body
    mocap_synth.distance_m: '2.0'
    mocap_synth.motion: hands_near_body
    mocap_synth.person_height_m: '1.7'
    mocap_synth.posture: seated
    mocap_synth.seat_height_m: '0.45'
    mocap_synth.seed: '0'
  duration:
    nanoseconds: 2966666667
  files:
  - duration:
      nanoseconds: 2966666667
    message_count: 990
    path: hands_near_body.mcap
    starting_time:
      nanoseconds_since_epoch: 1767225600000000000
  message_count: 990
  relative_file_paths:
  - hands_near_body.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1767225600000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 90
    topic_metadata:
      name: /stereo/left/image_raw
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Image
      type_description_hash: 
        RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47
  - message_count: 90
    topic_metadata:
      name: /stereo/right/image_raw
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Image
      type_description_hash: 
        RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47
  - message_count: 90
    topic_metadata:
      name: /stereo/left/camera_info
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/CameraInfo
      type_description_hash: 
        RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275
  - message_count: 90
    topic_metadata:
      name: /stereo/right/camera_info
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/CameraInfo
      type_description_hash: 
        RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275
  - message_count: 90
    topic_metadata:
      name: /ground_truth/joint_states
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 90
    topic_metadata:
      name: /ground_truth/head
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PointStamped
      type_description_hash: 
        RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897
  - message_count: 90
    topic_metadata:
      name: /ground_truth/left_hand
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PointStamped
      type_description_hash: 
        RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897
  - message_count: 90
    topic_metadata:
      name: /ground_truth/right_hand
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PointStamped
      type_description_hash: 
        RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897
  - message_count: 90
    topic_metadata:
      name: /ground_truth/left_elbow
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PointStamped
      type_description_hash: 
        RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897
  - message_count: 90
    topic_metadata:
      name: /ground_truth/right_elbow
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PointStamped
      type_description_hash: 
        RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897
  - message_count: 90
    topic_metadata:
      name: /ground_truth/model_scale
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64
      type_description_hash: 
        RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
  version: 9
