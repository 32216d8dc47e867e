"""Run-time parameter changes over the parameter services, each node in its own process.

A bad value (out of range, wrongly typed, not one of a string's choices, refused by the
processor, or read-only) is refused with a reason naming the parameter and what it accepts, and
``get_parameters`` still returns the last good value; a good value is accepted, and where it is
cheap to see, takes effect (markers stop, the model scale follows the camera height, the
disparity range follows ``min_depth_m``).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pytest
from ros_harness import NodeProcess, spin_until

pytestmark = pytest.mark.dds

FRAME = 'stereo_left_optical'
START_NS = 1_700_000_000_000_000_000
PERIOD_NS = 33_333_333

#: node -> (name, bad value, fragments the refusal reason must contain)
BAD_VALUES: dict[str, list[tuple[str, Any, list[str]]]] = {
    'pose_generator': [
        ('markers_rate_hz', 100.0, ['markers_rate_hz', 'Min: 0.0', 'Max: 60.0']),
        ('markers_rate_hz', float('nan'), ['markers_rate_hz', 'Min: 0.0', 'Max: 60.0']),
        ('markers_rate_hz', 'fast', ["'markers_rate_hz'", 'a double in [0.0, 60.0]']),
        ('alternatives', 1000, ['alternatives', 'Min: 2', 'Max: 200']),
        ('alternatives', 7, ['alternatives', 'not a valid step', 'step: 2']),
        ('alternatives', 2.5, ["'alternatives'", 'an integer in [2, 200]']),
        ('prefer_lower_elbow', 'yes', ["'prefer_lower_elbow'", 'a bool']),
        ('pairing_timeout_s', 0.2, ['pairing_timeout_s', 'read-only']),
    ],
    'model_scaler': [
        ('camera_height_m', 9.0, ['camera_height_m', 'Min: 0.1', 'Max: 5.0']),
        ('camera_height_m', 'high', ["'camera_height_m'", 'a double in [0.1, 5.0]']),
        ('window', 2.5, ["'window'", 'an integer in [1, 10000]']),
        ('posture', 'lying', ["'posture'", 'standing, seated']),
        ('posture', 3, ["'posture'", 'a string (one of: standing, seated)']),
        ('max_height_m', 1.0, ['min_height_m', 'max_height_m', 'bad height range']),
    ],
    'attention': [
        ('min_confidence', 1.5, ['min_confidence', 'Min: 0.0', 'Max: 1.0']),
        ('face_min_neighbors', 'many', ["'face_min_neighbors'", 'an integer in [1, 20]']),
        ('depth_method', 'median', ["'depth_method'", 'most_confident, robust']),
        ('opencv_threads', 2, ['opencv_threads', 'read-only']),
    ],
    'disparity': [
        ('block_size', 300, ['block_size', 'Min: 1', 'Max: 255']),
        ('block_size', 8, ['block_size', 'must be odd']),
        ('algorithm', 3, ["'algorithm'", 'a string (one of: bm, sgbm)']),
        ('lr_check', 'both', ["'lr_check'", 'none, internal, mirrored']),
        ('min_depth_m', -1.0, ['min_depth_m', 'Min: 0.0', 'Max: 100.0']),
        ('max_depth_m', 0.5, ['max_depth_m', 'must be beyond min_depth_m']),
        ('queue_size', 20, ['queue_size', 'read-only']),
    ],
    'stereo_driver': [  # a source is opened at start: read-only but the diagnostics period
        ('fps', 5000.0, ['fps', 'read-only']),
        ('fps', 'fast', ["'fps'", 'a double in [0.1, 1000.0]']),
        ('source', 'webcam', ['source', 'read-only']),
    ],
}


@pytest.fixture(scope='module')
def ros():  # type: ignore[no-untyped-def]
    import rclpy

    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()


class Remote:
    """Get and set one remote node's parameters through its parameter services."""

    def __init__(self, ros, node_name: str) -> None:  # type: ignore[no-untyped-def]
        from rclpy.parameter_client import AsyncParameterClient

        self.ros = ros
        self.node = ros.create_node(f'param_probe_{node_name}_{time.monotonic_ns()}')
        self.client = AsyncParameterClient(self.node, node_name)

    def ready(self, timeout: float = 30.0) -> bool:
        """Whether a request gets answered: services discovered *and* the answer's way back.

        A service is seen once its request reader matches, but Fast DDS drops an answer whose
        reader has not matched yet ("client will not receive response", after 100 ms); on a
        loaded machine the first request can come that early, so one is repeated until
        answered.
        """
        deadline = time.monotonic() + timeout
        if not self.client.wait_for_services(timeout_sec=timeout):
            return False
        while time.monotonic() < deadline:
            future = self.client.list_parameters([], 1)
            self.ros.spin_until_future_complete(self.node, future, timeout_sec=2.0)
            if future.done():
                return True
        return False

    def _wait(self, future):  # type: ignore[no-untyped-def]
        self.ros.spin_until_future_complete(self.node, future, timeout_sec=10.0)
        assert future.done(), 'parameter service did not answer'
        return future.result()

    def set(self, name: str, value: Any):  # type: ignore[no-untyped-def]
        from rclpy.parameter import Parameter

        return self._wait(self.client.set_parameters([Parameter(name, value=value)])).results[0]

    def get(self, name: str) -> Any:
        from rclpy.parameter import parameter_value_to_python

        values = self._wait(self.client.get_parameters([name])).values
        return parameter_value_to_python(values[0])

    def close(self) -> None:
        self.node.destroy_node()


