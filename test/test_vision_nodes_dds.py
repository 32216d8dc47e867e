"""stereo_driver and disparity over real DDS, each in its own process.

The test process is the probe: it receives the driver's raw pairs and the disparity node's
outputs and checks stamps (carried through, identical per pair), content and bad-input
handling; it also feeds the disparity node itself in a shuffled order.
"""

from __future__ import annotations

import os
import signal
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from ros_harness import NodeProcess, spin_until
from test_camera_encodings import mosaic, pack_yuv422
from test_disparity import textured_pair
from test_stereo_sources import PERIOD_NS, START_NS, TOPICS, write_bag

pytestmark = pytest.mark.dds

BOX = (slice(90, 150), slice(120, 200))  # inside the textured box at disparity 30


@pytest.fixture(scope='module')
def ros():  # type: ignore[no-untyped-def]
    import rclpy

    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()


@pytest.fixture()
def pair_folder(tmp_path: Path) -> Path:
    for i in range(3):
        left, right, _ = textured_pair(seed=i)
        cv2.imwrite(str(tmp_path / f'left{i}.png'), left)
        cv2.imwrite(str(tmp_path / f'right{i}.png'), right)
    return tmp_path


class Probe:
    """Subscribes the raw and processed stereo topics and keeps messages by stamp."""

    def __init__(self, ros) -> None:  # type: ignore[no-untyped-def]
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Image
        from stereo_msgs.msg import DisparityImage

        from mocap_ros.ros.stamps import stamp_to_ns

        self.node = ros.create_node(f'vision_probe_{time.monotonic_ns()}')
        self.received: dict[str, dict[int, object]] = {}
        profile = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        for topic, kind in (('/stereo/left/image_raw', Image), ('/stereo/right/image_raw', Image),
                            ('/stereo/disparity', DisparityImage),
                            ('/stereo/left/image_rect', Image), ('/stereo/confidence', Image)):
            self.received[topic] = {}
            self.node.create_subscription(
                kind, topic,
                lambda msg, t=topic: self.received[t].__setitem__(
                    stamp_to_ns(msg.header.stamp), msg), profile)

    def complete(self) -> set[int]:
        """Stamps seen on all three outputs."""
        outputs = ('/stereo/disparity', '/stereo/left/image_rect', '/stereo/confidence')
        return set.intersection(*(set(self.received[t]) for t in outputs))

    def close(self) -> None:
        self.node.destroy_node()


def test_driver_and_disparity_pipeline(ros, pair_folder: Path) -> None:  # type: ignore[no-untyped-def]
    from mocap_ros.ros.image_conversion import image_to_array

    probe = Probe(ros)

    def seen_everywhere() -> set[int]:
        return (probe.complete() & set(probe.received['/stereo/left/image_raw'])
                & set(probe.received['/stereo/right/image_raw']))

    driver_args = ['-p', 'source:=images', '-p', f'image_folder:={pair_folder}',
                   '-p', 'left_pattern:=left*.png', '-p', 'right_pattern:=right*.png',
                   '-p', 'fps:=15.0', '-p', 'loop:=true']
    try:
        with NodeProcess('mocap_ros.nodes.disparity') as disparity, \
                NodeProcess('mocap_ros.nodes.stereo_driver', driver_args) as driver:
            # Discovery of the two nodes may finish at different times: wait for stamps seen
            # both raw (from the driver) and processed.
            ok = spin_until(probe.node, lambda: len(seen_everywhere()) >= 6, timeout=30.0)
            assert driver.alive() and disparity.alive()
        assert ok, f'outputs: { {t: len(v) for t, v in probe.received.items()} }\n' \
                   f'{driver.output}\n{disparity.output}'
        raw_left = probe.received['/stereo/left/image_raw']
        raw_right = probe.received['/stereo/right/image_raw']
        # The driver stamps both sides of a pair identically.
        assert len(set(raw_left) & set(raw_right)) >= 6
        for stamp in seen_everywhere():
            msg = probe.received['/stereo/disparity'][stamp]
            assert msg.f == pytest.approx(300.0) and msg.t == pytest.approx(0.12)
            # Depths 1 to 6 m: 36 px down to 6 px, 32 disparities.
            assert msg.min_disparity == 6.0 and msg.max_disparity == 37.0
            assert msg.delta_d == pytest.approx(1 / 16)
            assert msg.header.frame_id == 'stereo_left_optical_frame'
            assert msg.image.encoding == '32FC1'
            assert (msg.image.width, msg.image.height) == (320, 240)
            assert msg.valid_window.x_offset == 41 and msg.valid_window.width > 200
            disparity_px = image_to_array(msg.image)
            box = disparity_px[BOX]
            assert np.median(box[box >= 0]) == pytest.approx(30.0, abs=0.5)
            rect = probe.received['/stereo/left/image_rect'][stamp]
            assert rect.encoding == 'mono8'
            # Identity rectification for the default (already rectified) rig.
            np.testing.assert_array_equal(image_to_array(rect), image_to_array(raw_left[stamp]))
            confidence = image_to_array(probe.received['/stereo/confidence'][stamp])
            assert confidence.dtype == np.uint8
            assert np.all(confidence[disparity_px < 0] == 0)
            assert np.median(confidence[BOX]) > 100
    finally:
        probe.close()


