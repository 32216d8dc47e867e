"""Dense disparity of a stereo pair with a per-pixel confidence (the paper's SVS stage).

Matching is correlation block matching (``cv2.StereoBM``, the kind of matcher SVS is) or,
optionally, semi-global matching (``cv2.StereoSGBM``). The confidence of a pixel is the
product of three terms in [0, 1], and 0 where the matcher found no disparity:

* texture: ``E / (E + E0)`` with ``E`` the mean squared horizontal Sobel response over the
  matching window and ``E0`` set by ``confidence_texture`` (the RMS gradient, grey levels per
  pixel, that gives 0.5). This is what SVS' "confidence" measures: a window without
  horizontal texture cannot be matched reliably. (Strong texture alone does not make a match
  right: on Middlebury Aloe most errors sit on textured depth edges, hence the next terms.)
* smoothness: ``1 / (1 + var / s^2)`` with ``var`` the variance of the valid disparities in
  the 5x5 neighbourhood and ``s`` = ``confidence_disparity_std``. Correlation windows that
  straddle a depth edge ("foreground fattening") are the matcher's main error and show up as
  a locally unsteady disparity; these are the region-border pixels the paper found to distort
  its depth estimates.
* left-right consistency (``lr_check``): with ``mirrored`` the right image's disparity is
  computed by the same matcher on the mirrored pair; a left pixel whose disparity the right
  image does not confirm within ``lr_max_diff`` px is invalidated, and the term falls linearly
  from 1 (exact agreement) to 0 at ``lr_max_diff + 1`` px. It also stands for uniqueness: an
  ambiguous match (repetitive texture, occlusion) is rarely found again from the other side.
  This doubles the matching work. ``internal`` uses the matcher's own left-right test
  (OpenCV's ``disp12MaxDiff``, derived from the same cost volume at a small extra cost): it
  only gates pixels, so the term is 1 for those kept. ``none`` skips the check. The matcher's
  uniqueness ratio and texture threshold gate pixels in every mode.

Disparity convention (that of stereo_msgs/DisparityImage): float32 pixels, ``d = x_left -
x_right - (cx_left - cx_right)``, depth ``Z = f * T / d``; a pixel is invalid when its value
is below ``DisparityResult.min_disparity`` (invalid pixels hold ``min_disparity - 1``, or
``min_disparity - factor`` when ``max_match_width`` makes the matching downsample by factor).
The processor is not meant for concurrent calls (it reuses work buffers between frames).
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields, replace
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from mocap_ros.core.camera_info import StereoCalibration
from mocap_ros.core.match_threads import MatchThreadChooser
from mocap_ros.core.rectification import StereoRectifier

# OpenCV's stubs type every result as a generic array, so these aliases stay loose.
Image = npt.NDArray[Any]
FloatImage = npt.NDArray[Any]
Disparity16 = npt.NDArray[Any]

ALGORITHMS = ('bm', 'sgbm')
#: Below this fraction of the matchable window with a disparity a pair is most likely not a
#: rectified left/right pair of this rig: the cameras swapped (2.8 % on the synthetic scene,
#: against 79 %), another rig's calibration, or a scene with no texture at all (textured
#: scenes give 40-80 %; Middlebury's Aloe 58 %).
SPARSE_MATCH_FRACTION = 0.10
_SMOOTHNESS_WINDOW = 5
PREFILTERS = ('xsobel', 'normalized_response')
# Not 'off': YAML (PyYAML, and rcl's parameter files) reads a bare off as false.
LR_CHECKS = ('none', 'internal', 'mirrored')


@dataclass(frozen=True)
class DisparityParams:
    """Matcher and confidence settings (the node's defaults live in config/disparity.yaml).

    Attributes:
        algorithm: ``bm`` (block matching) or ``sgbm`` (semi-global).
        min_disparity: smallest disparity searched, px.
        num_disparities: disparity range searched, px (positive multiple of 16); used as is
            when ``min_depth_m`` is 0.
        min_depth_m: nearest depth to match, metres; when positive the disparity range is
            derived from it and the calibration (up to ``f * T / min_depth_m``, the count
            rounded up to a multiple of 16), so one setting fits every image size.
        max_depth_m: with ``min_depth_m``: farthest depth to match, metres; the range then
            starts at that depth's disparity (``f * T / max_depth_m``, rounded down) instead
            of ``min_disparity``, if that is larger. Matching costs time in proportion to
            the range, and farther pixels are marked invalid. 0 = no far limit.
        block_size: matching window side, px (odd, 5..255 for bm, 1..11 for sgbm).
        texture_threshold: bm only: minimum window texture for a match (0 = off).
        uniqueness_ratio: best cost must beat the second best by this percentage (0 = off).
        speckle_window_size: largest blob of differing disparities removed as a speckle
            (0 = no speckle filter).
        speckle_range: disparity step, px, that separates speckle blobs (at least 1 with
            the filter on: 0 makes every blob a speckle).
        prefilter_type: bm only: ``xsobel`` or ``normalized_response``.
        prefilter_size: bm only: normalized-response window (odd, 5..255).
        prefilter_cap: clip of the prefiltered image (1..63).
        lr_check: left-right consistency check: ``none``, ``internal`` or ``mirrored`` (see
            the module docstring).
        lr_max_diff: largest left-right disagreement kept, px.
        confidence_texture: RMS horizontal gradient (grey levels/px) at which the texture
            term of the confidence is 0.5.
        confidence_disparity_std: local disparity standard deviation, px, at which the
            smoothness term of the confidence is 0.5.
        max_match_width: images wider than this are matched at 1/2 or 1/4 of their size
            (the smallest factor that fits, e.g. 640x480 -> 320x240), for speed; 0 = always
            full size. Disparities come back in full-size pixels with delta_d = factor / 16;
            the pixel settings above (disparities, block, speckle range, lr_max_diff) are
            then in matching-size pixels.
        match_threads: 1 matches on the caller's thread only; 2 runs the two matches (left
            and mirrored right) or the two halves of the left match on two threads. Two finish
            sooner when frames come back to back; at a camera's frame rate one costs less CPU
            for about the same time (an idle second core wakes late, on VMs most of all).
            0 (auto) uses two only while frames come nearly back to back
            (:mod:`mocap_ros.core.match_threads`).

    """

    algorithm: str = 'bm'
    min_disparity: int = 0
    num_disparities: int = 64
    min_depth_m: float = 1.0
    max_depth_m: float = 6.0
    block_size: int = 9
    texture_threshold: int = 10
    uniqueness_ratio: int = 10
    speckle_window_size: int = 100
    speckle_range: int = 4
    prefilter_type: str = 'xsobel'
    prefilter_size: int = 9
    prefilter_cap: int = 31
    lr_check: str = 'internal'
    lr_max_diff: int = 1
    confidence_texture: float = 0.5
    confidence_disparity_std: float = 0.5
    max_match_width: int = 320
    match_threads: int = 0

    def validate(self) -> None:
        """Raise ValueError naming the first setting OpenCV would reject."""
        self._validate_types()
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f'algorithm {self.algorithm!r} is not one of {ALGORITHMS}')
        if self.num_disparities <= 0 or self.num_disparities % 16:
            raise ValueError(f'num_disparities {self.num_disparities} must be a positive '
                             'multiple of 16')
        if self.block_size % 2 == 0:
            raise ValueError(f'block_size {self.block_size} must be odd')
        low, high = (5, 255) if self.algorithm == 'bm' else (1, 11)
        if not low <= self.block_size <= high:
            raise ValueError(f'block_size {self.block_size} must be in [{low}, {high}] for '
                             f'{self.algorithm}')
        if self.lr_check not in LR_CHECKS:
            raise ValueError(f'lr_check {self.lr_check!r} is not one of {LR_CHECKS}')
        if self.prefilter_type not in PREFILTERS:
            raise ValueError(f'prefilter_type {self.prefilter_type!r} is not one of '
                             f'{PREFILTERS}')
        if self.prefilter_size % 2 == 0 or not 5 <= self.prefilter_size <= 255:
            raise ValueError(f'prefilter_size {self.prefilter_size} must be odd, in [5, 255]')
        if not 1 <= self.prefilter_cap <= 63:
            raise ValueError(f'prefilter_cap {self.prefilter_cap} must be in [1, 63]')
        for name in ('texture_threshold', 'uniqueness_ratio', 'speckle_window_size',
                     'speckle_range', 'lr_max_diff'):
            if getattr(self, name) < 0:
                raise ValueError(f'{name} must not be negative')
        if self.speckle_range == 0 and self.speckle_window_size > 0:
            # Every blob of equal disparities is then a speckle: the map comes out empty.
            raise ValueError('speckle_range 0 removes every disparity; give at least 1 '
                             '(or speckle_window_size 0: no speckle filter)')
        if self.max_match_width < 0:
            raise ValueError('max_match_width must not be negative (0 = no limit)')
        if self.match_threads not in (0, 1, 2):
            raise ValueError(f'match_threads {self.match_threads} must be 0 (auto), 1 or 2')
        if self.min_depth_m < 0:
            raise ValueError('min_depth_m must not be negative (0 = use num_disparities)')
        if self.max_depth_m < 0:
            raise ValueError('max_depth_m must not be negative (0 = no far limit)')
        if 0 < self.max_depth_m <= self.min_depth_m:
            raise ValueError(f'max_depth_m {self.max_depth_m} must be beyond min_depth_m '
                             f'{self.min_depth_m} (or 0: no far limit)')
        if self.confidence_texture <= 0 or self.confidence_disparity_std <= 0:
            raise ValueError('confidence_texture and confidence_disparity_std must be positive')

    def _validate_types(self) -> None:
        """Each setting has its default's type: OpenCV refuses a float where it takes an int."""
        for field in fields(self):
            value = getattr(self, field.name)
            if isinstance(field.default, str):
                if not isinstance(value, str):
                    raise ValueError(f'{field.name} must be a string, got {value!r}')
            elif isinstance(field.default, int):
                if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                    raise ValueError(f'{field.name} must be an integer, got {value!r}')
            elif (isinstance(value, bool) or not isinstance(value, (int, float, np.number))
                  or not math.isfinite(value)):
                raise ValueError(f'{field.name} must be a finite number, got {value!r}')

    @classmethod
    def from_mapping(cls, values: dict[str, Any]) -> DisparityParams:
        """Build from a mapping holding (at least) every field, e.g. node parameters."""
        return cls(**{f.name: values[f.name] for f in fields(cls) if f.name in values})


