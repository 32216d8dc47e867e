"""The attentional mechanism (paper section 2.1): head and hands in 3D from one stereo frame.

Per frame, in this order:

1. face: Viola-Jones near the tracked head, or when lost around the skin blobs and, less
   often, over the whole image (:mod:`mocap_ros.core.face`). While tracked, the cascade runs every
   ``face_redetect_every`` frames; in between, and when it misses (a turned head), the head
   follows the last detected face as a template within the search window (the paper's
   template tracking), for at most ``head_max_unconfirmed`` frames without a detection;
2. silhouette: the face's disparity (confidence-weighted median of its central pixels) gives
   the band of relevant disparities, and the band's component holding the face is the
   silhouette (:mod:`mocap_ros.core.silhouette`);
3. skin: the skin mask inside the silhouette's box (:mod:`mocap_ros.core.skin`), the model then
   learning from the detected face;
4. hands: the two biggest skin regions inside the silhouette apart from the face, labelled and
   tracked coarse-to-fine (:mod:`mocap_ros.core.hands`, :mod:`mocap_ros.core.tracking`);
5. 3D: each region's disparity (:mod:`mocap_ros.core.region_depth`) and centroid,
   triangulated with the rectified calibration (:mod:`mocap_ros.core.triangulation`).

Step 1 needs the image only: :meth:`AttentionProcessor.find_head` does it, and
:meth:`AttentionProcessor.locate` the rest, so a node can search for the face while the
frame's disparity is still being matched (:meth:`AttentionProcessor.process` does both).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np
import numpy.typing as npt

from mocap_ros.core.face import FACE_BOX_WIDTH_M, Box, FaceDetector, FaceParams
from mocap_ros.core.hands import (
    SIDES,
    Hand,
    HandParams,
    HandTracker,
    Side,
    hand_evidence,
    head_exclusion_box,
)
from mocap_ros.core.region_depth import (
    RegionDepthEstimator,
    RegionDepthParams,
    region_samples,
    weighted_median,
)
from mocap_ros.core.silhouette import (
    Silhouette,
    SilhouetteParams,
    disparity_band,
    extract_silhouette,
)
from mocap_ros.core.skin import SkinModel, SkinParams
from mocap_ros.core.tracking import RegionTrack, TrackParams, match_template
from mocap_ros.core.triangulation import Point3, StereoCamera, triangulate

UInt8Image = npt.NDArray[np.uint8]
HeadSource = Literal['face', 'template', 'none']
STAGES: tuple[str, ...] = ('face', 'silhouette', 'skin', 'hands', 'depth_3d', 'total')


class InputError(ValueError):
    """The frame's images cannot be processed (sizes, types, no valid disparity)."""


@dataclass(frozen=True)
class AttentionParams:
    """Settings of :class:`AttentionProcessor`.

    Attributes:
        min_confidence: pixels below this confidence (0..1) give no disparity.
        face_depth_core: central fraction of the face box whose disparity is the face's.
        head_depth_offset_m: the head point (the head's centre, as the body model's
            ``head_center``) lies this far behind the face surface that stereo sees.
        hand_depth_offset_m: the hand centre lies this far behind the hand's visible surface.
        face_redetect_every: while tracked, the cascade runs every this many frames; the
            frames in between follow the last detected face as a template.
        head_max_unconfirmed: frames the head may follow its template without a cascade
            detection before it is lost.
        template_min_score: least normalised correlation of a template match.
        head_max_motion_face_widths: the template search radius around the predicted head,
            in face widths per frame.
        face_width_range_m: a face box whose width at the face's depth is outside this range
            (metres; a face's box is about ``FACE_BOX_WIDTH_M``) is no face: the head is
            dropped (both 0: no check). A textured wall matched as a face comes out half a
            metre wide.
        face: face detector settings.
        skin: skin model settings.
        silhouette: band and silhouette settings.
        hands: hand tracker settings.
        depth: region depth settings (for head and hands).
        head_track: head track settings.

    """

    min_confidence: float = 0.3
    face_depth_core: float = 0.6
    head_depth_offset_m: float = 0.08
    hand_depth_offset_m: float = 0.02
    face_redetect_every: int = 3
    head_max_unconfirmed: int = 10
    template_min_score: float = 0.6
    head_max_motion_face_widths: float = 0.5
    face_width_range_m: tuple[float, float] = (0.05, 0.30)
    face: FaceParams = field(default_factory=FaceParams)
    skin: SkinParams = field(default_factory=SkinParams)
    silhouette: SilhouetteParams = field(default_factory=SilhouetteParams)
    hands: HandParams = field(default_factory=HandParams)
    depth: RegionDepthParams = field(default_factory=RegionDepthParams)
    head_track: TrackParams = field(default_factory=lambda: TrackParams(max_misses=2))