class StereoFeed:
    """Publishes stereo frames (two mono images and their camera_info) as the driver does."""

    def __init__(self, node) -> None:  # type: ignore[no-untyped-def]
        from sensor_msgs.msg import CameraInfo, Image

        from mocap_ros.core.camera_info import ideal_stereo
        from mocap_ros.ros import qos

        self.node = node
        self.pubs = [node.create_publisher(kind, topic, qos.IMAGE_PUB_QOS) for kind, topic in (
            (Image, TOPICS[0]), (Image, TOPICS[1]), (CameraInfo, TOPICS[2]),
            (CameraInfo, TOPICS[3]))]
        self.rig = ideal_stereo(320, 240, 300.0, 0.12)
        self.left, self.right, _ = textured_pair()

    def connected(self) -> bool:
        return all(p.get_subscription_count() > 0 for p in self.pubs)

    def publish(self, stamp_ns: int, order=(0, 1, 2, 3), right_image=None, right_info=None,  # type: ignore[no-untyped-def]
                spin_s: float = 0.05, images=None, encoding: str = 'mono8',
                right_offset_ns: int = 0) -> None:
        """Publish one frame's four messages in ``order``, spinning ``spin_s`` after each.

        ``images`` (left, right) in ``encoding`` replace the feed's mono pair; the right
        camera's image and camera_info are stamped ``right_offset_ns`` after the left's.
        """
        from mocap_ros.ros.camera_info_msg import calibration_to_msg
        from mocap_ros.ros.image_conversion import array_to_image
        from mocap_ros.ros.stamps import ns_to_stamp

        stamp, right_stamp = ns_to_stamp(stamp_ns), ns_to_stamp(stamp_ns + right_offset_ns)
        right_image = self.right if right_image is None else right_image
        left_image, right_image = images or (self.left, right_image)
        msgs = [array_to_image(left_image, encoding, stamp, 'stereo_left_optical_frame'),
                array_to_image(right_image, encoding, right_stamp, 'stereo_right_optical_frame'),
                calibration_to_msg(self.rig.left, stamp, 'stereo_left_optical_frame'),
                calibration_to_msg(right_info or self.rig.right, right_stamp,
                                   'stereo_right_optical_frame')]
        for index in order:
            self.pubs[index].publish(msgs[index])
            if spin_s:
                spin_until(self.node, lambda: False, timeout=spin_s)


