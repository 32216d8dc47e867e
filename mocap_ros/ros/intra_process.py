"""Messages between the nodes of one process handed over as objects, while no one else reads them.

rclcpp's intra-process communication, for rclpy nodes on one
:class:`~mocap_ros.ros.lean_executor.LeanExecutor` (``mocap_container``). Without it a message
between two nodes of the same process is still converted to C, serialised, handed to the reader
by Fast DDS, deserialised and converted back to Python, and every hop wakes the executor once
more. With it, a publisher whose every matched subscription is one of the bus's puts the message
object itself in those subscriptions' inboxes, and the executor runs their callbacks in the same
round: a frame crosses the five nodes in about three rounds instead of a dozen.

A publish goes over DDS instead, so that every ROS tool sees the topic as usual, when:

* the publisher has a matched subscription the bus does not hold (another process, or a node of
  this process that is not :data:`SAFE_ATTRIBUTE`): its count of matched subscriptions is
  larger than the bus's inboxes for it. The local subscriptions then get the DDS copy, so every
  reader gets each message once, whichever way it went;
* the publisher is transient-local (latched): a reader that comes later must find the message
  in DDS's history;
* the message is not of the publisher's type (rclpy's publish raises as usual) or is serialised
  bytes.

Only nodes whose class sets :data:`SAFE_ATTRIBUTE` true take part, with the subscriptions whose
callback takes the message alone (not raw, no message info, no content filter) and whose QoS is
compatible with the publisher's. Such a node promises never to change a message after it has
published it, nor one it received: here a message is shared by its publisher and every local
reader. An inbox keeps the subscription's history depth (keep-last) and drops its oldest
message when full, as DDS's history does. When a reader outside the bus comes or goes while a
local subscription still has DDS copies queued, a message handed over may overtake them once.
"""

from __future__ import annotations

import threading
import weakref
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from rclpy.context import Context
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSCompatibility,
    qos_check_compatible,
)
from rclpy.subscription import Subscription

#: Class attribute of a node that may exchange messages as shared objects (see the module
#: docstring for the promise it makes).
SAFE_ATTRIBUTE = 'INTRA_PROCESS_SAFE'

_buses: weakref.WeakKeyDictionary[Context, IntraProcessBus] = weakref.WeakKeyDictionary()


def bus_of(context: Context) -> IntraProcessBus | None:
    """The bus serving the nodes of ``context`` in this process, if any."""
    return _buses.get(context)


def takes_part(node: Node) -> bool:
    """Whether ``node``'s class has made the promise of :data:`SAFE_ATTRIBUTE`."""
    return bool(getattr(type(node), SAFE_ATTRIBUTE, False))


class _Route:
    """One publisher's local subscriptions, and the publish that chooses between them and DDS."""

    def __init__(self, bus: IntraProcessBus, publisher: Publisher) -> None:
        self.bus = bus
        self.publisher = publisher
        self.msg_type: Any = publisher.msg_type
        self.dds_publish: Callable[[Any], None] = publisher.publish
        self._instance_publish = vars(publisher).get('publish')  # None: the class's own
        self.inboxes: list[deque[Any]] = []
        # The node holds the publisher; its publish now goes through the route.
        publisher.publish = self.publish  # type: ignore[method-assign]

    def restore(self) -> None:
        """Give the publisher back the publish it had."""
        if self._instance_publish is None:
            vars(self.publisher).pop('publish', None)
        else:
            self.publisher.publish = self._instance_publish  # type: ignore[method-assign]

    def publish(self, msg: Any) -> None:
        inboxes = self.inboxes
        if (not inboxes or not isinstance(msg, self.msg_type)
                or self.publisher.get_subscription_count() > len(inboxes)):
            self.dds_publish(msg)
            self.bus.sent_over_dds += 1
            return
        for inbox in inboxes:
            inbox.append(msg)
        self.bus.handed_over += 1
        self.bus.notify()


