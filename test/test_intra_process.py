"""Messages between the nodes of one executor handed over as objects (mocap_ros.ros.intra_process).

In-process, over a real rclpy context: a local reader gets the published object itself; a
reader the bus does not hold (another node, a latched topic) makes the publisher use DDS, and
then every reader gets each message once; inboxes keep the subscription's depth; a publish from
another thread wakes the executor; shutting down gives the publishers back their own publish.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
from ros_harness import spin_executor_until

rclpy = pytest.importorskip('rclpy')

from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile  # noqa: E402
from std_msgs.msg import Int32  # noqa: E402

from mocap_ros.nodes.attention import AttentionNode  # noqa: E402
from mocap_ros.nodes.disparity import DisparityNode  # noqa: E402
from mocap_ros.nodes.model_scaler import ModelScalerNode  # noqa: E402
from mocap_ros.nodes.pose_generator import PoseGeneratorNode  # noqa: E402
from mocap_ros.nodes.stereo_driver import StereoDriverNode  # noqa: E402
from mocap_ros.ros.intra_process import bus_of, takes_part  # noqa: E402
from mocap_ros.ros.lean_executor import LeanExecutor  # noqa: E402
from mocap_ros.ros.queued import messages_queued  # noqa: E402

TOPIC = '/intra_process_test'


class SafeNode(Node):
    INTRA_PROCESS_SAFE = True


@pytest.fixture()
def executor(context: Any) -> Iterator[LeanExecutor]:
    made = LeanExecutor(context=context, intra_process=True)
    yield made
    nodes = made.get_nodes()
    made.shutdown()
    for node in nodes:
        node.destroy_node()


def _node(executor: LeanExecutor, name: str, cls: type[Node] = SafeNode) -> Node:
    node = cls(name, context=executor._context)
    executor.add_node(node)
    return node


def _matched(executor: LeanExecutor, publisher: Any, count: int) -> None:
    # Readers of the same participant match at once; a spin lets the bus route them.
    assert spin_executor_until(executor, lambda: publisher.get_subscription_count() == count)
    executor.spin_once(timeout_sec=0.0)


def test_a_local_reader_gets_the_published_object_itself(executor: LeanExecutor) -> None:
    publisher = _node(executor, 'talker').create_publisher(Int32, TOPIC, 10)
    received: list[Any] = []
    _node(executor, 'listener').create_subscription(Int32, TOPIC, received.append, 10)
    _matched(executor, publisher, 1)
    sent = [Int32(data=value) for value in range(5)]
    for msg in sent:
        publisher.publish(msg)
    assert spin_executor_until(executor, lambda: len(received) == 5)
    assert all(got is msg for got, msg in zip(received, sent, strict=True))
    bus = executor.bus
    assert bus is not None and bus_of(executor._context) is bus
    assert (bus.handed_over, bus.sent_over_dds) == (5, 0)
    assert bus.routes == {TOPIC: 1}


def test_another_reader_makes_the_publisher_use_dds_and_each_reader_gets_each_message_once(
        executor: LeanExecutor) -> None:
    publisher = _node(executor, 'talker').create_publisher(Int32, TOPIC, 10)
    local: list[Any] = []
    _node(executor, 'listener').create_subscription(Int32, TOPIC, local.append, 10)
    # A node without the promise stands for any reader outside the bus (another process).
    outsider = _node(executor, 'outsider', Node)
    outside: list[Any] = []
    subscription = outsider.create_subscription(Int32, TOPIC, outside.append, 10)
    _matched(executor, publisher, 2)
    sent = [Int32(data=value) for value in range(5)]
    for msg in sent:
        publisher.publish(msg)
        executor.spin_once(timeout_sec=0.0)
    assert spin_executor_until(executor, lambda: len(local) == len(outside) == 5)
    executor.spin_once(timeout_sec=0.1)  # nothing more may come
    assert [m.data for m in local] == [m.data for m in outside] == list(range(5))
    assert not any(got is msg for got, msg in zip(local, sent, strict=True))  # DDS copies
    assert executor.bus is not None and executor.bus.sent_over_dds == 5

    # The outsider leaves: the publisher hands its messages over again.
    outsider.destroy_subscription(subscription)
    _matched(executor, publisher, 1)
    msg = Int32(data=99)
    publisher.publish(msg)
    assert spin_executor_until(executor, lambda: len(local) == 6)
    assert local[-1] is msg
    executor.spin_once(timeout_sec=0.1)
    assert len(local) == 6


def test_a_replaced_subscription_gets_the_messages(executor: LeanExecutor) -> None:
    publisher = _node(executor, 'talker').create_publisher(Int32, TOPIC, 10)
    listener = _node(executor, 'listener')
    old: list[Any] = []
    listener.destroy_subscription(listener.create_subscription(Int32, TOPIC, old.append, 10))
    _matched(executor, publisher, 0)
    first = listener.create_subscription(Int32, TOPIC, old.append, 10)
    _matched(executor, publisher, 1)
    # Replaced between two rounds: the executor's counts stay the same.
    listener.destroy_subscription(first)
    new: list[Any] = []
    listener.create_subscription(Int32, TOPIC, new.append, 10)
    _matched(executor, publisher, 1)
    msg = Int32(data=5)
    publisher.publish(msg)
    assert spin_executor_until(executor, lambda: len(new) == 1)
    assert new[0] is msg and not old


def test_a_latched_topic_stays_on_dds_for_late_readers(executor: LeanExecutor) -> None:
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    publisher = _node(executor, 'talker').create_publisher(Int32, TOPIC, latched)
    local: list[Any] = []
    _node(executor, 'listener').create_subscription(Int32, TOPIC, local.append, latched)
    _matched(executor, publisher, 1)
    msg = Int32(data=7)
    publisher.publish(msg)
    assert spin_executor_until(executor, lambda: len(local) == 1)
    assert local[0] is not msg and local[0].data == 7
    late: list[Any] = []
    _node(executor, 'late', Node).create_subscription(Int32, TOPIC, late.append, latched)
    assert spin_executor_until(executor, lambda: len(late) == 1) and late[0].data == 7
    assert executor.bus is not None and executor.bus.routes == {}


def test_an_inbox_keeps_the_subscription_depth_and_counts_as_queued(
        executor: LeanExecutor) -> None:
    publisher = _node(executor, 'talker').create_publisher(Int32, TOPIC, 10)
    received: list[int] = []
    subscription = _node(executor, 'listener').create_subscription(
        Int32, TOPIC, lambda m: received.append(m.data), 3)
    _matched(executor, publisher, 1)
    assert not messages_queued([subscription], executor._context)
    for value in range(5):
        publisher.publish(Int32(data=value))
    assert messages_queued([subscription], executor._context)
    assert spin_executor_until(executor, lambda: len(received) == 3)
    executor.spin_once(timeout_sec=0.1)
    assert received == [2, 3, 4]  # the oldest two dropped, as DDS's keep-last history does
    assert not messages_queued([subscription], executor._context)


def test_a_publish_from_another_thread_wakes_the_executor(executor: LeanExecutor) -> None:
    publisher = _node(executor, 'talker').create_publisher(Int32, TOPIC, 10)
    received: list[Any] = []
    _node(executor, 'listener').create_subscription(Int32, TOPIC, received.append, 10)
    _matched(executor, publisher, 1)
    msg = Int32(data=1)
    threading.Timer(0.2, publisher.publish, args=(msg,)).start()
    started = time.monotonic()
    while not received and time.monotonic() - started < 10.0:
        executor.spin_once(timeout_sec=10.0)
    assert received and received[0] is msg
    assert time.monotonic() - started < 5.0


def test_publishers_of_nodes_without_the_promise_go_over_dds(executor: LeanExecutor) -> None:
    plain = _node(executor, 'plain_talker', Node).create_publisher(Int32, TOPIC, 10)
    received: list[Any] = []
    _node(executor, 'listener').create_subscription(Int32, TOPIC, received.append, 10)
    _matched(executor, plain, 1)
    assert executor.bus is not None and executor.bus.routes == {}
    msg = Int32(data=3)
    plain.publish(msg)
    assert spin_executor_until(executor, lambda: len(received) == 1)
    assert received[0] is not msg and received[0].data == 3


def test_a_message_of_the_wrong_type_is_refused_as_by_rclpy(executor: LeanExecutor) -> None:
    publisher = _node(executor, 'talker').create_publisher(Int32, TOPIC, 10)
    _node(executor, 'listener').create_subscription(Int32, TOPIC, lambda m: None, 10)
    _matched(executor, publisher, 1)
    with pytest.raises(TypeError):
        publisher.publish('not an Int32')


def test_shutdown_gives_publishers_their_own_publish_back(executor: LeanExecutor) -> None:
    publisher = _node(executor, 'talker').create_publisher(Int32, TOPIC, 10)
    _node(executor, 'listener').create_subscription(Int32, TOPIC, lambda m: None, 10)
    _matched(executor, publisher, 1)
    assert 'publish' in vars(publisher)
    executor.shutdown()
    assert 'publish' not in vars(publisher)


def test_the_package_nodes_take_part_and_the_default_executor_has_no_bus(context: Any) -> None:
    for cls in (StereoDriverNode, DisparityNode, AttentionNode, ModelScalerNode,
                PoseGeneratorNode):
        assert getattr(cls, 'INTRA_PROCESS_SAFE', False), cls.__name__
    node = Node('plain', context=context)
    assert not takes_part(node)
    assert LeanExecutor(context=context).bus is None
    node.destroy_node()
