"""PoseGeneratorNode's pairing timer, with its callbacks called directly (and, for hands
queued behind an overdue timer, real DDS messages within this process)."""

from __future__ import annotations

import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PointStamped
from ros_harness import diagnostics_of

from mocap_ros.nodes.pose_generator import PoseGeneratorNode
from mocap_ros.ros import qos
from mocap_ros.ros.lean_executor import LeanExecutor
from mocap_ros.ros.queued import messages_queued
from mocap_ros.ros.stamps import ns_to_stamp

HEAD = np.array([0.0, -0.3, 2.0])
HANDS = {'left': np.array([0.3, 0.1, 1.8]), 'right': np.array([-0.3, 0.1, 1.8])}


def point(stamp_ns: int, xyz: np.ndarray) -> PointStamped:
    msg = PointStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = 'camera'
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in xyz)
    return msg


def test_the_pairing_timer_runs_only_while_a_head_waits() -> None:
    rclpy.init()
    try:
        node = PoseGeneratorNode(['--ros-args', '-p', 'pairing_timeout_s:=0.003'])
        emitted: list[int] = []
        node._publish = lambda result: emitted.append(result.stamp_ns)  # type: ignore[method-assign]
        feed = {stream: node._point_callback(stream) for stream in ('left', 'right', 'head')}
        timer = node._poll_timer

        # Hands, then the head (attention's order): complete at once, the timer never armed.
        feed['left'](point(1_000, HANDS['left']))
        feed['right'](point(1_000, HANDS['right']))
        feed['head'](point(1_000, HEAD))
        assert emitted == [1_000] and timer.is_canceled()

        # A head without hands arms the timer; when it fires (no hand queued) the frame goes
        # out, and the timer stops instead of firing on with nothing to do.
        feed['head'](point(2_000, HEAD))
        assert emitted == [1_000] and not timer.is_canceled()
        time.sleep(0.004)
        node._on_timer()
        assert emitted == [1_000, 2_000] and timer.is_canceled()

        # A hand that completes a waiting frame stops the timer too.
        feed['head'](point(3_000, HEAD))
        feed['left'](point(3_000, HANDS['left']))
        assert not timer.is_canceled()
        feed['right'](point(3_000, HANDS['right']))
        assert emitted == [1_000, 2_000, 3_000] and timer.is_canceled()
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


@pytest.mark.dds
def test_hands_queued_behind_an_overdue_timer_still_pair_with_their_head() -> None:
    """The node took a head and was then descheduled while the hands arrived: when it runs
    again, the executor fires the overdue timer before it takes the queued hands, and the
    timer must leave them one more round instead of holding both arms."""
    rclpy.init()
    try:
        node = PoseGeneratorNode(['--ros-args', '-p', 'pairing_timeout_s:=0.003'])
        frames: list[tuple[int, bool]] = []
        node._publish = lambda result: frames.append(  # type: ignore[method-assign]
            (result.stamp_ns, 'no_target' not in (result.solution.left.status,
                                                  result.solution.right.status)))
        sender = rclpy.create_node('hands_sender')
        publishers = {side: sender.create_publisher(PointStamped, f'/mocap/{side}_hand',
                                                    qos.RESULT_QOS) for side in HANDS}
        hand_subscriptions = [s for s in node.subscriptions
                              if s.topic_name in ('/mocap/left_hand', '/mocap/right_hand')]
        assert len(hand_subscriptions) == 2
        assert wait_until(lambda: all(p.get_subscription_count() for p in publishers.values()))
        executor = LeanExecutor()
        executor.add_node(node)
        for stamp in (1_000, 2_000, 3_000):
            node._point_callback('head')(point(stamp, HEAD))
            for side, publisher in publishers.items():
                publisher.publish(point(stamp, HANDS[side]))
            assert wait_until(lambda: all(messages_queued([s], node.context)
                                          for s in hand_subscriptions))
            time.sleep(0.004)  # past the head's 3 ms deadline
            node._on_timer()  # what the executor runs first in the round
            assert stamp not in [f[0] for f in frames]
            deadline = time.monotonic() + 10.0
            while stamp not in [f[0] for f in frames] and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
        assert frames == [(1_000, True), (2_000, True), (3_000, True)]
        assert node._pairer.dropped == 0
        executor.shutdown()
        sender.destroy_node()
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def wait_until(condition, timeout_s: float = 10.0) -> bool:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.01)
    return False


