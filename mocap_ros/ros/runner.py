"""Running a node process: init, spin, clean shutdown."""

from __future__ import annotations

import gc
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from types import FrameType

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

from mocap_ros.ros.dds_profile import apply_default_profile
from mocap_ros.ros.lean_executor import executor_choice, make_executor

RCLError = _rclpy.RCLError


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Create the node with ``factory`` and spin it until Ctrl-C or an external shutdown.

    A node that cannot start (bad configuration, or a parameter given on the command line that
    is out of range or of the wrong type) prints one line and returns 1. The executor is
    :class:`~mocap_ros.ros.lean_executor.LeanExecutor` unless ``MOCAP_EXECUTOR=standard``.
    """
    apply_default_profile()
    try:
        choice = executor_choice()
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    try:
        rclpy.init(args=list(args) if args is not None else None)
    except RCLError as exc:  # malformed --ros-args, e.g. an unreadable --params-file
        message = ' '.join(str(exc).split())
        print(f'error: {message}', file=sys.stderr)
        return 1
    node: Node | None = None
    try:
        node = factory()
        # What exists now (modules, the node) lives as long as the process. Kept out of the
        # cyclic collector, a full collection no longer stalls a frame (attention: 7-10 ms).
        gc.freeze()
        rclpy.spin(node, executor=make_executor(choice))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as exc:
        message = ' '.join(str(exc).split())
        print(f'error: {message}', file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def stop_on_signals() -> threading.Event:
    """Return an event that SIGINT and SIGTERM set, in place of rclpy's handlers.

    For processes that must finish their work (drain queues, close a bag) before the rclpy
    context goes down: init rclpy with ``SignalHandlerOptions.NO`` and loop until the event.
    """
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    return stop
