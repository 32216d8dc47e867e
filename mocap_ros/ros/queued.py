"""Whether subscriptions hold messages not yet taken, asked without waiting or taking them."""

from __future__ import annotations

from collections.abc import Sequence

from rclpy.context import Context
from rclpy.exceptions import InvalidHandle
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription

from mocap_ros.ros.intra_process import bus_of


def messages_queued(subscriptions: Sequence[Subscription], context: Context) -> bool:
    """Whether any of ``subscriptions`` has a message its executor has not taken yet.

    A wait with a zero timeout on a wait set of these subscriptions alone: it neither blocks
    nor takes anything. A callback that is about to act on something missing (a timeout) can
    ask this first, since executors run timers before the subscriptions that became ready in
    the same round. A subscription destroyed meanwhile counts as empty. Messages handed over
    within the process (:mod:`mocap_ros.ros.intra_process`) count too.
    """
    if not subscriptions:
        return False
    bus = bus_of(context)
    if bus is not None and bus.queued(subscriptions):
        return True
    wait_set = _rclpy.WaitSet(len(subscriptions), 0, 0, 0, 0, 0, context.handle)
    entered = []
    try:
        with context.handle:
            for sub in subscriptions:
                sub.handle.__enter__()
                entered.append(sub.handle)
                wait_set.add_subscription(sub.handle)
            wait_set.wait(0)
    except InvalidHandle:
        return False
    finally:
        for handle in reversed(entered):
            handle.__exit__(None, None, None)
    return bool(wait_set.get_ready_entities('subscription'))
