"""attention node over real DDS: the node in its own process, inputs and outputs in this one.

The test publishes generated frames (rectified left image, disparity, confidence, camera_info
with one capture stamp each) and checks that ``/mocap/head``, ``/mocap/left_hand`` and
``/mocap/right_hand`` come back with the same stamp and frame, at the true 3D positions; that a
missing hand is not published; that inputs which do not share a stamp are not paired; that bad
input is skipped with a warning while the node keeps running; and that the attention image and
the diagnostics are published. One test, in this process, checks that the face search starts as
soon as the image comes, before the frame's disparity.
"""

from __future__ import annotations

import numpy as np
import pytest
from attention_scene import RIGHT_HAND, Scene, make_scene
from ros_harness import NodeProcess, spin_until

from mocap_ros.core.triangulation import Point3

pytestmark = pytest.mark.dds

FRAME = 'stereo_left_optical'
START_NS = 1_700_000_000_000_000_000
PERIOD_NS = 33_333_333
OUTPUTS = ('head', 'left_hand', 'right_hand')


@pytest.fixture(scope='module')
def ros():  # type: ignore[no-untyped-def]
    import rclpy

    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()


def messages(scene: Scene, stamp_ns: int, confidence_stamp_ns: int | None = None,
             mono8_confidence: bool = False):  # type: ignore[no-untyped-def]
    from sensor_msgs.msg import CameraInfo
    from stereo_msgs.msg import DisparityImage

    from mocap_ros.ros.image_conversion import array_to_image
    from mocap_ros.ros.stamps import ns_to_stamp

    stamp = ns_to_stamp(stamp_ns)
    image = array_to_image(scene.left, 'bgr8', stamp, FRAME)
    disparity = DisparityImage()
    disparity.header = image.header
    disparity.image = array_to_image(scene.disparity, '32FC1', stamp, FRAME)
    disparity.f = float(scene.camera.fx)
    disparity.t = float(scene.camera.baseline_m)
    disparity.min_disparity = 0.0
    disparity.max_disparity = 64.0
    disparity.delta_d = 1.0 / 16.0
    if mono8_confidence:
        confidence_array = np.round(scene.confidence * 255).astype(np.uint8)
        encoding = 'mono8'
    else:
        confidence_array, encoding = scene.confidence, '32FC1'
    confidence = array_to_image(
        confidence_array, encoding,
        ns_to_stamp(confidence_stamp_ns if confidence_stamp_ns is not None else stamp_ns), FRAME,
    )
    info = CameraInfo()
    info.header = image.header
    info.height, info.width = scene.left.shape[:2]
    c = scene.camera
    info.k = [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0]
    info.p = [c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return image, disparity, confidence, info


def input_publishers(node):  # type: ignore[no-untyped-def]
    """Publishers of the attention node's four inputs, in the order of :func:`messages`."""
    from sensor_msgs.msg import CameraInfo, Image
    from stereo_msgs.msg import DisparityImage

    from mocap_ros.ros import qos

    return (node.create_publisher(Image, '/stereo/left/image_rect', qos.IMAGE_PUB_QOS),
            node.create_publisher(DisparityImage, '/stereo/disparity', qos.IMAGE_PUB_QOS),
            node.create_publisher(Image, '/stereo/confidence', qos.IMAGE_PUB_QOS),
            node.create_publisher(CameraInfo, '/stereo/left/camera_info', qos.IMAGE_PUB_QOS))


def test_attention_node(ros) -> None:  # type: ignore[no-untyped-def]
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import Image

    from mocap_ros.ros import qos
    from mocap_ros.ros.image_conversion import array_to_image, image_to_array
    from mocap_ros.ros.stamps import ns_to_stamp, stamp_to_ns

    node_process = NodeProcess('mocap_ros.nodes.attention',
                               ['-p', 'diagnostics_period_s:=0.5'])
    received: dict[str, dict[int, PointStamped]] = {name: {} for name in OUTPUTS}
    images: list[Image] = []
    diagnostics: list[DiagnosticArray] = []
    with node_process:
        node = ros.create_node('attention_probe')
        try:
            pubs = input_publishers(node)
            for name in OUTPUTS:
                node.create_subscription(
                    PointStamped, f'/mocap/{name}',
                    lambda m, n=name: received[n].__setitem__(stamp_to_ns(m.header.stamp), m),
                    qos.RESULT_QOS,
                )
            node.create_subscription(Image, '/mocap/attention/image', images.append,
                                     qos.IMAGE_QOS)
            node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append,
                                     qos.RESULT_QOS)
            ready = spin_until(
                node, lambda: all(p.get_subscription_count() >= 1 for p in pubs), 30.0
            )
            assert ready, f'attention node not up:\n{node_process.output}'

            def send(msgs, wait_for: str | None, stamp_ns: int) -> bool:  # type: ignore[no-untyped-def]
                """Publish one frame; with ``wait_for``, resend it until that output arrives.

                Images are best effort: a message lost on the way leaves the frame unpaired, and
                resending the same stamp completes it. Large best-effort messages published
                back to back are often lost here, hence the short pause after each.
                """
                for _ in range(1 if wait_for is None else 4):
                    for pub, msg in zip(pubs, msgs, strict=True):
                        pub.publish(msg)
                        spin_until(node, lambda: False, 0.02)
                    if wait_for is None:
                        spin_until(node, lambda: False, 0.3)
                        return True
                    if spin_until(node, lambda: stamp_ns in received[wait_for], 1.5):
                        return True
                return False

            # Warm-up: best-effort images sent before both sides have matched are lost, so
            # send until the first head comes back (these stamps are not checked).
            stamp = START_NS - 100 * PERIOD_NS
            warm = make_scene(seed=99)
            for _ in range(20):
                for pub, msg in zip(pubs, messages(warm, stamp), strict=True):
                    pub.publish(msg)
                    spin_until(node, lambda: False, 0.02)
                warm_stamp = stamp
                stamp += PERIOD_NS
                if spin_until(node, lambda s=warm_stamp: s in received['head'], 0.5):
                    break
            assert received['head'], f'no head during warm-up:\n{node_process.output}'

            truth: dict[int, dict[str, Point3 | None]] = {}
            stamp = START_NS
            # Frames of a person; frame 5 without the right hand; confidence as mono8 on odd
            # frames (both encodings are accepted).
            for k in range(8):
                scene = make_scene(seed=k, right_hand=None if k == 5 else RIGHT_HAND)
                msgs = messages(scene, stamp, mono8_confidence=k % 2 == 1)
                if not send(msgs, 'head', stamp):
                    node_process.stop()
                    pytest.fail(f'no head for frame {k}; node log:\n{node_process.output}')
                spin_until(node, lambda: False, 0.1)
                truth[stamp] = {'head': scene.head, 'left_hand': scene.hands.get('left'),
                                'right_hand': scene.hands.get('right')}
                stamp += PERIOD_NS
            good = dict(truth)

            # Inputs that do not share a stamp are not paired: nothing for either stamp.
            scene = make_scene(seed=20)
            unpaired = stamp
            send(messages(scene, unpaired, confidence_stamp_ns=unpaired + 1), None, unpaired)
            stamp += PERIOD_NS
            # Bad input: confidence of another size. Skipped, node alive.
            bad = stamp
            image, disparity, confidence, info = messages(scene, bad)
            confidence = array_to_image(np.ones((100, 100), np.float32), '32FC1',
                                        ns_to_stamp(bad), FRAME)
            for _ in range(3):  # best effort: make sure it gets there at least once
                send((image, disparity, confidence, info), None, bad)
            stamp += PERIOD_NS
            # And the node still works afterwards.
            after = stamp
            if not send(messages(scene, after), 'head', after):
                node_process.stop()
                pytest.fail(f'no head after bad input; node log:\n{node_process.output}')
            good[after] = {'head': scene.head, 'left_hand': scene.hands['left'],
                           'right_hand': scene.hands['right']}
            spin_until(node, lambda: any(
                s.name.startswith('attention') and any(kv.key == 'skipped' and kv.value != '0'
                                                       for kv in s.values)
                for a in diagnostics for s in a.status), 3.0)
            spin_until(node, lambda: False, 0.3)
            assert node_process.alive(), node_process.output
        finally:
            node.destroy_node()

    for stamp_ns, expected in good.items():
        for name, point in expected.items():
            if point is None:
                assert stamp_ns not in received[name], f'{name} published though not there'
                continue
            msg = received[name].get(stamp_ns)
            assert msg is not None, f'no {name} for stamp {stamp_ns}'
            assert msg.header.frame_id == FRAME
            measured = np.array([msg.point.x, msg.point.y, msg.point.z])
            assert np.linalg.norm(measured - point.as_array()) < 0.03, (name, measured, point)
    for name in OUTPUTS:
        sent = set(good) | {s for s in received[name] if s < START_NS}  # warm-up stamps
        assert set(received[name]) <= sent, f'{name} published for a stamp not sent'
        assert unpaired not in received[name] and bad not in received[name]
    assert 'frame skipped' in node_process.output and 'confidence' in node_process.output
    assert 'Traceback' not in node_process.output
    # The attention image: the left image with the head in yellow, same stamp and frame.
    assert images, 'no /mocap/attention/image'
    last = images[-1]
    assert stamp_to_ns(last.header.stamp) in good and last.header.frame_id == FRAME
    canvas = image_to_array(last)
    assert np.all(canvas == (0, 255, 255), axis=2).sum() > 50
    statuses = [s for a in diagnostics for s in a.status if s.name.startswith('attention')]
    assert statuses, 'no attention diagnostics'
    keys = {kv.key for s in statuses for kv in s.values}
    assert {'frames', 'skipped', 'head_found', 'face_ms_median', 'total_ms_median',
            'incomplete_dropped'} <= keys
    # The unpaired frame left two stamps incomplete (its own and its confidence's); each period
    # counts its own.
    incomplete = sum(int(kv.value) for s in statuses for kv in s.values
                     if kv.key == 'incomplete_dropped')
    assert incomplete >= 2