class IntraProcessBus:
    """The inboxes of one executor's local subscriptions, and the routes that fill them.

    Attributes:
        handed_over: publishes delivered as objects to local subscriptions.
        sent_over_dds: publishes of the bus's publishers that went over DDS (a reader outside
            the bus, or no local reader); latched publishers are not the bus's.

    """

    def __init__(self, context: Context, wake: Callable[[], None] | None = None) -> None:
        """Create the bus of ``context``'s nodes.

        Args:
            context: the rclpy context of the nodes; :func:`bus_of` finds the bus by it.
            wake: wakes the executor when a message is handed over from another thread.

        """
        self._wake = wake
        self._routes: dict[Publisher, _Route] = {}
        self._inboxes: dict[Subscription, deque[Any]] = {}
        self.executor_thread: int | None = None
        self.handed_over = 0
        self.sent_over_dds = 0
        _buses[context] = self

    @property
    def routes(self) -> dict[str, int]:
        """Each routed topic with its number of local subscriptions."""
        return {route.publisher.topic_name: len(route.inboxes)
                for route in self._routes.values() if route.inboxes}

    def connect(self, nodes: Iterable[Node]) -> None:
        """Route the publishers of ``nodes`` to their local subscriptions, as they are now.

        Called again whenever entities come or go: a subscription created since is meanwhile
        an unknown reader, so its publishers go over DDS and it misses nothing.
        """
        members = [node for node in nodes if takes_part(node)]
        subscriptions = [sub for node in members for sub in node.subscriptions
                         if _deliverable(sub)]
        inboxes = {sub: self._inboxes[sub] if sub in self._inboxes
                   else deque(maxlen=_depth(sub)) for sub in subscriptions}
        routes: dict[Publisher, _Route] = {}
        for node in members:
            for publisher in node.publishers:
                if publisher.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL:
                    continue
                route = self._routes.get(publisher)
                if route is None:
                    route = _Route(self, publisher)
                route.inboxes = [inboxes[sub] for sub in subscriptions
                                 if _connects(publisher, sub)]
                routes[publisher] = route
        for publisher, route in self._routes.items():
            if publisher not in routes:
                route.restore()
        self._routes = routes
        self._inboxes = inboxes

    def pending(self) -> bool:
        """Whether any inbox holds a message."""
        return any(self._inboxes.values())

    def take(self, subscription: Subscription) -> Any | None:
        """The oldest message in ``subscription``'s inbox, or None."""
        inbox = self._inboxes.get(subscription)
        if not inbox:
            return None
        return inbox.popleft()

    def queued(self, subscriptions: Sequence[Subscription]) -> bool:
        """Whether any of ``subscriptions`` has a message in its inbox."""
        return any(self._inboxes.get(sub) for sub in subscriptions)

    def notify(self) -> None:
        """Wake the executor if the message came from another thread than its own."""
        if self._wake is not None and threading.get_ident() != self.executor_thread:
            self._wake()

    def close(self) -> None:
        """Give every publisher back its own publish and empty the inboxes."""
        for route in self._routes.values():
            route.restore()
        self._routes = {}
        self._inboxes = {}


def _deliverable(sub: Subscription) -> bool:
    return (not sub.raw and sub._callback_type is Subscription.CallbackType.MessageOnly
            and not getattr(sub, 'is_cft_enabled', False))


def _depth(sub: Subscription) -> int | None:
    qos = sub.qos_profile
    if qos.history == HistoryPolicy.KEEP_ALL:
        return None
    return max(1, qos.depth)


def _connects(publisher: Publisher, sub: Subscription) -> bool:
    if publisher.topic_name != sub.topic_name or publisher.msg_type is not sub.msg_type:
        return False
    compatibility, _reason = qos_check_compatible(publisher.qos_profile, sub.qos_profile)
    return bool(compatibility != QoSCompatibility.ERROR)