@dataclass(frozen=True)
class DisparityResult:
    """Output of one pair.

    Attributes:
        rect_left: rectified left image, same channels and dtype as the input.
        disparity: float32 px (see module docstring); invalid pixels hold
            ``min_disparity - factor`` (``min_disparity - 1`` at full-size matching).
        confidence: float32 in [0, 1], exactly 0 where the disparity is invalid.
        min_disparity: smallest valid disparity value (in ``disparity``'s convention).
        max_disparity: largest valid disparity value.
        delta_d: disparity resolution, px (1/16 x the downsampling factor).
        valid_window: (x, y, width, height) of the region the matcher can fill.
        focal_px: rectified focal length.
        baseline_m: stereo baseline.

    """

    rect_left: Image
    disparity: FloatImage
    confidence: FloatImage
    min_disparity: float
    max_disparity: float
    delta_d: float
    valid_window: tuple[int, int, int, int]
    focal_px: float
    baseline_m: float

    @property
    def valid(self) -> npt.NDArray[np.bool_]:
        """Mask of pixels holding a disparity."""
        return self.disparity >= self.min_disparity

    @property
    def matched_fraction(self) -> float:
        """Fraction of the matchable window (``valid_window``) holding a disparity."""
        x, y, width, height = self.valid_window
        window = self.disparity[y:y + height, x:x + width]
        if window.size == 0:
            return 0.0
        return float(np.count_nonzero(window >= self.min_disparity)) / window.size