def check_bad_values(remote: Remote, node_name: str) -> None:
    for name, value, fragments in BAD_VALUES[node_name]:
        before = remote.get(name)
        result = remote.set(name, value)
        assert not result.successful, f'{node_name}: {name}={value!r} was accepted'
        for fragment in fragments:
            assert fragment in result.reason, (name, value, result.reason)
        assert remote.get(name) == before, f'{name} changed by a refused value'


def test_pose_generator_parameters(ros) -> None:  # type: ignore[no-untyped-def]
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import JointState
    from visualization_msgs.msg import MarkerArray

    from mocap_ros.ros import qos
    from mocap_ros.ros.stamps import ns_to_stamp, stamp_to_ns

    remote = Remote(ros, 'pose_generator')
    joints: list[int] = []
    markers: list[int] = []
    try:
        with NodeProcess('mocap_ros.nodes.pose_generator',
                         ['-p', 'pairing_timeout_s:=0.02']) as node:
            assert remote.ready(), node.output
            check_bad_values(remote, 'pose_generator')
            pub = remote.node.create_publisher(PointStamped, '/mocap/head', qos.RESULT_QOS)
            remote.node.create_subscription(
                JointState, '/upper_body/joint_states',
                lambda m: joints.append(stamp_to_ns(m.header.stamp)), qos.RESULT_QOS)
            remote.node.create_subscription(
                MarkerArray, '/upper_body/markers',
                lambda m: markers.append(stamp_to_ns(m.markers[0].header.stamp)), qos.RESULT_QOS)
            assert spin_until(remote.node, lambda: pub.get_subscription_count() > 0, 20.0)

            def send(stamp_ns: int) -> None:
                msg = PointStamped()
                msg.header.stamp = ns_to_stamp(stamp_ns)
                msg.header.frame_id = FRAME
                msg.point.x, msg.point.y, msg.point.z = 0.1, 0.1, 2.0
                pub.publish(msg)
                spin_until(remote.node, lambda: stamp_ns in joints, 3.0)

            send(START_NS)
            assert spin_until(remote.node, lambda: START_NS in markers, 3.0), node.output
            # A good value takes effect: markers off, joint states still published.
            for name, value in (('markers_rate_hz', 0.0), ('alternatives', 40),
                                ('prefer_lower_elbow', False), ('root_smoothing', 0.2)):
                result = remote.set(name, value)
                assert result.successful, result.reason
                assert remote.get(name) == value
            assert remote.set('max_point_distance_m', 5).successful  # an integer for a double
            assert remote.get('max_point_distance_m') == 5.0
            later = [START_NS + k * 10 * PERIOD_NS for k in range(1, 6)]
            for stamp in later:
                send(stamp)
            spin_until(remote.node, lambda: False, 0.3)
            assert set(later) <= set(joints), node.output
            assert not set(later) & set(markers)
            assert node.alive()
        assert 'Traceback' not in node.output
        assert 'parameters changed: markers_rate_hz=0.0' in node.output
    finally:
        remote.close()


