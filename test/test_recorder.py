"""The recorder: all it received is in the bag after SIGINT or SIGTERM, readable by two readers."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from ros_harness import spin_until

from mocap_ros.ros.recorder import matches, recording_qos

N = 2000


def test_topic_patterns() -> None:
    assert matches('/ground_truth/head', ['/ground_truth/*'])
    assert matches('/diagnostics', ['/mocap/*', '/diagnostics'])
    assert not matches('/mocap/head', ['/ground_truth/*', '/mocap/hea'])


def test_recording_qos_matches_what_publishers_offer() -> None:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    reliable = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
    best_effort = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    assert recording_qos([reliable]).reliability == ReliabilityPolicy.RELIABLE
    assert recording_qos([reliable, best_effort]).reliability == ReliabilityPolicy.BEST_EFFORT
    assert recording_qos([latched]).durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert recording_qos([latched, reliable]).durability == DurabilityPolicy.VOLATILE
    assert recording_qos((), latched=True).durability == DurabilityPolicy.TRANSIENT_LOCAL


def _read_counts(bag: Path) -> tuple[dict[str, int], dict[str, int], list[str]]:
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader

    rosbags_counts: dict[str, int] = {}
    first_data: list[str] = []
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            rosbags_counts[connection.topic] = rosbags_counts.get(connection.topic, 0) + 1
            if connection.topic == '/rec/typed' and len(first_data) < 3:
                first_data.append(reader.deserialize(raw, connection.msgtype).data)
    mcap_counts: dict[str, int] = {}
    for message in read_ros2_messages(str(bag / f'{bag.name}.mcap')):
        mcap_counts[message.channel.topic] = mcap_counts.get(message.channel.topic, 0) + 1
    return rosbags_counts, mcap_counts, first_data


@pytest.mark.dds
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_recorder_loses_nothing_received_when_stopped(tmp_path: Path, sig) -> None:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64, String

    bag = tmp_path / 'rec'
    rclpy.init()
    try:
        node = rclpy.create_node('recorder_feeder')
        burst = QoSProfile(depth=N, reliability=ReliabilityPolicy.RELIABLE)
        latched_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
        latched = node.create_publisher(Float64, '/rec/latched', latched_qos)
        latched.publish(Float64(data=1.25))  # before the recorder exists: must still be recorded
        typed = node.create_publisher(String, '/rec/typed', burst)
        found = node.create_publisher(String, '/rec/found', burst)
        ignored = node.create_publisher(String, '/other', burst)
        args = [str(bag), '/rec/typed', '/rec/*', '--type', '/rec/typed=std_msgs/msg/String']
        with _Recorder(args) as proc:
            assert spin_until(node, lambda: typed.get_subscription_count() > 0
                              and found.get_subscription_count() > 0, timeout=30.0)
            for k in range(N):
                typed.publish(String(data=f'typed {k}'))
                found.publish(String(data=f'found {k}'))
                ignored.publish(String(data='not recorded'))
            # Acknowledged = received by the recorder's reader; then stop it at once.
            assert typed.wait_for_all_acked(Duration(seconds=30))
            assert found.wait_for_all_acked(Duration(seconds=30))
            proc.send_signal(sig)
            code, output = proc.finish()
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    assert code == 0, output
    assert f'wrote {2 * N + 1} messages' in output
    rosbags_counts, mcap_counts, first = _read_counts(bag)
    expected = {'/rec/typed': N, '/rec/found': N, '/rec/latched': 1}
    assert rosbags_counts == expected
    assert mcap_counts == expected
    assert first == ['typed 0', 'typed 1', 'typed 2']  # written unchanged, in order


class _Recorder:
    """The recorder as a process with its output kept."""

    def __init__(self, args: list[str]) -> None:
        self._cmd = [sys.executable, '-m', 'mocap_ros.ros.recorder', *args]
        self._env = {**os.environ, 'PYTHONUNBUFFERED': '1'}
        self.proc: subprocess.Popen[str] | None = None

    def __enter__(self) -> _Recorder:
        self.proc = subprocess.Popen(self._cmd, env=self._env, text=True,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        return self

    def send_signal(self, sig) -> None:
        self.proc.send_signal(sig)

    def finish(self, timeout: float = 30.0) -> tuple[int, str]:
        out, _ = self.proc.communicate(timeout=timeout)
        return self.proc.returncode, out

    def __exit__(self, *exc) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()


def test_recorder_refuses_an_existing_bag(tmp_path: Path) -> None:
    result = subprocess.run([sys.executable, '-m', 'mocap_ros.ros.recorder', str(tmp_path), '/x'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert 'exists already' in result.stderr and 'Traceback' not in result.stderr


@pytest.mark.dds
def test_stop_path_writes_what_is_still_queued(tmp_path: Path) -> None:
    """Messages received but not yet taken when the stop comes are drained into the bag."""
    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from mocap_ros.ros.recorder import BagRecorder, drain

    bag = tmp_path / 'queued'
    rclpy.init()
    try:
        recorder_node = rclpy.create_node('queued_recorder')
        feeder = rclpy.create_node('queued_feeder')
        executor = SingleThreadedExecutor()
        executor.add_node(recorder_node)
        recorder = BagRecorder(recorder_node, bag, ['/queued'], {'/queued': 'std_msgs/msg/String'})
        publisher = feeder.create_publisher(
            String, '/queued', QoSProfile(depth=N, reliability=ReliabilityPolicy.RELIABLE))
        assert spin_until(feeder, lambda: publisher.get_subscription_count() > 0, timeout=30.0)
        for k in range(N):
            publisher.publish(String(data=str(k)))
        assert publisher.wait_for_all_acked(Duration(seconds=30))
        assert recorder.total == 0  # nothing taken yet: the recorder's executor never spun
        drain(executor, recorder)
        recorder.close()
        executor.shutdown()
        recorder_node.destroy_node()
        feeder.destroy_node()
    finally:
        rclpy.try_shutdown()
    rosbags_counts, mcap_counts, _ = _read_counts(bag)
    assert rosbags_counts == mcap_counts == {'/queued': N}
