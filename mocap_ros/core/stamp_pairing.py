"""Pairing two cameras' recorded stamps when all of them are known beforehand (a bag).

A stereo driver stamps both images of a pair with one capture time, so their stamps are equal.
Two cameras with drivers of their own (two webcams, two ``usb_cam`` nodes) stamp each frame
when it came: the stamps of a pair differ by a few milliseconds and never coincide. A bag of
such cameras has no exact pairs; it pairs by nearest stamp, as stereo_image_proc's
``approximate_sync`` does live. Offline every stamp is known, so a pair is two frames that are
each other's nearest (a right frame is never used twice, and a dropped frame leaves its
neighbour unpaired instead of pairing it with the wrong one).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

#: How the pairs are found.
PAIRING_MODES = ('auto', 'exact', 'approximate')

#: ``auto`` pairs exactly when at least this share of the shorter stream has an equal stamp.
EXACT_SHARE = 0.5

# The frame period assumed for a recording of one frame.
_DEFAULT_PERIOD_NS = 1_000_000_000 // 30


class StampPairing(NamedTuple):
    """The pairs of a recording.

    Attributes:
        right_to_left: right stamp -> the left stamp it pairs with (every pair's stamp is the
            left one's, as its outputs carry it).
        approximate: whether the pairs are by nearest stamp.
        tolerance_ns: the largest stamp difference paired (0 when exact).
        median_offset_ns: median right-minus-left stamp difference of the pairs.

    """

    right_to_left: dict[int, int]
    approximate: bool
    tolerance_ns: int
    median_offset_ns: int


def median_period_ns(stamps: Sequence[int]) -> int:
    """Median interval between distinct sorted stamps (0 for fewer than two)."""
    unique = np.unique(np.asarray(stamps, dtype=np.int64))
    return int(np.median(np.diff(unique))) if unique.size > 1 else 0


def nearest_pairs(left: Sequence[int], right: Sequence[int],
                  tolerance_ns: int) -> dict[int, int]:
    """Pair stamps that are each other's nearest and at most ``tolerance_ns`` apart.

    Returns:
        right stamp -> left stamp.

    """
    lefts = np.unique(np.asarray(left, dtype=np.int64))
    rights = np.unique(np.asarray(right, dtype=np.int64))
    if lefts.size == 0 or rights.size == 0:
        return {}
    nearest_right = _nearest(rights, lefts)
    nearest_left = _nearest(lefts, rights)
    pairs: dict[int, int] = {}
    for left_index, right_index in enumerate(nearest_right):
        if nearest_left[right_index] != left_index:
            continue
        left_stamp, right_stamp = int(lefts[left_index]), int(rights[right_index])
        if abs(right_stamp - left_stamp) <= tolerance_ns:
            pairs[right_stamp] = left_stamp
    return pairs


def _nearest(sorted_stamps: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """Index into ``sorted_stamps`` of the stamp nearest each query (the earlier on a tie)."""
    if sorted_stamps.size == 1:
        return np.zeros(queries.size, dtype=np.int64)
    after = np.clip(np.searchsorted(sorted_stamps, queries), 1, sorted_stamps.size - 1)
    before = after - 1
    closer_before = (queries - sorted_stamps[before]) <= (sorted_stamps[after] - queries)
    return np.where(closer_before, before, after)


def pair_stamps(left: Sequence[int], right: Sequence[int], mode: str = 'auto',
                tolerance_ns: int = 0) -> StampPairing:
    """Pair a recording's left and right stamps.

    Args:
        left: left image stamps, ns, in any order.
        right: right image stamps, ns.
        mode: ``exact`` (equal stamps), ``approximate`` (nearest, see :func:`nearest_pairs`),
            or ``auto``: exact when at least :data:`EXACT_SHARE` of the shorter stream has an
            equal stamp, else approximate.
        tolerance_ns: approximate: the largest difference paired; 0 = half the left camera's
            median frame period.

    Raises:
        ValueError: an unknown mode or a negative tolerance.

    """
    if mode not in PAIRING_MODES:
        raise ValueError(f'pairing mode {mode!r} is not one of {", ".join(PAIRING_MODES)}')
    if tolerance_ns < 0:
        raise ValueError(f'pairing tolerance must not be negative, not {tolerance_ns} ns')
    common = sorted(set(left) & set(right))
    shorter = min(len(set(left)), len(set(right)))
    if mode == 'exact' or (mode == 'auto' and shorter and len(common) >= EXACT_SHARE * shorter):
        return StampPairing({stamp: stamp for stamp in common}, False, 0, 0)
    tolerance = tolerance_ns or (median_period_ns(left) or _DEFAULT_PERIOD_NS) // 2
    pairs = nearest_pairs(left, right, tolerance)
    offsets = [right_stamp - left_stamp for right_stamp, left_stamp in pairs.items()]
    median = int(np.median(offsets)) if offsets else 0
    return StampPairing(pairs, True, tolerance, median)
