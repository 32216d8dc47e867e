"""A node process stopped by Ctrl-C exits 0, also when a second Ctrl-C follows during shutdown.

An impatient user presses Ctrl-C twice; GNU ``timeout`` and some supervisors send SIGINT to the
process and then to its group. The second signal used to raise KeyboardInterrupt inside
``destroy_node`` (a traceback) or after ``rclpy.try_shutdown`` (the process killed by SIGINT,
exit status -2), instead of the 0 a requested stop returns. And a node stopped while a timer
publishes (the stereo driver) could fail that publish on the context the signal had just shut
down ("publisher's context is invalid": a traceback, exit status 1).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from ros_harness import REPO

pytestmark = pytest.mark.dds


def _start(node: str = 'pose_generator', ready: str = 'pose_generator ready'
           ) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [sys.executable, '-m', f'mocap_ros.nodes.{node}'], cwd=REPO,
        env={**os.environ, 'PYTHONUNBUFFERED': '1'}, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True,
    )
    assert proc.stdout is not None
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        if ready in line:
            return proc
    proc.kill()
    pytest.fail(f'{node} did not come up: {proc.communicate()[0]}')


def _assert_clean_exit(proc: subprocess.Popen[str], after: str) -> None:
    """The process exits within 30 s with status 0 and no traceback."""
    try:
        output, _ = proc.communicate(timeout=30.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        output, _ = proc.communicate()
        pytest.fail(f'no exit 30 s after {after}:\n{output}')
    assert proc.returncode == 0, output
    assert 'Traceback' not in output, output


@pytest.mark.parametrize('gap_s', [0.002, 0.01, 0.02])
def test_a_second_interrupt_during_shutdown_still_exits_0(gap_s: float) -> None:
    proc = _start()
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    time.sleep(gap_s)
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    _assert_clean_exit(proc, 'two SIGINTs')


@pytest.mark.parametrize('run', range(3))
def test_a_node_stopped_while_it_publishes_exits_0(run: int) -> None:
    proc = _start('stereo_driver', 'stereo_driver: synthetic source')
    time.sleep(1.0 + 0.37 * run)  # publishing at 30 fps meanwhile
    proc.send_signal(signal.SIGINT)
    _assert_clean_exit(proc, 'SIGINT')