@dataclass
class AttentionResult:
    """Outcome of one frame.

    Attributes:
        head: head centre in the left rectified optical frame (metres), or None: the face
            box centre's viewing ray at the face's depth plus ``head_depth_offset_m``.
        left_hand: the person's left hand, or None.
        right_hand: the person's right hand, or None.
        head_box: face box in pixels, or None.
        head_source: ``'face'`` (cascade), ``'template'`` (followed) or ``'none'``.
        hands: the hand regions in pixels by side (None: not found).
        silhouette: the silhouette, or None.
        face_disparity: the face's disparity in pixels, or None.
        rejected_face: why the face found in the image was not taken for a head, or None.
        timings_ms: milliseconds per stage (keys :data:`STAGES`).

    """

    head: Point3 | None = None
    left_hand: Point3 | None = None
    right_hand: Point3 | None = None
    head_box: Box | None = None
    head_source: HeadSource = 'none'
    hands: dict[Side, Hand | None] = field(default_factory=lambda: {'left': None, 'right': None})
    silhouette: Silhouette | None = None
    face_disparity: float | None = None
    rejected_face: str | None = None
    timings_ms: dict[str, float] = field(default_factory=dict)

    def hand_point(self, side: Side) -> Point3 | None:
        """Return the 3D point of the person's ``side`` hand."""
        return self.left_hand if side == 'left' else self.right_hand


@dataclass(frozen=True)
class HeadObservation:
    """The head found in one rectified left image (:meth:`AttentionProcessor.find_head`).

    Attributes:
        image: the rectified left image, bgr8 or mono8.
        face: the face box in pixels, or None.
        source: ``'face'`` (cascade), ``'template'`` (followed) or ``'none'``.
        timings_ms: milliseconds of the head search (key ``face``).

    """

    image: UInt8Image
    face: Box | None
    source: HeadSource
    timings_ms: dict[str, float]


_FLOAT32_MAX = float(np.finfo(np.float32).max)


def validate_image(left: npt.NDArray[np.generic]) -> None:
    """Raise :class:`InputError` unless ``left`` is a uint8 grey or BGR image."""
    if left.dtype != np.uint8 or not (
        left.ndim == 2 or (left.ndim == 3 and left.shape[2] == 3)
    ):
        raise InputError(f'left image must be mono8 or bgr8, got {left.dtype}{list(left.shape)}')


def validate_inputs(
    left: npt.NDArray[np.generic],
    disparity: npt.NDArray[np.generic],
    confidence: npt.NDArray[np.generic],
    min_disparity: float,
) -> None:
    """Raise :class:`InputError` unless the three images fit together.

    ``left`` is uint8 grey or BGR, ``disparity`` float32, ``confidence`` uint8 (0..255) or
    float32 (0..1), all the same size, and some disparity is valid.
    """
    validate_image(left)
    if disparity.dtype != np.float32 or disparity.ndim != 2:
        raise InputError(f'disparity must be 32FC1, got {disparity.dtype}{list(disparity.shape)}')
    if confidence.ndim != 2 or confidence.dtype not in (np.uint8, np.float32):
        raise InputError(
            f'confidence must be mono8 or 32FC1, got {confidence.dtype}{list(confidence.shape)}'
        )
    size = left.shape[:2]
    if disparity.shape != size or confidence.shape != size:
        raise InputError(
            f'size mismatch: image {size[1]}x{size[0]}, disparity '
            f'{disparity.shape[1]}x{disparity.shape[0]}, confidence '
            f'{confidence.shape[1]}x{confidence.shape[0]}'
        )
    # Beyond float32's range no float32 disparity reaches the threshold, and below it every
    # finite one does; cast to float32 for the comparison, such a threshold would overflow.
    threshold = max(min_disparity, -_FLOAT32_MAX)
    if threshold > _FLOAT32_MAX or not np.any(disparity >= np.float32(threshold)):
        raise InputError(f'disparity has no valid pixel (none >= {min_disparity})')


