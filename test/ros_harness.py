"""Helpers for tests over real DDS: node processes and a spinning probe node."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent


class NodeProcess:
    """One node run as ``python -m <module> --ros-args ...`` in its own process.

    Use as a context manager; on exit the node gets SIGINT, then SIGKILL after a timeout.
    Its combined output is kept in :attr:`output` after exit.
    """

    def __init__(
        self, module: str, ros_args: Sequence[str] = (), env: dict[str, str] | None = None
    ) -> None:
        self.module = module
        self.ros_args = list(ros_args)
        self.env = {**os.environ, **(env or {}), 'PYTHONUNBUFFERED': '1'}
        self.proc: subprocess.Popen[str] | None = None
        self.output = ''

    def __enter__(self) -> NodeProcess:
        cmd = [sys.executable, '-m', self.module]
        if self.ros_args:
            cmd += ['--ros-args', *self.ros_args]
        self.proc = subprocess.Popen(
            cmd, cwd=REPO, env=self.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True,
        )
        return self

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self, timeout: float = 10.0) -> int:
        assert self.proc is not None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            out, _ = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        self.output = out or ''
        return int(self.proc.returncode)

    def wait_for_exit(self, timeout: float) -> int:
        """Let the node end by itself within ``timeout`` s (else stop it); its exit code."""
        assert self.proc is not None
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout=timeout)
        return self.stop()

    def __exit__(self, *exc: Any) -> None:
        self.stop()


def spin_executor_until(executor: Any, predicate: Callable[[], bool],
                        timeout: float = 5.0) -> bool:
    """Spin ``executor`` until ``predicate()`` holds or ``timeout`` seconds pass."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not predicate():
        executor.spin_once(timeout_sec=0.02)
    return predicate()


def spin_until(node: Any, predicate: Callable[[], bool], timeout: float) -> bool:
    """Spin ``node`` until ``predicate()`` holds or ``timeout`` seconds pass."""
    import rclpy

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        rclpy.spin_once(node, timeout_sec=0.05)
    return predicate()


def diagnostics_of(node: Any) -> list[Any]:
    """The DiagnosticStatus entries ``node`` reports from now on, kept instead of published."""
    reports: list[Any] = []

    def publish(array: Any) -> None:
        reports.extend(array.status)

    node._diagnostics.publisher.publish = publish
    return reports


def watched_from(watch: Any, start: float = 100.0) -> list[float]:
    """Put an ArrivalWatch on a clock the test moves (``now[0] += s``), started at ``start``."""
    now = [start]
    watch._clock = lambda: now[0]
    watch.start()
    return now
