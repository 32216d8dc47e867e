"""When a stream's messages last came: a stream that stopped, told from one that is slow."""

from __future__ import annotations

import time
from collections.abc import Callable

#: Weight of the newest interval in the running estimate of a stream's interval.
_INTERVAL_WEIGHT = 0.2


class ArrivalWatch:
    """The silence of one input stream, judged against its own pace.

    A stream that came is overdue once silent for twice its usual interval (and at least
    ``stopped_after_s``): a 1 fps image folder is slow, not stopped, between its frames. One that
    never came is overdue ``missing_after_s`` after :meth:`start`: a replay's driver holds its
    first pair until the whole graph has matched.

    Args:
        stopped_after_s: least silence after which a stream that came has stopped, s.
        missing_after_s: silence after :meth:`start` after which one that never came is missing.
        clock: monotonic seconds (replaced in tests).

    """

    def __init__(self, stopped_after_s: float, missing_after_s: float,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.stopped_after_s = stopped_after_s
        self.missing_after_s = missing_after_s
        self._clock = clock
        self._started: float | None = None
        self._last: float | None = None
        self._interval: float | None = None

    @property
    def came(self) -> bool:
        """Whether a message has come since :meth:`start`."""
        return self._last is not None

    def start(self) -> None:
        """The stream is subscribed to: its silence counts from now."""
        self._started = self._clock()

    def arrived(self) -> None:
        """A message came."""
        now = self._clock()
        if self._last is not None:
            interval = now - self._last
            self._interval = interval if self._interval is None else (
                (1.0 - _INTERVAL_WEIGHT) * self._interval + _INTERVAL_WEIGHT * interval)
        self._last = now

    def overdue_s(self, at_least_s: float = 0.0) -> float | None:
        """Seconds of silence if the stream is overdue (also ``at_least_s``), else None."""
        if self._started is None:
            return None  # not subscribed yet
        if self._last is None:
            silent = self._clock() - self._started
            return silent if silent >= max(self.missing_after_s, at_least_s) else None
        silent = self._clock() - self._last
        usual = 2.0 * self._interval if self._interval is not None else 0.0
        return silent if silent >= max(self.stopped_after_s, at_least_s, usual) else None