class AttentionProcessor:
    """Stateful per-frame head and hand finder; one instance per camera stream."""

    def __init__(self, params: AttentionParams) -> None:
        """Set up every stage.

        Raises:
            ValueError: inconsistent settings (a range whose low end is above its high end).

        """
        low, high = params.face_width_range_m
        if high > 0.0 and low > high:
            raise ValueError(f'face_min_width_m {low} is larger than face_max_width_m {high}')
        self.params = params
        self.face_detector = FaceDetector(params.face)
        self.skin = SkinModel(params.skin)
        self.hand_tracker = HandTracker(params.hands)
        self.head_track = RegionTrack(params.head_track)
        self._head_depth = RegionDepthEstimator(params.depth)
        self._hand_depth = {s: RegionDepthEstimator(params.depth) for s in SIDES}
        self._template: UInt8Image | None = None
        self._unconfirmed = 0
        self._min_disparity = params.depth.min_disparity
        # The last frame's rectified fx: the head search of the next image runs before its
        # camera_info is paired with it, and sizes the smallest face from it.
        self._focal_px: float | None = None

    def process(
        self,
        left_rect: npt.NDArray[np.uint8],
        disparity: npt.NDArray[np.float32],
        confidence: npt.NDArray[np.generic],
        camera: StereoCamera,
        min_disparity: float | None = None,
    ) -> AttentionResult:
        """Find head and hands in one rectified frame: :meth:`find_head`, then :meth:`locate`.

        Args:
            left_rect: rectified left image, bgr8 ``(h, w, 3)`` or mono8 ``(h, w)``; without
                colour there is no skin, so only the head is found.
            disparity: float32 disparity in pixels (invalid: below the minimum or non-finite).
            confidence: uint8 0..255 or float32 0..1 per pixel.
            camera: rectified calibration of the left camera.
            min_disparity: the stream's smallest valid disparity (DisparityImage
                ``min_disparity``), if stricter than ``params.depth.min_disparity``.

        Raises:
            InputError: the images do not fit together (see :func:`validate_inputs`); the
                head tracking is then left as it was.

        """
        lowest = self._lowest_disparity(min_disparity)
        validate_inputs(left_rect, disparity, confidence, lowest)
        return self._locate(self.find_head(left_rect, camera.fx), disparity, confidence, camera,
                            lowest)

    def find_head(self, left_rect: npt.NDArray[np.uint8],
                  focal_px: float | None = None) -> HeadObservation:
        """Look for the head in a rectified left image: the half of a frame that needs no depth.

        A node can run it as soon as the image arrives, while the disparity of the same frame
        is still being matched, and pass its result to :meth:`locate` with that disparity.
        Frames must be observed in capture order, each before the next one is observed.

        ``focal_px``, the rectified camera's fx if known (else that of the last located frame),
        sets the smallest face a lost search looks for (``face_max_distance_m``).

        Raises:
            InputError: the image is not mono8 or bgr8.

        """
        validate_image(left_rect)
        if focal_px is not None and focal_px > 0.0:
            self._focal_px = float(focal_px)
        timings: dict[str, float] = {}
        clock = _Clock(timings)
        colour = left_rect if left_rect.ndim == 3 else None
        grey: UInt8Image = left_rect
        if colour is not None:
            grey = cv2.cvtColor(left_rect, cv2.COLOR_BGR2GRAY)  # type: ignore[assignment]
        face, source = self._find_head(grey, colour)
        clock.lap('face')
        return HeadObservation(image=left_rect, face=face, source=source, timings_ms=timings)

    def _lowest_disparity(self, min_disparity: float | None) -> float:
        lowest = self.params.depth.min_disparity
        if min_disparity is not None and np.isfinite(min_disparity):
            lowest = max(lowest, float(min_disparity))
        return lowest

    def locate(
        self,
        observation: HeadObservation,
        disparity: npt.NDArray[np.float32],
        confidence: npt.NDArray[np.generic],
        camera: StereoCamera,
        min_disparity: float | None = None,
    ) -> AttentionResult:
        """Finish a frame :meth:`find_head` observed: silhouette, skin, hands and 3D points.

        Args:
            observation: the frame's head, from :meth:`find_head`.
            disparity: float32 disparity in pixels (invalid: below the minimum or non-finite).
            confidence: uint8 0..255 or float32 0..1 per pixel.
            camera: rectified calibration of the left camera.
            min_disparity: as in :meth:`process`.

        Raises:
            InputError: the images do not fit together (see :func:`validate_inputs`).

        """
        lowest = self._lowest_disparity(min_disparity)
        validate_inputs(observation.image, disparity, confidence, lowest)
        return self._locate(observation, disparity, confidence, camera, lowest)

    def _locate(
        self,
        observation: HeadObservation,
        disparity: npt.NDArray[np.float32],
        confidence: npt.NDArray[np.generic],
        camera: StereoCamera,
        lowest: float,
    ) -> AttentionResult:
        p = self.params
        self._min_disparity = lowest
        if self._focal_px is None and observation.face is None:
            # The search ran without the focal length, for faces of a tenth of the image
            # width (too coarse for a large image): the next frame searches all of it again.
            self.face_detector.search_whole_image_next()
        self._focal_px = float(camera.fx)
        left_rect = observation.image
        result = AttentionResult(head_box=observation.face, head_source=observation.source)
        result.timings_ms.update(observation.timings_ms)
        clock = _Clock(result.timings_ms)
        colour = left_rect if left_rect.ndim == 3 else None
        face = observation.face

        if face is not None:
            result.face_disparity = self._face_disparity(disparity, confidence, face)
        if face is not None and result.face_disparity is not None:
            result.rejected_face = self._implausible_face(face, result.face_disparity, camera)
            if result.rejected_face is not None:
                self._forget_head()
                face = result.head_box = result.face_disparity = None
                result.head_source = 'none'
        if face is not None and result.face_disparity is not None:
            near, far = disparity_band(
                camera.depth(result.face_disparity), camera.fx, camera.baseline_m,
                p.silhouette.reach_m, p.silhouette.min_depth_m,
            )
            band = (max(near, lowest), far)
            result.silhouette = extract_silhouette(disparity, band, face, p.silhouette)
        clock.lap('silhouette')

        skin = None
        if colour is not None and face is not None and result.silhouette is not None:
            skin = self._skin_mask(colour, result.silhouette.bbox)
            if result.head_source == 'face':
                self._learn_skin(colour, face)
        clock.lap('skin')

        if skin is not None and face is not None and result.silhouette is not None:
            exclude = head_exclusion_box(
                face, p.hands.face_exclusion, p.hands.hair_exclusion, p.hands.neck_exclusion
            )
            evidence = hand_evidence(skin, result.silhouette.mask, exclude)
            result.hands = self.hand_tracker.update(evidence, face)
        else:
            self.hand_tracker.coast()
        clock.lap('hands')

        self._locate_3d(result, disparity, confidence, camera)
        clock.lap('depth_3d')
        result.timings_ms['total'] = clock.total() + observation.timings_ms.get('face', 0.0)
        return result

    def _implausible_face(self, face: Box, face_disparity: float,
                          camera: StereoCamera) -> str | None:
        """Why a face box is too small or large for a face at its depth (None: plausible)."""
        low, high = self.params.face_width_range_m
        if low <= 0.0 and high <= 0.0:
            return None
        width_m = face.w * camera.depth(face_disparity) / camera.fx
        if low <= width_m <= (high if high > 0.0 else np.inf):
            return None
        return (f'a face box {width_m * 100:.0f} cm wide at its depth (a face is about '
                f'{FACE_BOX_WIDTH_M * 100:.0f} cm; face_min_width_m {low}, face_max_width_m '
                f'{high}): not a face, or a false disparity')

    def _forget_head(self) -> None:
        """Lose the head at once: its track, template, depth and the hands that followed."""
        self.head_track.active = False
        self._template = None
        self._head_depth.reset()
        self.hand_tracker.reset()

    def _find_head(
        self, grey: UInt8Image, colour: UInt8Image | None
    ) -> tuple[Box | None, HeadSource]:
        p = self.params
        track = self.head_track
        predicted = track.predicted_box() if track.active else None
        face = None
        source: HeadSource = 'none'
        due = self._unconfirmed + 1 >= p.face_redetect_every
        if predicted is None or due:
            # While lost, the face is first looked for on the skin blobs.
            skin = None
            if predicted is None and colour is not None and p.face.skin_candidates > 0:
                skin = self.skin.segment(self.skin.ycrcb(colour))
            face = self.face_detector.find(grey, predicted, skin, self._focal_px)
            source = 'face'
        template = self._template if self._unconfirmed < p.head_max_unconfirmed else None
        if face is None and predicted is not None and template is not None:
            radius = p.head_max_motion_face_widths * predicted.w
            match = match_template(grey, template, predicted, radius)
            if match is not None and match.score >= p.template_min_score:
                face, source = match.box, 'template'
        if face is None:
            track.coast()
            if not track.active:
                self._forget_head()
            return None, 'none'
        if source == 'face':
            self._unconfirmed = 0
            self._template = _face_template(grey, face)
        else:
            self._unconfirmed += 1
        if track.active:
            track.update(face.center, (face.w, face.h))
        else:
            track.start(face.center, (face.w, face.h))
            self._head_depth.reset()
        return face, source

    def _face_disparity(
        self, disparity: npt.NDArray[np.float32], confidence: npt.NDArray[np.generic], face: Box
    ) -> float | None:
        p = self.params
        height, width = disparity.shape
        slices = face.scaled_about_center(p.face_depth_core).clipped_slices(width, height)
        if slices is None:
            return None
        crop = disparity[slices]
        values, weights = region_samples(
            crop, confidence[slices], np.ones(crop.shape, dtype=bool),
            self._min_disparity, p.min_confidence,
        )
        return weighted_median(values, weights)

    def _skin_mask(self, colour: UInt8Image, box: Box) -> UInt8Image:
        height, width = colour.shape[:2]
        skin = np.zeros((height, width), dtype=np.uint8)
        slices = box.clipped_slices(width, height)
        if slices is not None:
            skin[slices] = self.skin.segment(self.skin.ycrcb(colour[slices]))
        return skin

    def _learn_skin(self, colour: UInt8Image, face: Box) -> None:
        height, width = colour.shape[:2]
        slices = face.clipped_slices(width, height)
        if slices is None:
            return
        rows, cols = slices
        local = face.shifted(-float(cols.start), -float(rows.start))
        self.skin.learn(self.skin.ycrcb(colour[rows, cols]), local)

    def _locate_3d(
        self,
        result: AttentionResult,
        disparity: npt.NDArray[np.float32],
        confidence: npt.NDArray[np.generic],
        camera: StereoCamera,
    ) -> None:
        p = self.params
        height, width = disparity.shape
        if result.head_box is not None:
            core = result.head_box.scaled_about_center(p.face_depth_core)
            slices = core.clipped_slices(width, height)
            if slices is not None:
                crop = disparity[slices]
                d = self._head_depth.estimate(
                    crop, confidence[slices], np.ones(crop.shape, dtype=bool),
                    self._min_disparity,
                )
                if d is not None:
                    u, v = result.head_box.center
                    result.head = triangulate(u, v, d, camera, p.head_depth_offset_m)
        for side in SIDES:
            estimator = self._hand_depth[side]
            if side in self.hand_tracker.acquired:
                estimator.reset()
            hand = result.hands.get(side)
            if hand is None:
                continue
            region = hand.region
            d = estimator.estimate(
                disparity[region.rows, region.cols], confidence[region.rows, region.cols],
                region.mask, self._min_disparity,
            )
            if d is None:
                continue
            point = triangulate(hand.centroid[0], hand.centroid[1], d, camera,
                                p.hand_depth_offset_m)
            if side == 'left':
                result.left_hand = point
            else:
                result.right_hand = point


class _Clock:
    """Milliseconds between successive laps, into a dict."""

    def __init__(self, laps: dict[str, float]) -> None:
        self._laps = laps
        self._start = self._last = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self._laps[name] = (now - self._last) * 1e3
        self._last = now

    def total(self) -> float:
        return (time.perf_counter() - self._start) * 1e3


def _face_template(grey: UInt8Image, face: Box) -> UInt8Image | None:
    x, y = round(face.x), round(face.y)
    w, h = max(1, round(face.w)), max(1, round(face.h))
    height, width = grey.shape
    if x < 0 or y < 0 or x + w > width or y + h > height:
        return None
    return grey[y : y + h, x : x + w].copy()