def test_mono_images_give_the_head_only_and_say_why_once(ros) -> None:  # type: ignore[no-untyped-def]
    """Infrared or mono stereo cameras: no colour, no skin model, so no hands; the node says
    so once instead of publishing nothing about them in silence."""
    import cv2
    from geometry_msgs.msg import PointStamped

    from mocap_ros.ros import qos
    from mocap_ros.ros.image_conversion import array_to_image
    from mocap_ros.ros.stamps import stamp_to_ns

    scene = make_scene(seed=5)
    grey = cv2.cvtColor(scene.left, cv2.COLOR_BGR2GRAY)
    received: dict[str, set[int]] = {name: set() for name in OUTPUTS}
    with NodeProcess('mocap_ros.nodes.attention') as node_process:
        node = ros.create_node('attention_mono_probe')
        try:
            pubs = input_publishers(node)
            for name in OUTPUTS:
                node.create_subscription(
                    PointStamped, f'/mocap/{name}',
                    lambda m, n=name: received[n].add(stamp_to_ns(m.header.stamp)),
                    qos.RESULT_QOS)
            assert spin_until(node, lambda: all(p.get_subscription_count() for p in pubs),
                              30.0), node_process.output
            for k in range(40):
                stamp = START_NS + k * PERIOD_NS
                image, disparity, confidence, info = messages(scene, stamp)
                mono = array_to_image(grey, 'mono8', image.header.stamp, FRAME)
                for pub, msg in zip(pubs, (mono, disparity, confidence, info), strict=True):
                    pub.publish(msg)
                    spin_until(node, lambda: False, 0.02)
                if len(received['head']) >= 10:
                    break
            spin_until(node, lambda: False, 0.5)
            assert node_process.alive()
        finally:
            node.destroy_node()
    assert len(received['head']) >= 10, node_process.output
    assert not received['left_hand'] and not received['right_hand']
    assert node_process.output.count('image_rect is mono8: without colour') == 1, \
        node_process.output


