"""How many worker threads OpenCV's parallel loops use in this process."""

from __future__ import annotations

import cv2


def set_opencv_threads(threads: int) -> None:
    """Set OpenCV's worker threads for this process.

    At 320x240..640x480 the stages are short, and OpenCV's parallel loops cost more CPU in
    hand-over than they save in wall time on a loaded 2-core machine: one thread measured
    about 1.7 ms CPU per tracked 320x240 frame against 2.5 ms with two, at equal wall time.
    """
    cv2.setNumThreads(int(threads))
