"""The wall-clock schedule of a replay at recorded timing, which never catches up in a burst.

A replay that falls behind (its process was descheduled, the disk was slow) must not publish
the messages it is late for back to back: a burst of more messages than a subscriber's queue
holds (``KEEP_LAST``) loses the oldest of them, so a half-second stall of a player cost a
graph test six frames. Once a message goes out more than ``max_lateness_s`` late, the rest of
the schedule moves by that lateness instead: the replay keeps its recorded spacing and ends
later.
"""

from __future__ import annotations

#: Lateness a replay absorbs without moving its schedule: timer jitter, well under a frame.
DEFAULT_MAX_LATENESS_S = 0.01


class ReplayClock:
    """When each recorded message is due, from its offset into the recording.

    The first call places the schedule so that the message it is asked about is due at that
    call's ``now_s``.

    Args:
        rate: replay speed (2 = twice as fast as recorded).
        max_lateness_s: lateness absorbed without moving the schedule.

    """

    def __init__(self, rate: float = 1.0,
                 max_lateness_s: float = DEFAULT_MAX_LATENESS_S) -> None:
        if not rate > 0.0:
            raise ValueError(f'rate must be positive, got {rate}')
        if not max_lateness_s >= 0.0:
            raise ValueError(f'max_lateness_s must be >= 0, got {max_lateness_s}')
        self._rate = rate
        self._max_lateness = max_lateness_s
        self._origin_s: float | None = None
        #: How far the schedule has moved in all, and how many times.
        self.delay_s = 0.0
        self.delays = 0

    def due_s(self, offset_s: float, now_s: float) -> float:
        """Wall-clock time at which the message ``offset_s`` into the recording is due."""
        if self._origin_s is None:
            self._origin_s = now_s - offset_s / self._rate
        return self._origin_s + offset_s / self._rate

    def sending(self, offset_s: float, now_s: float) -> float:
        """Note that the message ``offset_s`` in goes out at ``now_s``; return the delay taken.

        The delay is how far the schedule moved (0 unless the message is more than
        ``max_lateness_s`` late).
        """
        lateness = now_s - self.due_s(offset_s, now_s)
        if lateness <= self._max_lateness:
            return 0.0
        assert self._origin_s is not None  # set by due_s
        self._origin_s += lateness
        self.delay_s += lateness
        self.delays += 1
        return lateness

    def delay_note(self, delay_s: float) -> str:
        """What a replay tells its user when the schedule moved by ``delay_s`` (one line)."""
        times = 'time' if self.delays == 1 else 'times'
        return (f'fell {delay_s * 1e3:.0f} ms behind the recorded timing ({self.delays} {times}, '
                f'{self.delay_s:.2f} s in all): the rest of the replay moves by as much')