def test_a_disparity_source_without_confidence_gives_the_same_points(ros) -> None:  # type: ignore[no-untyped-def]
    """use_confidence false (stereo_image_proc, a GPU matcher): three inputs, and the head and
    hands come out at their true places, every valid disparity taken as confident."""
    from geometry_msgs.msg import PointStamped

    from mocap_ros.ros import qos
    from mocap_ros.ros.stamps import stamp_to_ns

    received: dict[str, dict[int, PointStamped]] = {name: {} for name in OUTPUTS}
    truth: dict[int, dict[str, Point3]] = {}
    with NodeProcess('mocap_ros.nodes.attention',
                     ['-p', 'use_confidence:=false']) as node_process:
        node = ros.create_node('attention_no_confidence_probe')
        try:
            image_pub, disparity_pub, confidence_pub, info_pub = input_publishers(node)
            for name in OUTPUTS:
                node.create_subscription(
                    PointStamped, f'/mocap/{name}',
                    lambda m, n=name: received[n].__setitem__(stamp_to_ns(m.header.stamp), m),
                    qos.RESULT_QOS)
            assert spin_until(node, lambda: all(p.get_subscription_count() for p in (
                image_pub, disparity_pub, info_pub)), 30.0), node_process.output
            assert confidence_pub.get_subscription_count() == 0  # not subscribed at all
            for k in range(40):
                stamp = START_NS + k * PERIOD_NS
                scene = make_scene(seed=k)
                image, disparity, _, info = messages(scene, stamp)
                for pub, msg in ((image_pub, image), (disparity_pub, disparity),
                                 (info_pub, info)):
                    pub.publish(msg)
                    spin_until(node, lambda: False, 0.02)
                truth[stamp] = {'head': scene.head, 'left_hand': scene.hands['left'],
                                'right_hand': scene.hands['right']}
                if sum(s in received['head'] for s in truth) >= 10:
                    break
            spin_until(node, lambda: False, 0.5)
            assert node_process.alive(), node_process.output
        finally:
            node.destroy_node()
    answered = [s for s in truth if s in received['head']]
    assert len(answered) >= 10, node_process.output
    for stamp in answered[3:]:  # after the hands' tracks have started
        for name, point in truth[stamp].items():
            msg = received[name].get(stamp)
            assert msg is not None, (name, stamp)
            measured = np.array([msg.point.x, msg.point.y, msg.point.z])
            assert np.linalg.norm(measured - point.as_array()) < 0.03, (name, measured, point)


