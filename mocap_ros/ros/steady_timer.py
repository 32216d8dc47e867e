"""Timers on the steady clock: pacing that must go on whatever ``use_sim_time`` says.

A node's own timers follow its ROS clock, which under ``use_sim_time`` stands still until
``/clock`` arrives. The stereo driver is what publishes ``/clock`` (``publish_clock``), so a
driver pacing its frames on that clock would wait for itself for ever; rosbag2's player paces
on the steady clock for the same reason.
"""

from __future__ import annotations

from collections.abc import Callable

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.timer import Timer


def create_steady_timer(node: Node, period_s: float, callback: Callable[[], None]) -> Timer:
    """Return ``node.create_timer(period_s, callback)`` on the steady clock."""
    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))
