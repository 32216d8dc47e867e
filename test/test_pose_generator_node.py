"""PoseGeneratorNode's pairing timer, with its callbacks called directly (no DDS traffic)."""

from __future__ import annotations

import time

import numpy as np
import rclpy
from geometry_msgs.msg import PointStamped

from mocap_ros.nodes.pose_generator import PoseGeneratorNode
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

        # A head without hands arms the timer; when it fires the frame goes out, and the
        # timer stops instead of firing on with nothing to do.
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