@dataclass(frozen=True)
class RectifiedPair:
    """A stereo pair rectified by :meth:`DisparityProcessor.rectify`, not yet matched.

    Attributes:
        rect_left: rectified left image, same channels and dtype as the input.
        gray_left: its grey version.
        gray_right: the rectified right image in grey.
        rectifier: the rectification used (the pair matches only with the same one).
        started: ``time.monotonic()`` when rectification began.

    """

    rect_left: Image
    gray_left: Image
    gray_right: Image
    rectifier: StereoRectifier
    started: float


def sparse_match_warning(fraction: float) -> str | None:
    """What to say when only ``fraction`` of the matchable window matched (None: enough did)."""
    if fraction >= SPARSE_MATCH_FRACTION:
        return None
    return (f'only {100 * fraction:.1f} % of the matchable pixels have a disparity: are the '
            'left and right images swapped, is the calibration that of this rig, is the scene '
            'textured and within the depth range matched?')


def _make_matcher(params: DisparityParams) -> cv2.StereoMatcher:
    matcher = _make_bare_matcher(params)
    matcher.setDisp12MaxDiff(params.lr_max_diff if params.lr_check == 'internal' else -1)
    return matcher


def _make_bare_matcher(params: DisparityParams) -> cv2.StereoMatcher:
    if params.algorithm == 'bm':
        bm = cv2.StereoBM.create(params.num_disparities, params.block_size)
        bm.setMinDisparity(params.min_disparity)
        bm.setTextureThreshold(params.texture_threshold)
        bm.setUniquenessRatio(params.uniqueness_ratio)
        bm.setSpeckleWindowSize(params.speckle_window_size)
        bm.setSpeckleRange(params.speckle_range)
        bm.setPreFilterType(cv2.STEREO_BM_PREFILTER_XSOBEL if params.prefilter_type == 'xsobel'
                            else cv2.STEREO_BM_PREFILTER_NORMALIZED_RESPONSE)
        bm.setPreFilterSize(params.prefilter_size)
        bm.setPreFilterCap(params.prefilter_cap)
        return bm
    area = params.block_size * params.block_size
    return cv2.StereoSGBM.create(
        minDisparity=params.min_disparity, numDisparities=params.num_disparities,
        blockSize=params.block_size, P1=8 * area, P2=32 * area,
        preFilterCap=params.prefilter_cap, uniquenessRatio=params.uniqueness_ratio,
        speckleWindowSize=params.speckle_window_size, speckleRange=params.speckle_range,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)


