"""Replaying the non-image topics of a rosbag2 (3D points, ground truth) with their timing.

Messages are published serialized, exactly as recorded, at the pace of their bag timestamps
(scaled by ``rate``), so header stamps stay the original capture stamps. A player that falls
behind moves the rest of its schedule rather than catching up in a burst
(:class:`~mocap_ros.core.replay_clock.ReplayClock`). With ``loop``, every pass after the first
shifts the header stamps by a whole number of bag lengths, so that downstream nodes see stamps
that keep increasing. Image topics are replayed by ``stereo_driver`` (``source:=bag``), not
here.

Run by ``mocap_graph --source bag``; also ``python -m mocap_ros.ros.bag_player BAG TOPIC...``.
"""

from __future__ import annotations

import argparse
import struct
import sys
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.signals import SignalHandlerOptions
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection, ConnectionExtRosbag2, QosDurability

from mocap_ros.core.bag_errors import bag_open_error
from mocap_ros.core.replay_clock import ReplayClock
from mocap_ros.ros.params import load_defaults
from mocap_ros.ros.recorder import matches, message_class
from mocap_ros.ros.runner import stop_on_signals
from mocap_ros.ros.stamps import ns_to_stamp, stamp_to_ns

#: Longest the player waits for the subscribers it was told to wait for.
WAIT_SUBSCRIBERS_S = 10.0
#: Pause after the last message, for reliable deliveries to complete.
END_SETTLE_S = 1.5


def start_settle_s() -> float:
    """The pause after the subscribers matched: the driver's default ``wait_settle_s``.

    Their side of a match can lag ours, by seconds when a discovery message was lost and waits
    for the next heartbeat (see ``subscriber_gate``); the driver waits as long for the same.
    """
    return float(load_defaults('stereo_driver')['wait_settle_s'])


class BagError(ValueError):
    """The bag is missing, unreadable, or lacks what was asked for."""


def open_bag(path: Path) -> AnyReader:
    """Open a bag for reading: a rosbag2 directory, a file inside one, or a bag file alone.

    A file alone is an MCAP or sqlite3 file without its ``metadata.yaml``, or a ROS 1 bag.
    ``OUT.mcap`` that does not exist names the bag directory ``OUT``, as ``mocap_graph
    --record OUT.mcap`` does.

    Raises:
        BagError: missing, not a bag, or corrupt; the message is one line.

    """
    path = Path(path)
    if path.is_file() and (path.parent / 'metadata.yaml').is_file():
        path = path.parent
    elif not path.exists() and path.suffix == '.mcap' \
            and (path.with_suffix('') / 'metadata.yaml').is_file():
        path = path.with_suffix('')  # `--record OUT.mcap` wrote the bag directory OUT
    if not path.exists():
        raise BagError(f'bag {path} does not exist')
    try:
        reader = AnyReader([path])
        reader.open()
    except Exception as exc:  # rosbags raises several unrelated types for a bad bag
        raise BagError(bag_open_error(path, exc)) from exc
    return reader


def bag_topics(path: Path) -> dict[str, str]:
    """Topic -> type name of a bag (reads only its metadata and summary).

    Raises:
        BagError: see :func:`open_bag`.

    """
    reader = open_bag(path)
    try:
        return {c.topic: c.msgtype for c in reader.connections}
    finally:
        reader.close()


def _offered_latched(connection: Connection) -> bool:
    ext = connection.ext
    if not isinstance(ext, ConnectionExtRosbag2):
        return False
    profiles = ext.offered_qos_profiles
    return bool(profiles) and all(p.durability == QosDurability.TRANSIENT_LOCAL for p in profiles)


