"""AttentionNode's warnings, with its methods called directly (no DDS)."""

from __future__ import annotations

from typing import Any

import rclpy
from ros_harness import diagnostics_of, watched_from

from mocap_ros.core.attention import AttentionResult
from mocap_ros.core.triangulation import Point3
from mocap_ros.nodes.attention import AttentionNode


def test_a_person_too_far_for_the_depth_resolution_is_warned_of() -> None:
    """At 640x480 (f 600 px, T 0.12 m) hands were 25-40 cm off at 4.5-5 m, without a word."""
    rclpy.init()
    try:
        node = AttentionNode()
        lines: list[str] = []

        def warning(message: str, **_: Any) -> None:
            lines.append(message)

        node.get_logger().warning = warning  # type: ignore[method-assign]
        focal_baseline = 600.0 * 0.12
        node._warn_if_far(AttentionResult(head=Point3(0.0, 0.0, 3.5)), focal_baseline)
        assert lines == []  # 17 cm a pixel: still usable (hands 5-8 cm off)
        node._warn_if_far(AttentionResult(head=Point3(0.0, 0.0, 4.5)), focal_baseline)
        assert len(lines) == 1 and lines[0].startswith(
            'the person is 4.5 m away, where one pixel of disparity is 28 cm of depth'), lines
        node._warn_if_far(AttentionResult(), focal_baseline)  # no head: nothing to say
        assert len(lines) == 1
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_no_frame_processed_names_the_inputs_no_node_publishes() -> None:
    """The disparity node gone: attention said only "no frame processed"."""
    from diagnostic_msgs.msg import DiagnosticStatus

    rclpy.init()
    try:
        node = AttentionNode()
        reports = diagnostics_of(node)
        now = watched_from(node._frame_watch)
        node._diagnostics.publish()  # a replay's first pair may be seconds away
        assert reports[-1].level == DiagnosticStatus.STALE, reports[-1].message
        now[0] += 10.0
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.WARN
        assert reports[-1].message.startswith(
            'no frame processed: no node publishes /stereo/left/image_rect'), reports[-1].message
        assert reports[-1].message.endswith('/stereo/left/camera_info')
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_a_slow_source_is_not_reported_as_stopped_between_its_frames() -> None:
    """A 1 fps image folder and reports every second: every other report had said WARN "no
    frame processed"."""
    from diagnostic_msgs.msg import DiagnosticStatus

    rclpy.init()
    try:
        node = AttentionNode()
        reports = diagnostics_of(node)
        now = watched_from(node._frame_watch)
        for _ in range(4):  # a frame a second, with a head
            node._frames += 1
            node._found['head'] += 1
            node._frame_watch.arrived()
            now[0] += 0.5
            node._diagnostics.publish()
            assert reports[-1].level == DiagnosticStatus.OK, reports[-1].message
            now[0] += 0.5
            node._diagnostics.publish()  # none in this half second: the next is not due
            assert reports[-1].level == DiagnosticStatus.OK, reports[-1].message
            assert reports[-1].message.startswith('waiting for the next frame')
        now[0] += 2.5  # three seconds without one: stopped
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.WARN
        assert reports[-1].message.startswith('no frame processed')
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
