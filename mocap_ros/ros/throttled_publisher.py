"""A publisher of something costly to build: only while subscribed, at most N messages a second."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from rclpy.publisher import Publisher


class ThrottledPublisher:
    """Says when a message is due: someone subscribes and a period has passed since the last.

    For views of a frame (the attention image, the model's meshes) that cost milliseconds to
    build and that nobody needs at the camera's full rate. The period runs on the steady clock.

    Args:
        publisher: the publisher.
        max_rate_hz: at most this many messages a second; 0 publishes none.
        clock: seconds, monotonic (tests give their own).

    """

    def __init__(self, publisher: Publisher, max_rate_hz: float,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.publisher = publisher
        self._clock = clock
        self._period: float | None = None
        self._last = -math.inf
        self.max_rate_hz = max_rate_hz

    @property
    def max_rate_hz(self) -> float:
        """The rate cap (0: off); setting it lets the next message through at once."""
        return 0.0 if self._period is None else 1.0 / self._period

    @max_rate_hz.setter
    def max_rate_hz(self, value: float) -> None:
        if not value >= 0.0:
            raise ValueError(f'max_rate_hz must be >= 0, got {value}')
        self._period = 1.0 / value if value > 0.0 else None
        self._last = -math.inf

    def due(self) -> bool:
        """Whether to build and publish a message now (if so, its time is taken as sent)."""
        if self._period is None or self.publisher.get_subscription_count() == 0:
            return False
        now = self._clock()
        if now - self._last < self._period:
            return False
        self._last = now
        return True

    def publish(self, msg: Any) -> None:
        """Publish ``msg`` (built after :meth:`due` said so)."""
        self.publisher.publish(msg)
