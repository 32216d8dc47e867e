"""Which of a node's inputs no node publishes: a stopped upstream node, a wrong remap."""

from __future__ import annotations

from collections.abc import Iterable

from rclpy.node import Node
from rclpy.subscription import Subscription


def unpublished_topics(node: Node, subscriptions: Iterable[Subscription]) -> list[str]:
    """The topics of ``subscriptions`` that no publisher in the ROS graph serves, in order."""
    return [sub.topic_name for sub in subscriptions if node.count_publishers(sub.topic_name) == 0]


def unpublished_note(node: Node, subscriptions: Iterable[Subscription]) -> str:
    """``'no node publishes /a, /b'``, or ``''`` when every input has a publisher."""
    topics = unpublished_topics(node, subscriptions)
    return f'no node publishes {", ".join(topics)}' if topics else ''


def head_silence_hint(node: Node, head_subscriptions: Iterable[Subscription]) -> str:
    """Why no head point comes: no node publishes it (attention stopped), or none is sent."""
    unpublished = unpublished_note(node, head_subscriptions)
    return (f'{unpublished}: is attention running?' if unpublished
            else 'nobody in view, or no images coming?')