def test_the_face_is_searched_for_as_soon_as_the_image_comes(ros) -> None:  # type: ignore[no-untyped-def]
    """In process: the image alone starts the frame's head search; its disparity ends it."""
    from mocap_ros.nodes.attention import AttentionNode

    node = AttentionNode()
    try:
        results: list = []  # type: ignore[type-arg]
        node._publish = lambda image, result: results.append(result)  # type: ignore[method-assign]
        image_in, *others = (node._callback(index) for index in range(4))
        scene = make_scene()
        image, disparity, confidence, info = messages(scene, START_NS)
        image_in(image)
        assert node._processor.head_track.active and not results
        for callback, msg in zip(others, (disparity, confidence, info), strict=True):
            callback(msg)
        assert len(results) == 1 and results[0].head_source == 'face'
        head = results[0].head
        assert head is not None and np.linalg.norm(head.as_array() - scene.head.as_array()) < 0.02
        # An image that cannot be searched is skipped with its frame, and counted once.
        image, disparity, confidence, info = messages(scene, START_NS + PERIOD_NS)
        image.encoding = 'mono16'
        for callback, msg in zip((image_in, *others), (image, disparity, confidence, info),
                                 strict=True):
            callback(msg)
        assert len(results) == 1 and node._skipped == 1
        assert 'mono16' in node._last_error
    finally:
        node.destroy_node()


def test_frames_without_a_head_for_seconds_are_said_in_the_log(ros, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A 1080p camera once found no face at all, and only /diagnostics said so."""
    from mocap_ros.nodes import attention

    node = attention.AttentionNode()
    warnings: list[str] = []
    logger = node.get_logger()
    monkeypatch.setattr(type(logger), 'warning',
                        lambda self, text, **kwargs: warnings.append(text))
    now = [1000.0]
    monkeypatch.setattr(attention.time, 'monotonic', lambda: now[0])
    try:
        for _ in range(10):  # 4.5 s without a head: not yet
            node._note_headless(True)
            now[0] += 0.5
        assert warnings == []
        node._note_headless(True)
        assert warnings == ['no head in the last 11 frames: a face is looked for frontal, in '
                            'view, at least 24 px wide and at most face_max_distance_m away']
        node._note_headless(False)  # found: the count starts again
        node._note_headless(True)
        assert len(warnings) == 1
    finally:
        node.destroy_node()
