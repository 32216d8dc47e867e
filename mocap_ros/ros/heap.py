"""Keep a node's freed image buffers for the next frame instead of giving them back each frame.

A frame passes through a node as a few buffers of 0.1-1 MB (the received image, the numpy
arrays made from it, the message published). glibc's ``malloc`` raises its mmap threshold to the
largest such buffer and trims the heap once more than twice that is free at its top; with
several buffers freed together at the end of a frame it trims every frame, and the next frame's
buffers fault their pages in again (attention: about 140 page faults a frame at 320x240, the
stereo driver 85). With the two thresholds fixed above a frame's working set, freed buffers are
reused as they are. A process then keeps up to 32 MiB it has freed instead of returning it;
its peak memory is what it was.
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Mapping

#: ``mallopt`` parameters (glibc's ``malloc.h``).
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3

#: Free memory kept at the top of the heap before it is returned to the system.
TRIM_THRESHOLD_BYTES = 32 * 1024 * 1024
#: Allocations up to this size come from the heap (glibc's ceiling is 32 MiB on 64-bit).
MMAP_THRESHOLD_BYTES = 16 * 1024 * 1024

#: Variables through which a user tunes glibc's allocator; when one is set, theirs wins.
USER_SETTINGS = ('MALLOC_TRIM_THRESHOLD_', 'MALLOC_MMAP_THRESHOLD_', 'MALLOC_TOP_PAD_')


def user_tuned(environ: Mapping[str, str]) -> bool:
    """Whether the environment already tunes glibc's allocator."""
    return (any(name in environ for name in USER_SETTINGS)
            or 'glibc.malloc.' in environ.get('GLIBC_TUNABLES', ''))


def keep_freed_memory(environ: Mapping[str, str] | None = None) -> bool:
    """Fix glibc's trim and mmap thresholds (see the module docstring) for this process.

    Args:
        environ: the environment to consult (default ``os.environ``).

    Returns:
        True when both thresholds were set; False when the user tunes the allocator already,
        or the C library has no ``mallopt`` (not glibc), or refused a value.
    """
    if user_tuned(os.environ if environ is None else environ):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError, TypeError):  # TypeError: no CDLL(None) on Windows
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    # mallopt returns 1 on success, 0 on error.
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
                and mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
