# ROS parameters of a regression / demo replay (mocap_graph --params-file, every node).
# Image subscriptions are best effort by default (a live camera drops rather than queues);
# a replay makes them reliable, keeping up to 100 frames a node has not taken yet (about 3 s at
# 30 fps), and their publishers keep 10 frames (not 2), so that a graph slower than the bag for
# a while falls behind instead of losing frames, and the figures measure accuracy. Attention's
# queue of frames waiting for the disparity node's outputs is deeper than the disparity node
# and attention can lag together (its camera_info comes straight from the driver). The queues
# are bounded, not keep_all: a graph slower than the bag for good fell further and further
# behind, its memory grew by gigabytes and attention's queue overflowed, after which no frame
# was posed; bounded, it loses the frames beyond 100 and goes on. mocap_graph waits at the end
# of the bag while joint states still come. Used by mocap_ros/tools/demo.py (replay).
/**:
  ros__parameters:
    qos_overrides:
      /stereo/left/image_raw:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          depth: 100
      /stereo/right/image_raw:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          depth: 100
      /stereo/left/camera_info:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          depth: 100
      /stereo/right/camera_info:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          depth: 100
      /stereo/left/image_rect:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          depth: 100
      /stereo/disparity:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          depth: 100
      /stereo/confidence:
        publisher:
          depth: 10
        subscription:
          reliability: reliable
          depth: 100
/**/attention:
  ros__parameters:
    queue_size: 1000