def _gray(image: Image, rgb: bool) -> Image:
    if image.ndim == 2:
        return image
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY if rgb else cv2.COLOR_BGR2GRAY)


def _check_pair(left: Image, right: Image, size: tuple[int, int]) -> None:
    for side, image in (('left', left), ('right', right)):
        if image.size == 0:
            raise ValueError(f'{side} image is empty')
        if image.dtype != np.uint8:
            raise ValueError(f'{side} image has dtype {image.dtype}, expected uint8')
        if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] not in (1, 3)):
            raise ValueError(f'{side} image shape {image.shape}: expected mono or 3 channels')
        height, width = image.shape[:2]
        if (width, height) != size:
            raise ValueError(f'{side} image is {width}x{height} but the calibration is '
                             f'{size[0]}x{size[1]}')


def matchable_columns(width: int, matching: DisparityParams) -> tuple[int, int]:
    """First and last column (matching size) the matcher can fill in an image this wide."""
    border = matching.block_size // 2
    first = matching.min_disparity + matching.num_disparities + border - 1
    margin = (border + matching.min_disparity if matching.min_disparity >= 0
              else max(border, -matching.min_disparity))
    return first, width - 1 - margin


def _check_fits(size: tuple[int, int], matching: DisparityParams, factor: int) -> None:
    """Raise ValueError if images of ``size`` leave the matcher nothing to match."""
    width, height = size[0] // factor, size[1] // factor
    window = matching.block_size
    if matching.algorithm == 'bm' and matching.prefilter_type == 'normalized_response':
        window = max(window, matching.prefilter_size)
    at = f' at 1/{factor} size' if factor > 1 else ''
    if min(width, height) < window:
        matched = f' ({width}x{height}{at})' if factor > 1 else ''
        raise ValueError(f'{size[0]}x{size[1]} images{matched} are smaller than the {window} px '
                         'matching window')
    first, last = matchable_columns(width, matching)
    if first >= last:
        highest = matching.min_disparity + matching.num_disparities - 1
        raise ValueError(f'{size[0]}x{size[1]} images leave no column to match: disparities '
                         f'{matching.min_disparity}..{highest} and the {window} px window '
                         f'need them wider than {first + width - last} px{at}')


