"""How many threads the stereo match uses per frame when ``match_threads`` is 0 (auto).

A second match thread only pays when frames come nearly back to back: at a camera's rate the
node idles between frames, the idle core wakes late (on VMs most of all), and splitting the
match costs CPU for a frame that is not sooner. Near saturation the second core is what keeps
up. :class:`MatchThreadChooser` tells the two apart from the node's own duty cycle (time in
:meth:`DisparityProcessor.process` over the time between calls), with a gap between the two
switching points so that the lighter two-thread frames do not switch it straight back.
"""

from __future__ import annotations

from collections import deque
from statistics import median

#: Two threads once matching takes more than this share of the time between frames.
TWO_THREADS_ABOVE = 0.4
#: Back to one thread below this share (measured while on two, which finish sooner).
ONE_THREAD_BELOW = 0.2


class MatchThreadChooser:
    """Pick 1 or 2 match threads from the median duty cycle of the last ``window`` frames.

    Args:
        window: frames the medians are taken over; a median ignores a single stalled frame.
        two_above: duty cycle above which two threads are used.
        one_below: duty cycle below which one thread is used again.

    """

    def __init__(self, window: int = 15, two_above: float = TWO_THREADS_ABOVE,
                 one_below: float = ONE_THREAD_BELOW) -> None:
        if window < 1 or not 0.0 < one_below < two_above:
            raise ValueError('need window >= 1 and 0 < one_below < two_above')
        self._intervals: deque[float] = deque(maxlen=window)
        self._durations: deque[float] = deque(maxlen=window)
        self._two_above = two_above
        self._one_below = one_below
        self._last_start: float | None = None
        self.threads = 1

    def start(self, now_s: float) -> int:
        """A frame starts at ``now_s`` (monotonic seconds); return the threads to match it with."""
        if self._last_start is not None and now_s > self._last_start:
            self._intervals.append(now_s - self._last_start)
        self._last_start = now_s
        if len(self._intervals) == self._intervals.maxlen and self._durations:
            duty = median(self._durations) / median(self._intervals)
            if self.threads == 1 and duty > self._two_above:
                self.threads = 2
            elif self.threads == 2 and duty < self._one_below:
                self.threads = 1
        return self.threads

    def finish(self, duration_s: float) -> None:
        """The frame started last took ``duration_s``."""
        self._durations.append(max(duration_s, 0.0))
