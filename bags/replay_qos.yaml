# ROS parameters of a regression / demo replay (mocap_graph --params-file, every node).
# Image subscriptions are best effort by default (a live camera drops rather than queues);
# a replay makes them reliable, and their publishers keep 10 frames (not 2) for a subscriber
# that falls behind, so that no frame is lost to the transport on a loaded machine and the
# figures measure accuracy. Used by mocap_ros/tools/demo.py (replay).
/**:
  ros__parameters:
    qos_overrides:
      /stereo/left/image_raw:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          depth: 10
      /stereo/right/image_raw:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          depth: 10
      /stereo/left/camera_info:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          depth: 10
      /stereo/right/camera_info:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          depth: 10
      /stereo/left/image_rect:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          depth: 10
      /stereo/disparity:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          depth: 10
      /stereo/confidence:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          depth: 10
