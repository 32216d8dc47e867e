"""The nodes' allocator setting: freed frame buffers are reused, not faulted in again."""

from __future__ import annotations

import platform
import subprocess
import sys

import pytest

from mocap_ros.ros.heap import keep_freed_memory, user_tuned

# A frame's worth of buffers, all freed together, as a node's callback leaves them.
_FAULTS_PER_FRAME = """
import resource, sys
import numpy as np
from mocap_ros.ros.heap import keep_freed_memory
if sys.argv[1] == 'keep' and not keep_freed_memory({}):
    sys.exit(3)
def frame():
    buffers = [np.ones(300_000, np.uint8) for _ in range(8)]
    return sum(int(b[-1]) for b in buffers)
for _ in range(5):
    frame()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(40):
    frame()
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 40)
"""


def _faults_per_frame(mode: str) -> float:
    done = subprocess.run([sys.executable, '-c', _FAULTS_PER_FRAME, mode], capture_output=True,
                          text=True, timeout=60, check=False)
    if done.returncode == 3:
        pytest.skip(f'no glibc mallopt here ({platform.libc_ver()})')
    assert done.returncode == 0, done.stderr
    return float(done.stdout.strip())


def test_freed_frame_buffers_are_reused_without_page_faults() -> None:
    kept = _faults_per_frame('keep')
    default = _faults_per_frame('default')
    # 8 buffers of 300 kB are 590 pages: by default the heap is trimmed after each frame and
    # faulted in again; kept, a frame touches pages it already has.
    assert default > 300, f'the default allocator no longer trims here ({default} faults)'
    assert kept < 10, f'{kept} page faults a frame with the thresholds fixed'


def test_a_user_allocator_setting_is_left_alone() -> None:
    assert user_tuned({'GLIBC_TUNABLES': 'glibc.malloc.trim_threshold=1000'})
    assert user_tuned({'MALLOC_MMAP_THRESHOLD_': '65536'})
    assert not user_tuned({'GLIBC_TUNABLES': 'glibc.cpu.hwcaps=-AVX'})
    assert not keep_freed_memory({'MALLOC_TRIM_THRESHOLD_': '0'})