def test_model_scaler_parameters(ros) -> None:  # type: ignore[no-untyped-def]
    from geometry_msgs.msg import PointStamped
    from std_msgs.msg import Float64

    from mocap_ros.ros import qos
    from mocap_ros.ros.stamps import ns_to_stamp

    remote = Remote(ros, 'model_scaler')
    scales: list[float] = []
    try:
        with NodeProcess('mocap_ros.nodes.model_scaler', ['-p', 'min_samples:=3']) as node:
            assert remote.ready(), node.output
            check_bad_values(remote, 'model_scaler')
            pub = remote.node.create_publisher(PointStamped, '/mocap/head', qos.RESULT_QOS)
            remote.node.create_subscription(Float64, '/mocap/model_scale',
                                            lambda m: scales.append(m.data), qos.LATCHED_QOS)
            assert spin_until(remote.node, lambda: pub.get_subscription_count() > 0, 20.0)

            def feed(count: int) -> None:
                for k in range(count):
                    msg = PointStamped()
                    msg.header.stamp = ns_to_stamp(START_NS + k * PERIOD_NS)
                    msg.header.frame_id = FRAME
                    msg.point.x, msg.point.y, msg.point.z = 0.0, 0.05, 2.0
                    pub.publish(msg)
                    spin_until(remote.node, lambda: False, 0.02)

            feed(5)
            assert spin_until(remote.node, lambda: len(scales) >= 1, 5.0), node.output
            first = scales[-1]
            result = remote.set('diagnostics_period_s', 0.25)
            assert result.successful, result.reason
            result = remote.set('camera_height_m', 1.2)
            assert result.successful, result.reason
            assert remote.set('posture', 'standing').successful
            assert remote.set('posture', 'seated').successful
            assert remote.get('camera_height_m') == 1.2
            count = len(scales)
            feed(5)
            assert spin_until(remote.node, lambda: len(scales) > count, 5.0), node.output
            # The camera is higher, so is the head above the seat: a taller person.
            assert scales[-1] > first * 1.05, (first, scales)
            assert node.alive()
        assert 'Traceback' not in node.output
    finally:
        remote.close()


def test_attention_parameters(ros) -> None:  # type: ignore[no-untyped-def]
    remote = Remote(ros, 'attention')
    try:
        with NodeProcess('mocap_ros.nodes.attention') as node:
            assert remote.ready(), node.output
            check_bad_values(remote, 'attention')
            for name, value in (('min_confidence', 0.4), ('depth_method', 'most_confident'),
                                ('attention_image_max_rate_hz', 2.0),
                                ('diagnostics_period_s', 0.5)):
                result = remote.set(name, value)
                assert result.successful, result.reason
                assert remote.get(name) == value
            # Each in its range, but the low end above the high one: refused, values kept.
            for name, value, reason in (
                    ('face_min_width_frac', 0.8, 'larger than face_max_width_frac 0.5'),
                    ('face_min_width_m', 0.5, 'larger than face_max_width_m 0.3')):
                before = remote.get(name)
                result = remote.set(name, value)
                assert not result.successful and reason in result.reason, result.reason
                assert remote.get(name) == before
            assert node.alive()
        assert 'Traceback' not in node.output
    finally:
        remote.close()


def test_disparity_parameters(ros) -> None:  # type: ignore[no-untyped-def]
    from sensor_msgs.msg import CameraInfo, Image
    from stereo_msgs.msg import DisparityImage
    from test_disparity import textured_pair
    from test_stereo_sources import TOPICS

    from mocap_ros.core.camera_info import ideal_stereo
    from mocap_ros.ros import qos
    from mocap_ros.ros.camera_info_msg import calibration_to_msg
    from mocap_ros.ros.image_conversion import array_to_image
    from mocap_ros.ros.stamps import ns_to_stamp, stamp_to_ns

    remote = Remote(ros, 'disparity')
    outputs: dict[int, float] = {}
    rig = ideal_stereo(320, 240, 300.0, 0.12)
    left, right, _ = textured_pair()
    try:
        with NodeProcess('mocap_ros.nodes.disparity') as node:
            assert remote.ready(), node.output
            check_bad_values(remote, 'disparity')
            probe = remote.node
            pubs = [probe.create_publisher(kind, topic, qos.IMAGE_PUB_QOS) for kind, topic in (
                (Image, TOPICS[0]), (Image, TOPICS[1]), (CameraInfo, TOPICS[2]),
                (CameraInfo, TOPICS[3]))]
            probe.create_subscription(
                DisparityImage, '/stereo/disparity',
                lambda m: outputs.__setitem__(stamp_to_ns(m.header.stamp), m.max_disparity),
                qos.IMAGE_QOS)
            assert spin_until(probe, lambda: all(p.get_subscription_count() for p in pubs), 20.0)
            spin_until(probe, lambda: False, 0.5)

            def pair(stamp_ns: int) -> float | None:
                stamp = ns_to_stamp(stamp_ns)
                for _ in range(4):  # best effort: resend until the output comes
                    for pub, msg in zip(pubs, (
                            array_to_image(left, 'mono8', stamp, FRAME),
                            array_to_image(right, 'mono8', stamp, FRAME),
                            calibration_to_msg(rig.left, stamp, FRAME),
                            calibration_to_msg(rig.right, stamp, FRAME)), strict=True):
                        pub.publish(msg)
                        spin_until(probe, lambda: False, 0.02)
                    if spin_until(probe, lambda: stamp_ns in outputs, 1.5):
                        return outputs[stamp_ns]
                return None

            before = pair(START_NS)
            assert before is not None, node.output
            result = remote.set('min_depth_m', 0.5)
            assert result.successful, result.reason
            assert remote.set('lr_check', 'mirrored').successful
            after = pair(START_NS + PERIOD_NS)
            assert after is not None, node.output
            # Half the nearest depth: twice the disparity range (f T / z = 36 -> 72 px).
            assert after > before + 16.0, (before, after)
            # In their ranges but too wide for the 320x240 camera in use: refused with the
            # reason (before: accepted, then every pair skipped as "bad camera_info").
            result = remote.set('block_size', 255)
            assert not result.successful and '255 px matching window' in result.reason, \
                result.reason
            result = remote.set('min_disparity', 256)
            assert not result.successful and 'no column to match' in result.reason, \
                result.reason
            assert pair(START_NS + 2 * PERIOD_NS) is not None, node.output
            assert node.alive()
        assert 'Traceback' not in node.output
    finally:
        remote.close()


