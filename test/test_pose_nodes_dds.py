"""pose_generator and model_scaler over real DDS, each in its own process.

The test process publishes head and hand points of a person ``SCALE`` times the model height,
in a camera optical frame, and receives the joint states, the root pose, the latched
robot_description and the model scale. It checks the names and stamps (one JointState per head
frame, stamps carried through), that a missing hand holds its arm, that a hand resting inside
the model's torso is moved out of it (``hand_on_body`` in ``/upper_body/arm_status``), the
scale estimate, and the URDF consistency: URDF forward kinematics with the received joint
positions, placed at the received root pose, puts ``l_hand``/``r_hand`` on the published points.
"""

from __future__ import annotations

import numpy as np
import pytest
from ros_harness import NodeProcess, spin_until
from test_urdf import urdf_forward_kinematics

from mocap_ros.core.body_model import JOINT_NAMES, arm_forward_kinematics, load_body_model
from mocap_ros.core.root_estimator import RootEstimator

pytestmark = pytest.mark.dds

FRAME = 'stereo_left_optical'
CAMERA_HEIGHT_M = 1.2
SCALE = 1.1
MODEL = load_body_model()
DIMS = MODEL.scaled(SCALE).dimensions
# Head centre of a standing person SCALE * 1.70 m tall, 2.2 m in front of a level camera.
HEAD_HEIGHT = SCALE * (MODEL.dimensions.hip_height_standing + MODEL.dimensions.head_center[2])
HEAD = np.array([0.15, CAMERA_HEIGHT_M - HEAD_HEIGHT, 2.2])
START_NS = 1_700_000_000_000_000_000
PERIOD_NS = 33_333_333