def test_disparity_pairs_shuffled_input_and_skips_bad_pairs(ros) -> None:  # type: ignore[no-untyped-def]
    from diagnostic_msgs.msg import DiagnosticArray

    probe = Probe(ros)
    diagnostics: dict[str, str] = {}

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith('disparity'):
                diagnostics.update({kv.key: kv.value for kv in status.values})

    probe.node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    feed = StereoFeed(probe.node)
    orders = [(1, 3, 2, 0), (0, 2, 3, 1), (3, 1, 0, 2), (2, 0, 1, 3)]
    good = [START_NS + i * PERIOD_NS for i in range(4)]
    bad_size, bad_info = START_NS + 10 * PERIOD_NS, START_NS + 11 * PERIOD_NS

    try:
        with NodeProcess('mocap_ros.nodes.disparity') as disparity:
            connected = spin_until(probe.node, feed.connected, 20.0)
            assert connected, disparity.output
            spin_until(probe.node, lambda: False, timeout=1.0)  # let discovery settle
            for stamp_ns, order in zip(good[:2], orders[:2], strict=True):
                feed.publish(stamp_ns, order)
            feed.publish(bad_size, orders[0], right_image=feed.right[::2, ::2].copy())
            uncalibrated = replace(feed.rig.right, K=np.zeros((3, 3)))
            feed.publish(bad_info, orders[1], right_info=uncalibrated)
            for stamp_ns, order in zip(good[2:], orders[2:], strict=True):
                feed.publish(stamp_ns, order)
            spin_until(probe.node, lambda: probe.complete() >= set(good), timeout=15.0)
            # Both bad pairs are counted (the log is rate-limited, so one line may cover both).
            counted = spin_until(probe.node, lambda: diagnostics.get('pairs_skipped') == '2'
                                 and diagnostics.get('pairs_processed') == '4', timeout=5.0)
            assert disparity.alive()
        assert probe.complete() == set(good), disparity.output
        assert counted, (diagnostics, disparity.output)
        assert diagnostics.get('match_threads') in {'1', '2'}, diagnostics  # what auto chose
        assert float(diagnostics['matched_fraction']) > 0.5, diagnostics
        assert 'pair skipped: right image is 160x120 but the calibration is 320x240' \
            in disparity.output
    finally:
        probe.close()


def test_disparity_warns_when_the_cameras_look_swapped(ros) -> None:  # type: ignore[no-untyped-def]
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    probe = Probe(ros)
    statuses: list[DiagnosticStatus] = []
    probe.node.create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda msg: statuses.extend(s for s in msg.status if s.name.startswith('disparity')), 10)
    feed = StereoFeed(probe.node)
    stamps = [START_NS + i * PERIOD_NS for i in range(5)]
    try:
        with NodeProcess('mocap_ros.nodes.disparity') as disparity:
            assert spin_until(probe.node, feed.connected, 20.0), disparity.output
            spin_until(probe.node, lambda: False, timeout=1.0)
            for stamp_ns in stamps:
                feed.publish(stamp_ns, images=(feed.right, feed.left))
                spin_until(probe.node, lambda: False, timeout=0.05)
            spin_until(probe.node, lambda: probe.complete() >= set(stamps), timeout=15.0)
            warned = spin_until(probe.node, lambda: any(
                s.level == DiagnosticStatus.WARN and 'swapped' in s.message
                for s in statuses), timeout=5.0)
        assert probe.complete() == set(stamps), disparity.output
        assert warned, ([s.message for s in statuses], disparity.output)
        fraction = next(kv.value for kv in statuses[-1].values if kv.key == 'matched_fraction')
        assert float(fraction) < 0.1
        assert 'are the left and right images swapped' in disparity.output
    finally:
        probe.close()


