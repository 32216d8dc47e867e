"""attention node: rectified left image + disparity -> 3D head and hands (paper section 2.1).

Subscribes ``/stereo/left/image_rect`` (bgr8, rgb8, or mono8: the head only, as hands are
found by their skin colour; said once in the log), ``/stereo/disparity``
(stereo_msgs/DisparityImage, 32FC1), ``/stereo/confidence`` (mono8 0..255 or 32FC1 0..1;
with ``use_confidence`` false it is not subscribed, for disparity sources that have none, such
as stereo_image_proc) and ``/stereo/left/camera_info``, paired by identical capture stamp.
Publishes
``/mocap/head``, ``/mocap/left_hand``, ``/mocap/right_hand`` (PointStamped in the image's
frame, the left rectified optical frame; a region not found is not published),
``/mocap/attention/image`` (only with subscribers, rate-limited) and ``/diagnostics``. All the
work is done by :class:`mocap_ros.core.attention.AttentionProcessor`: the face is searched for
as soon as the image comes (:meth:`~mocap_ros.core.attention.AttentionProcessor.find_head`),
so on a second core it runs while the disparity node still matches the frame, whose image it
publishes first; the rest waits for the frame's other inputs.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, NamedTuple

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped
from rclpy.subscription import Subscription
from sensor_msgs.msg import CameraInfo, Image
from stereo_msgs.msg import DisparityImage

from mocap_ros.core.arrival_watch import ArrivalWatch
from mocap_ros.core.attention import (
    STAGES,
    AttentionParams,
    AttentionProcessor,
    AttentionResult,
    HeadObservation,
    InputError,
)
from mocap_ros.core.camera_info import delivered_projection, roi_of
from mocap_ros.core.face import FaceParams
from mocap_ros.core.figures import draw_attention
from mocap_ros.core.hands import HandParams
from mocap_ros.core.opencv_threads import set_opencv_threads
from mocap_ros.core.region_depth import DEPTH_METHODS, RegionDepthParams
from mocap_ros.core.silhouette import SilhouetteParams
from mocap_ros.core.skin import SkinParams
from mocap_ros.core.stamp_sync import ExactTimeSynchronizer
from mocap_ros.core.tracking import TrackParams
from mocap_ros.core.triangulation import Point3, StereoCamera, depth_step_m
from mocap_ros.ros import qos
from mocap_ros.ros.diagnostics import DiagnosticsReporter, key_values
from mocap_ros.ros.frame_failures import describe_failure, log_frame_failure
from mocap_ros.ros.image_conversion import ImageConversionError, array_to_image, image_to_array
from mocap_ros.ros.input_publishers import unpublished_note
from mocap_ros.ros.params import ParamSpec, ValidatedNode, load_defaults
from mocap_ros.ros.runner import run_node
from mocap_ros.ros.stamps import stamp_to_ns
from mocap_ros.ros.subscriber_gate import GATE_PARAMS, SubscriberGate, parse_wanted
from mocap_ros.ros.throttled_publisher import ThrottledPublisher

NODE_NAME = 'attention'


PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('face_scale_factor', 'Viola-Jones pyramid step', 1.01, 2.0),
    ParamSpec('face_min_neighbors', 'cascade detections needed to accept a face', 1, 20),
    ParamSpec('face_tracked_min_neighbors', 'the same near the tracked face (window and size '
              'already bounded by the prediction)', 1, 20),
    ParamSpec('face_min_width_frac', 'smallest face searched while lost, fraction of the image '
              'width', 0.01, 1.0),
    ParamSpec('face_max_distance_m', 'while lost, faces down to the size of one this far away '
              'are searched too, if smaller than face_min_width_frac (needs the focal length of '
              'camera_info; 0: the fraction alone)', 0.0, 50.0),
    ParamSpec('face_max_width_frac', 'largest face searched while lost, fraction of the image '
              'width', 0.05, 1.0),
    ParamSpec('face_skin_candidates', 'while lost, skin blobs searched for a face each frame '
              '(0: none)', 0, 20),
    ParamSpec('face_candidate_tolerance', 'size tolerance of the face search around a skin blob',
              1.05, 4.0),
    ParamSpec('face_full_search_every', 'while the head is lost, search the whole image every N '
              'frames', 1, 100),
    ParamSpec('face_roi_margin', 'tracked search window = predicted face box grown this much',
              1.1, 5.0),
    ParamSpec('face_roi_face_px', 'the tracked window is resized so the face is this wide (px)',
              24.0, 200.0),
    ParamSpec('face_size_tolerance', 'the tracked face may be this factor smaller or larger',
              1.05, 3.0),
    ParamSpec('face_redetect_every', 'while tracked, run the cascade every N frames and follow '
              'the face as a template in between', 1, 30),
    ParamSpec('head_max_unconfirmed', 'frames the head may follow its template without a '
              'cascade detection before it is lost', 0, 300),
    ParamSpec('template_min_score', 'least normalised correlation of the head template', 0.0, 1.0),
    ParamSpec('head_max_motion_face_widths', 'head template search radius per frame, in face '
              'widths', 0.05, 5.0),
    ParamSpec('face_min_width_m', 'a face box narrower than this at its depth is no face (a '
              'face\'s box is about 0.15 m; both 0: no check), m', 0.0, 1.0),
    ParamSpec('face_max_width_m', 'a face box wider than this at its depth is no face (a textured '
              'wall taken for a face; 0: no upper limit), m', 0.0, 5.0),
    ParamSpec('head_depth_offset_m', 'the published head (its centre) lies this far behind the '
              'face surface, m', -0.5, 0.5),
    ParamSpec('hand_depth_offset_m', 'the published hand centre lies this far behind its visible '
              'surface, m', -0.5, 0.5),
    ParamSpec('reach_m', 'relevant disparities: face depth -/+ this (arm reach), m', 0.1, 5.0),
    ParamSpec('band_min_depth_m', 'the band of relevant disparities never reaches nearer than '
              'this, m', 0.05, 5.0),
    ParamSpec('valid_min_disparity', 'disparities below this (or non-finite) are invalid, px',
              0.0, 1000.0),
    ParamSpec('min_confidence', 'pixels less confident than this (0..1) give no disparity',
              0.0, 1.0),
    ParamSpec('face_depth_core', 'central fraction of the face box whose disparity is the '
              "face's", 0.1, 1.0),
    ParamSpec('silhouette_downsample_levels', 'silhouette components found at 1/2^N resolution, '
              'N at most this', 0, 3),
    ParamSpec('silhouette_coarse_face_px', 'and N small enough that the face stays this wide',
              2.0, 100.0),
    ParamSpec('silhouette_close_px', 'closing kernel side at that resolution (<= 1: none)', 0, 15),
    ParamSpec('silhouette_attach_gap_face_widths', 'a band region this close to the '
              'silhouette, in face widths, joins it (a hand whose forearm points at the camera, '
              'unmatched, is cut off from the body)', 0.0, 10.0),
    ParamSpec('silhouette_attach_max_area_faces', 'if no larger than this many face boxes and '
              '10 % nearer than the face (0: none joins)', 0.0, 50.0),
    ParamSpec('skin_learning_rate', 'weight of each detected face in the skin model', 0.0, 1.0),
    ParamSpec('skin_max_sigma', 'Mahalanobis distance in CrCb up to which a pixel is skin',
              0.5, 10.0),
    ParamSpec('skin_min_luma', 'darker pixels (Y, 0..255) are never skin', 0, 255),
    ParamSpec('skin_min_std', 'floor of the skin model standard deviation per axis', 0.5, 50.0),
    ParamSpec('skin_max_std_of_prior', 'ceiling of the learned skin standard deviation per axis, '
              'times the prior\'s (sensor noise and demosaicing widen a face\'s colour); 0: none',
              0.0, 10.0),
    ParamSpec('skin_chroma_blur_px', 'Gaussian window (odd px) smoothing the image before its '
              'colour is read as skin (sensor noise scattered clothing pixels into skin); 0: none',
              0, 15),
    ParamSpec('hand_min_area_face_frac', 'smallest hand blob, fraction of the face box area',
              0.0, 10.0),
    ParamSpec('hand_max_motion_face_widths', 'hand search radius per frame, in face widths',
              0.1, 20.0),
    ParamSpec('hand_face_exclusion', 'the face box grown this much in width is not a hand',
              1.0, 5.0),
    ParamSpec('hand_hair_exclusion', 'nor this many face heights above the face', 0.0, 5.0),
    ParamSpec('hand_neck_exclusion', 'nor this many face heights below the face', 0.0, 5.0),
    ParamSpec('hand_max_misses', 'unmatched frames before a hand is dropped', 0, 100),
    ParamSpec('hand_max_merged_frames', 'frames a hand may share the other hand\'s blob', 0, 1000),
    ParamSpec('depth_method', 'region disparity: robust (weighted median, filtered) or '
              "most_confident (the paper's)", choices=DEPTH_METHODS),
    ParamSpec('depth_full_support_px', 'valid pixels at which a region depth is fully trusted',
              1, 10000),
    ParamSpec('depth_gate_px', 'weakly supported disparity jumps larger than this are rejected',
              0.0, 100.0),
    ParamSpec('queue_size', 'stamps kept while waiting for all the inputs of one: the camera_info '
              'comes straight from the driver, ahead of the disparity node\'s outputs by as many '
              'frames as that node and this one lag (at most their image queue depths), and a '
              'shorter queue drops those frames', 1, 1000, read_only=True),
    ParamSpec('use_confidence', 'take /stereo/confidence; false: a disparity source without one '
              '(stereo_image_proc, a GPU matcher), every valid disparity fully confident',
              read_only=True),
    ParamSpec('attention_image_max_rate_hz', 'maximum rate of /mocap/attention/image, published '
              'only with subscribers (0: off)', 0.0, 1000.0),
    ParamSpec('diagnostics_period_s', 'period of /diagnostics', 0.1, 60.0),
    ParamSpec('opencv_threads', 'OpenCV worker threads of this process (0: OpenCV default); one '
              'costs the least CPU per frame at these image sizes', 0, 16, read_only=True),
    *GATE_PARAMS,
)

#: Node parameters that are not the processor's: the others rebuild the processor when they
#: change at run time (the head and hands are searched afresh, the skin model relearned).
NODE_PARAMS = ('queue_size', 'use_confidence', 'attention_image_max_rate_hz',
               'diagnostics_period_s', 'opencv_threads')
#: Frames without a head for this long are reported in the log (then every REPEAT s).
_HEADLESS_WARN_S = 5.0
_HEADLESS_REPEAT_S = 30.0
_WARN_PERIOD_S = 2.0
# Frames that have not come this long after the node subscribed are said to be missing, and
# frames that came are said to have stopped after this long (or two of their intervals).
_FIRST_FRAME_WAIT_S = 10.0
_FRAME_SILENCE_S = 2.0
#: Depth of one pixel of disparity at the head beyond which hands are unreliable, m (at 640x480
#: with the synthetic rig: 4.2 m; hands 10.7 cm off at 4 m, 25 cm at 4.5 m).
_COARSE_DEPTH_STEP_M = 0.25
_FAR_WARN_PERIOD_S = 10.0
_INPUTS = (
    ('image', Image, 'stereo/left/image_rect'),
    ('disparity', DisparityImage, 'stereo/disparity'),
    ('confidence', Image, 'stereo/confidence'),
    ('camera_info', CameraInfo, 'stereo/left/camera_info'),
)


def attention_params(p: dict[str, Any]) -> AttentionParams:
    """Map the node's flat parameters onto :class:`AttentionParams`."""
    return AttentionParams(
        min_confidence=float(p['min_confidence']),
        face_depth_core=float(p['face_depth_core']),
        face_redetect_every=int(p['face_redetect_every']),
        head_max_unconfirmed=int(p['head_max_unconfirmed']),
        template_min_score=float(p['template_min_score']),
        head_max_motion_face_widths=float(p['head_max_motion_face_widths']),
        face_width_range_m=(float(p['face_min_width_m']), float(p['face_max_width_m'])),
        head_depth_offset_m=float(p['head_depth_offset_m']),
        hand_depth_offset_m=float(p['hand_depth_offset_m']),
        face=FaceParams(
            scale_factor=float(p['face_scale_factor']),
            min_neighbors=int(p['face_min_neighbors']),
            tracked_min_neighbors=int(p['face_tracked_min_neighbors']),
            min_face_frac=float(p['face_min_width_frac']),
            max_distance_m=float(p['face_max_distance_m']),
            max_face_frac=float(p['face_max_width_frac']),
            full_search_every=int(p['face_full_search_every']),
            skin_candidates=int(p['face_skin_candidates']),
            candidate_tolerance=float(p['face_candidate_tolerance']),
            roi_margin=float(p['face_roi_margin']),
            roi_face_px=float(p['face_roi_face_px']),
            size_tolerance=float(p['face_size_tolerance']),
        ),
        skin=SkinParams(
            learning_rate=float(p['skin_learning_rate']),
            max_sigma=float(p['skin_max_sigma']),
            min_luma=int(p['skin_min_luma']),
            min_std=float(p['skin_min_std']),
            max_std_of_prior=float(p['skin_max_std_of_prior']),
            chroma_blur_px=int(p['skin_chroma_blur_px']),
        ),
        silhouette=SilhouetteParams(
            reach_m=float(p['reach_m']),
            min_depth_m=float(p['band_min_depth_m']),
            downsample_levels=int(p['silhouette_downsample_levels']),
            coarse_face_px=float(p['silhouette_coarse_face_px']),
            close_px=int(p['silhouette_close_px']),
            attach_gap_face_widths=float(p['silhouette_attach_gap_face_widths']),
            attach_max_area_faces=float(p['silhouette_attach_max_area_faces']),
        ),
        hands=HandParams(
            min_area_face_frac=float(p['hand_min_area_face_frac']),
            max_motion_face_widths=float(p['hand_max_motion_face_widths']),
            face_exclusion=float(p['hand_face_exclusion']),
            hair_exclusion=float(p['hand_hair_exclusion']),
            neck_exclusion=float(p['hand_neck_exclusion']),
            max_merged_frames=int(p['hand_max_merged_frames']),
            track=TrackParams(max_misses=int(p['hand_max_misses'])),
        ),
        depth=RegionDepthParams(
            method=p['depth_method'],
            min_disparity=float(p['valid_min_disparity']),
            min_confidence=float(p['min_confidence']),
            full_support_px=int(p['depth_full_support_px']),
            gate_px=float(p['depth_gate_px']),
        ),
    )


