"""Hierarchical region tracking (paper section 2.1): predict, search coarse, refine fine.

The paper tracked its salient regions with weighted templates on a bounded irregular pyramid.
Here a region is a blob of an evidence mask (skin inside the silhouette), tracked as follows:

1. Predict each region's position with a constant-velocity model (:class:`RegionTrack`).
2. Build an image pyramid of the evidence mask with ``cv2.pyrDown`` (:func:`build_pyramid`):
   at the coarsest level a pixel holds the evidence density of its footprint, so thresholding
   it joins fragmented skin and drops isolated specks; the connected components found there
   (:func:`coarse_blobs`) are the candidates, at a cost of ``1 / 4 ** levels`` of full size.
3. Bounded motion: a candidate is a match for a region only inside its search window, a radius
   around the prediction (the caller's gate).
4. Refine the matched blob at full resolution (:func:`refine`): the evidence pixels inside the
   blob's box that belong to the coarse component give the region's pixel mask, centroid and
   box.
5. A region without a match coasts on its prediction for a few frames, is reported as not
   found, and is dropped after ``max_misses`` frames; dropped regions are re-acquired by
   detection (the callers' fall back).

The pyramid depth follows the region size (:func:`choose_levels`), so a region keeps a few
coarse pixels across at any resolution.

The head between cascade detections is followed the paper's way, as a template
(:func:`match_template`): normalised cross-correlation over the search window at a pyramid
level where the face is about 16 pixels wide, then refined at full resolution.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from mocap_ros.core.face import Box

UInt8Image = npt.NDArray[np.uint8]


@dataclass(frozen=True)
class Blob:
    """A connected component found at a coarse pyramid level, in full-resolution pixels.

    Attributes:
        label: its label in :attr:`CoarseBlobs.labels`.
        centroid: ``(u, v)``.
        bbox: bounding box.
        area_px: area (coarse area times the level's scale squared).

    """

    label: int
    centroid: tuple[float, float]
    bbox: Box
    area_px: float


@dataclass(frozen=True)
class CoarseBlobs:
    """The candidates of one frame: coarse label image and its blobs, largest first."""

    labels: npt.NDArray[np.int32]
    level: int
    blobs: list[Blob]

    @property
    def scale(self) -> int:
        """Full-resolution pixels per coarse pixel."""
        return int(2**self.level)


@dataclass(frozen=True)
class Region:
    """A region refined at full resolution.

    Attributes:
        centroid: ``(u, v)`` of its pixels.
        bbox: bounding box of its pixels.
        area_px: number of its pixels.
        rows: row slice of the crop that :attr:`mask` covers.
        cols: column slice of that crop.
        mask: crop mask, 255 on the region's pixels.

    """

    centroid: tuple[float, float]
    bbox: Box
    area_px: int
    rows: slice
    cols: slice
    mask: UInt8Image


def choose_levels(region_px: float, coarse_px: float, max_levels: int) -> int:
    """Return the deepest level (<= ``max_levels``) at which ``region_px`` is >= ``coarse_px``."""
    if region_px <= coarse_px:
        return 0
    return int(min(max_levels, np.floor(np.log2(region_px / coarse_px))))


def build_pyramid(mask: UInt8Image, levels: int) -> list[UInt8Image]:
    """Return ``[mask, pyrDown(mask), ...]`` with ``levels`` reductions."""
    pyramid = [mask]
    for _ in range(levels):
        pyramid.append(cv2.pyrDown(pyramid[-1]))  # type: ignore[arg-type]
    return pyramid


def coarse_blobs(
    pyramid: list[UInt8Image], min_area_px: float, density_threshold: int
) -> CoarseBlobs:
    """Return the connected components of the coarsest level above a density threshold.

    Args:
        pyramid: from :func:`build_pyramid` of a 0/255 evidence mask.
        min_area_px: smallest blob kept, in full-resolution pixels.
        density_threshold: coarse pixels above this value (0..255) are evidence.

    """
    level = len(pyramid) - 1
    scale = 2**level
    coarse = pyramid[-1]
    binary = cv2.threshold(coarse, density_threshold, 255, cv2.THRESH_BINARY)[1]
    count, labels, stats, centroids = cv2.connectedComponentsWithStats(binary, connectivity=8)
    blobs: list[Blob] = []
    for label in range(1, count):
        area = float(stats[label, cv2.CC_STAT_AREA]) * scale * scale
        if area < min_area_px:
            continue
        # pyrDown keeps the (smoothed) even pixels: coarse pixel i is centred on i * scale.
        x, y, w, h = (float(v) * scale for v in stats[label, :4])
        half = 0.5 * scale
        cu, cv_ = (float(c) * scale for c in centroids[label])
        centroid = (cu, cv_)
        box = Box(x - half, y - half, w, h)
        blobs.append(Blob(label=label, centroid=centroid, bbox=box, area_px=area))
    blobs.sort(key=lambda b: -b.area_px)
    return CoarseBlobs(labels=labels.astype(np.int32, copy=False), level=level, blobs=blobs)


def refine(mask: UInt8Image, candidates: CoarseBlobs, blob: Blob) -> Region | None:
    """Return the full-resolution pixels of ``blob`` (evidence inside its coarse component)."""
    height, width = mask.shape
    scale = candidates.scale
    # Coarse pixels below the density threshold at the blob's rim still hold some of its
    # pixels: the blob is grown by one coarse pixel before its full-resolution pixels are taken.
    grown = Box(blob.bbox.x - scale, blob.bbox.y - scale, blob.bbox.w + 2 * scale,
                blob.bbox.h + 2 * scale)
    slices = grown.clipped_slices(width, height)
    if slices is None:
        return None
    rows, cols = slices
    crop = mask[rows, cols]
    if scale > 1:
        labels = candidates.labels
        coarse_rows = np.minimum((np.arange(rows.start, rows.stop) + scale // 2) // scale,
                                 labels.shape[0] - 1)
        coarse_cols = np.minimum((np.arange(cols.start, cols.stop) + scale // 2) // scale,
                                 labels.shape[1] - 1)
        own = (labels[coarse_rows[0] : coarse_rows[-1] + 1,
                      coarse_cols[0] : coarse_cols[-1] + 1] == blob.label).astype(np.uint8)
        own = cv2.dilate(own, np.ones((3, 3), np.uint8))
        owner = own[np.ix_(coarse_rows - coarse_rows[0], coarse_cols - coarse_cols[0])]
        crop = cv2.bitwise_and(crop, crop, mask=owner)  # type: ignore[assignment]
    return _region_of(crop, rows, cols)


def window_region(mask: UInt8Image, window: Box) -> Region | None:
    """Return the evidence pixels inside ``window`` as a region (None when there are none)."""
    height, width = mask.shape
    slices = window.clipped_slices(width, height)
    if slices is None:
        return None
    rows, cols = slices
    return _region_of(mask[rows, cols], rows, cols)


def _region_of(crop: UInt8Image, rows: slice, cols: slice) -> Region | None:
    moments = cv2.moments(crop, binaryImage=True)
    area = moments['m00']
    if area <= 0.0:
        return None
    x, y, w, h = cv2.boundingRect(crop)
    return Region(
        centroid=(cols.start + moments['m10'] / area, rows.start + moments['m01'] / area),
        bbox=Box(float(cols.start + x), float(rows.start + y), float(w), float(h)),
        area_px=int(area),
        rows=rows,
        cols=cols,
        mask=crop,
    )


@dataclass(frozen=True)
class TrackParams:
    """Settings of :class:`RegionTrack`.

    Attributes:
        velocity_gain: weight of the newest displacement in the velocity estimate (0..1).
        size_gain: weight of the newest size in the size estimate (0..1).
        max_misses: frames a region may go unmatched before it is dropped.

    """

    velocity_gain: float = 0.7
    size_gain: float = 0.5
    max_misses: int = 5


class RegionTrack:
    """Constant-velocity state of one tracked region (centre and size, pixels)."""

    def __init__(self, params: TrackParams) -> None:
        self.params = params
        self.active = False
        self.position = np.zeros(2)
        self.velocity = np.zeros(2)
        self.size = np.ones(2)
        self.misses = 0

    def start(self, position: tuple[float, float], size: tuple[float, float]) -> None:
        """Begin tracking at ``position`` with zero velocity."""
        self.active = True
        self.position = np.asarray(position, dtype=np.float64)
        self.velocity = np.zeros(2)
        self.size = np.asarray(size, dtype=np.float64)
        self.misses = 0

    def predict(self) -> tuple[float, float]:
        """Return the position expected in the next frame."""
        u, v = self.position + self.velocity
        return float(u), float(v)

    def predicted_box(self) -> Box:
        """Return the region's box at the predicted position."""
        u, v = self.predict()
        w, h = self.size
        return Box(u + 0.5 - 0.5 * w, v + 0.5 - 0.5 * h, float(w), float(h))

    def update(self, position: tuple[float, float], size: tuple[float, float]) -> None:
        """Correct with a measured position and size."""
        p = self.params
        new = np.asarray(position, dtype=np.float64)
        # Coasting moved the position by the velocity each missed frame; the displacement
        # since the last measurement is spread over the frames it took.
        last_measured = self.position - self.misses * self.velocity
        step = (new - last_measured) / (1 + self.misses)
        self.velocity = (1.0 - p.velocity_gain) * self.velocity + p.velocity_gain * step
        self.position = new
        self.size = (1.0 - p.size_gain) * self.size + p.size_gain * np.asarray(size, float)
        self.misses = 0

    def hold(self, position: tuple[float, float]) -> None:
        """Move to ``position`` keeping the velocity (a region merged with another)."""
        self.position = np.asarray(position, dtype=np.float64)
        self.misses = 0

    def coast(self) -> None:
        """No measurement this frame: move on the prediction; drop after ``max_misses``."""
        self.position = np.asarray(self.predict())
        self.misses += 1
        if self.misses > self.params.max_misses:
            self.active = False


@dataclass(frozen=True)
class TemplateMatch:
    """Where a template was found: its box in the image and the correlation score (-1..1)."""

    box: Box
    score: float


def match_template(
    grey: UInt8Image,
    template: UInt8Image,
    predicted: Box,
    radius_px: float,
    coarse_px: float = 16.0,
) -> TemplateMatch | None:
    """Find ``template`` (normalised cross-correlation) within ``radius_px`` of ``predicted``.

    Coarse to fine: the search window and the template are reduced with ``cv2.pyrDown`` until
    the template is about ``coarse_px`` wide, the best shift is found there, then refined at
    full resolution within one coarse pixel. The template has the predicted box's size.
    """
    th, tw = template.shape
    levels = choose_levels(float(min(th, tw)), coarse_px, 3)
    scale = 2**levels
    coarse = _match(grey, template, predicted, radius_px, levels)
    if coarse is None or levels == 0:
        return coarse
    return _match(grey, template, coarse.box, float(scale), 0)


def _match(
    grey: UInt8Image, template: UInt8Image, predicted: Box, radius_px: float, levels: int
) -> TemplateMatch | None:
    height, width = grey.shape
    th, tw = template.shape
    window = Box(predicted.x - radius_px, predicted.y - radius_px,
                 tw + 2.0 * radius_px, th + 2.0 * radius_px)
    slices = window.clipped_slices(width, height)
    if slices is None:
        return None
    rows, cols = slices
    search = grey[rows, cols]
    if search.shape[0] < th or search.shape[1] < tw:
        return None
    small_search, small_template = search, template
    for _ in range(levels):
        small_search = cv2.pyrDown(small_search)  # type: ignore[assignment]
        small_template = cv2.pyrDown(small_template)  # type: ignore[assignment]
    if (small_search.shape[0] < small_template.shape[0]
            or small_search.shape[1] < small_template.shape[1]):
        return None
    scores = cv2.matchTemplate(small_search, small_template, cv2.TM_CCOEFF_NORMED)
    _, best, _, (x, y) = cv2.minMaxLoc(scores)
    scale = 2**levels
    box = Box(float(cols.start + x * scale), float(rows.start + y * scale), float(tw), float(th))
    return TemplateMatch(box=box, score=float(best))