def test_disparity_reads_the_raw_encodings_cameras_publish(ros) -> None:  # type: ignore[no-untyped-def]
    """Bayer (machine-vision cameras), YUYV (webcams), bgra8 (the ZED) and mono16 pairs are
    decoded before matching: the box's disparity comes out as from mono8, image_rect in
    bgr8 (mono8 for mono16)."""
    from mocap_ros.ros.image_conversion import image_to_array

    probe = Probe(ros)
    feed = StereoFeed(probe.node)
    colour = [cv2.applyColorMap(image, cv2.COLORMAP_JET) for image in (feed.left, feed.right)]
    alpha = np.full(feed.left.shape, 255, np.uint8)
    cases = {  # encoding: ([left, right], image_rect encoding)
        'bayer_grbg8': ([mosaic(c, 'grbg') for c in colour], 'bgr8'),
        'yuyv': ([pack_yuv422(c, 'yuyv') for c in colour], 'bgr8'),
        'bgra8': ([np.dstack([c, alpha]) for c in colour], 'bgr8'),
        'mono16': ([image.astype(np.uint16) * 257 for image in (feed.left, feed.right)],
                   'mono8'),  # 257 n is n in 8 bits
    }
    stamps = {encoding: START_NS + i * PERIOD_NS for i, encoding in enumerate(cases)}
    try:
        with NodeProcess('mocap_ros.nodes.disparity') as disparity:
            assert spin_until(probe.node, feed.connected, 20.0), disparity.output
            spin_until(probe.node, lambda: False, timeout=1.0)  # let discovery settle
            for _ in range(4):  # best effort: resend what has not come out
                for encoding, (images, _) in cases.items():
                    if stamps[encoding] not in probe.complete():
                        feed.publish(stamps[encoding], images=images, encoding=encoding)
                if spin_until(probe.node, lambda: probe.complete() >= set(stamps.values()),
                              3.0):
                    break
            assert disparity.alive()
        assert probe.complete() >= set(stamps.values()), disparity.output
        for encoding, ((left, _), rect_encoding) in cases.items():
            stamp = stamps[encoding]
            box = image_to_array(probe.received['/stereo/disparity'][stamp].image)[BOX]
            assert np.median(box[box >= 0]) == pytest.approx(30.0, abs=0.5), encoding
            rect = probe.received['/stereo/left/image_rect'][stamp]
            assert rect.encoding == rect_encoding, encoding
            if encoding == 'bgra8':  # identity rectification: the image itself, alpha dropped
                np.testing.assert_array_equal(image_to_array(rect), left[:, :, :3])
            if encoding == 'mono16':
                np.testing.assert_array_equal(image_to_array(rect), feed.left)
        assert 'skipped' not in disparity.output
    finally:
        probe.close()


@pytest.mark.parametrize('approximate', [False, True])
def test_approximate_sync_pairs_cameras_that_stamp_their_own_frames(ros, approximate) -> None:  # type: ignore[no-untyped-def]
    """The right camera stamps 9 ms after the left (two free-running drivers): pairs come out,
    under the left stamps, only with approximate_sync; exact stamps pair in either mode."""
    from mocap_ros.ros.image_conversion import image_to_array

    probe = Probe(ros)
    feed = StereoFeed(probe.node)
    offset = [START_NS + i * PERIOD_NS for i in range(6)]
    exact = START_NS + 10 * PERIOD_NS
    args = ['-p', f'approximate_sync:={str(approximate).lower()}']
    try:
        with NodeProcess('mocap_ros.nodes.disparity', args) as disparity:
            assert spin_until(probe.node, feed.connected, 20.0), disparity.output
            spin_until(probe.node, lambda: False, timeout=1.0)  # let discovery settle
            for stamp_ns in offset:
                feed.publish(stamp_ns, right_offset_ns=9_000_000)
            for _ in range(4):  # best effort: resend until it comes out
                feed.publish(exact)
                if spin_until(probe.node, lambda: exact in probe.complete(), timeout=3.0):
                    break
            spin_until(probe.node, lambda: False, timeout=0.5)
            assert disparity.alive()
        # Best effort: a frame may be lost on the way, but none is paired under a wrong stamp.
        expected = {*offset, exact} if approximate else {exact}
        assert exact in probe.complete() and probe.complete() <= expected, disparity.output
        assert len(probe.complete()) >= len(expected) - 1, (probe.complete(), disparity.output)
        if approximate:
            stamp = min(probe.complete())
            box = image_to_array(probe.received['/stereo/disparity'][stamp].image)[BOX]
            assert np.median(box[box >= 0]) == pytest.approx(30.0, abs=0.5)
    finally:
        probe.close()


