# ROS parameters of a regression / demo replay (mocap_graph --params-file, every node).
# Image subscriptions are best effort by default (a live camera drops rather than queues);
# a replay makes them reliable and keeps every frame a node has not taken yet (keep_all), and
# their publishers keep 10 frames (not 2), so that a graph slower than the bag falls behind
# instead of losing frames, and the figures measure accuracy. Attention's queue of frames
# waiting for the disparity node's outputs is as deep (its camera_info comes straight from the
# driver, as far ahead as the disparity node lags). The queued frames take memory: about
# 14 MB per second of 320x240 images that the graph is behind. mocap_graph waits at the end
# of the bag while joint states still come. Used by mocap_ros/tools/demo.py (replay).
/**:
  ros__parameters:
    qos_overrides:
      /stereo/left/image_raw:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          history: keep_all
      /stereo/right/image_raw:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          history: keep_all
      /stereo/left/camera_info:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          history: keep_all
      /stereo/right/camera_info:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          history: keep_all
      /stereo/left/image_rect:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          history: keep_all
      /stereo/disparity:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          history: keep_all
      /stereo/confidence:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          history: keep_all
/**/attention:
  ros__parameters:
    queue_size: 1000