def camera_from_messages(disparity: DisparityImage, info: CameraInfo,
                         image_size: tuple[int, int] | None = None) -> StereoCamera:
    """Rectified calibration: f and T from the disparity image, fy, cx, cy from P.

    P is that of the delivered image: a camera_info with binning or a region of interest is
    mapped as image_geometry maps it.

    Args:
        disparity: the frame's disparity image.
        info: the left camera_info of the frame.
        image_size: (width, height) of the frame's disparity image; the image the camera_info
            describes (its size, or its region of interest, binned) must be that size. A
            camera_info without a size is not checked.

    Raises:
        InputError: the focal length, baseline or projection matrix is unusable, or the
            camera_info describes an image of another size.

    """
    roi = roi_of(info)
    try:
        P, delivered = delivered_projection(info.width, info.height, info.p, info.binning_x,
                                            info.binning_y, roi)
        camera = StereoCamera(fx=float(disparity.f), fy=float(P[1, 1]), cx=float(P[0, 2]),
                              cy=float(P[1, 2]), baseline_m=float(disparity.t))
    except ValueError as exc:
        raise InputError(f'unusable calibration: {exc}') from exc
    if image_size is not None and delivered is not None and delivered != tuple(image_size):
        reduced = (max(int(info.binning_x), 1), max(int(info.binning_y), 1)) != (1, 1) \
            or any(roi)
        how = ' after its binning and region of interest' if reduced else ''
        raise InputError(f'camera_info describes a {delivered[0]}x{delivered[1]} image{how}, '
                         f'the disparity is {image_size[0]}x{image_size[1]}')
    return camera


