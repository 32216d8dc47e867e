"""stereo_driver node: stereo pairs from a camera, video, image folder, bag or the synthetic scene.

Publishes ``/stereo/left/image_raw`` and ``/stereo/right/image_raw`` (sensor_msgs/Image,
``bgr8`` or ``mono8`` as captured) and ``/stereo/left/camera_info``,
``/stereo/right/camera_info``, all four with the pair's capture stamp. The frames come from
:mod:`mocap_ros.core.stereo_sources` (bags: :mod:`mocap_ros.core.bag_source`); the
calibration from the bag's camera_info topics or the synthetic rig when the source has one,
else from the camera_info YAML files
(``left_camera_info_url`` / ``right_camera_info_url``: a path, a ``file://`` or
``package://<package>/<path>`` URL as camera_info_manager takes, or empty for
``config/stereo_left.yaml`` / ``config/stereo_right.yaml``). Frames of another size than the
calibration but the same aspect ratio get the calibration scaled to them. ``/diagnostics``
says what the source does: publishing, skipping frames (and why), waiting, or ended.

A timer publishes at the source rate (``rate`` > 0 overrides it); a bag plays with its
recorded timing divided by ``rate_factor``, and a replay that falls behind moves the rest of
its schedule instead of catching up in a burst that subscribers' queues would drop. When a
finite source (video, folder, bag without ``loop``) ends, the node logs it and stops
publishing; it stays alive (as a camera driver that lost its camera would) unless
``exit_at_end`` is true, in which case it shuts down cleanly (exit code 0, once the last frames
have had :data:`~mocap_ros.ros.runner.DRAIN_S` to reach their readers). A
source that cannot be opened stops the node at start with one error line.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.publisher import Publisher
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image

from mocap_ros.config_paths import resolve_url
from mocap_ros.core.bag_source import BagSource
from mocap_ros.core.camera_info import StereoCalibration, load_stereo_calibration
from mocap_ros.core.publish_rate import PublishRate
from mocap_ros.core.replay_clock import ReplayClock
from mocap_ros.core.stamp_pairing import PAIRING_MODES
from mocap_ros.core.stereo_sources import (
    CameraSource,
    FrameError,
    ImageFolderSource,
    SourceError,
    StereoFrame,
    StereoSource,
    SyntheticSource,
    VideoSource,
)
from mocap_ros.core.synth.gestures import gesture_names
from mocap_ros.ros import qos
from mocap_ros.ros.camera_info_msg import calibration_to_msg, restamped
from mocap_ros.ros.diagnostics import DiagnosticsReporter, key_values
from mocap_ros.ros.frame_failures import describe_failure, log_frame_failure
from mocap_ros.ros.image_conversion import array_to_image
from mocap_ros.ros.params import ParamSpec, ValidatedNode, load_defaults
from mocap_ros.ros.runner import request_exit, run_node
from mocap_ros.ros.stamps import ns_to_stamp
from mocap_ros.ros.steady_timer import create_steady_timer
from mocap_ros.ros.subscriber_gate import GATE_PARAMS, SubscriberGate, parse_wanted

NODE_NAME = 'stereo_driver'
SOURCES = ('camera', 'video', 'images', 'bag', 'synthetic')

PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('source', 'where pairs come from', choices=SOURCES, read_only=True),
    ParamSpec('rate', 'publishing rate, Hz (0 = the source rate: fps, the video file rate or '
              'the bag timing)', 0.0, 1000.0, read_only=True),
    ParamSpec('loop', 'restart video, folder and bag sources at their end', read_only=True),
    ParamSpec('exit_at_end', 'shut the node down when a finite source ends', read_only=True),
    *GATE_PARAMS,
    ParamSpec('wait_settle_s', 'after the subscribers of wait_for_subscribers matched, hold '
              'the first pair this much longer: their own side of the match can lag', 0.0,
              60.0, read_only=True),
    ParamSpec('width', 'camera/synthetic image width, px (per camera)', 16, 4096,
              read_only=True),
    ParamSpec('height', 'camera/synthetic image height, px', 16, 4096, read_only=True),
    ParamSpec('fps', 'camera/images/synthetic frame rate, Hz', 0.1, 1000.0, read_only=True),
    ParamSpec('left_device', 'camera: left (or side-by-side) device, index or path',
              read_only=True),
    ParamSpec('right_device', 'camera: right device (empty = left_device is side by side)',
              read_only=True),
    ParamSpec('camera_fourcc', 'camera: pixel format asked for, e.g. MJPG (two webcams on one '
              'USB bus often need it); empty = the driver default', read_only=True),
    ParamSpec('left_video', 'video: left (or side-by-side) file', read_only=True),
    ParamSpec('right_video', 'video: right file (empty = left_video is side by side)',
              read_only=True),
    ParamSpec('image_folder', 'images: folder of left/right pairs', read_only=True),
    ParamSpec('left_pattern', 'images: glob of left images in the folder', read_only=True),
    ParamSpec('right_pattern', 'images: glob of right images in the folder', read_only=True),
    ParamSpec('bag_path', 'bag: rosbag2 folder or file (sqlite3 or MCAP)', read_only=True),
    ParamSpec('left_topic', 'bag: left image topic, sensor_msgs/Image or CompressedImage (a '
              'topic the bag lacks is read from its /compressed topic when it has that)',
              read_only=True),
    ParamSpec('right_topic', 'bag: right image topic (as left_topic)', read_only=True),
    ParamSpec('bag_pairing', 'bag: pair left and right by equal stamp (exact), by nearest '
              'stamp (approximate: cameras stamped one by one), or auto: exact when at least '
              'half the frames have an equal stamp', choices=PAIRING_MODES, read_only=True),
    ParamSpec('bag_pairing_tolerance_s', 'bag, approximate pairing: largest stamp '
              'difference paired (0 = half the frame period)', 0.0, 10.0, read_only=True),
    ParamSpec('left_info_topic', 'bag: left camera_info topic (used when present)',
              read_only=True),
    ParamSpec('right_info_topic', 'bag: right camera_info topic', read_only=True),
    ParamSpec('rate_factor', 'bag: playback speed relative to the recording', 0.01, 100.0,
              read_only=True),
    ParamSpec('synthetic_gesture', 'synthetic: gesture name', choices=gesture_names(),
              read_only=True),
    ParamSpec('synthetic_seed', 'synthetic: seed of textures and noise', 0, 2**31 - 1,
              read_only=True),
    ParamSpec('left_camera_info_url', 'left camera_info YAML: path, file:// or package:// URL '
              '(empty = package default; given, it replaces a bag\'s camera_info)',
              read_only=True),
    ParamSpec('right_camera_info_url', 'right camera_info YAML: path, file:// or package:// '
              'URL (empty = package default)', read_only=True),
    ParamSpec('publish_clock', 'publish /clock (rosgraph_msgs/Clock) with each pair\'s stamp, '
              'as ros2 bag play --clock does, for tools run with use_sim_time when replaying '
              'recorded stamps', read_only=True),
    ParamSpec('left_frame_id', 'frame id of the left images', read_only=True),
    ParamSpec('right_frame_id', 'frame id of the right images', read_only=True),
    ParamSpec('diagnostics_period_s', 'period of /diagnostics, s', 0.1, 60.0),
)

_WARN_PERIOD_S = 2.0
_MAX_SKIPPED_IN_A_ROW = 1000


def _own_calibration_given(p: dict[str, Any]) -> bool:
    """Whether calibration files were given (both cameras', or neither: ValueError for one)."""
    given = [name for name in ('left_camera_info_url', 'right_camera_info_url') if p[name]]
    if len(given) == 1:
        other = ({'left_camera_info_url', 'right_camera_info_url'} - set(given)).pop()
        # The other camera would take the synthetic rig's file: a rig that does not exist.
        raise ValueError(f'{given[0]} is set but {other} is not: a stereo calibration needs '
                         'both cameras\' files (mocap_calibrate writes both)')
    return bool(given)


def open_source(p: dict[str, Any], own_calibration: bool) -> StereoSource:
    """Open the source the parameters describe (SourceError, a ValueError, if impossible).

    ``own_calibration``: calibration files were given, and replace a bag's camera_info.
    """
    kind = p['source']
    needed = {'video': 'left_video', 'images': 'image_folder', 'bag': 'bag_path'}.get(kind)
    if needed is not None and not str(p[needed]).strip():
        # Empty, it would name the current directory.
        raise SourceError(f'source {kind} needs {needed} (-p {needed}:=PATH)')
    if kind == 'camera':
        return CameraSource(str(p['left_device']), str(p['right_device']), int(p['width']),
                            int(p['height']), float(p['fps']), str(p['camera_fourcc']))
    if kind == 'video':
        return VideoSource(p['left_video'], p['right_video'], bool(p['loop']))
    if kind == 'images':
        return ImageFolderSource(p['image_folder'], p['left_pattern'], p['right_pattern'],
                                 float(p['fps']), bool(p['loop']))
    if kind == 'bag':
        return BagSource(p['bag_path'], p['left_topic'], p['right_topic'],
                         p['left_info_topic'], p['right_info_topic'], float(p['rate_factor']),
                         bool(p['loop']), p['bag_pairing'],
                         float(p['bag_pairing_tolerance_s']), use_camera_info=not own_calibration)
    return SyntheticSource(int(p['width']), int(p['height']), p['synthetic_gesture'],
                           int(p['synthetic_seed']), float(p['fps']))


class StereoDriverNode(ValidatedNode):
    """Publishes the pairs of a :class:`StereoSource` with their camera_info."""

    #: Never changes a message it published or received (mocap_ros.ros.intra_process).
    INTRA_PROCESS_SAFE: ClassVar[bool] = True
    #: Renamed on 2026-12-24 (one name, one meaning across the nodes).
    RENAMED_PARAMS: ClassVar[Mapping[str, str]] = {
        'bag_pairing_tolerance_seconds': 'bag_pairing_tolerance_s'}

    def __init__(self, cli_args: Sequence[str] | None = None) -> None:
        super().__init__(NODE_NAME, cli_args=list(cli_args) if cli_args else None)
        p = self.declare_validated(PARAMS, load_defaults(NODE_NAME), self._apply_params)
        self._frame_ids = (p['left_frame_id'], p['right_frame_id'])
        self._exit_at_end = bool(p['exit_at_end'])
        wanted = parse_wanted(p['wait_for_subscribers'])
        own_calibration = _own_calibration_given(p)
        self._source = open_source(p, own_calibration)
        try:
            calibration = self._calibration(p, own_calibration)
            pubs = self._create_publishers(p)
            self._gate = SubscriberGate(self, {pub.topic_name: pub for pub in pubs}, wanted,
                                        float(p['wait_timeout_s']), lambda: None,
                                        settle_s=float(p['wait_settle_s']))
        except ValueError:
            self._source.close()
            raise
        self._calibrations: dict[tuple[int, int], StereoCalibration] = {
            calibration.size: calibration}
        self._info_msgs: dict[tuple[int, int], tuple[CameraInfo, CameraInfo]] = {}
        rate = float(p['rate'])
        self._replay = p['source'] == 'bag' and rate <= 0.0
        period = 1.0 / (rate if rate > 0.0 else self._source.rate_hz)
        self._replay_clock = ReplayClock()
        self._pending: StereoFrame | None = None
        self.published = 0
        self.skipped = 0
        #: The source gave no usable pair at all (the process then exits 1).
        self.failed = False
        self._last_skip = ''
        self._skipped_in_a_row = 0
        self._source_kind = str(p['source'])
        self._frame_period_s = period
        self._last_published_s = time.monotonic()  # (the start, before the first pair)
        self._rate = PublishRate()
        self._ended = False
        self._reported = (0, 0)  # published, skipped at the last diagnostics
        self._diagnostics = DiagnosticsReporter(self, float(p['diagnostics_period_s']),
                                                self._diagnostic_status)
        self._timer = create_steady_timer(self, period, self._on_timer)
        self.get_logger().info(
            f'stereo_driver: {p["source"]} source, '
            + ('recorded timing' if self._replay else f'{1.0 / period:.1f} Hz')
            + f', calibration {calibration.size[0]}x{calibration.size[1]}, '
            f'baseline {calibration.baseline_m:.4f} m')

    def _apply_params(self, values: dict[str, Any], changed: dict[str, Any]) -> None:
        """Make a run-time change take effect: the diagnostics period (the rest is read-only)."""
        if 'diagnostics_period_s' in changed:
            self._diagnostics.period_s = float(values['diagnostics_period_s'])

    def _calibration(self, p: dict[str, Any], own_calibration: bool) -> StereoCalibration:
        """Say what the source noted; the calibration of its pairs, and where it came from."""
        for note in self._source.notes:
            self.get_logger().info(note)
        for warning in self._source.warnings:
            self.get_logger().warning(warning)
        if isinstance(self._source, ImageFolderSource) and not self._source.paired_by_name:
            self.get_logger().warning(
                f'no left and right image names in common ({p["left_pattern"]} / '
                f'{p["right_pattern"]}): pairing the files in order')
        calibration = self._source.calibration or load_stereo_calibration(
            resolve_url(p['left_camera_info_url'], 'stereo_left.yaml'),
            resolve_url(p['right_camera_info_url'], 'stereo_right.yaml'))
        if p['source'] == 'bag' and own_calibration:
            self.get_logger().info('calibration from left_camera_info_url and '
                                   'right_camera_info_url (the bag\'s camera_info is not read)')
        if self._source.calibration is None and p['source'] != 'synthetic' \
                and not own_calibration:
            missing = getattr(self._source, 'missing_info_topics', [])
            lacking = (f'the bag has no camera_info on {" and ".join(missing)}'
                       if p['source'] == 'bag' else 'no camera_info URL given')
            self.get_logger().warning(
                f'{lacking}: using the package\'s calibration of the synthetic rig '
                '(config/stereo_left.yaml, stereo_right.yaml), so 3D positions are only right '
                'for a camera of that geometry; set left_camera_info_url and '
                'right_camera_info_url (mocap_calibrate writes both)')
        return calibration

    def _create_publishers(self, p: dict[str, Any]) -> list[Publisher]:
        """The four camera publishers (left, right, their camera_info) and /clock if wanted."""
        topics = ((Image, 'stereo/left/image_raw'), (Image, 'stereo/right/image_raw'),
                  (CameraInfo, 'stereo/left/camera_info'),
                  (CameraInfo, 'stereo/right/camera_info'))
        pubs = [self.create_publisher(kind, topic, **qos.overridable(qos.IMAGE_PUB_QOS))
                for kind, topic in topics]
        self._left_pub, self._right_pub, self._left_info_pub, self._right_info_pub = pubs
        # /clock as rosbag2's player publishes it: reliable, keep the last 1.
        self._clock_pub = (self.create_publisher(Clock, '/clock', 1)
                           if p['publish_clock'] else None)
        return pubs

    def _read(self) -> tuple[StereoFrame | None, bool]:
        """Return (frame or None at the end, whether a bad frame was skipped instead)."""
        try:
            frame = self._source.read()
        except FrameError as exc:
            self._skip(str(exc), exc.notable)
            return None, True
        if frame is not None and self._skipped_in_a_row:
            if self._skipped_in_a_row > 1:
                self.get_logger().info(f'frames again after {self._skipped_in_a_row} skipped')
            self._skipped_in_a_row = 0
        return frame, False

    def _count_skip(self, reason: str) -> None:
        self.skipped += 1
        self._skipped_in_a_row += 1
        self._last_skip = reason

    def _skip(self, reason: str, notable: bool = False) -> None:
        self._count_skip(reason)
        if notable:  # a change of the source's state: said every time
            self.get_logger().warning(f'frame skipped: {reason}')
        else:
            self.get_logger().warning(f'frame skipped: {reason}',
                                      throttle_duration_sec=_WARN_PERIOD_S)

    def _read_good(self) -> StereoFrame | None:
        """Read past bad frames (a replay keeps its schedule from the next good one)."""
        for _ in range(_MAX_SKIPPED_IN_A_ROW):
            frame, skipped = self._read()
            if not skipped:
                return frame
        self.get_logger().error(f'{_MAX_SKIPPED_IN_A_ROW} bad frames in a row')
        return None

    def _on_timer(self) -> None:
        try:
            self._tick()
        except Exception as exc:  # never let one frame take the node (or its container) down
            self._count_skip(describe_failure(exc))
            log_frame_failure(self, 'a frame', exc)

    def _tick(self) -> None:
        if not self._gate.is_open:  # hold the first pair until the graph has matched
            return
        if self._replay:
            frame = self._pending if self._pending is not None else self._read_good()
            self._pending = None
        else:
            frame, skipped = self._read()
            if skipped:  # a timer-paced source just waits for its next tick
                return
        if frame is None:
            self._finish()
            return
        if self._replay:
            self._keep_pace(frame)
        self._publish(frame)
        if self._replay:
            self._schedule_next()

    def _keep_pace(self, frame: StereoFrame) -> None:
        clock = self._replay_clock
        delay_s = clock.sending(frame.play_offset_s or 0.0, time.monotonic())
        if delay_s:
            self.get_logger().warning(clock.delay_note(delay_s),
                                      throttle_duration_sec=_WARN_PERIOD_S)

    def _schedule_next(self) -> None:
        self._pending = self._read_good()
        if self._pending is None:
            self._finish()
            return
        now = time.monotonic()
        due = self._replay_clock.due_s(self._pending.play_offset_s or 0.0, now)
        self._timer.timer_period_ns = max(int((due - now) * 1e9), 100_000)
        self._timer.reset()

    def _calibration_for(self, width: int, height: int) -> StereoCalibration | None:
        size = (width, height)
        if size not in self._calibrations:
            base = next(iter(self._calibrations.values()))
            try:
                self._calibrations[size] = base.scaled(width, height)
            except ValueError as exc:
                self._skip(str(exc))
                return None
            self.get_logger().warning(
                f'frames are {width}x{height}: the calibration of {base.size[0]}x{base.size[1]} '
                'is scaled to them; right only if the camera was calibrated at another '
                'resolution of the same field of view (else give its own calibration)')
        return self._calibrations[size]

    def _publish(self, frame: StereoFrame) -> None:
        height, width = frame.left.shape[:2]
        calibration = self._calibration_for(width, height)
        if calibration is None:
            return
        infos = self._info_msgs.get((width, height))
        if infos is None:
            infos = (calibration_to_msg(calibration.left, ns_to_stamp(0), self._frame_ids[0]),
                     calibration_to_msg(calibration.right, ns_to_stamp(0), self._frame_ids[1]))
            self._info_msgs[(width, height)] = infos
        stamp = ns_to_stamp(frame.stamp_ns)
        if self._clock_pub is not None:  # before the images, so their stamp is not ahead
            self._clock_pub.publish(Clock(clock=stamp))
        encoding = 'mono8' if frame.left.ndim == 2 else 'bgr8'
        left = array_to_image(frame.left, encoding, stamp, self._frame_ids[0])
        right = array_to_image(frame.right, encoding, stamp, self._frame_ids[1])
        self._left_pub.publish(left)
        self._right_pub.publish(right)
        self._left_info_pub.publish(restamped(infos[0], stamp))
        self._right_info_pub.publish(restamped(infos[1], stamp))
        self.published += 1
        self._last_published_s = time.monotonic()
        self._rate.published(self._last_published_s)

    def _finish(self) -> None:
        self._timer.cancel()
        self._ended = True
        then = 'shutting down' if self._exit_at_end else 'no more frames will be published'
        if self._source.end_note:
            self.get_logger().warning(self._source.end_note)
        if self.published == 0 and self.skipped:
            self.failed = True  # the process exits 1 (mocap_ros.ros.runner)
            self.get_logger().error(
                f'source ended without a usable pair: all {self.skipped} were skipped (the last: '
                f'{self._last_skip}); {then}')
        else:
            skipped = f', {self.skipped} skipped' if self.skipped else ''
            self.get_logger().info(f'source ended after {self.published} pairs{skipped}; {then}')
        if self._exit_at_end:
            request_exit(self)

    def _diagnostic_status(self) -> DiagnosticStatus:
        published, skipped = self._reported
        self._reported = (self.published, self.skipped)
        now = time.monotonic()
        rate_hz = self._rate.reading()
        status = DiagnosticStatus(name=self.diagnostic_name('stereo source'),
                                  hardware_id=self._source_kind, level=DiagnosticStatus.OK,
                                  message='publishing')
        if self.failed:
            status.level = DiagnosticStatus.ERROR
            status.message = f'source ended without a usable pair (the last: {self._last_skip})'
        elif self._ended:
            status.message = f'source ended after {self.published} pairs'
        elif not self._gate.is_open:
            status.level = DiagnosticStatus.STALE
            status.message = 'waiting for the subscribers of wait_for_subscribers'
        elif self.skipped > skipped and self.published == published:
            status.level = DiagnosticStatus.WARN
            status.message = f'every frame skipped since the last report: {self._last_skip}'
        elif self.published == published and (
                now - self._last_published_s > 2.0 * self._frame_period_s):
            status.level = DiagnosticStatus.WARN
            status.message = 'no pair published since the last report'
            rate_hz = 0.0
        status.values = key_values({
            'source': self._source_kind,
            'pairs_published': self.published,
            'frames_skipped': self.skipped,
            'last_skip': self._last_skip,
            # Against rate_hz_wanted, a source that cannot keep up (under load, a synthetic
            # scene at 27 of its 30 fps) shows here: it skips no frame, it just falls behind.
            'rate_hz': '' if rate_hz is None else f'{rate_hz:.1f}',
            'rate_hz_wanted': f'{1.0 / self._frame_period_s:.1f}',
        })
        return status

    def destroy_node(self) -> None:
        """Release the source with the node."""
        self._source.close()
        super().destroy_node()


#: The node class, for :mod:`mocap_ros.ros.container`.
NODE_CLASS = StereoDriverNode


def main(args: Sequence[str] | None = None) -> int:
    """Run the stereo_driver node."""
    return run_node(StereoDriverNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