def _hand_targets(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame hands of a comfortable random pose (forearms forward, away from the body)."""
    root = RootEstimator().update(HEAD, DIMS)
    points = []
    for side in ('left', 'right'):
        angles = np.array([rng.uniform(-0.9, -0.2), rng.uniform(0.1, 0.5),
                           rng.uniform(-0.3, 0.3), rng.uniform(0.6, 1.4)])
        points.append(root.to_camera(arm_forward_kinematics(DIMS, side, angles).hand))
    return points[0], points[1]


def _left_hand_on_the_belly() -> np.ndarray:
    """Camera-frame point 1 cm inside the front of the model's torso box, left of centre."""
    root = RootEstimator().update(HEAD, DIMS)
    bounds = DIMS.torso_box.bounds
    belly = np.array([bounds[1] - 0.01, 0.03, 0.5 * (bounds[4] + bounds[5])])
    return root.to_camera(belly)


@pytest.fixture(scope='module')
def ros():  # type: ignore[no-untyped-def]
    import rclpy

    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()


def test_pose_generator_and_model_scaler(ros) -> None:  # type: ignore[no-untyped-def]
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import PointStamped, PoseStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, String
    from visualization_msgs.msg import Marker, MarkerArray

    from mocap_ros.ros import qos
    from mocap_ros.ros.stamps import ns_to_stamp, stamp_to_ns

    # The scale taken at once: every frame's hands are checked against the last URDF below.
    generator = NodeProcess('mocap_ros.nodes.pose_generator',
                            ['-p', 'pairing_timeout_s:=0.05', '-p', 'markers_rate_hz:=5.0',
                             '-p', 'max_scale_rate_per_s:=100.0'])
    scaler = NodeProcess('mocap_ros.nodes.model_scaler',
                         ['-p', f'camera_height_m:={CAMERA_HEIGHT_M}', '-p', 'min_samples:=5',
                          '-p', 'window:=20', '-p', 'posture:=standing'])
    with generator, scaler:
        node = ros.create_node('pose_nodes_probe')
        try:
            pubs = {
                name: node.create_publisher(PointStamped, f'/mocap/{name}', qos.RESULT_QOS)
                for name in ('head', 'left_hand', 'right_hand')
            }
            joints: list[JointState] = []
            roots: list[PoseStamped] = []
            urdfs: list[str] = []
            scales: list[float] = []
            markers: list[MarkerArray] = []
            diagnostics: list[DiagnosticArray] = []
            arm_status: list[DiagnosticArray] = []
            node.create_subscription(MarkerArray, '/upper_body/markers', markers.append,
                                     qos.RESULT_QOS)
            node.create_subscription(DiagnosticArray, '/upper_body/arm_status',
                                     arm_status.append, qos.RESULT_QOS)
            node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append,
                                     qos.RESULT_QOS)
            node.create_subscription(JointState, '/upper_body/joint_states', joints.append,
                                     qos.RESULT_QOS)
            node.create_subscription(PoseStamped, '/upper_body/root_pose', roots.append,
                                     qos.RESULT_QOS)
            node.create_subscription(String, '/upper_body/robot_description',
                                     lambda m: urdfs.append(m.data), qos.LATCHED_QOS)
            node.create_subscription(Float64, '/mocap/model_scale',
                                     lambda m: scales.append(m.data), qos.LATCHED_QOS)

            ready = spin_until(
                node,
                lambda: pubs['head'].get_subscription_count() >= 2
                and pubs['left_hand'].get_subscription_count() >= 1
                and pubs['right_hand'].get_subscription_count() >= 1
                and bool(urdfs),
                timeout=30.0,
            )
            assert ready, f'nodes not up:\n{generator.output}\n{scaler.output}'
            assert generator.alive() and scaler.alive()

            def publish(name: str, stamp_ns: int, point: np.ndarray) -> None:
                msg = PointStamped()
                msg.header.stamp = ns_to_stamp(stamp_ns)
                msg.header.frame_id = FRAME
                msg.point.x, msg.point.y, msg.point.z = (float(v) for v in point)
                pubs[name].publish(msg)

            # Phase 1: head only, until the model scale reaches the pose generator.
            sent_heads: list[int] = []
            stamp = START_NS
            for _ in range(10):
                publish('head', stamp, HEAD)
                sent_heads.append(stamp)
                stamp += PERIOD_NS
                spin_until(node, lambda: False, 0.03)
            assert spin_until(node, lambda: bool(scales) and len(urdfs) >= 2, 15.0), (
                f'no scale / second URDF: scales={scales} urdfs={len(urdfs)}'
            )
            assert scales[-1] == pytest.approx(SCALE, abs=1e-6)

            # Phase 2: hands; every 4th frame lacks the right hand.
            rng = np.random.default_rng(7)
            inputs: dict[int, tuple[np.ndarray, np.ndarray | None]] = {}
            for k in range(24):
                left, right = _hand_targets(rng)
                # Hands before the head, as attention publishes them: a frame is then complete
                # when its head arrives. Head first, a stall longer than pairing_timeout_s
                # between the head and its hands emits the frame without them, as it should
                # (the likely cause of one CI failure, with head first, not reproduced).
                publish('left_hand', stamp, left)
                missing = k % 4 == 3
                if not missing:
                    publish('right_hand', stamp, right)
                publish('head', stamp, HEAD)
                inputs[stamp] = (left, None if missing else right)
                sent_heads.append(stamp)
                stamp += PERIOD_NS
                spin_until(node, lambda: False, 0.03)
            # Phase 3: the left hand rests on the belly, inside the model's torso, for longer
            # than reacquire_after_s: the arm is posed with the hand moved out of the body.
            on_belly: list[int] = []
            resting_right = next(r for _, r in reversed(inputs.values()) if r is not None)
            for _ in range(15):
                publish('left_hand', stamp, _left_hand_on_the_belly())
                publish('right_hand', stamp, resting_right)
                publish('head', stamp, HEAD)
                sent_heads.append(stamp)
                on_belly.append(stamp)
                stamp += PERIOD_NS
                spin_until(node, lambda: False, 0.03)
            if not spin_until(node, lambda: len(joints) >= len(sent_heads), 15.0):
                generator.stop()
                pytest.fail(f'{len(joints)} joint states for {len(sent_heads)} head frames; '
                            f'pose_generator log:\n{generator.output}')
            spin_until(node, lambda: False, 0.3)  # nothing extra may arrive
            # No head any more (nobody in view): the diagnostics say so once the frames are
            # overdue (1.5 s, or two of their intervals), at the next report after that.
            quiet_from = len(diagnostics)
            assert spin_until(node, lambda: any(
                s.message.startswith('no frame posed for') for a in diagnostics[quiet_from:]
                for s in a.status if s.name == 'pose_generator: pose'), 6.0), generator.output
        finally:
            node.destroy_node()

    # One JointState per head frame, stamps carried through, in order.
    received = [stamp_to_ns(m.header.stamp) for m in joints]
    assert received == sent_heads
    assert [stamp_to_ns(m.header.stamp) for m in roots] == sent_heads
    for msg in joints:
        assert list(msg.name) == list(JOINT_NAMES)
        assert msg.header.frame_id == ''
        assert len(msg.position) == 8 and np.all(np.isfinite(msg.position))
    assert all(m.header.frame_id == FRAME for m in roots)
    # Per frame, with its stamp: was each arm measured, or held, and since when.
    assert [stamp_to_ns(a.header.stamp) for a in arm_status] == sent_heads
    arms = {stamp_to_ns(a.header.stamp): {s.name.split(': ')[1]: s for s in a.status}
            for a in arm_status}

    def value(status: DiagnosticStatus, key: str) -> str:
        return next(kv.value for kv in status.values if kv.key == key)

    for k, stamp_ns in enumerate(sent_heads):
        left_arm, right_arm = arms[stamp_ns]['left arm'], arms[stamp_ns]['right arm']
        if k < 10:  # head only: the rest pose, never measured
            for arm in (left_arm, right_arm):
                assert arm.level == DiagnosticStatus.WARN and value(arm, 'measured') == 'false'
                assert value(arm, 'held_for_s') == 'never measured', arm
            continue
        assert value(left_arm, 'model_scale_source') == 'model_scaler'
        assert value(right_arm, 'hand_on_body') == 'false', right_arm
        if stamp_ns in on_belly:
            continue
        assert left_arm.level == DiagnosticStatus.OK and value(left_arm, 'measured') == 'true'
        assert value(left_arm, 'hand_on_body') == 'false', left_arm
        if inputs[stamp_ns][1] is None:
            assert right_arm.level == DiagnosticStatus.WARN
            assert value(right_arm, 'status') == 'no_target'
            held = float(value(right_arm, 'held_for_s'))
            assert held == pytest.approx(PERIOD_NS / 1e9, abs=1e-6)
            assert right_arm.message.startswith('hand not found: last pose held for')
        else:
            assert value(right_arm, 'measured') == 'true'
    # Inside the body no pose reaches the hand; once the arm may take any elbow position again
    # it is posed with the hand moved out, and says so.
    belly_arms = [arms[stamp_ns]['left arm'] for stamp_ns in on_belly]
    assert all(value(arm, 'hand_on_body') == 'true' for arm in belly_arms[-5:]), belly_arms
    assert all(arm.level == DiagnosticStatus.OK for arm in belly_arms[-5:]), belly_arms
    assert markers, 'no /upper_body/markers'
    for marker in markers[-1].markers:
        assert marker.type == Marker.TRIANGLE_LIST and marker.header.frame_id == FRAME
        assert len(marker.points) > 0 and len(marker.points) % 3 == 0
    statuses = [s for a in diagnostics for s in a.status if s.name.startswith('pose_generator')]
    assert statuses, 'no pose_generator diagnostics'
    keys = {kv.key for kv in statuses[-1].values}
    assert {'left_status', 'right_status', 'processing_ms_median'} & keys

    urdf = urdfs[-1]
    by_stamp = {stamp_to_ns(m.header.stamp): (j, m) for j, m in zip(joints, roots, strict=True)}
    previous_right = None
    checked = 0
    for stamp_ns, (left, right) in inputs.items():
        joint_msg, root_msg = by_stamp[stamp_ns]
        p, o = root_msg.pose.position, root_msg.pose.orientation
        x, y, z, w = o.x, o.y, o.z, o.w
        rotation = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ])
        poses = urdf_forward_kinematics(
            urdf, dict(zip(joint_msg.name, joint_msg.position, strict=True)), rotation,
            np.array([p.x, p.y, p.z]),
        )
        np.testing.assert_allclose(poses['l_hand'][1], left, atol=1e-6, err_msg=(
            f'frame {stamp_ns}, scales {scales}, {len(urdfs)} URDFs; pose_generator log:\n'
            f'{generator.output[-3000:]}'))
        right_positions = list(joint_msg.position[4:])
        if right is None:
            assert right_positions == previous_right, 'missing right hand: the arm must hold'
        else:
            np.testing.assert_allclose(poses['r_hand'][1], right, atol=1e-6)
            checked += 1
        previous_right = right_positions
    assert checked == 18
    assert generator.output.count('Traceback') == 0 and scaler.output.count('Traceback') == 0


