"""The disparity of a tracked region (paper section 4): most confident pixel, or robust.

The paper took the disparity of the region's most confident pixel, and named its failure case:
a region shrunk to a few pixels, whose one "most confident" pixel was wrong. The robust
estimator takes the confidence-weighted median of the region's valid disparities and filters it
over time with a gain that shrinks with the region's support (number of valid pixels), gating
jumps that a small region cannot justify, so a region of one pixel mostly keeps the previous
frames' value instead of adopting its pixel.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

DepthMethod = Literal['most_confident', 'robust']
DEPTH_METHODS: tuple[DepthMethod, ...] = ('most_confident', 'robust')

Array = npt.NDArray[np.generic]


def region_samples(
    disparity: Array,
    confidence: Array,
    mask: Array,
    min_disparity: float,
    min_confidence: float,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Return the region's valid disparities and their confidences (0..1).

    Args:
        disparity: float disparity in pixels; non-finite or below ``min_disparity`` is invalid.
        confidence: same shape, uint8 0..255 or float 0..1.
        mask: same shape, non-zero inside the region.
        min_disparity: smallest valid disparity.
        min_confidence: pixels below this confidence (0..1) are ignored.

    """
    d = disparity[mask.astype(bool, copy=False)].astype(np.float64, copy=False)
    c = confidence[mask.astype(bool, copy=False)].astype(np.float64, copy=False)
    if confidence.dtype == np.uint8:
        c = c / 255.0
    keep = np.isfinite(d) & (d >= min_disparity) & (c >= min_confidence)
    return d[keep], c[keep]


def most_confident_disparity(
    disparities: npt.NDArray[np.float64], confidences: npt.NDArray[np.float64]
) -> float | None:
    """Return the disparity of the most confident sample (the paper's choice), or None."""
    if disparities.size == 0:
        return None
    return float(disparities[int(np.argmax(confidences))])


def weighted_median(
    values: npt.NDArray[np.float64], weights: npt.NDArray[np.float64]
) -> float | None:
    """Return the weighted median of ``values`` (weights >= 0), or None when empty."""
    if values.size == 0:
        return None
    order = np.argsort(values)
    cumulative = np.cumsum(weights[order])
    total = cumulative[-1]
    if not total > 0.0:
        return float(np.median(values))
    index = int(np.searchsorted(cumulative, 0.5 * total))
    return float(values[order][min(index, values.size - 1)])


@dataclass(frozen=True)
class RegionDepthParams:
    """Settings of :class:`RegionDepthEstimator`.

    Attributes:
        method: ``'robust'`` or ``'most_confident'``.
        min_disparity: smallest valid disparity in pixels.
        min_confidence: confidence (0..1) below which a pixel is ignored.
        full_support_px: valid pixels at which a measurement is fully trusted (robust).
        min_gain: temporal gain of a one-pixel measurement (robust).
        gate_px: a less than fully supported measurement this far from the filtered value is
            rejected (robust).
        max_rejections: after this many consecutive rejections the filter restarts.
        max_hold_frames: frames the filtered value is kept while the region has no valid pixel.

    """

    method: DepthMethod = 'robust'
    min_disparity: float = 0.5
    min_confidence: float = 0.3
    full_support_px: int = 20
    min_gain: float = 0.05
    gate_px: float = 2.0
    max_rejections: int = 5
    max_hold_frames: int = 3


class RegionDepthEstimator:
    """Disparity of one tracked region over time (one instance per region)."""

    def __init__(self, params: RegionDepthParams) -> None:
        if params.method not in DEPTH_METHODS:
            raise ValueError(f'unknown depth method {params.method!r}')
        self.params = params
        self._value: float | None = None
        self._rejections = 0
        self._held = 0

    def reset(self) -> None:
        """Forget the history (the region was lost and is re-acquired)."""
        self._value = None
        self._rejections = 0
        self._held = 0

    def estimate(
        self, disparity: Array, confidence: Array, mask: Array, min_disparity: float | None = None
    ) -> float | None:
        """Return the region's disparity for this frame, or None when it has none.

        ``disparity``, ``confidence`` and ``mask`` are the same-shaped crops around the region;
        ``min_disparity`` raises the smallest valid disparity for this frame (the stream's own
        validity limit).
        """
        p = self.params
        lowest = p.min_disparity if min_disparity is None else max(p.min_disparity, min_disparity)
        values, weights = region_samples(disparity, confidence, mask, lowest, p.min_confidence)
        if p.method == 'most_confident':
            return most_confident_disparity(values, weights)
        measured = weighted_median(values, weights)
        if measured is None:
            self._held += 1
            if self._held > p.max_hold_frames:
                self._value = None
            return self._value
        self._held = 0
        return self._filter(measured, values.size)

    def _filter(self, measured: float, support_px: int) -> float:
        p = self.params
        support = min(1.0, support_px / float(p.full_support_px))
        if self._value is None:
            self._value = measured
            return measured
        innovation = measured - self._value
        if support < 1.0 and abs(innovation) > p.gate_px:
            self._rejections += 1
            if self._rejections <= p.max_rejections:
                return self._value
            self._value = measured
        else:
            gain = max(p.min_gain, support)
            self._value += gain * innovation
        self._rejections = 0
        return self._value