def test_stereo_driver_parameters(ros) -> None:  # type: ignore[no-untyped-def]
    remote = Remote(ros, 'stereo_driver')
    try:
        with NodeProcess('mocap_ros.nodes.stereo_driver', ['-p', 'fps:=5.0']) as node:
            assert remote.ready(), node.output
            check_bad_values(remote, 'stereo_driver')
            result = remote.set('diagnostics_period_s', 0.25)
            assert result.successful, result.reason
            assert remote.get('diagnostics_period_s') == 0.25
            assert node.alive()
        assert 'Traceback' not in node.output
    finally:
        remote.close()


def test_read_only_parameters_say_so() -> None:
    from mocap_ros.nodes import attention, disparity, model_scaler, pose_generator, stereo_driver
    from mocap_ros.ros.params import ParamSpec

    for module in (attention, disparity, model_scaler, pose_generator, stereo_driver):
        specs: tuple[ParamSpec, ...] = module.PARAMS
        for spec in specs:
            text = spec.descriptor(np.float64(0.0).item()).description
            assert ('read-only' in text) == spec.read_only, (module.NODE_NAME, spec.name)


def test_an_integer_step_is_checked_and_described() -> None:
    from mocap_ros.ros.params import ParamSpec, accepted_values, check_value

    spec = ParamSpec('alternatives', 'even', 2, 200, step=2)
    check_value(spec, 2)
    check_value(spec, 40)
    with pytest.raises(ValueError, match="'alternatives': 7 is not 2 plus a multiple of 2"):
        check_value(spec, 7)
    assert accepted_values(spec, 20) == 'an integer in [2, 200] in steps of 2'
    assert spec.descriptor(20).integer_range[0].step == 2


@pytest.mark.parametrize('name', ['stereo_driver', 'disparity', 'attention', 'model_scaler',
                                  'pose_generator'])
def test_the_package_config_applies_to_a_node_in_a_namespace(name: str) -> None:
    """rcl reads a section keyed `model_scaler:` as `/model_scaler` alone: under
    `-r __ns:=/cam2` every node had ignored its config file (`/**/model_scaler:` now)."""
    import rclpy
    from rclpy.node import Node

    from mocap_ros.config_paths import config_path
    from mocap_ros.ros.params import load_defaults

    context = rclpy.Context()
    rclpy.init(context=context, args=['--ros-args', '-r', '__ns:=/cam2', '--params-file',
                                      str(config_path(f'{name}.yaml'))])
    try:
        node = Node(name, context=context, automatically_declare_parameters_from_overrides=True)
        try:
            given = {key: param.value for key, param in node.get_parameters_by_prefix('').items()}
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    expected = {key: value for key, value in load_defaults(name).items()
                if not isinstance(value, dict)}  # qos_overrides: nested
    assert {key: given.get(key) for key in expected} == expected


