"""A node's ``/diagnostics``: the publisher, the steady timer and the message around a status.

Each node builds its own :class:`DiagnosticStatus` (what it has to say is its own); this is
the part every node shares, as diagnostic_updater's ``Updater`` is in C++ (that package is not
among the PyPI wheels this project installs from).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from mocap_ros.ros import qos
from mocap_ros.ros.frame_failures import log_frame_failure
from mocap_ros.ros.steady_timer import create_steady_timer

#: Absolute: every node of every graph of a domain reports there, as aggregators expect.
DIAGNOSTICS_TOPIC = '/diagnostics'


class DiagnosticsReporter:
    """Publishes ``report()`` on ``/diagnostics`` every ``period_s`` seconds.

    The period runs on the steady clock: under ``use_sim_time`` a ROS-clock timer stops with
    ``/clock``, and so would the reports that should say why.

    Args:
        node: the node that reports.
        period_s: seconds between reports.
        report: builds the node's status at each report.

    """

    def __init__(self, node: Node, period_s: float,
                 report: Callable[[], DiagnosticStatus]) -> None:
        self._node = node
        self._report = report
        self.publisher = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               qos.RESULT_QOS)
        self._timer = create_steady_timer(node, period_s, self.publish)

    @property
    def period_s(self) -> float:
        """Seconds between reports; setting it restarts the period."""
        return self._timer.timer_period_ns * 1e-9

    @period_s.setter
    def period_s(self, value: float) -> None:
        self._timer.timer_period_ns = int(value * 1e9)
        self._timer.reset()

    def publish(self) -> None:
        """Build the status now and publish it (a failure is logged: the node goes on)."""
        try:
            array = DiagnosticArray(status=[self._report()])
            array.header.stamp = self._node.get_clock().now().to_msg()
            self.publisher.publish(array)
        except Exception as exc:  # a report is never worth the node
            log_frame_failure(self._node, 'the /diagnostics report', exc)


def key_values(values: Mapping[str, object]) -> list[KeyValue]:
    """``KeyValue`` entries in the order given; values other than strings go through ``str``."""
    return [KeyValue(key=key, value=value if isinstance(value, str) else str(value))
            for key, value in values.items()]