class _ObservedImage(NamedTuple):
    """An image_rect message and the head search on it, or why it could not be searched."""

    msg: Image
    head: HeadObservation | None
    error: str = ''


def _focal_of(info: CameraInfo) -> float | None:
    """The rectified fx of the image a camera_info describes (None: not calibrated)."""
    fx = float(info.p[0]) / max(1, int(info.binning_x))
    return fx if math.isfinite(fx) and fx > 0.0 else None


class AttentionNode(ValidatedNode):
    """Thin ROS wrapper around :class:`AttentionProcessor`."""

    #: Never changes a message it published or received (mocap_ros.ros.intra_process).
    INTRA_PROCESS_SAFE: ClassVar[bool] = True
    #: Renamed on 2026-12-24 (one name, one meaning across the nodes).
    RENAMED_PARAMS: ClassVar[Mapping[str, str]] = {
        'sync_queue_size': 'queue_size', 'min_depth_m': 'band_min_depth_m',
        'min_disparity': 'valid_min_disparity'}

    def __init__(self, cli_args: Sequence[str] | None = None) -> None:
        super().__init__(NODE_NAME, cli_args=list(cli_args) if cli_args else None)
        params = self.declare_validated(PARAMS, load_defaults(NODE_NAME), self._apply_params)
        if int(params['opencv_threads']) > 0:
            set_opencv_threads(int(params['opencv_threads']))
        self._processor = AttentionProcessor(attention_params(params))
        self._input_subs: list[Subscription] = []  # set when the gate opens
        self._frame_watch = ArrivalWatch(_FRAME_SILENCE_S, _FIRST_FRAME_WAIT_S)
        self._inputs = tuple(entry for entry in _INPUTS
                             if params['use_confidence'] or entry[0] != 'confidence')
        self._sync: ExactTimeSynchronizer[Any] = ExactTimeSynchronizer(
            len(self._inputs), int(params['queue_size'])
        )
        self._full_confidence: np.ndarray | None = None
        self._frames = 0
        self._skipped = 0
        self._warned_mono = False
        self._headless_since: float | None = None  # monotonic time of the first headless frame
        self._headless_frames = 0
        self._dropped_reported = 0
        self._found = {'head': 0, 'left_hand': 0, 'right_hand': 0}
        self._times: dict[str, list[float]] = {stage: [] for stage in STAGES}
        self._last_error = ''
        self._last_head_source = 'none'
        #: fx of the newest camera_info: the head search on an image that came before its
        #: disparity sizes the faces it looks for with it (mocap_ros.core.face).
        self._focal_hint: float | None = None

        self._pubs = {
            name: self.create_publisher(PointStamped, f'mocap/{name}', qos.RESULT_QOS)
            for name in ('head', 'left_hand', 'right_hand')
        }
        self._image_pub = self.create_publisher(Image, 'mocap/attention/image',
                                                **qos.overridable(qos.IMAGE_PUB_QOS))
        self._images = ThrottledPublisher(self._image_pub,
                                          float(params['attention_image_max_rate_hz']))
        outputs = (*self._pubs.values(), self._image_pub)
        self._gate = SubscriberGate(self, {pub.topic_name: pub for pub in outputs},
                                    parse_wanted(params['wait_for_subscribers']),
                                    float(params['wait_timeout_s']), self._subscribe_inputs)
        self._diagnostics = DiagnosticsReporter(self, float(params['diagnostics_period_s']),
                                                self._diagnostic_status)
        self.get_logger().info(
            f'attention ready: reach {params["reach_m"]} m, depth {params["depth_method"]}'
        )

    def _subscribe_inputs(self) -> None:
        self._frame_watch.start()
        self._input_subs = [
            self.create_subscription(
                msg_type, topic, self._callback(index), **qos.overridable(qos.IMAGE_QOS)
            )
            for index, (_, msg_type, topic) in enumerate(self._inputs)
        ]

    def _apply_params(self, params: dict[str, Any], changed: dict[str, Any]) -> None:
        """Make run-time parameter changes take effect (ValueError refuses them)."""
        if any(name not in NODE_PARAMS for name in changed):
            self._processor = AttentionProcessor(attention_params(params))
        if 'attention_image_max_rate_hz' in changed:
            self._images.max_rate_hz = float(params['attention_image_max_rate_hz'])
        if 'diagnostics_period_s' in changed:
            self._diagnostics.period_s = float(params['diagnostics_period_s'])

    def _callback(self, index: int):  # type: ignore[no-untyped-def]
        def callback(msg: Any) -> None:
            try:
                take(msg)
            except Exception as exc:  # never let one frame take the node (or its container) down
                self._skipped += 1
                self._last_error = describe_failure(exc)
                log_frame_failure(self, 'a frame', exc)

        def take(msg: Any) -> None:
            # The face is searched for as the image comes, while its disparity is matched.
            if isinstance(msg, CameraInfo):
                self._focal_hint = _focal_of(msg)
            entry = self._observe(msg) if index == 0 else msg
            complete = self._sync.add(index, stamp_to_ns(msg.header.stamp), entry)
            if complete is None:
                return
            if len(complete) == len(_INPUTS):
                self._on_frame(*complete)
            else:  # no confidence topic: every valid disparity fully confident
                image, disparity, info = complete
                self._on_frame(image, disparity, None, info)

        return callback

    def _confidence_array(self, confidence: Image | None,
                          disparity: DisparityImage) -> np.ndarray:
        if confidence is not None:
            if confidence.encoding not in ('mono8', '32FC1'):
                raise InputError(
                    f'confidence encoding {confidence.encoding!r} is not mono8 or 32FC1'
                )
            return image_to_array(confidence)
        shape = (int(disparity.image.height), int(disparity.image.width))
        if self._full_confidence is None or self._full_confidence.shape != shape:
            self._full_confidence = np.full(shape, 255, np.uint8)
        return self._full_confidence

    def _observe(self, image: Image) -> _ObservedImage:
        try:
            left = image_to_array(image)
            if image.encoding not in ('bgr8', 'rgb8', 'mono8'):
                raise InputError(f'image_rect encoding {image.encoding!r} is not bgr8/rgb8/mono8')
            if image.encoding == 'rgb8':
                left = np.ascontiguousarray(left[:, :, ::-1])
            observation = self._processor.find_head(left,  # type: ignore[arg-type]
                                                    self._focal_hint)
        except (InputError, ImageConversionError) as exc:
            return _ObservedImage(image, None, str(exc))
        return _ObservedImage(image, observation)

    def _on_frame(self, observed: _ObservedImage, disparity: DisparityImage,
                  confidence: Image | None, info: CameraInfo) -> None:
        image = observed.msg
        try:
            if observed.head is None:
                raise InputError(observed.error)
            if disparity.image.encoding != '32FC1':
                raise InputError(f'disparity encoding {disparity.image.encoding!r} is not 32FC1')
            result = self._processor.locate(
                observed.head,
                image_to_array(disparity.image),  # type: ignore[arg-type]
                self._confidence_array(confidence, disparity),
                camera_from_messages(disparity, info,
                                     (disparity.image.width, disparity.image.height)),
                float(disparity.min_disparity),
            )
        except (InputError, ImageConversionError) as exc:
            self._skipped += 1
            self._last_error = str(exc)
            self.get_logger().warning(
                f'frame skipped: {exc}', throttle_duration_sec=_WARN_PERIOD_S
            )
            return
        if image.encoding == 'mono8' and not self._warned_mono:
            self._warned_mono = True
            self.get_logger().warning(
                'image_rect is mono8: without colour there is no skin model, so only the head '
                'is found, never the hands (stereo cameras in colour are needed for them)')
        self._frames += 1
        self._frame_watch.arrived()
        self._publish(image, result)
        self._publish_image(image, observed.head.image, result)
        self._warn_if_far(result, float(disparity.f) * float(disparity.t))

    def _warn_if_far(self, result: AttentionResult, focal_baseline: float) -> None:
        """Say when the person is so far that one pixel of disparity is a big step in depth."""
        if result.head is None or not focal_baseline > 0.0:
            return
        step_m = depth_step_m(result.head.z, focal_baseline)
        if step_m > _COARSE_DEPTH_STEP_M:
            self.get_logger().warning(
                f'the person is {result.head.z:.1f} m away, where one pixel of disparity is '
                f'{step_m * 100:.0f} cm of depth: hand points are unreliable (tens of cm off); '
                'come nearer, or use larger images or a wider baseline',
                throttle_duration_sec=_FAR_WARN_PERIOD_S)

    def _publish(self, image: Image, result: AttentionResult) -> None:
        # The head closes the frame: published last, it tells the pose generator that the
        # frame's hands, if found, are already there (one DDS port delivers in publish order),
        # so a frame without a hand need not wait long for it.
        points: dict[str, Point3 | None] = {
            'left_hand': result.left_hand, 'right_hand': result.right_hand, 'head': result.head,
        }
        for name, point in points.items():
            if point is None:
                continue
            msg = PointStamped()
            msg.header = image.header
            msg.point.x, msg.point.y, msg.point.z = point.x, point.y, point.z
            self._pubs[name].publish(msg)
            self._found[name] += 1
        for stage in STAGES:
            self._times[stage].append(result.timings_ms.get(stage, 0.0))
        self._last_head_source = result.head_source
        if result.rejected_face is not None:
            self.get_logger().warning(f'face dropped: {result.rejected_face}',
                                      throttle_duration_sec=_WARN_PERIOD_S)
        self._note_headless(result.head is None)

    def _note_headless(self, headless: bool) -> None:
        """Say in the log, not only in /diagnostics, when frames keep coming without a head."""
        if not headless:
            self._headless_since, self._headless_frames = None, 0
            return
        now = time.monotonic()
        if self._headless_since is None:
            self._headless_since = now
        self._headless_frames += 1
        if now - self._headless_since >= _HEADLESS_WARN_S:
            self.get_logger().warning(
                f'no head in the last {self._headless_frames} frames: a face is looked for '
                'frontal, in view, at least 24 px wide and at most face_max_distance_m away',
                throttle_duration_sec=_HEADLESS_REPEAT_S)

    def _publish_image(self, image: Image, left: np.ndarray, result: AttentionResult) -> None:
        if not self._images.due():
            return
        canvas = draw_attention(left, result)
        self._images.publish(
            array_to_image(canvas, 'bgr8', image.header.stamp, image.header.frame_id)
        )

    def _diagnostic_status(self) -> DiagnosticStatus:
        """The status of the frames since the last report (whose counts it starts again)."""
        status = DiagnosticStatus(name=self.diagnostic_name('head and hands'),
                                  hardware_id=NODE_NAME)
        frames = self._frames
        overdue = self._frame_watch.overdue_s(2.0 * self._diagnostics.period_s) is not None
        if frames == 0 and not self._skipped and not overdue and self._frame_watch.came:
            status.level = DiagnosticStatus.OK  # a slow source's next frame is not due yet
            status.message = f'waiting for the next frame (head {self._last_head_source})'
        elif frames == 0 and not self._skipped and not overdue:
            # A replay's driver holds its first pair until the whole graph has matched.
            status.level = DiagnosticStatus.STALE
            status.message = 'no frame yet'
        elif frames == 0:
            status.level = DiagnosticStatus.WARN
            status.message = 'no frame processed' + (
                f' ({self._skipped} skipped: {self._last_error})' if self._skipped else ''
            )
            unpublished = unpublished_note(self, self._input_subs)
            if unpublished:
                status.message += f': {unpublished}'
        elif self._found['head'] == 0:
            status.level = DiagnosticStatus.WARN
            status.message = 'no head found'
        else:
            status.level = DiagnosticStatus.OK
            status.message = f'head {self._last_head_source}'
        values: dict[str, object] = {
            'frames': frames,
            'skipped': self._skipped,
            # Stamps that never got all their inputs (an image lost on the way), this period.
            'incomplete_dropped': self._sync.dropped - self._dropped_reported,
            'head_state': self._last_head_source,
        }
        self._dropped_reported = self._sync.dropped
        for name, count in self._found.items():
            values[f'{name}_found'] = f'{count}/{frames}'
        for stage, times in self._times.items():
            if times:
                values[f'{stage}_ms_median'] = f'{statistics.median(times):.3f}'
        if self._last_error:
            values['last_error'] = self._last_error
        status.values = key_values(values)
        self._frames = self._skipped = 0
        self._found = dict.fromkeys(self._found, 0)
        self._times = {stage: [] for stage in STAGES}
        return status


#: The node class, for :mod:`mocap_ros.ros.container`.
NODE_CLASS = AttentionNode


def main(args: Sequence[str] | None = None) -> int:
    """Run the attention node."""
    return run_node(AttentionNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
