"""One frame's unexpected failure, said in one line and survived.

A bug, or input nobody foresaw, must cost the frame, not the node: an exception out of a
callback ends ``spin()``, and in ``mocap_container`` every node of the graph with it.
"""

from __future__ import annotations

import traceback
from pathlib import Path

from rclpy.node import Node

_FAILURE_PERIOD_S = 2.0


def describe_failure(exc: BaseException) -> str:
    """``'TypeError: message (at module.py:123 in function)'``: the innermost frame raised."""
    frames = traceback.extract_tb(exc.__traceback__)
    where = f' (at {Path(frames[-1].filename).name}:{frames[-1].lineno} in ' \
        f'{frames[-1].name})' if frames else ''
    return f'{type(exc).__name__}: {exc}{where}'


def log_frame_failure(node: Node, what: str, exc: BaseException) -> None:
    """Log, throttled, that ``what`` (one frame's work) failed with ``exc``.

    Nothing is said while the node's context shuts down: a publish cut short by Ctrl-C is the
    stop, not a failure.
    """
    if not node.context.ok():
        return
    node.get_logger().error(f'{what} failed: {describe_failure(exc)}',
                            throttle_duration_sec=_FAILURE_PERIOD_S)