def test_pose_generator_survives_bad_points(ros) -> None:  # type: ignore[no-untyped-def]
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import JointState

    from mocap_ros.ros import qos
    from mocap_ros.ros.stamps import ns_to_stamp, stamp_to_ns

    generator = NodeProcess('mocap_ros.nodes.pose_generator', ['-p', 'pairing_timeout_s:=0.02'])
    with generator:
        node = ros.create_node('pose_nodes_bad_probe')
        try:
            pubs = {
                name: node.create_publisher(PointStamped, f'/mocap/{name}', qos.RESULT_QOS)
                for name in ('head', 'left_hand', 'right_hand')
            }
            joints: list[JointState] = []
            node.create_subscription(JointState, '/upper_body/joint_states', joints.append,
                                     qos.RESULT_QOS)
            assert spin_until(
                node, lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()), 30.0
            ), 'pose_generator not up'

            def publish(name: str, stamp_ns: int, point: list[float], frame: str = FRAME) -> None:
                msg = PointStamped()
                msg.header.stamp = ns_to_stamp(stamp_ns)
                msg.header.frame_id = frame
                msg.point.x, msg.point.y, msg.point.z = (float(v) for v in point)
                pubs[name].publish(msg)
                spin_until(node, lambda: False, 0.03)

            good = list(HEAD)
            hand = list(HEAD + np.array([0.25, 0.45, -0.35]))
            nan, inf = float('nan'), float('inf')
            stamp = START_NS
            expected: list[int] = []
            for head, left in (
                (good, hand),                 # fine
                ([nan, 0.0, 1.0], hand),      # bad head: frame skipped
                (good, [inf, 0.0, 1.0]),      # bad hand: arm held
                ([0.0, 0.0, -1.0], hand),     # behind the camera: skipped
                (good, [0.0, 0.0, 1e6]),      # absurd distance: arm held
                ([0.0, 0.0, 0.0], None),      # zero: skipped
                (good, hand),                 # fine again
            ):
                publish('head', stamp, head)
                if left is not None:
                    publish('left_hand', stamp, left)
                if np.all(np.isfinite(head)) and head[2] > 0.0:
                    expected.append(stamp)
                stamp += PERIOD_NS
            publish('head', stamp, good)
            publish('left_hand', stamp, hand, frame='another_frame')  # frame mismatch: held
            expected.append(stamp)
            publish('head', stamp, good)  # repeated stamp: dropped
            publish('head', stamp - PERIOD_NS, good)  # older stamp: dropped
            stamp += PERIOD_NS
            publish('head', stamp, good)
            expected.append(stamp)
            ok = spin_until(node, lambda: len(joints) >= len(expected), 10.0)
            spin_until(node, lambda: False, 0.3)
            assert generator.alive(), 'pose_generator died'
        finally:
            node.destroy_node()
    assert ok, f'{len(joints)} of {len(expected)} joint states\n{generator.output}'
    assert [stamp_to_ns(m.header.stamp) for m in joints] == expected
    for msg in joints:
        assert np.all(np.isfinite(msg.position))
    held = np.array([m.position[:4] for m in joints])
    # Frames 1 (bad hand) and 2 (absurd hand) and the frame-id mismatch hold the left arm.
    np.testing.assert_array_equal(held[1], held[0])
    np.testing.assert_array_equal(held[2], held[1])
    np.testing.assert_array_equal(held[4], held[3])
    assert 'Traceback' not in generator.output
    # Warnings are throttled per call site, so only the first of each kind is certain.
    assert 'not three finite numbers' in generator.output