def replay_qos(latched: bool) -> QoSProfile:
    """Reliable publishers (they match reliable and best-effort subscribers alike)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1 if latched else 100,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def _stamp_format(data: bytes, msg_type: Any) -> str | None:
    """The ``struct`` layout of the header stamp of a message serialized header first.

    None when the type has no header first or the data is not plain CDR (LE or BE).
    """
    if not hasattr(msg_type, 'get_fields_and_field_types'):
        return None
    fields = list(msg_type.get_fields_and_field_types())
    if not fields or fields[0] != 'header' or len(data) < 12 or data[1] not in (0, 1):
        return None
    return '<iI' if data[1] == 1 else '>iI'  # CDR_LE / CDR_BE


def header_stamp_ns(data: bytes, msg_type: Any) -> int | None:
    """The header stamp of a serialized message that starts with its header, else None."""
    layout = _stamp_format(data, msg_type)
    if layout is None:
        return None
    sec, nanosec = struct.unpack_from(layout, data, 4)
    return int(sec) * 1_000_000_000 + int(nanosec)


def shift_header_stamp(data: bytes, msg_type: Any, offset_ns: int) -> bytes:
    """Return the serialized message with its ``header.stamp`` moved by ``offset_ns``.

    A message that starts with its header has the stamp's two integers right after the
    4-byte CDR encapsulation: they are rewritten in place, so every other byte stays as
    recorded. Re-serialised by rclpy, a JointState with empty arrays came out 8 bytes longer
    than its CDR (stray padding), which rosbags then refused to read from the recording.
    """
    if offset_ns == 0:
        return data
    layout = _stamp_format(data, msg_type)
    if layout is not None:
        sec, nanosec = struct.unpack_from(layout, data, 4)
        shifted = ns_to_stamp(int(sec) * 1_000_000_000 + int(nanosec) + offset_ns)
        out = bytearray(data)
        struct.pack_into(layout, out, 4, shifted.sec, shifted.nanosec)
        return bytes(out)
    if not hasattr(msg_type, 'get_fields_and_field_types') or \
            'header' not in msg_type.get_fields_and_field_types():
        return data
    msg = deserialize_message(data, msg_type)
    msg.header.stamp = ns_to_stamp(stamp_to_ns(msg.header.stamp) + offset_ns)
    return bytes(serialize_message(msg))


def ros1_to_ros2(source: Any, target: Any) -> Any:
    """Fill the rclpy message ``target`` from a (rosbags) ROS 1 message; return it.

    Fields are copied by name, recursively: what ROS 1 has and ROS 2 lacks (the header's
    ``seq``) is left out, and ROS 1's upper-case names (CameraInfo's ``D K R P``) are read for
    ROS 2's lower-case ones.
    """
    for name, kind in target.get_fields_and_field_types().items():
        value = getattr(source, name, None)
        if value is None:
            value = getattr(source, name.upper(), None)
        if value is None:
            continue
        current = getattr(target, name)
        if hasattr(current, 'get_fields_and_field_types'):
            ros1_to_ros2(value, current)
        elif kind.startswith('sequence<') and '/' in kind:
            element = message_class(_msg_type_name(kind[len('sequence<'):].split(',')[0]
                                                   .rstrip('>')))
            setattr(target, name, [ros1_to_ros2(item, element()) for item in value])
        else:
            setattr(target, name, value.tolist() if hasattr(value, 'tolist') else value)
    return target


def _msg_type_name(name: str) -> str:
    """``pkg/Name`` (rclpy's field types) as ``pkg/msg/Name``."""
    package, _, message = name.partition('/')
    return name if message.startswith('msg/') else f'{package}/msg/{message}'


@dataclass
class _Track:
    publisher: Publisher
    msg_type: Any


class BagPlayer:
    """Publishes the selected topics of one bag.

    A ROS 1 bag's messages are converted to ROS 2 ones (:func:`ros1_to_ros2`) before they
    are published; a rosbag2's go out as they were recorded.

    Args:
        node: node to create the publishers on.
        path: bag directory or file.
        patterns: topic names or fnmatch patterns to replay.
        renames: bag topic -> the topic it is published on (default: its own name).

    Raises:
        BagError: unreadable bag, or none of its topics matches.

    """

    def __init__(self, node: Node, path: Path, patterns: Sequence[str],
                 renames: Mapping[str, str] | None = None) -> None:
        self._reader = open_bag(path)
        self._logger = node.get_logger()
        self._ros1 = not getattr(self._reader, 'is2', True)
        self._connections = [c for c in self._reader.connections if matches(c.topic, patterns)]
        if not self._connections:
            self._reader.close()
            raise BagError(f'bag {path} has none of the topics {", ".join(patterns)}')
        renames = renames or {}
        self._tracks: dict[str, _Track] = {}  # by bag topic
        for connection in self._connections:
            if connection.topic in self._tracks:
                continue
            msg_type = message_class(connection.msgtype)
            self._tracks[connection.topic] = _Track(
                node.create_publisher(msg_type, renames.get(connection.topic, connection.topic),
                                      replay_qos(_offered_latched(connection))),
                msg_type,
            )
        self.published = 0
        self._clock: ReplayClock | None = None

    @property
    def delays(self) -> int:
        """How often the replay fell behind its recorded timing and moved its schedule."""
        return self._clock.delays if self._clock is not None else 0

    @property
    def delay_s(self) -> float:
        """How far the schedule moved in all, seconds."""
        return self._clock.delay_s if self._clock is not None else 0.0

    @property
    def topics(self) -> list[str]:
        """Topics this player publishes (after ``renames``)."""
        return sorted(track.publisher.topic_name for track in self._tracks.values())

    def wait_for_subscribers(self, wanted: dict[str, int], stop: threading.Event,
                             timeout: float = WAIT_SUBSCRIBERS_S) -> list[str]:
        """Wait until each topic has the given number of subscribers; return those short of it.

        ``wanted``: published topic name (after ``renames``) -> subscribers.
        """
        publishers = {track.publisher.topic_name: track.publisher
                      for track in self._tracks.values()}
        wanted = {t: n for t, n in wanted.items() if t in publishers}

        def short() -> list[str]:
            return [t for t, n in wanted.items() if publishers[t].get_subscription_count() < n]

        deadline = time.monotonic() + timeout
        while not stop.is_set() and time.monotonic() < deadline:
            if not short():
                time.sleep(start_settle_s())
                return []
            time.sleep(0.05)
        return short()

    def _messages(self) -> Iterator[tuple[str, int, bytes | Any]]:
        """(bag topic, log time, CDR bytes or, from a ROS 1 bag, an rclpy message)."""
        for connection, timestamp, data in self._reader.messages(connections=self._connections):
            if self._ros1:
                msg = self._reader.deserialize(data, connection.msgtype)
                yield connection.topic, timestamp, ros1_to_ros2(
                    msg, self._tracks[connection.topic].msg_type())
            else:
                yield connection.topic, timestamp, bytes(data)

    def play(self, stop: threading.Event, rate: float = 1.0, loop: bool = False) -> None:
        """Publish until the bag ends (or forever with ``loop``) or ``stop`` is set."""
        if not rate > 0.0:
            raise BagError(f'rate must be positive, got {rate}')
        start_ns = self._reader.start_time
        loop_ns = self._loop_length_ns() if loop else 0
        self._clock = clock = ReplayClock(rate)
        passes = 0
        while not stop.is_set():
            offset_ns = passes * loop_ns
            for topic, timestamp, data in self._messages():
                offset_s = (offset_ns + timestamp - start_ns) / 1e9
                due = clock.due_s(offset_s, time.monotonic())
                while not stop.is_set() and (delay := due - time.monotonic()) > 0:
                    stop.wait(min(delay, 0.1))
                if stop.is_set():
                    return
                delay_s = clock.sending(offset_s, time.monotonic())
                if delay_s and clock.delays == 1:
                    self._logger.warning(f'{clock.delay_note(delay_s)} (said once; totals at '
                                         'the end)')
                track = self._tracks[topic]
                if isinstance(data, bytes):
                    data = shift_header_stamp(data, track.msg_type, offset_ns)
                elif offset_ns and hasattr(data, 'header'):
                    data.header.stamp = ns_to_stamp(stamp_to_ns(data.header.stamp) + offset_ns)
                track.publisher.publish(data)
                self.published += 1
            passes += 1
            if not loop:
                return

    def _loop_length_ns(self) -> int:
        """How far each pass moves the stamps: as the stereo driver moves its frames'.

        The span of the distinct header stamps plus their mean spacing, the driver's rule for
        a bag's left images, so that a looped replay's ground truth keeps the stamps of the
        frames it belongs to (a fixed 30 fps gap, and rosbags' end time one past the last
        message, put them 1 ns or a frame apart).
        """
        stamps: set[int] = set()
        logged: set[int] = set()  # for a bag of messages without headers
        for topic, timestamp, data in self._messages():
            stamp = header_stamp_ns(data, self._tracks[topic].msg_type) if isinstance(
                data, bytes) else None
            if stamp is None:
                logged.add(timestamp)
            else:
                stamps.add(stamp)
        ordered = sorted(stamps or logged)
        if len(ordered) < 2:
            return 1_000_000_000 // 30
        span = ordered[-1] - ordered[0]
        return int(span + span / (len(ordered) - 1))

    def close(self) -> None:
        """Close the bag."""
        self._reader.close()


def main(argv: Sequence[str] | None = None) -> int:
    """Replay until the bag ends (exit 0), or SIGINT/SIGTERM."""
    parser = argparse.ArgumentParser(
        prog='python -m mocap_ros.ros.bag_player',
        description='Replay non-image topics of a rosbag2 with their original timing.',
    )
    parser.add_argument('bag', type=Path)
    parser.add_argument('topics', nargs='+', help='topic names or fnmatch patterns')
    parser.add_argument('--rate', type=float, default=1.0, help='speed factor (default 1)')
    parser.add_argument('--loop', action='store_true', help='start over at the end')
    parser.add_argument('--wait-for', action='append', default=[], metavar='TOPIC[=N]',
                        help='before playing, wait until TOPIC has N subscribers (default 1)')
    parser.add_argument('--node-name', default='mocap_bag_player')
    parser.add_argument('--rename', action='append', default=[], metavar='BAG_TOPIC=TOPIC',
                        help='publish a bag topic under another name (repeatable)')
    args = parser.parse_args(argv)
    renames = dict(item.partition('=')[::2] for item in args.rename)
    stop = stop_on_signals()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = Node(args.node_name)
    player: BagPlayer | None = None
    try:
        player = BagPlayer(node, args.bag, args.topics, renames)
        wanted = {}
        for item in args.wait_for:
            topic, _, count = item.partition('=')
            wanted[topic] = int(count) if count.isdigit() else 1
        missing = player.wait_for_subscribers(wanted, stop)
        if missing:
            print(f'warning: too few subscribers on {", ".join(missing)}; playing anyway',
                  flush=True)
        print(f'playing {", ".join(player.topics)} from {args.bag}', flush=True)
        player.play(stop, rate=args.rate, loop=args.loop)
        if not stop.is_set():
            stop.wait(END_SETTLE_S)  # let reliable deliveries of the last messages complete
        behind = (f'; fell behind {player.delays} times, {player.delay_s:.2f} s in all'
                  if player.delays else '')
        print(f'published {player.published} messages{behind}', flush=True)
    except BagError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    finally:
        if player is not None:
            player.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
