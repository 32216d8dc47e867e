"""disparity node: rectified left image, disparity and confidence from a raw stereo pair.

Modelled on stereo_image_proc's disparity node. Subscribes ``/stereo/left/image_raw``,
``/stereo/right/image_raw``, ``/stereo/left/camera_info`` and ``/stereo/right/camera_info``,
paired by identical capture stamp (with ``approximate_sync``, as stereo_image_proc's, the two
cameras by nearest stamp, each image with its own camera_info). The images may be in any
encoding a camera driver publishes (:data:`mocap_ros.core.camera_encodings.CAMERA_ENCODINGS`:
mono8/16, bgr8, rgb8, bgra8, rgba8, Bayer 8/16 bit, YUV 4:2:2), both in the same; they are
decoded as image_proc's debayer node would before rectification. Publishes, with the left
image's stamp and frame id:

* ``/stereo/disparity`` (stereo_msgs/DisparityImage, 32FC1): ``f`` and ``t`` (baseline, m)
  from the right projection matrix, ``min_disparity``/``max_disparity`` of the search,
  ``delta_d`` = 1/16 px (x the matching downsampling), ``valid_window``; invalid pixels hold a
  value below ``min_disparity`` (``min_disparity - 1`` when matching at full size).
* ``/stereo/left/image_rect``: mono8, bgr8 and rgb8 as they came, mono16 as mono8, every other
  colour encoding as bgr8. It is published as soon as it is rectified, before the matching,
  so that attention can search it for the face meanwhile.
* ``/stereo/confidence`` (mono8): per-pixel confidence x 255, 0 where the disparity is invalid
  (see :mod:`mocap_ros.core.disparity` for what it measures).
* ``/diagnostics``: pairs processed and skipped, processing time.

The work is :class:`mocap_ros.core.disparity.DisparityProcessor`; its rectification maps are
rebuilt only when the camera_info content changes. A pair whose images or camera_info are
unusable is skipped with a rate-limited warning.

Where the node shares its executor thread with other nodes (``mocap_container``) and frames
come nearly back to back, the match of a pair runs on a worker thread of its own
(``background_match: auto``; :mod:`mocap_ros.core.ordered_worker`): the shared thread goes on
with the other nodes' work, attention's face search in the image just published among it,
while OpenCV matches with the GIL released. Outputs still leave in frame order, and the node
takes the next pair only while at most two are matching. In a process of its own the node has
nothing else to do meanwhile, and the hand-over would only add a thread wake-up per frame.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Sequence
from typing import Any, ClassVar

import cv2
import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.subscription import Subscription
from sensor_msgs.msg import CameraInfo, Image, RegionOfInterest
from std_msgs.msg import Header
from stereo_msgs.msg import DisparityImage

from mocap_ros.core.arrival_watch import ArrivalWatch
from mocap_ros.core.camera_encodings import decode_camera_image, decoded_encoding
from mocap_ros.core.camera_info import roi_of
from mocap_ros.core.disparity import (
    ALGORITHMS,
    LR_CHECKS,
    PREFILTERS,
    DisparityParams,
    DisparityProcessor,
    DisparityResult,
    RectifiedPair,
    sparse_match_warning,
)
from mocap_ros.core.match_threads import DutyCycleSwitch
from mocap_ros.core.ordered_worker import OrderedWorker
from mocap_ros.core.stamp_sync import (
    JUMP_BACK_NS,
    ApproximateStereoSynchronizer,
    ExactTimeSynchronizer,
)
from mocap_ros.ros import qos
from mocap_ros.ros.camera_info_msg import msgs_to_stereo
from mocap_ros.ros.diagnostics import DiagnosticsReporter, key_values
from mocap_ros.ros.frame_failures import describe_failure, log_frame_failure
from mocap_ros.ros.image_conversion import array_to_image, image_to_array
from mocap_ros.ros.input_publishers import unpublished_note
from mocap_ros.ros.params import ParamSpec, ValidatedNode, load_defaults
from mocap_ros.ros.runner import run_node
from mocap_ros.ros.stamps import stamp_to_ns
from mocap_ros.ros.subscriber_gate import GATE_PARAMS, SubscriberGate, parse_wanted

NODE_NAME = 'disparity'
STREAMS = ('left image', 'right image', 'left camera_info', 'right camera_info')
#: ``background_match`` values: auto (while sharing a thread and busy), always, never
#: (not on/off, which YAML and ``-p`` read as booleans).
BACKGROUND_MODES = ('auto', 'always', 'never')

PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('algorithm', 'bm: block matching (as SVS); sgbm: semi-global', choices=ALGORITHMS),
    ParamSpec('min_disparity', 'smallest disparity searched, px', -256, 256),
    ParamSpec('num_disparities', 'disparity range searched, px (multiple of 16)', 16, 512),
    ParamSpec('min_depth_m', 'nearest depth matched, m: sets the disparity range from the '
              'calibration (0 = use num_disparities)', 0.0, 100.0),
    ParamSpec('max_depth_m', 'with min_depth_m: farthest depth matched, m; farther pixels are '
              'invalid and the range, whose cost grows with it, starts at this depth\'s '
              'disparity (0 = no far limit)', 0.0, 1000.0),
    ParamSpec('block_size', 'matching window, px (odd; bm 5..255, sgbm 1..11)', 1, 255),
    ParamSpec('texture_threshold', 'bm: minimum window texture (0 = off)', 0, 10000),
    ParamSpec('uniqueness_ratio', 'best match must beat the second by this % (0 = off)', 0,
              100),
    ParamSpec('speckle_window_size', 'largest speckle removed, px (0 = no speckle filter)', 0,
              10000),
    ParamSpec('speckle_range', 'disparity step that separates speckles, px (at least 1 with '
              'the filter on)', 0, 64),
    ParamSpec('prefilter_type', 'bm prefilter', choices=PREFILTERS),
    ParamSpec('prefilter_size', 'bm normalized-response window (odd)', 5, 255),
    ParamSpec('prefilter_cap', 'prefilter clip', 1, 63),
    ParamSpec('lr_check', 'left-right check: none, internal (matcher, cheap) or mirrored '
              '(second match, graded confidence)', choices=LR_CHECKS),
    ParamSpec('lr_max_diff', 'largest left-right disagreement kept, px', 0, 64),
    ParamSpec('confidence_texture', 'RMS gradient (grey levels/px) giving texture confidence '
              '0.5', 0.01, 100.0),
    ParamSpec('confidence_disparity_std', 'local disparity std (px) giving smoothness '
              'confidence 0.5', 0.01, 100.0),
    ParamSpec('max_match_width', 'wider images are matched at 1/2 or 1/4 size, for speed '
              '(0 = always full size)', 0, 8192),
    ParamSpec('match_threads', 'threads of the match: 1 costs the least CPU at a camera\'s '
              'rate, 2 is faster back to back, 0 picks per frame from the node\'s load', 0, 2),
    ParamSpec('background_match', 'match on a worker thread, so that the executor thread goes '
              'on with other work: auto does while the node shares its executor with other '
              'nodes and frames come nearly back to back', choices=BACKGROUND_MODES),
    ParamSpec('queue_size', 'incomplete stamps kept while pairing', 1, 100, read_only=True),
    ParamSpec('approximate_sync', 'pair the two cameras by nearest stamp, for cameras that '
              'stamp their frames independently (else identical stamps only)', read_only=True),
    ParamSpec('approximate_sync_tolerance_seconds', 'approximate_sync: largest stamp '
              'difference of a pair (0 = no limit but the nearest frame)', 0.0, 10.0,
              read_only=True),
    ParamSpec('diagnostics_period_s', 'period of /diagnostics, s', 0.1, 60.0),
    *GATE_PARAMS,
)
#: Node parameters that are not the matcher's: the others, changed at run time, rebuild the
#: matcher for the next pair.
NODE_PARAMS = ('queue_size', 'approximate_sync', 'approximate_sync_tolerance_seconds',
               'diagnostics_period_s', 'background_match')
#: Pairs matching or waiting for the worker at most; the node waits before taking another.
_BACKGROUND_DEPTH = 2

_WARN_PERIOD_S = 2.0
# Input silent this long (or two report periods, if longer) after it came is said to have
# stopped: a camera driver that died or paused.
_SILENCE_S = 2.0
# Input that never came is said to be missing after this long: a replay's driver holds its first
# pair until every subscriber of the graph has matched, seconds after this node subscribed.
_NEVER_CAME_S = 10.0
_SILENCE_WARN_PERIOD_S = 10.0
#: Pairs over which the matched fraction is judged, and how often its warning is logged.
_MATCHED_WINDOW = 30
_SPARSE_WARN_PERIOD_S = 10.0


def _info_key(msg: CameraInfo) -> tuple[Any, ...]:
    return (msg.width, msg.height, msg.distortion_model, tuple(msg.d), tuple(msg.k),
            tuple(msg.r), tuple(msg.p), msg.binning_x, msg.binning_y, roi_of(msg))


class DisparityNode(ValidatedNode):
    """Thin ROS wrapper around :class:`DisparityProcessor`."""

    #: Never changes a message it published or received (mocap_ros.ros.intra_process).
    INTRA_PROCESS_SAFE: ClassVar[bool] = True

    def __init__(self, cli_args: Sequence[str] | None = None) -> None:
        super().__init__(NODE_NAME, cli_args=list(cli_args) if cli_args else None)
        p = self.declare_validated(PARAMS, load_defaults(NODE_NAME), self._apply_params)
        self._params = DisparityParams.from_mapping(p)
        self._params.validate()
        self._processor: DisparityProcessor | None = None
        self._info_keys: tuple[Any, ...] | None = None
        self._sync: ExactTimeSynchronizer[Any] | ApproximateStereoSynchronizer[Any]
        if p['approximate_sync']:
            self._sync = ApproximateStereoSynchronizer(
                int(p['queue_size']), int(float(p['approximate_sync_tolerance_seconds']) * 1e9))
        else:
            self._sync = ExactTimeSynchronizer(len(STREAMS), int(p['queue_size']))
        self._disparity_pub = self.create_publisher(DisparityImage, 'stereo/disparity',
                                                    **qos.overridable(qos.IMAGE_PUB_QOS))
        self._rect_pub = self.create_publisher(Image, 'stereo/left/image_rect',
                                               **qos.overridable(qos.IMAGE_PUB_QOS))
        self._confidence_pub = self.create_publisher(Image, 'stereo/confidence',
                                                     **qos.overridable(qos.IMAGE_PUB_QOS))
        self.processed = 0
        self.skipped = 0
        self._last_skip = ''
        self._reported = (0, 0, 0)  # processed, skipped, dropped at the last diagnostics
        self._input_watch = ArrivalWatch(_SILENCE_S, _NEVER_CAME_S)
        self._input_subs: list[Subscription] = []
        self._pending_at_report: set[int] = set()  # stamps waiting at the last diagnostics
        # Matched fraction of the recent pairs: a swapped pair or a wrong calibration shows.
        self._matched: deque[float] = deque(maxlen=_MATCHED_WINDOW)
        self._last_ms = 0.0
        self._background_mode = str(p['background_match'])
        self._worker = OrderedWorker(_BACKGROUND_DEPTH, name='disparity_match')
        self._busy = DutyCycleSwitch()
        self._in_background = False
        outputs = (self._disparity_pub, self._rect_pub, self._confidence_pub)
        self._gate = SubscriberGate(self, {pub.topic_name: pub for pub in outputs},
                                    parse_wanted(p['wait_for_subscribers']),
                                    float(p['wait_timeout_s']), self._subscribe_inputs)
        self._diagnostics = DiagnosticsReporter(self, float(p['diagnostics_period_s']),
                                                self._diagnostic_status)
        params = self._params
        range_text = f'{params.num_disparities} disparities from {params.min_disparity}'
        if params.min_depth_m > 0:
            far = f'to {params.max_depth_m} m' if params.max_depth_m > 0 else 'on'
            range_text = f'disparities for depths from {params.min_depth_m} m {far}'
        self.get_logger().info(
            f'disparity ready: {params.algorithm}, {range_text}, block {params.block_size}, '
            f'left-right check {params.lr_check}, background match {self._background_mode}')

    def _subscribe_inputs(self) -> None:
        self._input_watch.start()
        for index, (kind, topic) in enumerate((
            (Image, 'stereo/left/image_raw'), (Image, 'stereo/right/image_raw'),
            (CameraInfo, 'stereo/left/camera_info'), (CameraInfo, 'stereo/right/camera_info'),
        )):
            self._input_subs.append(self.create_subscription(
                kind, topic, lambda msg, i=index: self._on_message(i, msg),
                **qos.overridable(qos.IMAGE_QOS)))

    def _apply_params(self, values: dict[str, Any], changed: dict[str, Any]) -> None:
        """Make run-time parameter changes take effect (ValueError refuses them)."""
        if 'background_match' in changed:
            self._background_mode = str(values['background_match'])
        if any(name not in NODE_PARAMS for name in changed):
            params = DisparityParams.from_mapping(values)
            params.validate()
            # Parameters that do not fit the camera in use (a window or range wider than its
            # images) are refused now, not found out by skipping every pair.
            rebuilt = (DisparityProcessor(self._processor.calibration, params)
                       if self._processor is not None else None)
            self._worker.drain()  # the pairs matching now finish with the processor they began
            self._params = params
            if self._processor is not None:
                self._processor.close()
            self._processor = rebuilt
            self._info_keys = None
        if 'diagnostics_period_s' in changed:
            self._diagnostics.period_s = float(values['diagnostics_period_s'])

    def _on_message(self, stream: int, msg: Any) -> None:
        self._input_watch.arrived()
        try:
            self._take(stream, msg)
        except Exception as exc:  # never let one pair take the node (or its container) down
            self._fail(exc, 'a stereo pair')

    def _take(self, stream: int, msg: Any) -> None:
        stamp = stamp_to_ns(msg.header.stamp)
        if isinstance(self._sync, ApproximateStereoSynchronizer):
            restarts = self._sync.restarts
            groups = self._sync.add(stream, stamp, msg)
            if self._sync.restarts != restarts:
                self.get_logger().warning(
                    f'{STREAMS[stream]} stamp {stamp} is more than {JUMP_BACK_NS * 1e-9:g} s '
                    'older than the newest: the stamps jumped back, so the pairing starts afresh')
            for group in groups:
                self._on_pair(*group)
            return
        group = self._sync.add(stream, stamp, msg)
        if group is not None:
            self._on_pair(*group)

    def _fail(self, exc: Exception, what: str) -> None:
        """Count a pair lost to an unexpected error, and say so."""
        self.skipped += 1
        self._last_skip = describe_failure(exc)
        log_frame_failure(self, what, exc)

    def _skip(self, reason: str) -> None:
        self.skipped += 1
        self._last_skip = reason
        self.get_logger().warning(f'pair skipped: {reason}', throttle_duration_sec=_WARN_PERIOD_S)

    def _take_stall_report(self) -> str | None:
        """Why no pair was matched since the last report though input came (None: fine).

        Takes the report: the counts it compares against become the current ones, so a second
        call in the same report period says nothing of what the first said.
        """
        counts = (self.processed, self.skipped, self._sync.dropped)
        (processed, skipped, dropped), self._reported = self._reported, counts
        if counts[0] > processed:
            return None
        if counts[1] > skipped:
            return f'every pair skipped since the last report (the last: {self._last_skip})'
        if counts[2] > dropped:
            if isinstance(self._sync, ApproximateStereoSynchronizer):
                return (f'{counts[2] - dropped} left frames found no right frame to pair with '
                        'since the last report (see approximate_sync_tolerance_seconds)')
            lost = counts[2] - dropped
            missing = [STREAMS[i] for i in self._sync.missing_streams()]
            if missing:
                return (f'{lost} stamps dropped since the last report without a complete pair: '
                        f'no {" or ".join(missing)} came with any of them')
            return (f'{lost} stamps dropped since the last report without a complete pair: '
                    'the left and right images and their camera_info must carry the same '
                    'stamp, or set approximate_sync for cameras that stamp their frames '
                    'independently')
        return self._take_waiting_report()

    def _silence_report(self) -> str | None:
        """What to say of input that stopped, or never came (None: it comes, or may yet)."""
        watch = self._input_watch
        silent_s = watch.overdue_s(2.0 * self._diagnostics.period_s)
        if silent_s is None:
            return None
        unpublished = unpublished_note(self, self._input_subs)
        why = f'{unpublished}: is the stereo driver running?' if unpublished else \
            'is the stereo driver running?'
        if not watch.came:
            return f'no image or camera_info came in {silent_s:.0f} s since the start ({why})'
        return f'no image or camera_info has come for {silent_s:.0f} s ({why})'

    def _take_waiting_report(self) -> str | None:
        """Why stamps have waited a whole report period for a missing message (None: none has).

        Input that stopped after a message was lost on its way: nothing newer drops them.
        Takes the report, as :meth:`_take_stall_report` does: the stamps pending now are those
        the next report compares against.
        """
        if not isinstance(self._sync, ExactTimeSynchronizer):
            return None
        pending = set(self._sync.pending_stamps())
        waited, self._pending_at_report = pending & self._pending_at_report, pending
        if not waited:
            return None
        return (f'{len(waited)} stamps wait for a missing image or camera_info since the last '
                'report (lost on their way? large images between processes need the Fast DDS '
                'profile of config/fastdds_localhost.xml in the publisher too)')

    def _processor_for(self, left_info: CameraInfo,
                       right_info: CameraInfo) -> DisparityProcessor | None:
        keys = (_info_key(left_info), _info_key(right_info))
        if self._processor is not None and keys == self._info_keys:
            return self._processor
        self._worker.drain()  # a new calibration: the pairs matching now finish first
        try:
            stereo = msgs_to_stereo(left_info, right_info)
        except ValueError as exc:
            self._skip(f'bad camera_info: {exc}')
            return None
        try:
            if self._processor is None:
                self._processor = DisparityProcessor(stereo, self._params)
            elif self._processor.set_calibration(stereo):
                self.get_logger().info('camera_info changed: rectification maps rebuilt')
            else:
                self._info_keys = keys
                return self._processor
            self.get_logger().info(
                f'calibration {stereo.size[0]}x{stereo.size[1]}, f {stereo.focal_px:.1f} px, '
                f'baseline {stereo.baseline_m:.4f} m: {self._processor.num_disparities} '
                f'disparities from {self._processor.min_disparity}, matched at '
                f'1/{self._processor.downsample} size')
        except ValueError as exc:  # the calibration is valid, the matching does not fit it
            self._skip(f'the disparity parameters do not fit the {stereo.size[0]}x'
                       f'{stereo.size[1]} camera: {exc}')
            return None
        self._info_keys = keys
        return self._processor

    def _on_pair(self, left_msg: Image, right_msg: Image, left_info: CameraInfo,
                 right_info: CameraInfo) -> None:
        start = time.perf_counter()
        processor = self._processor_for(left_info, right_info)
        if processor is None:
            return
        if left_msg.encoding != right_msg.encoding:
            self._skip(f'left is {left_msg.encoding}, right is {right_msg.encoding}')
            return
        try:
            encoding = decoded_encoding(left_msg.encoding)
            left = decode_camera_image(image_to_array(left_msg), left_msg.encoding)
            right = decode_camera_image(image_to_array(right_msg), right_msg.encoding)
            pair = processor.rectify(left, right, rgb=encoding == 'rgb8')
        except ValueError as exc:  # the images' ImageDataError, or the processor's checks
            self._skip(str(exc))
            return
        header = left_msg.header
        # Before matching: attention looks for the face in it while this node matches.
        self._rect_pub.publish(array_to_image(pair.rect_left, encoding, header.stamp,
                                              header.frame_id))
        rectified_s = time.perf_counter() - start
        self._set_background(self._busy.start(start))
        if self._in_background:
            # On auto (0) one thread: the executor thread is the other core's work meanwhile.
            threads = 1 if self._params.match_threads == 0 else None
            self._worker.submit(self._match_and_publish, processor, pair, header, rectified_s,
                                threads)
        else:
            self._worker.drain()  # pairs still matching in the background leave first
            self._match_and_publish(processor, pair, header, rectified_s, None)

    def _set_background(self, busy: bool) -> None:
        if self._background_mode == 'auto':
            background = busy and self._shares_executor()
        else:
            background = self._background_mode == 'always'
        if background != self._in_background and self._background_mode == 'auto':
            self.get_logger().info(
                'matching on a worker thread: this node shares its executor and frames come '
                'nearly back to back' if background else
                'matching on the executor thread again: frames no longer come back to back')
        self._in_background = background

    def _shares_executor(self) -> bool:
        executor = self.executor
        return executor is not None and len(executor.get_nodes()) > 1

    def _match_and_publish(self, processor: DisparityProcessor, pair: RectifiedPair,
                           header: Header, rectified_s: float, threads: int | None) -> None:
        """Match and publish one pair (on the worker thread when matching in the background)."""
        started = time.perf_counter()
        try:
            result = processor.match(pair, threads)
            self._publish(result, header)
        except ValueError as exc:  # a calibration change overtook the pair
            self._skip(str(exc))
            return
        except Exception as exc:  # on the worker it would come back in the next callback
            self._fail(exc, 'matching a stereo pair')
            return
        self._matched.append(result.matched_fraction)
        # The node's own work, not the time the pair waited for the worker.
        work_s = rectified_s + time.perf_counter() - started
        self._busy.finish(work_s)
        self.processed += 1
        self._last_ms = work_s * 1e3

    def _publish(self, result: DisparityResult, header: Header) -> None:
        disparity = DisparityImage()
        disparity.header = header
        disparity.image = array_to_image(result.disparity, '32FC1', header.stamp,
                                         header.frame_id)
        disparity.f = result.focal_px
        disparity.t = result.baseline_m
        x, y, width, height = result.valid_window
        disparity.valid_window = RegionOfInterest(x_offset=x, y_offset=y, width=width,
                                                  height=height)
        disparity.min_disparity = result.min_disparity
        disparity.max_disparity = result.max_disparity
        disparity.delta_d = result.delta_d
        confidence = np.asarray(cv2.convertScaleAbs(result.confidence, alpha=255.0),
                                dtype=np.uint8)
        self._disparity_pub.publish(disparity)
        self._confidence_pub.publish(array_to_image(confidence, 'mono8', header.stamp,
                                                    header.frame_id))

    def _diagnostic_status(self) -> DiagnosticStatus:
        status = DiagnosticStatus(
            name=self.diagnostic_name('stereo matching'), hardware_id='stereo',
            level=DiagnosticStatus.OK if self.processed else DiagnosticStatus.STALE,
            message='matching' if self.processed else 'no stereo pair yet')
        stall = self._take_stall_report()
        silent = self._silence_report()
        matched = float(np.median(self._matched)) if self._matched else None
        sparse = None if matched is None else sparse_match_warning(matched)
        if silent is not None:  # also what the stamps still waiting are waiting for
            status.level = DiagnosticStatus.WARN
            status.message = silent
            self.get_logger().warning(silent, throttle_duration_sec=_SILENCE_WARN_PERIOD_S)
        elif stall is not None:
            status.level = DiagnosticStatus.WARN
            status.message = stall
            self.get_logger().warning(stall, throttle_duration_sec=_WARN_PERIOD_S)
        elif sparse is not None:
            status.level = DiagnosticStatus.WARN
            status.message = sparse
            self.get_logger().warning(f'{sparse} (median of the last {len(self._matched)} '
                                      'pairs)', throttle_duration_sec=_SPARSE_WARN_PERIOD_S)
        values: dict[str, object] = {
            'pairs_processed': self.processed,
            'pairs_skipped': self.skipped,
            'incomplete_dropped': self._sync.dropped,
            'last_processing_ms': f'{self._last_ms:.2f}',
        }
        if matched is not None:
            values['matched_fraction'] = f'{matched:.3f}'
        if self._processor is not None:
            values['match_threads'] = self._processor.match_threads
        values['background_match'] = str(self._in_background).lower()
        status.values = key_values(values)
        return status

    def destroy_node(self) -> None:
        """Stop the match worker and the processor's threads with the node."""
        try:
            self._worker.close()
        except Exception as exc:  # e.g. a publish that the shutdown cut short
            self.get_logger().warning(f'the last pairs matched in the background: {exc}')
        if self._processor is not None:
            self._processor.close()
        super().destroy_node()


#: The node class, for :mod:`mocap_ros.ros.container`.
NODE_CLASS = DisparityNode


def main(args: Sequence[str] | None = None) -> int:
    """Run the disparity node."""
    return run_node(DisparityNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