@pytest.mark.serial  # best-effort images into a stopped process: a neighbour's load drops them
def test_a_stalled_disparity_node_loses_none_of_the_frames_its_queues_hold(ros) -> None:  # type: ignore[no-untyped-def]
    """Descheduled while four frames come in, the node processes all four once it runs again:
    its image queues hold sensor data's five frames, not two."""
    probe = Probe(ros)
    feed = StereoFeed(probe.node)
    stamps = [START_NS + i * PERIOD_NS for i in range(4)]
    try:
        with NodeProcess('mocap_ros.nodes.disparity') as disparity:
            assert spin_until(probe.node, feed.connected, 20.0), disparity.output
            spin_until(probe.node, lambda: False, timeout=1.0)  # let discovery settle
            feed.publish(START_NS - PERIOD_NS)  # a frame through, so the node is running
            assert spin_until(probe.node, lambda: len(probe.complete()) == 1, 15.0), \
                disparity.output
            assert disparity.proc is not None
            os.kill(disparity.proc.pid, signal.SIGSTOP)
            try:
                for stamp_ns in stamps:
                    feed.publish(stamp_ns, spin_s=0.0)
                    spin_until(probe.node, lambda: False, timeout=0.02)
            finally:
                os.kill(disparity.proc.pid, signal.SIGCONT)
            spin_until(probe.node, lambda: probe.complete() >= set(stamps), timeout=15.0)
            assert disparity.alive()
        assert probe.complete() - {START_NS - PERIOD_NS} == set(stamps), disparity.output
    finally:
        probe.close()


