"""A tool process's own node, spun in a background thread, with its own rclpy context."""

from __future__ import annotations

import contextlib
import threading
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rclpy.node import Node


class BackgroundNode:
    """A node spinning in a daemon thread; the tool keeps its own signal handling.

    Create the subscriptions on :attr:`node` and then call :meth:`start`. rclpy is imported
    here, not with the module, so that tools import it only when they talk to a graph.
    """

    def __init__(self, name: str) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self._context = Context()
        # No arguments: the tool's own command line (mocap_graph --remap A:=B) is not ROS's,
        # and rcl would read every A:=B in it as a remapping, with a deprecation warning each.
        rclpy.init(args=[], context=self._context,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node: Node = rclpy.create_node(name, context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name=f'{name}-spin', daemon=True)

    def start(self) -> None:
        """Start spinning."""
        self._thread.start()

    def _spin(self) -> None:
        with contextlib.suppress(Exception):  # the context was shut down under us
            self._executor.spin()

    def is_up(self, node_name: str) -> bool:
        """Whether a node of that name (or ``/namespace/name``) is visible in the graph."""
        namespace, _, name = node_name.rpartition('/')
        try:
            if not namespace:
                return name in self.node.get_node_names()
            return (name, namespace) in self.node.get_node_names_and_namespaces()
        except Exception:  # graph queries fail only while shutting down
            return False

    def close(self) -> None:
        """Stop spinning and shut this node's context down."""
        self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()  # type: ignore[no-untyped-call]
        self._context.try_shutdown()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
