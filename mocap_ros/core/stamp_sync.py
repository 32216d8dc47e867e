"""Pairing messages of several streams by identical capture stamp (message_filters' exact time)."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from typing import Generic, TypeVar

T = TypeVar('T')


class ExactTimeSynchronizer(Generic[T]):
    """Collect messages from ``n`` streams and emit a tuple once all share one stamp.

    Stamps are integer nanoseconds. At most ``queue_size`` incomplete stamps are kept; the
    oldest is dropped (and counted) when a newer one arrives past that. A set completed for a
    stamp also drops every older incomplete set, since streams arrive in order.
    """

    def __init__(self, streams: int, queue_size: int = 10) -> None:
        if streams < 1 or queue_size < 1:
            raise ValueError('streams and queue_size must be positive')
        self._streams = streams
        self._queue_size = queue_size
        self._pending: OrderedDict[int, list[T | None]] = OrderedDict()
        self.dropped = 0

    def add(self, stream: int, stamp_ns: int, item: T) -> tuple[T, ...] | None:
        """Add ``item`` of ``stream``; return the complete tuple for its stamp, if any."""
        if not 0 <= stream < self._streams:
            raise ValueError(f'stream index {stream} out of range')
        slots = self._pending.get(stamp_ns)
        if slots is None:
            slots = [None] * self._streams
            self._pending[stamp_ns] = slots
            while len(self._pending) > self._queue_size:
                self._pending.popitem(last=False)
                self.dropped += 1
        slots[stream] = item
        if any(slot is None for slot in slots):
            return None
        for old in [s for s in self._pending if s < stamp_ns]:
            del self._pending[old]
            self.dropped += 1
        del self._pending[stamp_ns]
        return tuple(slot for slot in slots if slot is not None)

    def pending_stamps(self) -> Sequence[int]:
        """Stamps still waiting for a stream, oldest first."""
        return list(self._pending)
