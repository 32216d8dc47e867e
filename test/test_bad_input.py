"""Bad input over real DDS: each node in its own process, fed bursts of bad frames.

For each kind of bad input the node logs a clear warning, rate-limited (a burst of frames
within one throttle period, 2 s, gives one or two lines, not one per frame), skips the frame,
publishes nothing for it and keeps running: a good frame afterwards is processed. What
test_vision_nodes_dds.py, test_attention_node_dds.py and test_pose_nodes_dds.py already
cover (a right image of another size, a right K of zeros, a confidence of another size, each
kind of bad point for the pose generator) is not repeated; the core parsers of files (bags,
calibration, BVH, body model) are tested here without DDS.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from bvh_samples import MINIMAL_BVH
from ros_harness import NodeProcess, spin_until

FRAME = 'stereo_left_optical'
START_NS = 1_700_000_000_000_000_000
PERIOD_NS = 33_333_333
THROTTLE_S = 2.0
#: Lines one burst may log: the first frame, and one more if the burst straddles a period.
MAX_LINES_PER_BURST = 3


@pytest.fixture(scope='module')
def ros():  # type: ignore[no-untyped-def]
    import rclpy

    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()


def lines_with(output: str, fragment: str) -> int:
    return sum(fragment in line for line in output.splitlines())


def burst(node, publish: Callable[[int], None], first_stamp: int, count: int,  # type: ignore[no-untyped-def]
          gap_s: float = 0.01) -> int:
    """Publish ``count`` frames quickly (well within one throttle period), then wait out the
    throttle period; return the next stamp. (Publishing needs no spinning; spin_once would
    wait for work up to its timeout.)"""
    for k in range(count):
        publish(first_stamp + k * PERIOD_NS)
        time.sleep(gap_s)
    spin_until(node, lambda: False, THROTTLE_S + 0.1)
    return first_stamp + count * PERIOD_NS


# -- disparity -------------------------------------------------------------------------------


@pytest.mark.dds
@pytest.mark.serial
def test_disparity_skips_bad_pairs_rate_limited(ros) -> None:  # type: ignore[no-untyped-def]
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import CameraInfo, Image
    from stereo_msgs.msg import DisparityImage
    from test_disparity import textured_pair
    from test_stereo_sources import TOPICS

    from mocap_ros.core.camera_info import ideal_stereo
    from mocap_ros.ros import qos
    from mocap_ros.ros.camera_info_msg import calibration_to_msg
    from mocap_ros.ros.image_conversion import array_to_image
    from mocap_ros.ros.stamps import ns_to_stamp, stamp_to_ns

    rig = ideal_stereo(320, 240, 300.0, 0.12)
    big = ideal_stereo(640, 480, 600.0, 0.12)
    left, right, _ = textured_pair()
    probe = ros.create_node(f'bad_disparity_probe_{time.monotonic_ns()}')
    pubs = [probe.create_publisher(kind, topic, qos.IMAGE_PUB_QOS) for kind, topic in (
        (Image, TOPICS[0]), (Image, TOPICS[1]), (CameraInfo, TOPICS[2]), (CameraInfo, TOPICS[3]))]
    outputs: set[int] = set()
    probe.create_subscription(DisparityImage, '/stereo/disparity',
                              lambda m: outputs.add(stamp_to_ns(m.header.stamp)), qos.IMAGE_QOS)
    diagnostics: dict[str, str] = {}

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith('disparity'):
                diagnostics.update({kv.key: kv.value for kv in status.values})

    probe.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)

    def image(array: np.ndarray, encoding: str, stamp) -> Image:  # type: ignore[no-untyped-def]
        return array_to_image(array, encoding, stamp, FRAME)

    def empty(stamp) -> Image:  # type: ignore[no-untyped-def]
        msg = Image(encoding='mono8')
        msg.header.stamp = stamp
        return msg

    def pair(make_left=None, make_right=None, left_info=rig.left, right_info=rig.right,  # type: ignore[no-untyped-def]
             infos: bool = True) -> Callable[[int], None]:
        def publish(stamp_ns: int) -> None:
            stamp = ns_to_stamp(stamp_ns)
            msgs = [(make_left or (lambda s: image(left, 'mono8', s)))(stamp),
                    (make_right or (lambda s: image(right, 'mono8', s)))(stamp)]
            if infos:
                zero = CameraInfo(width=320, height=240)
                zero.header.stamp = stamp
                msgs += [calibration_to_msg(left_info, stamp, FRAME) if left_info else zero,
                         calibration_to_msg(right_info, stamp, FRAME) if right_info else zero]
            for pub, msg in zip(pubs, msgs, strict=False):
                pub.publish(msg)
        return publish

    sixteen = left.astype(np.uint16) * 256
    kinds = [  # (publisher, log fragment, frames)
        (pair(lambda s: image(sixteen, '16UC1', s), lambda s: image(sixteen, '16UC1', s)),
         "unsupported encoding '16UC1'", 100),
        (pair(make_right=lambda s: image(np.dstack([right] * 3), 'bgr8', s)),
         'left is mono8, right is bgr8', 20),
        (pair(empty, empty), 'empty image', 20),
        (pair(lambda s: image(left[::2, ::2].copy(), 'mono8', s),
              lambda s: image(right[::2, ::2].copy(), 'mono8', s)),
         'left image is 160x120 but the calibration is 320x240', 20),
        (pair(left_info=None, right_info=None), 'bad camera_info', 20),
        (pair(left_info=big.left), 'bad camera_info', 20),
        (pair(infos=False), None, 20),  # camera_info missing: never paired, nothing logged
    ]
    try:
        with NodeProcess('mocap_ros.nodes.disparity') as node:
            assert spin_until(probe, lambda: all(p.get_subscription_count() for p in pubs),
                              20.0), node.output
            spin_until(probe, lambda: False, 0.5)
            stamp = START_NS
            for publish, _, count in kinds:
                stamp = burst(probe, publish, stamp, count)
            good = pair()
            for _ in range(4):  # best effort: resend until the output comes
                good(stamp)
                if spin_until(probe, lambda: stamp in outputs, 1.5):
                    break
            spin_until(probe, lambda: 'pairs_skipped' in diagnostics, 2.0)
            assert node.alive(), node.output
    finally:
        probe.destroy_node()
    assert outputs == {stamp}, f'bad pairs published or good one not: {outputs}\n{node.output}'
    assert 'Traceback' not in node.output
    for _, fragment, _ in kinds:
        if fragment is not None:
            # 'bad camera_info' is two bursts.
            assert 1 <= lines_with(node.output, fragment) <= 2 * MAX_LINES_PER_BURST, (
                fragment, node.output)
    # 100 + 5 x 20 bad pairs (best effort, many arrive) in 6 bursts: a handful of lines.
    assert lines_with(node.output, 'pair skipped') <= 6 * MAX_LINES_PER_BURST, node.output
    assert int(diagnostics.get('pairs_skipped', '0')) >= 30, diagnostics
    assert lines_with(node.output, "unsupported encoding '16UC1'") <= MAX_LINES_PER_BURST


# -- attention -------------------------------------------------------------------------------


@pytest.mark.dds
@pytest.mark.serial
def test_attention_skips_bad_frames_rate_limited(ros) -> None:  # type: ignore[no-untyped-def]
    from attention_scene import make_scene
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import CameraInfo, Image
    from stereo_msgs.msg import DisparityImage
    from test_attention_node_dds import messages

    from mocap_ros.ros import qos
    from mocap_ros.ros.image_conversion import array_to_image
    from mocap_ros.ros.stamps import stamp_to_ns

    scene = make_scene(seed=3)
    probe = ros.create_node(f'bad_attention_probe_{time.monotonic_ns()}')
    pubs = (
        probe.create_publisher(Image, '/stereo/left/image_rect', qos.IMAGE_PUB_QOS),
        probe.create_publisher(DisparityImage, '/stereo/disparity', qos.IMAGE_PUB_QOS),
        probe.create_publisher(Image, '/stereo/confidence', qos.IMAGE_PUB_QOS),
        probe.create_publisher(CameraInfo, '/stereo/left/camera_info', qos.IMAGE_PUB_QOS),
    )
    heads: set[int] = set()
    probe.create_subscription(PointStamped, '/mocap/head',
                              lambda m: heads.add(stamp_to_ns(m.header.stamp)), qos.RESULT_QOS)

    def frame(change: Callable[[list], None] | None = None,  # type: ignore[type-arg]
              drop_info: bool = False) -> Callable[[int], None]:
        def publish(stamp_ns: int) -> None:
            msgs = list(messages(scene, stamp_ns))
            if change is not None:
                change(msgs)
            for pub, msg in zip(pubs, msgs[:3] if drop_info else msgs, strict=False):
                pub.publish(msg)
                time.sleep(0.001)  # large best-effort messages back to back get lost
        return publish

    def set_image(index: int, array: np.ndarray, encoding: str):  # type: ignore[no-untyped-def]
        def change(msgs: list) -> None:  # type: ignore[type-arg]
            stamp = msgs[0].header.stamp
            new = array_to_image(array, encoding, stamp, FRAME)
            if index == 1:
                msgs[1].image = new
            else:
                msgs[index] = new
        return change

    def empty_image(msgs: list) -> None:  # type: ignore[type-arg]
        stamp = msgs[0].header.stamp
        msgs[0] = Image(encoding='bgr8')
        msgs[0].header.stamp = stamp
        msgs[0].header.frame_id = FRAME

    def zero_calibration(msgs: list) -> None:  # type: ignore[type-arg]
        msgs[1].f = 0.0
        msgs[1].t = 0.0
        msgs[3].k = [0.0] * 9
        msgs[3].p = [0.0] * 12

    def double_size_info(msgs: list) -> None:  # type: ignore[type-arg]
        msgs[3].width, msgs[3].height = 2 * msgs[3].width, 2 * msgs[3].height

    grey16 = (scene.left[:, :, 0].astype(np.uint16) * 256)
    no_valid = np.full(scene.disparity.shape, np.nan, np.float32)
    kinds = [
        (frame(set_image(0, grey16, 'mono16')), "image_rect encoding 'mono16'", 100),
        (frame(set_image(1, scene.left[:, :, 0].copy(), 'mono8')),
         "disparity encoding 'mono8'", 15),
        (frame(empty_image), 'empty image', 15),
        (frame(set_image(1, no_valid, '32FC1')), 'disparity has no valid pixel', 15),
        (frame(set_image(1, np.zeros_like(no_valid), '32FC1')),
         'disparity has no valid pixel', 15),
        (frame(set_image(0, scene.left[::2, ::2].copy(), 'bgr8')), 'size mismatch', 15),
        (frame(zero_calibration), 'unusable calibration', 15),
        (frame(double_size_info), 'camera_info describes a', 15),
        (frame(drop_info=True), None, 15),  # camera_info missing: never complete
    ]

    def first_head(stamp: int, tries: int = 20) -> int | None:
        for _ in range(tries):
            frame()(stamp)
            if spin_until(probe, lambda s=stamp: s in heads, 0.7):
                return stamp
            stamp += PERIOD_NS
        return None

    try:
        with NodeProcess('mocap_ros.nodes.attention') as node:
            assert spin_until(probe, lambda: all(p.get_subscription_count() for p in pubs),
                              30.0), node.output
            warm = first_head(START_NS - 100 * PERIOD_NS)
            assert warm is not None, f'no head during warm-up\n{node.output}'
            heads.clear()
            stamp = START_NS
            for publish, _, count in kinds:
                stamp = burst(probe, publish, stamp, count)
            bad_stamps = set(range(START_NS, stamp, PERIOD_NS))
            after = first_head(stamp, tries=6)
            assert node.alive(), node.output
    finally:
        probe.destroy_node()
    assert after is not None, f'no head after the bad frames\n{node.output}'
    assert not heads & bad_stamps, 'a head was published for a bad frame'
    assert 'Traceback' not in node.output
    for _, fragment, _ in kinds:
        if fragment is not None:
            assert 1 <= lines_with(node.output, fragment) <= 2 * MAX_LINES_PER_BURST, (
                fragment, node.output)
    assert lines_with(node.output, 'frame skipped') <= 7 * MAX_LINES_PER_BURST, node.output


# -- model_scaler and pose_generator ------------------------------------------------------


@pytest.mark.dds
@pytest.mark.serial
def test_model_scaler_rejects_bad_head_points_rate_limited(ros) -> None:  # type: ignore[no-untyped-def]
    from geometry_msgs.msg import PointStamped
    from std_msgs.msg import Float64

    from mocap_ros.ros import qos
    from mocap_ros.ros.stamps import ns_to_stamp

    probe = ros.create_node(f'bad_scaler_probe_{time.monotonic_ns()}')
    pub = probe.create_publisher(PointStamped, '/mocap/head', qos.RESULT_QOS)
    scales: list[float] = []
    probe.create_subscription(Float64, '/mocap/model_scale', lambda m: scales.append(m.data),
                              qos.LATCHED_QOS)
    nan, inf = float('nan'), float('inf')
    bad = [[nan, 0.0, 2.0], [0.0, inf, 2.0], [0.0, 0.0, 0.0], [0.0, 0.0, -2.0],
           [0.0, 0.05, 1e6], [0.0, -50.0, 2.0]]

    def point(values: list[float], stamp_ns: int, frame_id: str = FRAME) -> None:
        msg = PointStamped()
        msg.header.stamp = ns_to_stamp(stamp_ns)
        msg.header.frame_id = frame_id
        msg.point.x, msg.point.y, msg.point.z = values
        pub.publish(msg)

    try:
        with NodeProcess('mocap_ros.nodes.model_scaler', ['-p', 'min_samples:=3']) as node:
            assert spin_until(probe, lambda: pub.get_subscription_count() > 0, 20.0)
            burst(probe, lambda s: point(bad[(s - START_NS) // PERIOD_NS % len(bad)], s),
                  START_NS, 120)
            assert not scales, f'a scale from bad points: {scales}'
            # Repeated and out-of-order stamps do not matter to a height estimate.
            for k in (5, 5, 3, 4):
                point([0.0, 0.05, 2.0], START_NS + k * PERIOD_NS)
                time.sleep(0.02)
            assert spin_until(probe, lambda: bool(scales), 5.0), node.output
            assert node.alive()
    finally:
        probe.destroy_node()
    assert np.isfinite(scales[-1]) and 0.5 < scales[-1] < 1.4, scales
    assert 'Traceback' not in node.output
    assert 1 <= lines_with(node.output, 'rejected (not finite, behind the camera, too far') \
        <= MAX_LINES_PER_BURST, node.output


@pytest.mark.dds
@pytest.mark.serial
def test_model_scaler_warns_when_its_estimate_is_clamped(ros) -> None:  # type: ignore[no-untyped-def]
    """A rig set 1 m higher than it is: a 1.70 m person's head says 2.77 m, clamped to 2.2 m,
    and the log says which parameters to check (before: the clamped height alone)."""
    from geometry_msgs.msg import PointStamped
    from std_msgs.msg import Float64

    from mocap_ros.ros import qos
    from mocap_ros.ros.stamps import ns_to_stamp

    probe = ros.create_node(f'clamped_scaler_probe_{time.monotonic_ns()}')
    pub = probe.create_publisher(PointStamped, '/mocap/head', qos.RESULT_QOS)
    scales: list[float] = []
    probe.create_subscription(Float64, '/mocap/model_scale', lambda m: scales.append(m.data),
                              qos.LATCHED_QOS)

    def point(stamp_ns: int) -> None:
        msg = PointStamped()
        msg.header.stamp = ns_to_stamp(stamp_ns)
        msg.header.frame_id = FRAME
        msg.point.x, msg.point.y, msg.point.z = 0.0, -0.59, 2.0  # head 1.59 m up, camera 1 m
        pub.publish(msg)

    args = ['-p', 'min_samples:=3', '-p', 'camera_height_m:=2.0', '-p', 'posture:=standing']
    try:
        with NodeProcess('mocap_ros.nodes.model_scaler', args) as node:
            assert spin_until(probe, lambda: pub.get_subscription_count() > 0, 20.0)
            burst(probe, point, START_NS, 10)
            assert spin_until(probe, lambda: bool(scales), 5.0), node.output
            spin_until(probe, lambda: False, 0.3)
    finally:
        probe.destroy_node()
    assert scales[-1] == pytest.approx(2.2 / 1.7)
    assert lines_with(node.output, 'the head says the person is 2.77 m tall, outside '
                      'min_height_m 1.0 .. max_height_m 2.2: clamped to 2.20 m. Are '
                      'camera_height_m (2.0 m)') == 1, node.output


@pytest.mark.dds
@pytest.mark.serial
def test_pose_generator_bad_frames_rate_limited(ros) -> None:  # type: ignore[no-untyped-def]
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from mocap_ros.ros import qos
    from mocap_ros.ros.stamps import ns_to_stamp, stamp_to_ns

    probe = ros.create_node(f'bad_pose_probe_{time.monotonic_ns()}')
    pubs = {name: probe.create_publisher(PointStamped, f'/mocap/{name}', qos.RESULT_QOS)
            for name in ('head', 'left_hand')}
    joints: list[JointState] = []
    probe.create_subscription(JointState, '/upper_body/joint_states', joints.append,
                              QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE))
    left_arm: list[str] = []
    probe.create_subscription(
        DiagnosticArray, '/upper_body/arm_status',
        lambda m: left_arm.extend(s.message for s in m.status if s.name.endswith('left arm')),
        QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE))

    def point(name: str, values: list[float], stamp_ns: int, frame_id: str = FRAME) -> None:
        msg = PointStamped()
        msg.header.stamp = ns_to_stamp(stamp_ns)
        msg.header.frame_id = frame_id
        msg.point.x, msg.point.y, msg.point.z = values
        pubs[name].publish(msg)

    head, hand = [0.15, 0.1, 2.2], [0.4, 0.5, 1.9]
    try:
        with NodeProcess('mocap_ros.nodes.pose_generator',
                         ['-p', 'pairing_timeout_s:=0.02']) as node:
            assert spin_until(probe, lambda: all(p.get_subscription_count() for p in
                                                 pubs.values()), 20.0)
            stamp = burst(probe, lambda s: point('head', [float('nan'), 0.0, 1.0], s),
                          START_NS, 100)
            point('head', head, stamp)
            assert spin_until(probe, lambda: len(joints) == 1, 5.0), node.output
            # 25 head points older than the last frame (by 0.2-1 s: farther back is a jump back
            # in time, which restarts the pairing), one stamped 0 right after the first of them
            # (its line was hidden by their throttle), and 100 left hands in another frame.
            point('head', head, stamp - 10**9)
            point('head', head, 0)
            burst(probe, lambda s: point('head', head, s - 10**9), stamp + PERIOD_NS, 24)
            stamp += PERIOD_NS
            for k in range(100):
                point('head', head, stamp + k * PERIOD_NS)
                point('left_hand', hand, stamp + k * PERIOD_NS, frame_id='another_frame')
                time.sleep(0.005)
            assert spin_until(probe, lambda: len(joints) >= 95, 10.0), (len(joints), node.output)
            spin_until(probe, lambda: False, 0.3)
            assert node.alive()
    finally:
        probe.destroy_node()
    stamps = [stamp_to_ns(m.header.stamp) for m in joints]
    assert stamps == sorted(set(stamps)), 'joint states out of order or repeated'
    assert all(np.all(np.isfinite(m.position)) for m in joints)
    assert 'Traceback' not in node.output
    for fragment in ('not three finite numbers', 'is out of order (1000.0 ms older than the '
                     'last frame posed); dropped',
                     "differs from the head frame 'stereo_left_optical'",
                     'head point has stamp 0 (its publisher did not stamp it'):
        assert 1 <= lines_with(node.output, fragment) <= MAX_LINES_PER_BURST, (
            fragment, node.output)
    # The arm's status says why it holds (before: "hand not found").
    assert left_arm and left_arm[-1].startswith(
        "hand point ignored (frame_id 'another_frame' differs from the head frame"), left_arm


# -- stereo_driver and files -----------------------------------------------------------------


@pytest.mark.dds
@pytest.mark.serial
def test_driver_skips_a_truncated_frame_of_a_bag(tmp_path: Path) -> None:
    from test_stereo_sources import write_bag

    write_bag(tmp_path / 'bag', 6, truncate=2)
    args = ['-p', 'source:=bag', '-p', f'bag_path:={tmp_path / "bag"}',
            '-p', 'rate_factor:=4.0', '-p', 'exit_at_end:=true']
    with NodeProcess('mocap_ros.nodes.stereo_driver', args) as driver:
        code = driver.wait_for_exit(20.0)
    assert code == 0, driver.output
    assert lines_with(driver.output, 'frame skipped') == 1, driver.output
    assert 'truncated' in driver.output
    assert 'source ended after 5 pairs, 1 skipped' in driver.output
    assert 'calibration of the synthetic rig' not in driver.output  # the bag's camera_info


@pytest.mark.dds
@pytest.mark.serial
def test_driver_says_so_when_no_pair_of_a_folder_was_usable(tmp_path: Path) -> None:
    import cv2

    # 641x479: the 320x240 calibration cannot be scaled to it (the aspect ratio changes).
    for i in range(3):
        for side in ('left', 'right'):
            cv2.imwrite(str(tmp_path / f'{side}{i}.png'), np.full((479, 641), 100, np.uint8))
    args = ['-p', 'source:=images', '-p', f'image_folder:={tmp_path}', '-p', 'fps:=30.0',
            '-p', 'exit_at_end:=true']
    with NodeProcess('mocap_ros.nodes.stereo_driver', args) as driver:
        code = driver.wait_for_exit(20.0)
    assert code == 1, driver.output  # a replay that gave nothing failed
    assert 'source ended without a usable pair: all 3 were skipped' in driver.output
    assert 'aspect ratio' in driver.output and 'Traceback' not in driver.output
    assert lines_with(driver.output, 'no camera_info URL given: using the package\'s '
                      'calibration of the synthetic rig') == 1, driver.output


@pytest.mark.dds
@pytest.mark.serial
def test_driver_takes_the_users_calibration_over_the_bags(tmp_path: Path) -> None:
    from test_stereo_sources import write_bag

    from mocap_ros.config_paths import config_path

    write_bag(tmp_path / 'uncalibrated', 3, zero_k=True)
    write_bag(tmp_path / 'left_info_only', 3, info_sides=('left',))
    base = ['-p', 'source:=bag', '-p', 'rate_factor:=4.0', '-p', 'exit_at_end:=true']
    files = ['-p', f'left_camera_info_url:={config_path("stereo_left.yaml")}',
             '-p', f'right_camera_info_url:={config_path("stereo_right.yaml")}']
    runs = {
        'refused': [*base, '-p', f'bag_path:={tmp_path / "uncalibrated"}'],
        'own files': [*base, '-p', f'bag_path:={tmp_path / "uncalibrated"}', *files],
        'one side': [*base, '-p', f'bag_path:={tmp_path / "left_info_only"}'],
    }
    outputs = {}
    for name, args in runs.items():
        with NodeProcess('mocap_ros.nodes.stereo_driver', args) as driver:
            outputs[name] = (driver.wait_for_exit(20.0), driver.output)
    code, text = outputs['refused']
    assert code == 1 and 'uncalibrated' in text and 'left_camera_info_url' in text, text
    code, text = outputs['own files']
    assert code == 0 and 'source ended after 3 pairs' in text, text
    assert "(the bag's camera_info is not read)" in text
    code, text = outputs['one side']
    assert code == 0 and ('the bag has no camera_info on /stereo/right/camera_info: using the '
                          "package's calibration") in text, text


def _bag_source(path: Path):  # type: ignore[no-untyped-def]
    from test_stereo_sources import TOPICS

    from mocap_ros.core.bag_source import BagSource

    return BagSource(path, *TOPICS)


def test_bag_files_missing_truncated_or_without_topics(tmp_path: Path) -> None:
    from test_stereo_sources import write_bag

    from mocap_ros.core.stereo_sources import SourceError

    write_bag(tmp_path / 'bag', 3)
    storage = next((tmp_path / 'bag').glob('*.mcap'))
    cut = tmp_path / 'cut'
    cut.mkdir()
    (cut / 'metadata.yaml').write_bytes((tmp_path / 'bag' / 'metadata.yaml').read_bytes())
    (cut / storage.name).write_bytes(storage.read_bytes()[: storage.stat().st_size // 2])
    with pytest.raises(SourceError):
        _bag_source(cut)
    (cut / storage.name).unlink()
    with pytest.raises(SourceError):
        _bag_source(cut)  # metadata without its storage file
    other = tmp_path / 'other'
    write_bag(other, 2, with_info=False)
    source = _bag_source(other)  # camera_info topics are optional
    assert source.calibration is None
    source.close()


def test_calibration_yaml_missing_or_malformed(tmp_path: Path) -> None:
    from mocap_ros.config_paths import config_path
    from mocap_ros.core.camera_info import load_camera_info, load_stereo_calibration

    good = config_path('stereo_left.yaml').read_text(encoding='utf-8')
    cases = {
        'missing.yaml': None,
        'not_yaml.yaml': 'image_width: [320\n',
        'list.yaml': '- 1\n- 2\n',
        'empty.yaml': '',
        'no_size.yaml': good.replace('image_width', 'image_wide'),
        'short_k.yaml': good.replace('rows: 3', 'rows: 2', 1),
        'text_k.yaml': good.replace('data: [', 'data: [abc, ', 1),
        'binary.yaml': b'\xff\xfe\x00garbage',
    }
    for name, text in cases.items():
        path = tmp_path / name
        if isinstance(text, bytes):
            path.write_bytes(text)
        elif text is not None:
            path.write_text(text, encoding='utf-8')
        with pytest.raises(ValueError):
            load_camera_info(path)
        with pytest.raises(ValueError):
            load_stereo_calibration(path, config_path('stereo_right.yaml'))


def test_body_model_yaml_missing_or_malformed(tmp_path: Path) -> None:
    from mocap_ros.config_paths import config_path
    from mocap_ros.core.body_model import load_body_model

    good = config_path('body_model.yaml').read_text(encoding='utf-8')
    load_body_model(config_path('body_model.yaml'))
    cases = ['', '- 1\n', 'key: [unclosed\n', good[: len(good) // 2],
             '\n'.join(line for line in good.splitlines() if 'upper_arm' not in line)]
    for k, text in enumerate(cases):
        path = tmp_path / f'body{k}.yaml'
        path.write_text(text, encoding='utf-8')
        with pytest.raises(ValueError):
            load_body_model(path)
    with pytest.raises(ValueError):
        load_body_model(tmp_path / 'missing.yaml')
    (tmp_path / 'binary.yaml').write_bytes(b'\xff\xfe\x00\x01')
    with pytest.raises(ValueError):
        load_body_model(tmp_path / 'binary.yaml')


def test_bvh_file_malformed(tmp_path: Path) -> None:
    from mocap_ros.core.bvh import load_bvh, parse_bvh

    text = (Path(__file__).parent / 'data').glob('**/*.bvh')
    sample = next(iter(text), None)
    base = sample.read_text(encoding='utf-8') if sample else MINIMAL_BVH
    parse_bvh(base)
    cases = ['', 'garbage', base[: len(base) // 3], base.replace('MOTION', 'MOTIONS'),
             base.replace('Frames:', 'Frames: x'), base.replace('CHANNELS 6', 'CHANNELS 9'),
             base.replace('{', '', 1), base + '\n1 2 3\n']
    for text in cases:
        with pytest.raises(ValueError):
            parse_bvh(text)
    with pytest.raises((ValueError, OSError)):
        load_bvh(tmp_path / 'missing.bvh')
    (tmp_path / 'binary.bvh').write_bytes(b'\xff\xfe\x00\x01')
    with pytest.raises(ValueError):
        load_bvh(tmp_path / 'binary.bvh')


