"""Holding a node's input until its outputs' subscribers have matched, so a replay loses nothing.

DDS discovery matches each publisher with each subscriber on its own schedule (a few hundred
ms per pair, seconds on a loaded machine), and a volatile reliable publisher drops what it
publishes before a subscriber has matched. A replay of a finite source through a chain of
nodes would so lose its first frames at whichever hop matched last.

Each node of such a graph is therefore given, in ``wait_for_subscribers``, how many
subscribers each of its output topics will have; it subscribes to its own inputs only once
they have all matched (the driver, which has no inputs, holds its first pair instead). A node
is then visible to its upstream publisher only when everything downstream of it is connected
as far as each publisher can see. A publisher cannot see the subscriber's own side of a match,
which can follow by a few hundred ms on a loaded machine, and by seconds when a discovery
message was lost and waits for the next heartbeat of its reliable writer (Fast DDS's default
period: 3 s), so the driver also waits ``settle_s`` after its counts are met before the first
pair goes out. Every other hop matched on its publisher's side before the driver's did, so
that one wait gives each of them at least as long. ``mocap_graph`` fills the parameter in
from its node table for bag, video and image-folder sources; a live camera does not wait.
After ``wait_timeout_s`` the node goes ahead anyway and says which topics lacked subscribers.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping

from rclpy.node import Node
from rclpy.publisher import Publisher

from mocap_ros.ros.params import ParamSpec
from mocap_ros.ros.steady_timer import create_steady_timer

#: How often the matched counts are looked at while waiting.
POLL_PERIOD_S = 0.05

GATE_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('wait_for_subscribers', 'hold the input (the driver: its first pair) until each '
              'output topic has this many matched subscribers, as "TOPIC=N,TOPIC=N" (empty = '
              'start at once), so that a replay loses no frame to discovery', read_only=True),
    ParamSpec('wait_timeout_s', 'go ahead anyway after waiting this long for subscribers', 0.0,
              600.0, read_only=True),
)


def parse_wanted(text: str) -> dict[str, int]:
    """Parse ``"TOPIC=N,TOPIC=N"`` (``TOPIC`` alone means 1) into subscriber counts.

    Raises:
        ValueError: a malformed item, a topic not starting with ``/`` or a negative count.

    """
    wanted: dict[str, int] = {}
    for item in (part.strip() for part in text.split(',')):
        if not item:
            continue
        topic, sep, count_text = item.partition('=')
        topic = topic.strip()
        try:
            count = int(count_text) if sep else 1
        except ValueError:
            raise ValueError(f'wait_for_subscribers: {item!r} is not TOPIC=N') from None
        if not topic.startswith('/') or count < 0:
            raise ValueError(f'wait_for_subscribers: {item!r} needs an absolute topic name and '
                             'a count >= 0')
        wanted[topic] = count
    return wanted


def format_wanted(wanted: Mapping[str, int]) -> str:
    """The ``wait_for_subscribers`` text of ``wanted`` (the inverse of :func:`parse_wanted`)."""
    return ','.join(f'{topic}={count}' for topic, count in wanted.items())


class SubscriberGate:
    """Calls ``on_open`` once the node's publishers have the wanted matched subscribers.

    Args:
        node: the node whose timer polls the counts.
        publishers: the node's publishers by topic name.
        wanted: subscribers wanted per topic (:func:`parse_wanted`); empty opens at once.
        timeout_s: open anyway after this long, with a warning naming what was missing.
        on_open: called once, from the constructor when nothing is wanted, else from a timer
            callback of ``node``.
        settle_s: once the counts are there, wait this much longer (only when something was
            wanted). A publisher sees its side of a match; the subscriber's side, which it
            cannot see, can follow a few hundred ms later on a loaded machine, and a volatile
            subscriber loses what was published before it.

    Raises:
        ValueError: ``wanted`` names a topic the node does not publish.

    """

    def __init__(self, node: Node, publishers: Mapping[str, Publisher],
                 wanted: Mapping[str, int], timeout_s: float,
                 on_open: Callable[[], None], settle_s: float = 0.0) -> None:
        unknown = sorted(set(wanted) - set(publishers))
        if unknown:
            raise ValueError(f'wait_for_subscribers names {", ".join(unknown)}, which this node '
                             f'does not publish (it publishes {", ".join(sorted(publishers))})')
        self._node = node
        self._waiting = {topic: (publishers[topic], count) for topic, count in wanted.items()
                         if count > 0}
        self._deadline = time.monotonic() + timeout_s
        self._settle = float(settle_s)
        self._matched_at: float | None = None
        self._on_open = on_open
        self.is_open = False
        self._timer = None
        if self._poll():
            return
        missing = self._shortfall()
        node.get_logger().info(f'waiting for subscribers: {missing}' if missing else
                               f'subscribers matched; settling for {self._settle} s')
        self._timer = create_steady_timer(node, POLL_PERIOD_S, self._poll)

    def _shortfall(self) -> str:
        counts = {topic: (publisher.get_subscription_count(), wanted)
                  for topic, (publisher, wanted) in self._waiting.items()}
        return ', '.join(f'{topic} {have}/{wanted}' for topic, (have, wanted) in counts.items()
                         if have < wanted)

    def _poll(self) -> bool:
        if self.is_open:
            return True
        missing = self._shortfall()
        now = time.monotonic()
        if missing and now < self._deadline:
            self._matched_at = None
            return False
        if not missing and self._waiting and self._settle > 0.0 and now < self._deadline:
            if self._matched_at is None:
                self._matched_at = now
            if now - self._matched_at < self._settle:
                return False
        if missing:
            self._node.get_logger().warning(f'going ahead without all subscribers: {missing}')
        if self._timer is not None:
            self._timer.cancel()  # not destroyed: this may be its own callback
        self.is_open = True
        self._on_open()
        return True
