"""Running a node process: init, spin, clean shutdown."""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

from mocap_ros.ros.dds_profile import apply_default_profile

RCLError = _rclpy.RCLError


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Create the node with ``factory`` and spin it until Ctrl-C or an external shutdown.

    A node that cannot start (bad configuration, or a parameter given on the command line that
    is out of range or of the wrong type) prints one line and returns 1.
    """
    apply_default_profile()
    try:
        rclpy.init(args=list(args) if args is not None else None)
    except RCLError as exc:  # malformed --ros-args, e.g. an unreadable --params-file
        message = ' '.join(str(exc).split())
        print(f'error: {message}', file=sys.stderr)
        return 1
    node: Node | None = None
    try:
        node = factory()
        rclpy.spin(node)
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
