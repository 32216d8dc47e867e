"""A QoS override of one topic changes that topic's endpoint only.

rclpy writes ``qos_overrides`` into the profile object an endpoint is created with; the nodes
must hand it a copy, or one override would leak into the shared profile and every endpoint
created after it (found when a depth override of /stereo/left/camera_info deepened the image
publishers too).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from rclpy.qos import ReliabilityPolicy, qos_profile_sensor_data

from mocap_ros.ros import qos

OVERRIDES = """\
/**:
  ros__parameters:
    qos_overrides:
      /stereo/left/image_rect:
        subscription:
          reliability: reliable
          depth: 7
      /stereo/left/camera_info:
        publisher:
          depth: 50
      /mocap/attention/image:
        publisher:
          depth: 9
"""


@pytest.fixture()
def ros(tmp_path: Path):  # type: ignore[no-untyped-def]
    import rclpy

    params = tmp_path / 'overrides.yaml'
    params.write_text(OVERRIDES, encoding='utf-8')
    rclpy.init(args=['test', '--ros-args', '--params-file', str(params)])
    yield rclpy
    rclpy.try_shutdown()


def test_an_override_of_one_topic_leaves_the_others(ros) -> None:  # type: ignore[no-untyped-def]
    from mocap_ros.nodes.attention import AttentionNode
    from mocap_ros.nodes.stereo_driver import StereoDriverNode

    attention = AttentionNode()
    driver = StereoDriverNode()
    try:
        profiles = {sub.topic_name: sub.qos_profile for sub in attention.subscriptions}
        assert profiles['/stereo/left/image_rect'].reliability == ReliabilityPolicy.RELIABLE
        assert profiles['/stereo/left/image_rect'].depth == 7
        for topic in ('/stereo/disparity', '/stereo/confidence', '/stereo/left/camera_info'):
            assert profiles[topic].reliability == ReliabilityPolicy.BEST_EFFORT, topic
            assert profiles[topic].depth == qos.IMAGE_QOS.depth, topic
        own = {pub.topic_name: pub.qos_profile for pub in attention.publishers}
        assert own['/mocap/attention/image'].depth == 9
        publishers = {pub.topic_name: pub.qos_profile for pub in driver.publishers}
        assert publishers['/stereo/left/camera_info'].depth == 50
        for topic in ('/stereo/left/image_raw', '/stereo/right/image_raw',
                      '/stereo/right/camera_info'):
            assert publishers[topic].depth == qos.IMAGE_PUB_QOS.depth, topic
        assert qos.IMAGE_QOS.reliability == ReliabilityPolicy.BEST_EFFORT
        assert qos.IMAGE_QOS.depth == 5 and qos.IMAGE_PUB_QOS.depth == 2
        assert qos_profile_sensor_data == qos.IMAGE_QOS
    finally:
        driver.destroy_node()
        attention.destroy_node()
