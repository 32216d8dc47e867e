"""DisparityNode's diagnostics, with its message callback called directly (no DDS)."""

from __future__ import annotations

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from ros_harness import diagnostics_of, watched_from
from sensor_msgs.msg import CameraInfo, Image

from mocap_ros.nodes.disparity import DisparityNode
from mocap_ros.ros.stamps import ns_to_stamp

START_NS = 1_700_000_000_000_000_000
PERIOD_NS = 33_333_333


def stamped(msg: Image | CameraInfo, stamp_ns: int) -> Image | CameraInfo:
    msg.header.stamp = ns_to_stamp(stamp_ns)
    return msg


def test_stamps_left_waiting_by_a_lost_message_are_reported() -> None:
    """Input that stops after an image was lost on its way: nothing newer drops the stamps
    waiting for it, so the drop count stayed 0 and the status OK."""
    rclpy.init()
    try:
        node = DisparityNode()
        reports = diagnostics_of(node)
        for k in range(3):  # each without its right image (stream 1)
            for stream, msg in ((0, Image()), (2, CameraInfo()), (3, CameraInfo())):
                node._on_message(stream, stamped(msg, START_NS + k * PERIOD_NS))
        node._diagnostics.publish()  # they have just come: nothing to say yet
        assert reports[-1].level == DiagnosticStatus.STALE, reports[-1].message
        node._diagnostics.publish()  # a whole report period later, still waiting
        assert reports[-1].level == DiagnosticStatus.WARN
        assert reports[-1].message.startswith('3 stamps wait for a missing image or '
                                              'camera_info since the last report'), \
            reports[-1].message
        node._diagnostics.publish()  # still the same three: said again
        assert reports[-1].level == DiagnosticStatus.WARN
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_input_that_stops_is_said_to_have_stopped() -> None:
    """A stereo driver killed or paused: the status had stayed OK "matching" (killed), or
    blamed a message lost on its way and the Fast DDS profile every second (paused)."""
    rclpy.init()
    try:
        node = DisparityNode()
        reports = diagnostics_of(node)
        now = watched_from(node._input_watch)
        for stream, msg in ((0, Image()), (2, CameraInfo()), (3, CameraInfo())):
            node._on_message(stream, stamped(msg, START_NS))
        node._diagnostics.publish()
        assert 'no image or camera_info' not in reports[-1].message
        now[0] += 1.5  # within two report periods of the last message: nothing to say
        node._diagnostics.publish()
        assert 'no image or camera_info' not in reports[-1].message
        now[0] += 5.0
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.WARN
        assert reports[-1].message == (
            'no image or camera_info has come for 6 s (no node publishes /stereo/left/image_raw, '
            '/stereo/right/image_raw, /stereo/left/camera_info, /stereo/right/camera_info: is '
            'the stereo driver running?)'), reports[-1].message
        node._on_message(0, stamped(Image(), START_NS + PERIOD_NS))  # it comes again
        node._diagnostics.publish()
        assert 'no image or camera_info' not in reports[-1].message
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_input_that_never_comes_is_pointed_out_with_the_topics_nobody_publishes() -> None:
    """The README's ZED remap with no ZED running: nothing was said but STALE "no stereo pair
    yet" on /diagnostics, no WARN in the log."""
    rclpy.init(args=['--ros-args', '-r', '/stereo/left/image_raw:=/zed/left/image_rect_color'])
    try:
        node = DisparityNode()
        reports = diagnostics_of(node)
        now = watched_from(node._input_watch)
        now[0] += 5.0  # a replay's driver holds its first pair until the graph has matched
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.STALE, reports[-1].message
        now[0] += 5.0
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.WARN
        assert reports[-1].message.startswith(
            'no image or camera_info came in 10 s since the start (no node publishes '
            '/zed/left/image_rect_color, /stereo/right/image_raw'), reports[-1].message
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