def test_diagnostics_say_when_hands_come_without_a_head() -> None:
    from diagnostic_msgs.msg import DiagnosticStatus

    rclpy.init()
    try:
        node = PoseGeneratorNode(['--ros-args', '-p', 'pairing_timeout_s:=0.0'])
        reports = diagnostics_of(node)
        feed = {stream: node._point_callback(stream) for stream in ('left', 'right')}
        second = 1_000_000_000
        for stream in ('left', 'right'):
            feed[stream](point(100 * second, HANDS[stream]))
        feed['head'] = node._point_callback('head')
        feed['head'](point(100 * second, HEAD))  # one frame posed, then hands alone
        for k in range(1, 4):
            for stream in ('left', 'right'):
                feed[stream](point(100 * second + k * second // 30, HANDS[stream]))
        node._diagnostics.publish()
        time.sleep(0.6)  # the hands' heads are given up on (4 x timeout + 0.5 s)
        feed['left'](point(100 * second + 4 * second // 30, HANDS['left']))
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.WARN
        assert reports[-1].message == ('no frame posed since the last report: 6 hand points '
                                       'came without a head point of their stamp (is '
                                       '/mocap/head published?)'), reports[-1].message
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_diagnostics_warn_while_points_come_and_no_frame_is_posed() -> None:
    """Stamps that went back half a second: every point dropped, and the report says so."""
    from diagnostic_msgs.msg import DiagnosticStatus

    rclpy.init()
    try:
        node = PoseGeneratorNode(['--ros-args', '-p', 'pairing_timeout_s:=0.0'])
        reports = diagnostics_of(node)
        feed = {stream: node._point_callback(stream) for stream in ('left', 'right', 'head')}
        second = 1_000_000_000
        for stream in ('left', 'right', 'head'):
            feed[stream](point(100 * second, HANDS.get(stream, HEAD)))
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.OK, reports[-1].message
        for k in range(1, 6):  # older than the frame posed, by less than a jump back
            for stream in ('left', 'right', 'head'):
                feed[stream](point(100 * second - k * second // 10, HANDS.get(stream, HEAD)))
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.WARN
        assert 'no frame posed since the last report: 15 points dropped' in reports[-1].message
        # Twenty seconds back is a restart of the source's clock: frames are posed again.
        for stream in ('left', 'right', 'head'):
            feed[stream](point(80 * second, HANDS.get(stream, HEAD)))
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.OK, reports[-1].message
        assert node._frames == 2
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_diagnostics_name_the_head_topic_when_no_node_publishes_it() -> None:
    """Attention killed: the report had said "nobody in view?" while nothing published the
    head points at all."""
    from diagnostic_msgs.msg import DiagnosticStatus

    rclpy.init()
    try:
        node = PoseGeneratorNode(['--ros-args', '-p', 'pairing_timeout_s:=0.0'])
        reports = diagnostics_of(node)
        feed = {stream: node._point_callback(stream) for stream in ('left', 'right', 'head')}
        for stream in ('left', 'right', 'head'):
            feed[stream](point(100_000_000_000, HANDS.get(stream, HEAD)))
        node._diagnostics.publish()
        node._posed_watch._last -= 2.0  # type: ignore[operator]  # nothing for 2 s
        node._diagnostics.publish()  # and no node publishes /mocap/head
        assert reports[-1].level == DiagnosticStatus.WARN
        assert 'no head point came (no node publishes /mocap/head: is attention running?)' in \
            reports[-1].message, reports[-1].message
        head_publisher = node.create_publisher(PointStamped, '/mocap/head', qos.RESULT_QOS)
        node._diagnostics.publish()  # a publisher, but no point: nobody in view
        assert 'no head point came (nobody in view, or no images coming?)' in \
            reports[-1].message
        node.destroy_publisher(head_publisher)
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_a_new_scale_is_reached_over_frames_each_with_its_urdf() -> None:
    from std_msgs.msg import Float64

    rclpy.init()
    try:
        node = PoseGeneratorNode(['--ros-args', '-p', 'pairing_timeout_s:=0.0'])
        urdfs: list[str] = []
        node._urdf_pub.publish = lambda msg: urdfs.append(msg.data)  # type: ignore[method-assign]
        node._publish = lambda result: None  # type: ignore[method-assign]
        feed = {stream: node._point_callback(stream) for stream in ('left', 'right', 'head')}
        period = 1_000_000_000 // 30

        def frame(k: int) -> None:
            for stream in ('left', 'right', 'head'):
                feed[stream](point(100_000_000_000 + k * period, HANDS.get(stream, HEAD)))

        frame(0)
        node._on_scale(Float64(data=1.1))  # frames are posed: not at once
        assert urdfs == [] and node._pipeline.scale == 1.0
        for k in range(1, 30):
            frame(k)
        assert node._pipeline.scale == 1.1
        assert 5 <= len(urdfs) <= 20  # one per frame of the ramp (about 0.4 s)
        assert urdfs[-1] == node._pipeline.urdf()
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_diagnostics_warn_of_an_arm_held_a_second_not_of_one_missed_hand() -> None:
    """A hand missed in the frame before a report turned a healthy graph's status WARN in one
    report of ten."""
    from diagnostic_msgs.msg import DiagnosticStatus

    rclpy.init()
    try:
        node = PoseGeneratorNode(['--ros-args', '-p', 'pairing_timeout_s:=0.0'])
        reports = diagnostics_of(node)
        period = 1_000_000_000 // 30

        def frame(k: int, left: bool = True) -> None:
            stamp = 100_000_000_000 + k * period
            for stream in ('left', 'right', 'head'):
                if stream != 'left' or left:
                    node._point_callback(stream)(point(stamp, HANDS.get(stream, HEAD)))

        for k in range(10):
            frame(k)
        frame(10, left=False)  # one frame without the left hand
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.OK, reports[-1].message
        assert reports[-1].message.startswith('left no_target')
        for k in range(11, 45):  # over a second of it
            frame(k, left=False)
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.WARN, reports[-1].message
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_a_slow_source_is_not_reported_as_stopped_between_its_frames() -> None:
    """A 1 fps image folder and reports at 2 Hz: every other report had said WARN "no frame
    posed"."""

    rclpy.init()
    try:
        node = PoseGeneratorNode(['--ros-args', '-p', 'pairing_timeout_s:=0.0'])
        reports = diagnostics_of(node)
        now = [100.0]
        node._posed_watch._clock = lambda: now[0]
        feed = {stream: node._point_callback(stream) for stream in ('left', 'right', 'head')}
        for k in range(4):  # a frame a second
            for stream in ('left', 'right', 'head'):
                feed[stream](point(100_000_000_000 + k * 1_000_000_000, HANDS.get(stream, HEAD)))
            for _ in range(2):
                now[0] += 0.5
                node._diagnostics.publish()
                assert 'no frame posed' not in reports[-1].message, reports[-1].message
        now[0] += 2.5  # stopped
        node._diagnostics.publish()
        assert reports[-1].message.startswith('no frame posed for'), reports[-1].message
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