def test_a_parameter_the_node_does_not_have_is_named(ros) -> None:  # type: ignore[no-untyped-def]
    """ROS ignores an override the node does not declare: a misspelt or renamed name kept its
    default without a word (the pose generator's diagnostics_rate_hz is diagnostics_period_s).
    Another node's parameter is not named: a `/**:` section gives it to every node."""
    from mocap_ros.nodes.pose_generator import PoseGeneratorNode
    from mocap_ros.ros.params import ignored_overrides, renamed_overrides

    node = PoseGeneratorNode([
        '--ros-args', '-r', f'__node:=ignored_probe_{time.monotonic_ns()}',
        '-p', 'diagnostics_rate_hz:=1.0', '-p', 'diagnostics_period_s:=2.0',
        '-p', 'use_sim_time:=false', '-p', 'qos_overrides./upper_body/x.publisher.depth:=3',
        '-p', 'alternative:=20', '-p', 'camera_height_m:=1.5'])  # the model scaler's
    try:
        assert ignored_overrides(node) == ['alternative']
        assert renamed_overrides(node) == [('diagnostics_rate_hz', 'diagnostics_period_s')]
        assert node._diagnostics.period_s == pytest.approx(2.0)
    finally:
        node.destroy_node()


def test_a_renamed_parameter_is_named_with_its_new_name(ros) -> None:  # type: ignore[no-untyped-def]
    """Attention's min_depth_m is band_min_depth_m, but the disparity node still has a
    min_depth_m of its own: as a name of the package, the old one passed unnoticed."""
    from mocap_ros.nodes.attention import AttentionNode
    from mocap_ros.ros.params import ignored_overrides, renamed_overrides

    node = AttentionNode([
        '--ros-args', '-r', f'__node:=renamed_probe_{time.monotonic_ns()}',
        '-p', 'min_depth_m:=0.5', '-p', 'sync_queue_size:=5', '-p', 'reach_m:=0.8',
        '-p', 'min_dept_m:=0.5'])
    try:
        assert renamed_overrides(node) == [('min_depth_m', 'band_min_depth_m'),
                                           ('sync_queue_size', 'queue_size')]
        assert ignored_overrides(node) == ['min_dept_m']  # the renamed are not said twice
    finally:
        node.destroy_node()


@pytest.mark.dds
def test_a_node_started_with_a_parameter_it_does_not_have_says_so(ros) -> None:  # type: ignore[no-untyped-def]
    remote = Remote(ros, 'model_scaler')
    try:
        with NodeProcess('mocap_ros.nodes.model_scaler',
                         ['-p', 'change_treshold:=0.1', '-p', 'change_threshold:=0.1']) as node:
            assert remote.ready(), node.output
    finally:
        remote.node.destroy_node()
    assert 'ignoring parameters no mocap_ros node has: change_treshold' in node.output, \
        node.output
    assert 'ignoring renamed parameters: change_threshold (now scale_change_threshold)' in \
        node.output, node.output


def test_an_unknown_synthetic_gesture_is_refused_with_the_gestures_there_are(ros) -> None:  # type: ignore[no-untyped-def]
    from mocap_ros.core.synth.gestures import gesture_names
    from mocap_ros.nodes.stereo_driver import StereoDriverNode

    with pytest.raises(ValueError, match='synthetic_gesture') as refused:
        StereoDriverNode(['--ros-args', '-r', f'__node:=gesture_probe_{time.monotonic_ns()}',
                          '-p', 'synthetic_gesture:=moonwalk'])
    assert all(name in str(refused.value) for name in gesture_names()), refused.value


def test_an_integer_for_a_double_is_taken_at_start_as_at_run_time(ros) -> None:  # type: ignore[no-untyped-def]
    """``-p reach_m:=1`` (or ``reach_m: 1`` in a params file) had stopped the node with rclpy's
    type error, where ``ros2 param set`` converts it; a double for an integer is still refused."""
    from rclpy.exceptions import InvalidParameterTypeException

    from mocap_ros.nodes.attention import AttentionNode

    probe = f'__node:=integer_probe_{time.monotonic_ns()}'
    node = AttentionNode(['--ros-args', '-r', probe, '-p', 'reach_m:=1'])
    try:
        reach = node.get_parameter('reach_m')
        assert reach.type_ == reach.Type.DOUBLE and reach.value == 1.0
        assert node.set_parameters_atomically([type(reach)('reach_m', value=2)]).successful
        assert node.get_parameter('reach_m').value == 2.0
    finally:
        node.destroy_node()
    with pytest.raises(InvalidParameterTypeException, match='face_redetect_every'):
        AttentionNode(['--ros-args', '-r', probe, '-p', 'face_redetect_every:=2.0'])
