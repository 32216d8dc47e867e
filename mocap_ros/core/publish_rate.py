"""The rate of a stream measured between its messages, not by counting them per report window."""

from __future__ import annotations


class PublishRate:
    """Messages per second over the whole intervals between messages.

    A count per report window alternates at a slow or uneven rate: a 0.5 Hz source reported
    every second shows 1.0 and 0.0 in turn, a 2.5 Hz one 2.0 and 3.0. Here each reading spans
    from the last message before the previous reading to the last message now, so it is the
    source's own rate (0.5, 2.5) whatever the report period.
    """

    def __init__(self) -> None:
        self._count = 0
        self._last_s: float | None = None
        # (time, count) of the last message at the previous reading; the first message before.
        self._mark: tuple[float, int] | None = None
        self._rate_hz: float | None = None

    def published(self, at_s: float) -> None:
        """A message went out at ``at_s`` (monotonic seconds)."""
        self._count += 1
        self._last_s = at_s
        if self._mark is None:
            self._mark = (at_s, 1)

    def reading(self) -> float | None:
        """The rate over the messages since the previous reading, Hz.

        Returns:
            That rate; the previous reading's when no message came since (a slow source's
            next one not yet due); None before two messages have gone out.

        """
        if self._last_s is None or self._mark is None:
            return None
        since_s, since_count = self._mark
        messages = self._count - since_count
        if messages > 0 and self._last_s > since_s:
            self._rate_hz = messages / (self._last_s - since_s)
        self._mark = (self._last_s, self._count)
        return self._rate_hz
