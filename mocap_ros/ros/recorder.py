"""Recording topics into a rosbag2 MCAP bag, losing nothing received on SIGINT or SIGTERM.

Messages are taken serialized (``raw=True``) and written unchanged with their type name and
the ROS 2 Jazzy message definition of ``rosbags``. The bag timestamp of a message is its
receive time (as ``ros2 bag record`` does); header stamps stay inside the messages.

Topics are given as names or ``fnmatch`` patterns (``/ground_truth/*``). Patterns, and names
whose type is not given, are subscribed once a publisher appears, with a QoS matching what the
publishers offer (latched topics are received as latched). Names given with a type are
subscribed at once, so that the first messages of a source that starts right after the
recorder are not missed.

On SIGINT or SIGTERM the recorder keeps taking what its subscriptions already hold until they
are empty, then closes the bag (index, summary, ``metadata.yaml``), so the bag is complete and
readable. Only SIGKILL loses data (the open chunk, at most about 1 MiB).

Run by ``mocap_graph --record``; also ``python -m mocap_ros.ros.recorder OUT TOPIC...``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import threading
import time
from collections.abc import Iterable, Sequence
from fnmatch import fnmatchcase
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.errors import WriterError
from rosbags.typesys import Stores, get_typestore

from mocap_ros.ros.runner import stop_on_signals

#: Recording subscriptions keep all samples: with KEEP_LAST a burst that outruns the writer
#: would overwrite samples already received. (A KEEP_LAST publisher is never blocked by this.)
RECORD_DEPTH = 1000
#: After a stop request, drain until nothing arrived for this long (bounded by DRAIN_MAX_S).
DRAIN_QUIET_S = 0.3
DRAIN_MAX_S = 10.0
DISCOVERY_PERIOD_S = 0.2


def message_class(type_name: str) -> Any:
    """Return the rclpy message class of ``pkg/msg/Name``.

    Raises:
        ValueError: the name is malformed or the type is not installed.

    """
    parts = type_name.split('/')
    if len(parts) != 3 or not all(parts):
        raise ValueError(f'malformed message type {type_name!r} (expected pkg/msg/Name)')
    try:
        return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
    except (ImportError, AttributeError) as exc:
        raise ValueError(f'message type {type_name!r} is not installed: {exc}') from exc


def matches(topic: str, patterns: Iterable[str]) -> bool:
    """Whether ``topic`` equals one of ``patterns`` or matches it as an fnmatch pattern."""
    return any(topic == p or fnmatchcase(topic, p) for p in patterns)


def recording_qos(offered: Sequence[QoSProfile], latched: bool = False) -> QoSProfile:
    """QoS that matches every offered profile: best effort if any publisher is, latched if all are.

    With no offered profile (subscribing ahead of the publisher), reliable and volatile unless
    ``latched``.
    """
    if offered:
        reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
        latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    else:
        reliable = True
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL,
        depth=RECORD_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def bag_qos(profile: QoSProfile) -> Qos:
    """Return the rosbags form of ``profile`` for the bag's ``offered_qos_profiles``."""
    zero = QosTime(0, 0)
    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=zero,
        lifespan=zero,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=zero,
        avoid_ros_namespace_conventions=False,
    )


