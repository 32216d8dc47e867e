"""Whether a node's frames come nearly back to back, and how many threads its match then uses.

A second match thread only pays when frames come nearly back to back: at a camera's rate the
node idles between frames, the idle core wakes late (on VMs most of all), and splitting the
match costs CPU for a frame that is not sooner. Near saturation the second core is what keeps
up. :class:`DutyCycleSwitch` tells the two apart from the node's own duty cycle (time in its
frame's work over the time between frames), with a gap between the two switching points so
that the lighter frames of the busy setting do not switch it straight back.
:class:`MatchThreadChooser` turns that into 1 or 2 match threads (``match_threads: 0``); the
disparity node uses a switch of its own to move the match off a thread it shares with other
nodes (``background_match: auto``).
"""

from __future__ import annotations

import threading
from collections import deque
from statistics import median

#: Busy once the work takes more than this share of the time between frames.
BUSY_ABOVE = 0.4
#: Not busy again below this share (measured while busy, which may make frames shorter).
IDLE_BELOW = 0.2


class DutyCycleSwitch:
    """Busy or not, from the median duty cycle of the last ``window`` frames.

    :meth:`start` and :meth:`finish` may be called from different threads (a frame's work can
    end on a worker while the next frame starts).

    Args:
        window: frames the medians are taken over; a median ignores a single stalled frame.
        busy_above: duty cycle above which the switch turns busy.
        idle_below: duty cycle below which it turns back.

    """

    def __init__(self, window: int = 15, busy_above: float = BUSY_ABOVE,
                 idle_below: float = IDLE_BELOW) -> None:
        if window < 1 or not 0.0 < idle_below < busy_above:
            raise ValueError('need window >= 1 and 0 < idle_below < busy_above')
        self._intervals: deque[float] = deque(maxlen=window)
        self._durations: deque[float] = deque(maxlen=window)
        self._busy_above = busy_above
        self._idle_below = idle_below
        self._last_start: float | None = None
        self._lock = threading.Lock()
        self.busy = False

    def start(self, now_s: float) -> bool:
        """A frame starts at ``now_s`` (monotonic seconds); return whether the node is busy."""
        with self._lock:
            if self._last_start is not None and now_s > self._last_start:
                self._intervals.append(now_s - self._last_start)
            self._last_start = now_s
            if len(self._intervals) == self._intervals.maxlen and self._durations:
                duty = median(self._durations) / median(self._intervals)
                if not self.busy and duty > self._busy_above:
                    self.busy = True
                elif self.busy and duty < self._idle_below:
                    self.busy = False
            return self.busy

    def finish(self, duration_s: float) -> None:
        """A frame's work took ``duration_s`` (the latest frame's, or one started before it)."""
        with self._lock:
            self._durations.append(max(duration_s, 0.0))


class MatchThreadChooser:
    """Pick 1 or 2 match threads: 2 while a :class:`DutyCycleSwitch` is busy.

    Args:
        window: the switch's window (:class:`DutyCycleSwitch`).
        two_above: duty cycle above which two threads are used (the switch's ``busy_above``).
        one_below: duty cycle below which one is used again (its ``idle_below``).

    """

    def __init__(self, window: int = 15, two_above: float = BUSY_ABOVE,
                 one_below: float = IDLE_BELOW) -> None:
        self._switch = DutyCycleSwitch(window, two_above, one_below)

    @property
    def threads(self) -> int:
        """Threads the latest frame was given."""
        return 2 if self._switch.busy else 1

    def start(self, now_s: float) -> int:
        """A frame starts at ``now_s`` (monotonic seconds); return the threads to match it with."""
        return 2 if self._switch.start(now_s) else 1

    def finish(self, duration_s: float) -> None:
        """The frame started last took ``duration_s``."""
        self._switch.finish(duration_s)
