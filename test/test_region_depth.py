"""Region depth: the paper's most-confident pixel vs. the robust estimator, against truth.

The scene: a region at a known depth whose disparity has Gaussian noise and outliers that may
carry high confidence (as block matching gives at borders), and which shrinks to one pixel
(the paper's failure case, section 4, Fig. 8).
"""

from __future__ import annotations

import numpy as np
import pytest

from mocap_ros.core.region_depth import (
    RegionDepthEstimator,
    RegionDepthParams,
    most_confident_disparity,
    region_samples,
    weighted_median,
)
from mocap_ros.core.triangulation import StereoCamera

RIG = StereoCamera(fx=300.0, fy=300.0, cx=159.5, cy=119.5, baseline_m=0.12)
TRUE_Z = 1.7
SIZE = 41


def frame(
    rng: np.random.Generator, radius: float, true_d: float, outliers: float = 0.15
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A crop with a disc region of ``radius`` px at disparity ``true_d``."""
    disparity = (true_d + rng.normal(0.0, 0.3, (SIZE, SIZE))).astype(np.float32)
    bad = rng.random((SIZE, SIZE)) < outliers
    disparity[bad] = rng.uniform(0.6 * true_d, 1.6 * true_d, int(bad.sum()))
    confidence = rng.uniform(0.3, 1.0, (SIZE, SIZE)).astype(np.float32)
    invalid = rng.random((SIZE, SIZE)) < 0.05
    disparity[invalid] = np.nan
    yy, xx = np.mgrid[0:SIZE, 0:SIZE] - SIZE // 2
    mask = (xx**2 + yy**2 <= radius**2).astype(np.uint8) * 255
    return disparity, confidence, mask


def run_sequence(method: str, seed: int = 0) -> np.ndarray:
    """Depth errors (m) of a region shrinking from 20 px radius to one pixel over 60 frames."""
    rng = np.random.default_rng(seed)
    estimator = RegionDepthEstimator(RegionDepthParams(method=method))  # type: ignore[arg-type]
    true_d = RIG.disparity(TRUE_Z)
    errors = []
    for radius in np.linspace(20.0, 0.0, 60):
        d = estimator.estimate(*frame(rng, radius, true_d))
        errors.append(abs(RIG.depth(d) - TRUE_Z) if d is not None else np.inf)
    return np.asarray(errors)


def test_robust_beats_most_confident_on_shrinking_region() -> None:
    robust = np.concatenate([run_sequence('robust', seed) for seed in range(5)])
    paper = np.concatenate([run_sequence('most_confident', seed) for seed in range(5)])
    print(
        f'\nshrinking region, depth error over 5 x 60 frames (m): '
        f'most_confident mean {paper.mean():.4f} p95 {np.percentile(paper, 95):.4f} '
        f'max {paper.max():.4f}; robust mean {robust.mean():.4f} '
        f'p95 {np.percentile(robust, 95):.4f} max {robust.max():.4f}'
    )
    assert np.all(np.isfinite(robust))
    assert robust.mean() < 0.5 * paper.mean()
    assert np.percentile(robust, 95) < 0.03
    # The paper's choice fails: a confident outlier gives errors of decimetres.
    assert paper.max() > 0.2


def test_last_frames_one_pixel_region() -> None:
    """The failure case itself: the region is a single (here wrong) pixel."""
    rng = np.random.default_rng(7)
    true_d = RIG.disparity(TRUE_Z)
    estimator = RegionDepthEstimator(RegionDepthParams(method='robust'))
    for _ in range(10):
        estimator.estimate(*frame(rng, 12.0, true_d))
    disparity = np.full((1, 1), 1.4 * true_d, np.float32)
    confidence = np.ones((1, 1), np.float32)
    mask = np.full((1, 1), 255, np.uint8)
    d = estimator.estimate(disparity, confidence, mask)
    assert d is not None and abs(RIG.depth(d) - TRUE_Z) < 0.02
    paper = RegionDepthEstimator(RegionDepthParams(method='most_confident'))
    d_paper = paper.estimate(disparity, confidence, mask)
    assert d_paper is not None and abs(RIG.depth(d_paper) - TRUE_Z) > 0.3


def test_robust_follows_a_moving_region_without_lag() -> None:
    rng = np.random.default_rng(1)
    estimator = RegionDepthEstimator(RegionDepthParams(method='robust'))
    errors = []
    for k in range(30):
        true_d = 15.0 + 0.4 * k  # the hand approaches the camera
        d = estimator.estimate(*frame(rng, 10.0, true_d))
        assert d is not None
        errors.append(abs(d - true_d))
    assert max(errors) < 0.25


def test_default_method_is_the_better_one() -> None:
    from mocap_ros.ros.params import load_defaults

    assert load_defaults('attention')['depth_method'] == 'robust'
    assert RegionDepthParams().method == 'robust'


def test_most_confident_pixel_is_picked() -> None:
    disparity = np.array([[10.0, 11.0], [12.0, 13.0]], np.float32)
    confidence = np.array([[10, 250], [30, 255]], np.uint8)
    mask = np.array([[255, 255], [255, 0]], np.uint8)
    values, weights = region_samples(disparity, confidence, mask, 0.5, 0.0)
    assert most_confident_disparity(values, weights) == 11.0


def test_invalid_pixels_are_ignored() -> None:
    disparity = np.array([[np.nan, -1.0, np.inf, 20.0]], np.float32)
    confidence = np.ones((1, 4), np.float32)
    mask = np.full((1, 4), 255, np.uint8)
    values, _ = region_samples(disparity, confidence, mask, 0.5, 0.0)
    assert values.tolist() == [20.0]


def test_weighted_median() -> None:
    values = np.array([1.0, 2.0, 3.0, 100.0])
    assert weighted_median(values, np.array([1.0, 1.0, 1.0, 0.1])) == 2.0
    assert weighted_median(values, np.array([0.0, 0.0, 0.0, 1.0])) == 100.0
    assert weighted_median(np.array([]), np.array([])) is None


def test_empty_region_gives_none_after_hold() -> None:
    estimator = RegionDepthEstimator(RegionDepthParams(method='robust', max_hold_frames=2))
    disparity = np.full((3, 3), 20.0, np.float32)
    confidence = np.ones((3, 3), np.float32)
    full = np.full((3, 3), 255, np.uint8)
    empty = np.zeros((3, 3), np.uint8)
    assert estimator.estimate(disparity, confidence, full) == pytest.approx(20.0)
    assert estimator.estimate(disparity, confidence, empty) == pytest.approx(20.0)
    assert estimator.estimate(disparity, confidence, empty) == pytest.approx(20.0)
    assert estimator.estimate(disparity, confidence, empty) is None