class BagRecorder:
    """Subscribes to the selected topics on ``node`` and writes every message into a bag.

    Args:
        node: the node to subscribe with (spun by the caller).
        out: bag directory to create (must not exist).
        patterns: topic names or fnmatch patterns.
        types: topic -> type for topics to subscribe ahead of their publishers.
        latched: topics among ``types`` to subscribe transient-local.

    Raises:
        ValueError: ``out`` exists or cannot be created, or a given type is unknown.

    """

    def __init__(
        self,
        node: Node,
        out: Path,
        patterns: Sequence[str],
        types: dict[str, str] | None = None,
        latched: Iterable[str] = (),
    ) -> None:
        self._node = node
        self._patterns = tuple(patterns)
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self._lock = threading.Lock()
        self._subscriptions: dict[str, Subscription] = {}
        self._connections: dict[str, Connection] = {}
        self._skipped: set[str] = set()
        self.counts: dict[str, int] = {}
        self.last_receive = time.monotonic()
        self.path = out
        if out.exists():
            raise ValueError(f'{out} exists already; choose a new bag name')
        self._writer: Writer | None = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
        try:
            self._writer.open()
        except (OSError, WriterError) as exc:
            raise ValueError(f'cannot create bag {out}: {exc}') from exc
        latched = set(latched)
        for topic, type_name in (types or {}).items():
            self._subscribe(topic, type_name, recording_qos((), latched=topic in latched))
        self._timer = node.create_timer(DISCOVERY_PERIOD_S, self.discover)
        self.discover()

    @property
    def total(self) -> int:
        """Messages written so far."""
        return sum(self.counts.values())

    def discover(self) -> None:
        """Subscribe to newly published topics that match the patterns."""
        for topic, type_names in self._node.get_topic_names_and_types():
            if topic in self._subscriptions or topic in self._skipped:
                continue
            if not matches(topic, self._patterns):
                continue
            offered = [info.qos_profile for info in
                       self._node.get_publishers_info_by_topic(topic)]
            if not offered:
                continue  # only subscribers so far: wait for a publisher to learn its QoS
            self._subscribe(topic, type_names[0], recording_qos(offered))

    def _subscribe(self, topic: str, type_name: str, qos: QoSProfile) -> None:
        if type_name not in self._typestore.types:
            self._node.get_logger().warning(
                f'not recording {topic}: type {type_name} has no ROS 2 Jazzy definition'
            )
            self._skipped.add(topic)
            return
        msg_type = message_class(type_name)
        assert self._writer is not None
        with self._lock:
            self._connections[topic] = self._writer.add_connection(
                topic, type_name, typestore=self._typestore, offered_qos_profiles=[bag_qos(qos)]
            )
            self.counts[topic] = 0

        def write(data: bytes, info: dict[str, Any]) -> None:
            self._write(topic, data, int(info.get('received_timestamp') or time.time_ns()))

        self._subscriptions[topic] = self._node.create_subscription(
            msg_type, topic, write, qos, raw=True
        )

    def _write(self, topic: str, data: bytes, stamp_ns: int) -> None:
        with self._lock:
            if self._writer is None:
                return
            self._writer.write(self._connections[topic], stamp_ns, data)
            self.counts[topic] += 1
            self.last_receive = time.monotonic()
            first = self.counts[topic] == 1
        if first:
            # Tells the user (and tests) from when on a topic is in the bag: DDS matches a
            # new publisher only after discovery, so a source's first frames can precede this.
            self._node.get_logger().info(f'recording {topic}')

    def close(self) -> None:
        """Close the bag (idempotent); later messages are ignored."""
        with self._lock:
            writer, self._writer = self._writer, None
        if writer is not None:
            writer.close()


def drain(executor: SingleThreadedExecutor, recorder: BagRecorder) -> None:
    """Take everything the subscriptions already hold: spin until quiet, bounded in time."""
    start = time.monotonic()
    recorder.last_receive = start
    while time.monotonic() - start < DRAIN_MAX_S:
        executor.spin_once(timeout_sec=0.02)
        if time.monotonic() - recorder.last_receive > DRAIN_QUIET_S:
            break


def _parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog='python -m mocap_ros.ros.recorder',
        description='Record topics into a rosbag2 MCAP bag (stop with Ctrl-C or SIGTERM).',
    )
    parser.add_argument('out', type=Path, help='bag directory to create')
    parser.add_argument('topics', nargs='+', help='topic names or fnmatch patterns')
    parser.add_argument('--type', action='append', default=[], metavar='TOPIC=TYPE',
                        help='subscribe TOPIC at once as TYPE (pkg/msg/Name)')
    parser.add_argument('--latched', action='append', default=[], metavar='TOPIC',
                        help='a --type topic to receive as latched (transient local)')
    parser.add_argument('--node-name', default='mocap_recorder')
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Record until SIGINT or SIGTERM; return the exit status."""
    args = _parse_args(argv)
    types: dict[str, str] = {}
    for item in args.type:
        topic, sep, type_name = item.partition('=')
        if not sep:
            print(f'error: --type expects TOPIC=TYPE, got {item!r}', file=sys.stderr)
            return 2
        types[topic] = type_name
    # Our own handlers: rclpy's would shut the context down before the queues are drained.
    stop = stop_on_signals()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = Node(args.node_name)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    recorder: BagRecorder | None = None
    try:
        recorder = BagRecorder(node, args.out, args.topics, types, args.latched)
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
        drain(executor, recorder)
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    finally:
        if recorder is not None:
            recorder.close()
            print(f'wrote {recorder.total} messages on {len(recorder.counts)} topics to '
                  f'{recorder.path}', flush=True)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