def downsample_factor(width: int, height: int, max_match_width: int) -> int:
    """Smallest factor in (1, 2, 4) bringing ``width`` within ``max_match_width`` (0 = 1).

    The factor must divide the image size; a size it does not divide is matched at the
    largest factor that does.
    """
    factor = 1
    while (max_match_width and width // factor > max_match_width and factor < 4
           and width % (2 * factor) == 0 and height % (2 * factor) == 0):
        factor *= 2
    return factor


class DisparityProcessor:
    """Rectification, matching and confidence for one calibration.

    The rectification maps and matchers are built once; :meth:`set_calibration` rebuilds the
    maps only when the calibration really changed. One processor serves one caller at a time
    (it reuses work buffers between frames), except that :meth:`rectify` may run while another
    thread matches an earlier pair: it only reads the maps. On two threads (``match_threads``
    2, or 0 while frames come nearly back to back) the left and the mirrored right match run
    concurrently (OpenCV releases the GIL), or two halves of the left match otherwise.
    """

    def __init__(self, calibration: StereoCalibration, params: DisparityParams) -> None:
        """Validate both and build the maps and matchers.

        Raises:
            ValueError: invalid calibration or parameters.

        """
        params.validate()
        self.params = params
        self._rectifier = StereoRectifier(calibration)
        self._matching = self._matching_params(calibration)
        self._downsample = self._factor(calibration)
        _check_fits(calibration.size, self._matching, self._downsample)
        self._left_matcher = _make_matcher(self._matching)
        self._right_matcher = _make_matcher(self._matching)
        self._pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix='disparity')
        self._threads = MatchThreadChooser()
        self._grid: tuple[FloatImage, FloatImage] | None = None
        self._buffers: dict[str, FloatImage] = {}
        texture_energy = (8.0 * params.confidence_texture) ** 2  # 3x3 Sobel gain is 8
        self._texture_energy = np.float32(texture_energy)
        self._disparity_variance = np.float32(params.confidence_disparity_std ** 2)

    @property
    def calibration(self) -> StereoCalibration:
        """The calibration in use."""
        return self._rectifier.calibration

    def set_calibration(self, calibration: StereoCalibration) -> bool:
        """Switch to ``calibration``; return whether the maps were rebuilt.

        Raises:
            ValueError: the new calibration is invalid (the old one stays in use).

        """
        if calibration == self._rectifier.calibration:
            return False
        rectifier = StereoRectifier(calibration)
        matching = self._matching_params(calibration)
        factor = self._factor(calibration)
        _check_fits(calibration.size, matching, factor)
        if matching != self._matching or self._downsample != factor:
            self._left_matcher = _make_matcher(matching)
            self._right_matcher = _make_matcher(matching)
            self._matching = matching
        self._rectifier = rectifier
        self._downsample = factor
        return True

    def _factor(self, calibration: StereoCalibration) -> int:
        return downsample_factor(*calibration.size, self.params.max_match_width)

    def _matching_params(self, calibration: StereoCalibration) -> DisparityParams:
        """Return the parameters with the range that ``min_depth_m`` and ``max_depth_m`` set."""
        p = self.params
        if p.min_depth_m <= 0:
            return p
        k = self._factor(calibration)
        focal_baseline = calibration.focal_px * calibration.baseline_m

        def disparity_at(depth_m: float) -> float:  # in matching-size pixels
            return (focal_baseline / depth_m + calibration.cx_offset_px) / k

        smallest = p.min_disparity
        if p.max_depth_m > 0:
            smallest = max(smallest, int(np.floor(disparity_at(p.max_depth_m))))
        largest = disparity_at(p.min_depth_m)
        needed = max(16, int(np.ceil((largest - smallest + 1) / 16.0)) * 16)
        return replace(p, min_disparity=smallest, num_disparities=needed)

    @property
    def downsample(self) -> int:
        """Factor by which images are shrunk for matching with the current calibration."""
        return self._downsample

    @property
    def num_disparities(self) -> int:
        """The disparity range searched with the current calibration."""
        return self._matching.num_disparities

    @property
    def min_disparity(self) -> int:
        """The smallest disparity searched with the current calibration, matching-size px."""
        return self._matching.min_disparity

    def close(self) -> None:
        """Stop the worker threads."""
        self._pool.shutdown(wait=True)

    def valid_window(self) -> tuple[int, int, int, int]:
        """(x, y, width, height) of the pixels the matcher can fill (as stereo_image_proc)."""
        p = self._matching
        k = self._downsample
        width, height = self._rectifier.calibration.size
        width, height = width // k, height // k
        border = p.block_size // 2
        left, right = matchable_columns(width, p)
        top, bottom = border, height - 1 - border
        return left * k, top * k, max(0, right - left) * k, max(0, bottom - top) * k

    def process(self, left: Image, right: Image, rgb: bool = False) -> DisparityResult:
        """Rectify and match one pair: :meth:`match` of :meth:`rectify` (same arguments).

        Raises:
            ValueError: the images are empty, not uint8, or do not match the calibration.

        """
        return self.match(self.rectify(left, right, rgb))

    def rectify(self, left: Image, right: Image, rgb: bool = False) -> RectifiedPair:
        """Rectify one pair, ready for :meth:`match` (a node can publish the left image first).

        Args:
            left: raw left image, uint8 mono (h, w) or 3-channel (h, w, 3).
            right: raw right image of the same shape.
            rgb: 3-channel images are RGB rather than BGR.

        Raises:
            ValueError: the images are empty, not uint8, or do not match the calibration.

        """
        started = time.monotonic()
        size = self._rectifier.calibration.size
        _check_pair(left, right, size)
        if left.ndim == 3 and left.shape[2] == 1:
            left = left[:, :, 0]
        if right.ndim == 3 and right.shape[2] == 1:
            right = right[:, :, 0]
        rect_left = self._rectifier.rectify_left(left)
        # Grey before remapping the right image: a third of the remap work.
        gray_left = _gray(rect_left, rgb)
        gray_right = self._rectifier.rectify_right(_gray(right, rgb))
        return RectifiedPair(rect_left, gray_left, gray_right, self._rectifier, started)

    def match(self, pair: RectifiedPair, threads: int | None = None) -> DisparityResult:
        """Match a pair that :meth:`rectify` rectified with the current calibration.

        Args:
            pair: the rectified pair.
            threads: 1 or 2 match threads for this pair; None: as ``match_threads`` says.

        Raises:
            ValueError: the calibration changed since the pair was rectified, or ``threads``
                is not 1, 2 or None.

        """
        if pair.rectifier is not self._rectifier:
            raise ValueError('the pair was rectified with another calibration')
        if threads is not None:
            if threads not in (1, 2):
                raise ValueError(f'threads {threads} must be 1 or 2')
            return self._match(pair, threads)
        if self.params.match_threads:
            return self._match(pair, self.params.match_threads)
        try:  # auto: the chooser times only what it chooses for, rectification included
            return self._match(pair, self._threads.start(pair.started))
        finally:
            self._threads.finish(time.monotonic() - pair.started)

    @property
    def match_threads(self) -> int:
        """Threads the last frame was matched with (``match_threads`` 0 chooses per frame)."""
        return self.params.match_threads or self._threads.threads

    def _match(self, pair: RectifiedPair, threads: int) -> DisparityResult:
        gray_left, gray_right = pair.gray_left, pair.gray_right
        p = self._matching
        if self._downsample > 1:
            size = self._rectifier.calibration.size
            shrunk = (size[0] // self._downsample, size[1] // self._downsample)
            gray_left = cv2.resize(gray_left, shrunk, interpolation=cv2.INTER_AREA)
            gray_right = cv2.resize(gray_right, shrunk, interpolation=cv2.INTER_AREA)
        if p.lr_check == 'mirrored' and threads == 1:
            disp16 = self._left_matcher.compute(gray_left, gray_right)
            right_disp16 = self._match_right(gray_left, gray_right)
        elif p.lr_check == 'mirrored':
            left_job = self._pool.submit(self._left_matcher.compute, gray_left, gray_right)
            right_disp16 = self._match_right(gray_left, gray_right)
            disp16 = left_job.result()
        else:
            disp16 = self._match_left(gray_left, gray_right, threads)
            right_disp16 = None
        return self._finish(pair.rect_left, gray_left, disp16, right_disp16)

    def _match_left(self, gray_left: Image, gray_right: Image, threads: int) -> Disparity16:
        overlap = max(self.params.block_size, self.params.prefilter_size)
        height = gray_left.shape[0]
        if self.params.algorithm != 'bm' or height < 4 * overlap or threads == 1:
            return self._left_matcher.compute(gray_left, gray_right)
        # Block matching is row-local: two halves overlapping by a window give the full-frame
        # result, except that a speckle crossing the seam is judged by its part in each half
        # (0.1 % of the pixels differ on Aloe).
        half = height // 2
        top = self._pool.submit(self._left_matcher.compute, gray_left[: half + overlap],
                                gray_right[: half + overlap])
        bottom = self._right_matcher.compute(gray_left[half - overlap:],
                                             gray_right[half - overlap:])
        return np.vstack((top.result()[:half], bottom[overlap:]))

    def _match_right(self, gray_left: Image, gray_right: Image) -> Disparity16:
        # Mirrored, the right image becomes a left one. Padding by the disparity range lets the
        # matcher reach the columns it would otherwise leave empty (its left margin).
        pad = self._matching.num_disparities + max(self._matching.min_disparity, 0)
        mirrored_left = cv2.copyMakeBorder(cv2.flip(gray_right, 1), 0, 0, pad, 0,
                                           cv2.BORDER_REPLICATE)
        mirrored_right = cv2.copyMakeBorder(cv2.flip(gray_left, 1), 0, 0, pad, 0,
                                            cv2.BORDER_REPLICATE)
        disp = self._right_matcher.compute(mirrored_left, mirrored_right)
        return cv2.flip(disp[:, pad:], 1)

    def _pixel_grid(self, width: int, height: int) -> tuple[FloatImage, FloatImage]:
        if self._grid is None or self._grid[0].shape != (height, width):
            columns, rows = np.meshgrid(np.arange(width, dtype=np.float32),
                                        np.arange(height, dtype=np.float32))
            self._grid = (columns, rows)
        return self._grid

    def _finish(self, rect_left: Image, gray_left: Image, disp16: Disparity16,
                right_disp16: Disparity16 | None) -> DisparityResult:
        p = self._matching
        # The matchers already mark invalid pixels (min_disparity - 1) * 16.
        matched = np.multiply(disp16, np.float32(1.0 / 16.0), dtype=np.float32)
        valid = disp16 >= p.min_disparity * 16
        confidence = self._texture(gray_left)
        if right_disp16 is not None:
            agreement = self._agreement(matched, right_disp16)
            rejected = valid & (agreement <= 0.0)
            valid &= ~rejected
            matched[rejected] = np.float32(p.min_disparity - 1)
            cv2.multiply(confidence, agreement, dst=confidence)
        valid_u8 = valid.view(np.uint8)
        cv2.multiply(confidence, self._smoothness(matched, valid_u8), dst=confidence)
        # Zero confidence wherever the disparity is invalid, in the same pass.
        cv2.multiply(confidence, valid_u8, dst=confidence, dtype=cv2.CV_32F)
        k = self._downsample
        if k > 1:
            # Nearest neighbour keeps invalid markers from blending into valid disparities.
            full = self._rectifier.calibration.size
            matched = cv2.resize(matched, full, interpolation=cv2.INTER_NEAREST) * np.float32(k)
            confidence = cv2.resize(confidence, full, interpolation=cv2.INTER_NEAREST)
        offset = self._rectifier.calibration.cx_offset_px
        min_d = float(p.min_disparity * k) - offset
        if offset:
            matched -= np.float32(offset)
        return DisparityResult(
            rect_left=rect_left, disparity=matched, confidence=confidence,
            min_disparity=min_d, max_disparity=min_d + (p.num_disparities - 1) * k,
            delta_d=k / 16.0, valid_window=self.valid_window(),
            focal_px=self._rectifier.focal_px, baseline_m=self._rectifier.baseline_m)

    def _agreement(self, matched: FloatImage, right_disp16: Disparity16) -> FloatImage:
        """1 where the right image confirms the left disparity, falling to 0 at max diff + 1."""
        p = self._matching
        # Invalid right pixels get a disparity no left one can agree with.
        right = np.multiply(right_disp16, np.float32(1.0 / 16.0), dtype=np.float32)
        right[right_disp16 < p.min_disparity * 16] = -1e6
        height, width = matched.shape
        columns, rows = self._pixel_grid(width, height)
        # The right disparity seen from each left pixel: sample it at x - d.
        seen = cv2.remap(right, cv2.subtract(columns, matched), rows, cv2.INTER_NEAREST,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=-1e6)
        disagreement = cv2.absdiff(seen, matched)
        scale = np.float32(1.0 / (p.lr_max_diff + 1))
        agreement = 1.0 - disagreement * scale
        # Past lr_max_diff the match is rejected outright, not merely down-weighted.
        agreement[disagreement > p.lr_max_diff] = 0.0
        return agreement

    def _scratch(self, name: str, shape: tuple[int, ...]) -> FloatImage:
        """A float32 work buffer kept between frames (fresh large allocations page-fault)."""
        buffer = self._buffers.get(name)
        if buffer is None or buffer.shape != shape:
            buffer = np.empty(shape, np.float32)
            self._buffers[name] = buffer
        return buffer

    def _texture(self, gray: Image) -> FloatImage:
        """Texture term (a new array: it becomes the confidence)."""
        shape = gray.shape
        gradient = cv2.Sobel(gray, cv2.CV_32F, 1, 0, dst=self._scratch('gradient', shape),
                             ksize=3)
        window = (self.params.block_size, self.params.block_size)
        energy = cv2.sqrBoxFilter(gradient, cv2.CV_32F, window, dst=self._scratch('energy', shape),
                                  normalize=True)
        denominator = np.add(energy, self._texture_energy,
                             out=self._scratch('denominator', shape))
        return cv2.divide(energy, denominator)

    def _smoothness(self, matched: FloatImage, valid_u8: Image) -> FloatImage:
        """``s^2 / (s^2 + var)`` of the valid disparities in the window around each pixel."""
        shape = matched.shape
        window = (_SMOOTHNESS_WINDOW, _SMOOTHNESS_WINDOW)
        values = cv2.multiply(matched, valid_u8, dst=self._scratch('values', shape),
                              dtype=cv2.CV_32F)
        count = cv2.boxFilter(valid_u8, cv2.CV_32F, window, dst=self._scratch('count', shape),
                              normalize=False)
        total = cv2.boxFilter(values, cv2.CV_32F, window, dst=self._scratch('total', shape),
                              normalize=False)
        squares = cv2.sqrBoxFilter(values, cv2.CV_32F, window,
                                   dst=self._scratch('squares', shape), normalize=False)
        # With n values, n^2 var = n sum(d^2) - sum(d)^2, so the ratio needs no division by n.
        scaled = cv2.multiply(count, count, dst=self._scratch('scaled', shape),
                              scale=float(self._disparity_variance))
        cv2.multiply(squares, count, dst=squares)
        cv2.multiply(total, total, dst=total)
        spread = cv2.subtract(squares, total, dst=squares)
        # Rounding can make the spread slightly negative; the floor also keeps 0 / 0 (no valid
        # neighbour) from giving NaN.
        np.maximum(spread, 1e-6, out=spread)
        cv2.add(spread, scaled, dst=spread)
        return cv2.divide(scaled, spread, dst=self._scratch('smoothness', shape))