@pytest.mark.parametrize('sim_time', [False, True], ids=['wall_time', 'use_sim_time'])
def test_driver_replays_bag_with_original_stamps(ros, tmp_path: Path, sim_time: bool) -> None:  # type: ignore[no-untyped-def]
    """Looping, so that pairs keep coming after discovery: stamps stay on the recorded grid
    (later loops shifted by whole loop lengths), identical left and right.

    Under ``use_sim_time`` too, with the subscriber gate: the driver paces on the steady clock
    (on its ROS clock it waited for the /clock it publishes itself, and published nothing).
    """
    from rosgraph_msgs.msg import Clock

    from mocap_ros.ros.stamps import stamp_to_ns

    write_bag(tmp_path / 'bag', 6)
    probe = Probe(ros)
    clock: list[int] = []
    probe.node.create_subscription(Clock, '/clock', lambda m: clock.append(stamp_to_ns(m.clock)),
                                   1)
    args = ['-p', 'source:=bag', '-p', f'bag_path:={tmp_path / "bag"}',
            '-p', 'rate_factor:=2.0', '-p', 'loop:=true', '-p', 'publish_clock:=true']
    if sim_time:
        args += ['-p', 'use_sim_time:=true',
                 '-p', 'wait_for_subscribers:=/stereo/left/image_raw=1']
    try:
        with NodeProcess('mocap_ros.nodes.stereo_driver', args) as driver:
            ok = spin_until(probe.node,
                            lambda: len(probe.received['/stereo/right/image_raw']) >= 12, 30.0)
        assert ok, driver.output
        left = set(probe.received['/stereo/left/image_raw'])
        right = set(probe.received['/stereo/right/image_raw'])
        assert len(left & right) >= 10
        for stamp in left | right:
            assert (stamp - START_NS) % PERIOD_NS == 0
        assert any((stamp - START_NS) // PERIOD_NS >= 6 for stamp in left)  # a later loop
        # /clock follows the pairs' stamps (ros2 bag play --clock), for use_sim_time tools.
        assert len(clock) >= 10 and clock == sorted(clock), clock
        assert set(clock) <= {START_NS + k * PERIOD_NS for k in range(100)}
    finally:
        probe.close()


def test_a_stalled_driver_replay_goes_on_at_the_recorded_spacing(ros, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Stopped for 0.5 s (10 frames of a 20 fps bag), the replay does not send the frames it is
    late for in a burst, of which subscribers keeping five images would drop half."""
    from sensor_msgs.msg import Image

    from mocap_ros.ros.stamps import stamp_to_ns

    write_bag(tmp_path / 'bag', 30)
    probe = Probe(ros)
    arrivals: dict[int, float] = {}
    probe.node.create_subscription(
        Image, '/stereo/left/image_raw',
        lambda msg: arrivals.setdefault(stamp_to_ns(msg.header.stamp), time.monotonic()), 50)
    args = ['-p', 'source:=bag', '-p', f'bag_path:={tmp_path / "bag"}',
            '-p', 'wait_for_subscribers:=/stereo/left/image_raw=2']  # the probe's and ours
    try:
        with NodeProcess('mocap_ros.nodes.stereo_driver', args) as driver:
            assert spin_until(probe.node, lambda: len(arrivals) >= 5, 30.0)
            assert driver.proc is not None
            os.kill(driver.proc.pid, signal.SIGSTOP)
            try:
                time.sleep(0.5)
            finally:
                os.kill(driver.proc.pid, signal.SIGCONT)
            resumed = time.monotonic()
            complete = spin_until(probe.node, lambda: len(arrivals) >= 30, 20.0)
            driver.stop()
        missing = sorted(set(range(30)) - {(s - START_NS) // PERIOD_NS for s in arrivals})
        assert complete, (missing, driver.output)
        assert 'behind the recorded timing' in driver.output
        after = sorted(t for t in arrivals.values() if t >= resumed)
        # At 20 fps, 0.15 s holds three or four frames; a burst would bring the ten late ones.
        assert sum(t < after[0] + 0.15 for t in after) <= 4, [round(t - resumed, 3) for t in after]
    finally:
        probe.close()


def test_driver_exits_cleanly_at_the_end_when_asked(tmp_path: Path) -> None:
    write_bag(tmp_path / 'bag', 6)
    args = ['-p', 'source:=bag', '-p', f'bag_path:={tmp_path / "bag"}',
            '-p', 'rate_factor:=4.0', '-p', 'exit_at_end:=true']
    with NodeProcess('mocap_ros.nodes.stereo_driver', args) as driver:
        code = driver.wait_for_exit(20.0)
    assert code == 0, driver.output
    assert 'source ended after 6 pairs; shutting down' in driver.output


@pytest.mark.parametrize('args, message', [
    (['-p', 'source:=images', '-p', 'image_folder:=/nonexistent'], 'image folder not found'),
    (['-p', 'source:=bag', '-p', 'bag_path:=/nonexistent.mcap'], 'bag not found'),
    (['-p', 'source:=video', '-p', 'left_video:=/nonexistent.avi'], 'video file not found'),
    (['-p', 'source:=camera', '-p', 'left_device:=/dev/no_such_camera',
      '-p', "right_device:=''"], 'cannot open camera'),
    (['-p', 'width:=320.0'], "parameter 'width' to '320.0' of type 'DOUBLE'"),
    (['-p', 'source:=images', '-p', 'image_folder:=test/data/opencv_chessboard',
      '-p', 'left_camera_info_url:=/nonexistent.yaml',
      '-p', 'right_camera_info_url:=config/stereo_right.yaml'], 'cannot read camera_info'),
])
def test_driver_start_errors_are_one_line(args, message) -> None:  # type: ignore[no-untyped-def]
    with NodeProcess('mocap_ros.nodes.stereo_driver', args) as driver:
        code = driver.wait_for_exit(20.0)
    assert code == 1, driver.output
    errors = [line for line in driver.output.splitlines() if line.startswith('error: ')]
    assert len(errors) == 1 and message in errors[0], driver.output
    assert 'Traceback' not in driver.output
