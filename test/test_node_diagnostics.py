"""The nodes' /diagnostics, their callbacks called directly or spun in this process."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped
from ros_harness import diagnostics_of

from mocap_ros.nodes.model_scaler import ModelScalerNode
from mocap_ros.nodes.stereo_driver import StereoDriverNode


@pytest.fixture()
def ros() -> Iterator[None]:
    rclpy.init()
    try:
        yield
    finally:
        rclpy.try_shutdown()


def values(status: DiagnosticStatus) -> dict[str, str]:
    return {pair.key: pair.value for pair in status.values}


def test_the_stereo_driver_says_what_its_source_does(ros: None) -> None:
    node = StereoDriverNode(['-p', 'width:=64', '-p', 'height:=48'])
    try:
        reports = diagnostics_of(node)
        for _ in range(3):
            node._on_timer()
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.OK, reports[-1].message
        assert reports[-1].name.endswith('stereo_driver: stereo source')
        assert values(reports[-1])['pairs_published'] == '3'
        assert values(reports[-1])['source'] == 'synthetic'
        assert float(values(reports[-1])['rate_hz']) > 0.0
        assert values(reports[-1])['rate_hz_wanted'] == '30.0'
        node._diagnostics.publish()  # none since, but the last is not two frame periods old
        assert reports[-1].level == DiagnosticStatus.OK
        node._last_published_s -= 1.0  # a second without a pair: a stalled source
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.WARN
        assert reports[-1].message == 'no pair published since the last report'
        assert values(reports[-1])['rate_hz'] == '0.0'
        node._finish()
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.OK
        assert reports[-1].message == 'source ended after 3 pairs'
    finally:
        node.destroy_node()


def head_at_height(node: ModelScalerNode, height_m: float) -> PointStamped:
    """A head point 2 m in front of the camera that makes the person ``height_m`` tall."""
    estimator = node._estimator
    low, high = (estimator.sample_ratio([0.0, y, 2.0]) for y in (0.0, -1.0))
    target = height_m / 1.70
    msg = PointStamped()
    msg.point.y, msg.point.z = -(target - low) / (high - low), 2.0
    return msg


def test_the_model_scaler_says_its_estimate_and_when_it_is_clamped(ros: None) -> None:
    node = ModelScalerNode()
    try:
        reports = diagnostics_of(node)
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.STALE
        assert reports[-1].message.startswith('no estimate yet: 0 usable head points')
        needed = node.get_parameter('min_samples').value
        for _ in range(needed):
            node._on_head(head_at_height(node, 1.80))
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.OK, reports[-1].message
        assert reports[-1].message.startswith('height 1.800 m')
        assert values(reports[-1])['head_points'] == str(needed)
        too_tall = 1.1 * node.get_parameter('max_height_m').value
        for _ in range(2 * node.get_parameter('window').value):
            node._on_head(head_at_height(node, too_tall))
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.WARN
        assert 'clamped to' in reports[-1].message and 'camera_height_m' in reports[-1].message
    finally:
        node.destroy_node()


def test_the_driver_says_each_change_of_its_source_and_when_frames_come_again(
        ros: None) -> None:
    """A camera opened again after failed grabs: the 2 s throttle of skipped frames had hidden
    the message in every run at 30 fps."""
    from mocap_ros.core.stereo_sources import FrameError

    node = StereoDriverNode(['-p', 'width:=64', '-p', 'height:=48'])
    try:
        good = node._source.read()
        script = [FrameError('camera grab failed (1 in a row)'),
                  FrameError('camera grab failed (2 in a row)'),
                  FrameError('camera grab failed 3 times in a row: the device was opened again',
                             notable=True),
                  FrameError('camera grab failed (4 in a row)'),
                  FrameError('camera grab failed 5 times in a row: the device was opened again',
                             notable=True),
                  good]

        def read() -> object:
            step = script.pop(0)
            if isinstance(step, Exception):
                raise step
            return step

        node._source.read = read  # type: ignore[method-assign]
        said: list[tuple[str, str, bool]] = []  # level, message, throttled
        logger = node.get_logger()
        logger.warning = lambda m, **kw: said.append(  # type: ignore[method-assign]
            ('warning', m, 'throttle_duration_sec' in kw))
        logger.info = lambda m, **kw: said.append(  # type: ignore[method-assign]
            ('info', m, 'throttle_duration_sec' in kw))
        for _ in range(6):
            node._read()
        assert [(m, throttled) for _, m, throttled in said if 'grab failed' in m] == [
            ('frame skipped: camera grab failed (1 in a row)', True),
            ('frame skipped: camera grab failed (2 in a row)', True),
            ('frame skipped: camera grab failed 3 times in a row: the device was opened again',
             False),
            ('frame skipped: camera grab failed (4 in a row)', True),
            ('frame skipped: camera grab failed 5 times in a row: the device was opened again',
             False)]
        assert ('info', 'frames again after 5 skipped', False) in said
    finally:
        node.destroy_node()


def test_the_model_scaler_warns_when_head_points_stop_and_keeps_its_scale(ros: None) -> None:
    """Head points that stop (nobody in view, attention stopped) had left the status OK."""
    node = ModelScalerNode()
    try:
        reports = diagnostics_of(node)
        for _ in range(node.get_parameter('min_samples').value):
            node._on_head(head_at_height(node, 1.80))
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.OK, reports[-1].message
        node._head_watch._last -= 5.0  # five seconds since the last head point
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.WARN
        assert reports[-1].message.startswith('no head point for 5.0 s (no node publishes '
                                              '/mocap/head: is attention running?)')
        assert 'model scale 1.0588 is kept' in reports[-1].message
        assert values(reports[-1])['model_scale'] == '1.0588'
        node.create_publisher(PointStamped, 'mocap/head', 1)  # attention up, nobody in view
        node._diagnostics.publish()
        assert reports[-1].message.startswith('no head point for 5.0 s (nobody in view, or no '
                                              'images coming?)')
        node._on_head(head_at_height(node, 1.80))
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.OK, reports[-1].message
        # Points that keep coming but are all rejected (20 m away) leave the estimate as stale.
        node._head_watch._last -= 5.0
        for _ in range(3):
            far = PointStamped()
            far.point.z = 20.0
            node._on_head(far)
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.WARN
        assert reports[-1].message.startswith('no usable head point for 5.0 s (3 rejected '
                                              'since: not finite'), reports[-1].message
        node._on_head(head_at_height(node, 1.80))
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.OK, reports[-1].message
    finally:
        node.destroy_node()


def test_the_model_scaler_warns_when_it_rejects_every_head_point(ros: None) -> None:
    """A camera_height_m far from the rig's: every point rejected, and the status had stayed
    STALE "no estimate yet" as if no point came."""
    node = ModelScalerNode(['--ros-args', '-p', 'camera_height_m:=4.5'])
    try:
        reports = diagnostics_of(node)
        for _ in range(20):
            msg = PointStamped()
            msg.point.y, msg.point.z = -0.3, 2.0  # a seated person's head, 1 m high camera
            node._on_head(msg)
        node._diagnostics.publish()
        assert reports[-1].level == DiagnosticStatus.WARN, reports[-1].message
        assert reports[-1].message.startswith('all 20 head points rejected')
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name', ['stereo_driver', 'disparity', 'attention', 'model_scaler',
                                  'pose_generator'])
def test_diagnostics_are_reported_under_sim_time_with_no_clock(ros: None, name: str) -> None:
    """With use_sim_time and /clock stopped (a paused bag), the reports on the ROS clock had
    stopped too, just when they were needed."""
    import importlib
    import time

    from rclpy.executors import SingleThreadedExecutor

    module = importlib.import_module(f'mocap_ros.nodes.{name}')
    node = module.NODE_CLASS(['--ros-args', '-p', 'use_sim_time:=true'])
    reports = diagnostics_of(node)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        deadline = time.monotonic() + 2.5
        while not reports and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert reports, f'{name}: no /diagnostics in 2.5 s'
    finally:
        executor.remove_node(node)
        node.destroy_node()


def test_an_unexpected_error_costs_the_frame_not_the_node(ros: None) -> None:
    """A bug or unforeseen input raised out of a callback: spin() ended, and in
    mocap_container every node of the graph with it."""
    from sensor_msgs.msg import CameraInfo, Image

    from mocap_ros.nodes.attention import AttentionNode
    from mocap_ros.nodes.disparity import DisparityNode
    from mocap_ros.nodes.pose_generator import PoseGeneratorNode
    from mocap_ros.ros.frame_failures import describe_failure

    def broken(*_: object) -> None:
        raise RuntimeError('a bug')

    said: list[str] = []
    disparity = DisparityNode()
    disparity._on_pair = broken  # type: ignore[method-assign]
    disparity.get_logger().error = lambda m, **_: said.append(m)  # type: ignore[method-assign]
    for stream, msg in ((0, Image()), (1, Image()), (2, CameraInfo()), (3, CameraInfo())):
        disparity._on_message(stream, msg)  # complete: the pair is taken, and fails
    assert disparity.skipped == 1 and said[-1].startswith(
        'a stereo pair failed: RuntimeError: a bug (at test_node_diagnostics.py:'), said
    attention = AttentionNode()
    attention._observe = broken  # type: ignore[method-assign]
    attention.get_logger().error = lambda m, **_: said.append(m)  # type: ignore[method-assign]
    attention._callback(0)(Image())
    assert attention._skipped == 1 and said[-1].startswith('a frame failed: RuntimeError')
    generator = PoseGeneratorNode()
    generator._handle = broken  # type: ignore[method-assign]
    generator.get_logger().error = lambda m, **_: said.append(m)  # type: ignore[method-assign]
    generator._point_callback('head')(PointStamped())
    assert said[-1].startswith('a head point failed: RuntimeError: a bug')
    assert describe_failure(ValueError('x')) == 'ValueError: x'  # never raised: no place
    for node in (disparity, attention, generator):
        node.destroy_node()


def test_the_reporter_stamps_and_publishes_the_status_and_survives_a_failed_report(
        ros: None) -> None:
    from rclpy.node import Node

    from mocap_ros.ros.diagnostics import DiagnosticsReporter, key_values

    node = Node('reporter_probe')
    try:
        calls: list[int] = []

        def report() -> DiagnosticStatus:
            calls.append(1)
            if len(calls) == 2:
                raise KeyError('a counter the status reads')
            return DiagnosticStatus(name='probe: x', values=key_values({'n': len(calls),
                                                                        'text': 'a'}))

        reporter = DiagnosticsReporter(node, 1.0, report)
        published: list[object] = []
        reporter.publisher.publish = published.append  # type: ignore[method-assign]
        reporter.publish()
        reporter.publish()  # raises inside: logged, nothing published, no exception out
        reporter.publish()
        assert len(calls) == 3 and len(published) == 2
        first = published[0]
        assert first.header.stamp.sec > 0  # type: ignore[attr-defined]
        assert values(first.status[0]) == {'n': '1', 'text': 'a'}  # type: ignore[attr-defined]
        assert reporter.publisher.topic_name == '/diagnostics'
        reporter.period_s = 0.25
        assert reporter.period_s == pytest.approx(0.25)
    finally:
        node.destroy_node()


@pytest.mark.parametrize('node_class', [StereoDriverNode, ModelScalerNode])
def test_the_report_period_changes_at_run_time_in_every_node(ros: None, node_class: type) -> None:
    from rclpy.parameter import Parameter

    node = node_class()
    try:
        assert node._diagnostics.period_s == pytest.approx(1.0)
        result = node.set_parameters([Parameter('diagnostics_period_s', value=0.25)])[0]
        assert result.successful, result.reason
        assert node._diagnostics.period_s == pytest.approx(0.25)
    finally:
        node.destroy_node()
