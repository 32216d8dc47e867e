"""Tracking primitives: pyramid, coarse blobs, full-resolution refinement, prediction."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mocap_ros.core.face import Box
from mocap_ros.core.tracking import (
    RegionTrack,
    TrackParams,
    build_pyramid,
    choose_levels,
    coarse_blobs,
    match_template,
    refine,
    window_region,
)


def disc(mask: np.ndarray, u: float, v: float, radius: float) -> None:
    yy, xx = np.mgrid[0 : mask.shape[0], 0 : mask.shape[1]]
    mask[(xx - u) ** 2 + (yy - v) ** 2 <= radius**2] = 255


@pytest.mark.parametrize('levels', [0, 1, 2, 3])
def test_coarse_blobs_locate_regions_in_full_resolution_pixels(levels: int) -> None:
    mask = np.zeros((240, 320), np.uint8)
    disc(mask, 80.3, 60.7, 14.0)
    disc(mask, 230.0, 170.0, 10.0)
    pyramid = build_pyramid(mask, levels)
    assert [p.shape for p in pyramid] == [
        (-(-240 // 2**k), -(-320 // 2**k)) for k in range(levels + 1)
    ]
    found = coarse_blobs(pyramid, min_area_px=50.0, density_threshold=64)
    assert len(found.blobs) == 2
    big, small = found.blobs
    # Coarse centroids are within a coarse pixel of the truth.
    assert np.hypot(big.centroid[0] - 80.3, big.centroid[1] - 60.7) <= max(1.0, 2**levels / 2)
    assert np.hypot(small.centroid[0] - 230.0, small.centroid[1] - 170.0) <= max(
        1.0, 2**levels / 2
    )
    assert big.area_px == pytest.approx(np.pi * 14**2, rel=0.5)


@pytest.mark.parametrize('levels', [1, 2])
def test_refine_gives_exact_centroid_and_only_the_blob_pixels(levels: int) -> None:
    mask = np.zeros((240, 320), np.uint8)
    disc(mask, 100.0, 100.0, 12.0)
    disc(mask, 130.0, 100.0, 6.0)  # a neighbour within the first one's box margin
    found = coarse_blobs(build_pyramid(mask, levels), 20.0, 64)
    blob = max(found.blobs, key=lambda b: b.area_px)
    region = refine(mask, found, blob)
    assert region is not None
    own = np.zeros_like(mask)
    disc(own, 100.0, 100.0, 12.0)
    m = cv2.moments(own, binaryImage=True)
    assert region.centroid == pytest.approx((m['m10'] / m['m00'], m['m01'] / m['m00']))
    assert region.area_px == np.count_nonzero(own)


def test_window_region_measures_inside_the_window_only() -> None:
    mask = np.zeros((100, 100), np.uint8)
    mask[10:20, 10:20] = 255
    mask[50:60, 50:60] = 255
    region = window_region(mask, Box(40, 40, 30, 30))
    assert region is not None
    assert region.centroid == pytest.approx((54.5, 54.5))
    assert window_region(mask, Box(80, 0, 10, 10)) is None


def test_choose_levels_keeps_the_region_a_few_coarse_pixels_wide() -> None:
    assert choose_levels(30.0, 8.0, 3) == 1
    assert choose_levels(64.0, 8.0, 3) == 3
    assert choose_levels(640.0, 8.0, 3) == 3
    assert choose_levels(6.0, 8.0, 3) == 0


def test_constant_velocity_prediction_and_coasting() -> None:
    track = RegionTrack(TrackParams(velocity_gain=1.0, max_misses=2))
    track.start((10.0, 20.0), (8.0, 8.0))
    for k in range(1, 5):
        track.update((10.0 + 3.0 * k, 20.0 - 1.0 * k), (8.0, 8.0))
    assert track.predict() == pytest.approx((25.0, 15.0))
    track.coast()
    assert track.active and track.predict() == pytest.approx((28.0, 14.0))
    track.coast()
    assert track.active
    track.coast()
    assert not track.active


def test_velocity_after_coasting_spreads_the_correction() -> None:
    track = RegionTrack(TrackParams(velocity_gain=1.0))
    track.start((0.0, 0.0), (5.0, 5.0))
    track.update((2.0, 0.0), (5.0, 5.0))
    track.coast()  # predicted 4, not seen
    track.update((8.0, 0.0), (5.0, 5.0))  # really moved 3 per frame over the two frames
    assert track.velocity[0] == pytest.approx(3.0)


def test_template_found_after_a_shift() -> None:
    rng = np.random.default_rng(0)
    image = cv2.GaussianBlur(rng.integers(0, 255, (120, 160), dtype=np.uint8), (5, 5), 0)
    template = image[40:70, 60:90].copy()
    shifted = np.roll(image, (5, -7), axis=(0, 1))
    match = match_template(shifted, template, Box(60, 40, 30, 30), radius_px=10.0)
    assert match is not None and match.score > 0.95
    assert (match.box.x, match.box.y) == (53.0, 45.0)
    # Outside the search radius it is not found where it is.
    far = match_template(shifted, template, Box(60, 40, 30, 30), radius_px=3.0)
    assert far is None or (far.box.x, far.box.y) != (53.0, 45.0)
