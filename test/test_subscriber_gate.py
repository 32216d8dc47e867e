"""A node takes input only once its outputs' subscribers have matched (loss-free replays).

The parsing and the graph table's counts are checked without DDS; over DDS, a model_scaler told
to wait for two subscribers of /mocap/model_scale must not subscribe to /mocap/head while it has
one, must subscribe once it has two, and must say so; a wrong topic is refused at start.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from ros_harness import NodeProcess, spin_until

from mocap_ros.ros.subscriber_gate import format_wanted, parse_wanted
from mocap_ros.tools import graph
from mocap_ros.tools import graph_spec as gs
from mocap_ros.tools.demo import bags_dir


def test_parse_wanted_reads_counts_and_defaults_to_one() -> None:
    assert parse_wanted('') == {}
    assert parse_wanted(' /a=2, /b ,/c=0') == {'/a': 2, '/b': 1, '/c': 0}
    assert parse_wanted(format_wanted({'/x/y': 3, '/z': 1})) == {'/x/y': 3, '/z': 1}


@pytest.mark.parametrize('text', ['a=1', '/a=x', '/a=-1', '=2'])
def test_parse_wanted_refuses_malformed_items(text: str) -> None:
    with pytest.raises(ValueError, match='wait_for_subscribers'):
        parse_wanted(text)


def test_expected_subscribers_counts_the_graph_and_the_recorder() -> None:
    names = gs.NODE_NAMES
    assert gs.expected_subscribers('disparity', names) == {
        '/stereo/left/image_rect': 1, '/stereo/disparity': 1, '/stereo/confidence': 1}
    assert gs.expected_subscribers('stereo_driver', names)['/stereo/left/camera_info'] == 2
    recorded = gs.expected_subscribers('attention', names, lambda t: t.startswith('/mocap/'))
    assert recorded == {'/mocap/head': 3, '/mocap/left_hand': 2, '/mocap/right_hand': 2,
                        '/mocap/attention/image': 1}
    # In a half graph only the nodes that run count; a leaf without a recorder waits for none.
    assert gs.expected_subscribers('attention', ('attention', 'pose_generator')) == {
        '/mocap/head': 1, '/mocap/left_hand': 1, '/mocap/right_hand': 1}
    assert gs.expected_subscribers('pose_generator', names) == {}


def test_a_topic_switched_off_by_a_parameter_is_not_waited_for(tmp_path: Path) -> None:
    """Attention without ``use_confidence`` never subscribes to /stereo/confidence."""
    names = gs.NODE_NAMES
    without = gs.expected_subscribers(
        'disparity', names,
        params=lambda node: {'use_confidence': False} if node == 'attention' else {})
    assert without == {'/stereo/left/image_rect': 1, '/stereo/disparity': 1}

    params = tmp_path / 'params.yaml'
    params.write_text('attention:\n  ros__parameters:\n    use_confidence: false\n',
                      encoding='utf-8')
    bag = str(bags_dir() / 'slow_wave')

    def disparity_wait(*options: str) -> dict[str, int]:
        plan = graph.plan_run(graph.build_parser().parse_args(
            ['--source', 'bag', '--bag', bag, *options]))
        disparity = next(p for p in plan.processes if p.name == 'disparity')
        (wait,) = (a.partition(':=')[2] for a in disparity.argv
                   if a.startswith('wait_for_subscribers:='))
        return parse_wanted(wait)

    assert disparity_wait()['/stereo/confidence'] == 1
    assert '/stereo/confidence' not in disparity_wait('--params-file', str(params))
    # Recorded, it still has the recorder's subscription.
    recorded = disparity_wait('--params-file', str(params), '--record',
                              str(tmp_path / 'rec'), '--record-images')
    assert recorded['/stereo/confidence'] == 1
    wildcard = tmp_path / 'all.yaml'
    wildcard.write_text('/**:\n  ros__parameters:\n    use_confidence: false\n',
                        encoding='utf-8')
    assert '/stereo/confidence' not in disparity_wait('--params-file', str(wildcard))


@pytest.fixture(scope='module')
def ros():  # type: ignore[no-untyped-def]
    import rclpy

    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()


@pytest.mark.dds
def test_node_subscribes_only_once_its_outputs_have_matched(ros) -> None:  # type: ignore[no-untyped-def]
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    probe = ros.create_node('gate_probe')
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    args = ['-p', 'wait_for_subscribers:=/mocap/model_scale=2', '-p', 'wait_timeout_s:=120.0']
    with NodeProcess('mocap_ros.nodes.model_scaler', args) as node:
        first = probe.create_subscription(Float64, '/mocap/model_scale', lambda _: None, latched)
        assert spin_until(probe, lambda: probe.count_publishers('/mocap/model_scale') == 1, 30.0)
        # One of the two subscribers is there: the node must keep its input closed.
        time.sleep(2.0)
        assert probe.count_subscribers('/mocap/head') == 0
        second = probe.create_subscription(Float64, '/mocap/model_scale', lambda _: None,
                                           latched)
        assert spin_until(probe, lambda: probe.count_subscribers('/mocap/head') == 1, 30.0), \
            'the node did not subscribe to /mocap/head once both subscribers had matched'
        assert node.alive()
    assert 'waiting for subscribers: /mocap/model_scale ' in node.output, node.output
    probe.destroy_subscription(first)
    probe.destroy_subscription(second)
    probe.destroy_node()


@pytest.mark.dds
def test_a_topic_the_node_does_not_publish_is_refused() -> None:
    args = ['-p', 'wait_for_subscribers:=/mocap/head=1']
    with NodeProcess('mocap_ros.nodes.model_scaler', args) as node:
        assert node.proc is not None
        node.proc.wait(timeout=60)
    assert node.proc.returncode != 0
    assert '/mocap/head, which this node does not publish' in node.output, node.output


@pytest.mark.dds
def test_gate_settles_after_the_counts_are_met(ros) -> None:  # type: ignore[no-untyped-def]
    from std_msgs.msg import Float64

    from mocap_ros.ros.subscriber_gate import SubscriberGate

    node = ros.create_node('gate_settle')
    publisher = node.create_publisher(Float64, '/gate_settle/topic', 10)
    opened: list[float] = []
    gate = SubscriberGate(node, {'/gate_settle/topic': publisher}, {'/gate_settle/topic': 1},
                          60.0, lambda: opened.append(time.monotonic()), settle_s=1.0)
    assert not gate.is_open
    subscription = node.create_subscription(Float64, '/gate_settle/topic', lambda _: None, 10)
    assert spin_until(node, lambda: publisher.get_subscription_count() == 1, 30.0)
    matched = time.monotonic()
    assert spin_until(node, lambda: gate.is_open, 30.0)
    assert len(opened) == 1
    assert opened[0] - matched >= 0.9, 'opened before the settle time had passed'
    node.destroy_subscription(subscription)
    node.destroy_node()
