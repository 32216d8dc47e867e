"""Disparity and confidence: Middlebury Aloe quality, known synthetic geometry, bad input.

Quality figures (measured with this code; ``python -m pytest test/test_disparity.py -s``
prints them): Aloe at a quarter of its size (320x277, the pipeline's working size), default
parameters: bad-pixel rate (|d - gt| > 2 px over pixels the matcher marks valid and the ground
truth knows) 3.4 %, density (valid / known) 58 %. With ``lr_check: mirrored`` 2.3 % at 56 %;
without any left-right check 5.8 % at 60 %. Confidence: bad-pixel rate above the median
confidence about 1 %, below it about 6 %.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from ros_harness import spin_executor_until

from mocap_ros.config_paths import config_path
from mocap_ros.core.camera_info import StereoCalibration, ideal_stereo
from mocap_ros.core.disparity import (
    DisparityParams,
    DisparityProcessor,
    DisparityResult,
    RectifiedPair,
)
from mocap_ros.core.stamp_sync import ExactTimeSynchronizer
from mocap_ros.ros.params import load_defaults

ALOE = Path(__file__).resolve().parent / 'data' / 'middlebury_aloe'


Images = tuple[np.ndarray, np.ndarray, np.ndarray]


def textured_pair(width: int = 320, height: int = 240, background_d: int = 12,
                  foreground_d: int = 30, seed: int = 0) -> Images:
    """Left/right grey images of a textured wall with a textured box in front of it.

    Returns (left, right, true left disparity). The box spans the central third of the left
    image; the right image is the left one seen ``d`` px further left per layer.
    """
    rng = np.random.default_rng(seed)

    def texture(w: int) -> np.ndarray:
        noise = cv2.GaussianBlur(rng.uniform(0, 255, (height, w)).astype(np.float32), (0, 0), 1.0)
        return cv2.normalize(noise, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)

    margin = 64
    wall, box = texture(width + margin), texture(width + margin)
    x0, x1, y0, y1 = width // 3, 2 * width // 3, height // 3, 2 * height // 3
    left = wall[:, :width].copy()
    left[y0:y1, x0:x1] = box[y0:y1, x0:x1]
    truth = np.full((height, width), float(background_d), np.float32)
    truth[y0:y1, x0:x1] = foreground_d
    right = wall[:, background_d: background_d + width].copy()
    # A left pixel x of the box appears at x - d in the right image.
    right[y0:y1, x0 - foreground_d: x1 - foreground_d] = box[y0:y1, x0:x1]
    return left, right, truth


def default_params() -> DisparityParams:
    return DisparityParams.from_mapping(load_defaults('disparity'))


def test_config_defaults_equal_core_defaults() -> None:
    yaml_params = load_defaults('disparity')
    for field in fields(DisparityParams):
        assert yaml_params[field.name] == getattr(DisparityParams(), field.name), field.name


@pytest.fixture(scope='module')
def aloe_quarter() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    left = cv2.imread(str(ALOE / 'aloeL.jpg'))
    right = cv2.imread(str(ALOE / 'aloeR.jpg'))
    truth = cv2.imread(str(ALOE / 'aloeGT.png'), cv2.IMREAD_UNCHANGED).astype(np.float32)
    height, width = left.shape[0] // 4, left.shape[1] // 4
    shrink = (width, height)
    return (cv2.resize(left, shrink, interpolation=cv2.INTER_AREA),
            cv2.resize(right, shrink, interpolation=cv2.INTER_AREA),
            cv2.resize(truth, shrink, interpolation=cv2.INTER_NEAREST) / 4.0)


def aloe_scores(result: DisparityResult,
                truth: np.ndarray) -> tuple[float, float, np.ndarray, np.ndarray]:
    known = truth > 0
    scored = result.valid & known
    bad = np.abs(result.disparity - truth) > 2.0
    return (float((bad & scored).sum() / scored.sum()), float(scored.sum() / known.sum()),
            scored, bad)


def run_aloe(images, params: DisparityParams) -> DisparityResult:  # type: ignore[no-untyped-def]
    """Match with 64 disparities: Aloe at 1/4 size spans 0..53 px."""
    params = replace(params, min_depth_m=0.0, num_disparities=64)
    left, right, _ = images
    height, width = left.shape[:2]
    return DisparityProcessor(ideal_stereo(width, height, 500.0, 0.1), params).process(left, right)


def test_aloe_ground_truth_scale_is_full_size_pixels(aloe_quarter) -> None:  # type: ignore[no-untyped-def]
    """aloeGT.png holds full-size disparity in px: at 1/4 size it matches value / 4, not
    value / 4 x 2 or x 1/2 (the other scalings that occur in Middlebury files)."""
    result = run_aloe(aloe_quarter, default_params())
    truth = aloe_quarter[2]
    for factor, expected_good in ((1.0, True), (2.0, False), (0.5, False)):
        bad_rate, _, _, _ = aloe_scores(result, truth * factor)
        assert (bad_rate < 0.2) == expected_good, (factor, bad_rate)


def test_aloe_bad_pixel_rate_and_density(aloe_quarter) -> None:  # type: ignore[no-untyped-def]
    """Bound: measured 3.4 % bad at 58 % density (default parameters); the bounds (5 % bad,
    50 % density) leave room for OpenCV version differences in JPEG decoding and matching, and
    stay well below what breaks (no left-right check: 5.8 %)."""
    bad_rate, density, _, _ = aloe_scores(run_aloe(aloe_quarter, default_params()),
                                          aloe_quarter[2])
    print(f'Aloe 1/4 default: bad {bad_rate:.4f}, density {density:.3f}')
    assert bad_rate < 0.05
    assert density > 0.50


def test_aloe_left_right_checks_improve_quality(aloe_quarter) -> None:  # type: ignore[no-untyped-def]
    rates = {}
    for mode in ('none', 'internal', 'mirrored'):
        rates[mode], density, _, _ = aloe_scores(
            run_aloe(aloe_quarter, replace(default_params(), lr_check=mode)), aloe_quarter[2])
        print(f'Aloe 1/4 lr_check={mode}: bad {rates[mode]:.4f}, density {density:.3f}')
    assert rates['mirrored'] < rates['internal'] < rates['none']
    assert rates['mirrored'] < 0.035


@pytest.mark.parametrize('mode', ['internal', 'mirrored'])
def test_one_match_thread_gives_the_whole_frame_match(aloe_quarter, mode) -> None:  # type: ignore[no-untyped-def]
    """On one thread the left image is matched whole; on two, in halves that differ from it
    only where a speckle crosses the seam (mirrored: both ways the same two matches)."""
    one = run_aloe(aloe_quarter, replace(default_params(), lr_check=mode, match_threads=1))
    two = run_aloe(aloe_quarter, replace(default_params(), lr_check=mode, match_threads=2))
    differ = np.mean(one.disparity != two.disparity)
    if mode == 'mirrored':
        assert differ == 0.0
    else:
        assert 0.0 <= differ < 0.005
    left, right, _ = aloe_quarter
    params = replace(default_params(), lr_check=mode, min_depth_m=0.0, num_disparities=64)
    processor = DisparityProcessor(ideal_stereo(left.shape[1], left.shape[0], 500.0, 0.1),
                                   replace(params, match_threads=1))
    grey = [cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) for image in (left, right)]
    whole = processor._left_matcher.compute(*grey)
    valid = one.valid & (whole >= 0)
    assert np.array_equal(one.disparity[valid], whole[valid] / np.float32(16.0))


@pytest.mark.parametrize('mode', ['internal', 'mirrored'])
def test_confidence_is_informative(aloe_quarter, mode) -> None:  # type: ignore[no-untyped-def]
    result = run_aloe(aloe_quarter, replace(default_params(), lr_check=mode))
    _, _, scored, bad = aloe_scores(result, aloe_quarter[2])
    confidence = result.confidence
    threshold = np.median(confidence[scored])
    high, low = scored & (confidence > threshold), scored & (confidence <= threshold)
    high_rate, low_rate = bad[high].mean(), bad[low].mean()
    print(f'{mode}: bad above median confidence {high_rate:.4f}, below {low_rate:.4f}')
    assert high_rate < 0.5 * low_rate


def test_a_pair_rectified_first_and_matched_later_gives_what_process_gives() -> None:
    left, right, _ = textured_pair()
    processor = DisparityProcessor(ideal_stereo(320, 240, 300.0, 0.12), default_params())
    pair = processor.rectify(left, right)
    assert pair.rect_left is left  # an ideal pair needs no remapping
    matched, whole = processor.match(pair), processor.process(left, right)
    assert np.array_equal(matched.disparity, whole.disparity)
    assert np.array_equal(matched.confidence, whole.confidence)
    # A pair rectified before the calibration changed no longer fits the maps.
    assert processor.set_calibration(ideal_stereo(320, 240, 310.0, 0.12))
    with pytest.raises(ValueError, match='another calibration'):
        processor.match(pair)
    processor.close()


def test_known_geometry_and_result_conventions() -> None:
    left, right, truth = textured_pair()
    processor = DisparityProcessor(ideal_stereo(320, 240, 300.0, 0.12),
                                   replace(default_params(), max_depth_m=0.0))
    assert processor.downsample == 1
    result = processor.process(left, right)
    assert result.delta_d == pytest.approx(1 / 16)
    assert result.disparity.dtype == np.float32 and result.confidence.dtype == np.float32
    assert result.focal_px == 300.0 and result.baseline_m == pytest.approx(0.12)
    # min_depth_m 1.0 m, no far limit: f T / 1 m = 36 px, 37 values rounded up to 48.
    assert processor.num_disparities == 48 and processor.min_disparity == 0
    assert result.min_disparity == 0.0 and result.max_disparity == 47.0
    x, y, w, h = result.valid_window
    assert (x, y) == (47 + 4, 4) and x + w <= 320 and y + h <= 240
    valid = result.valid
    error = np.abs(result.disparity - truth)[valid]
    assert valid.mean() > 0.6
    assert np.median(error) < 0.25 and np.mean(error > 1.0) < 0.02
    # Invalid pixels: below min_disparity, confidence exactly 0; valid ones in (0, 1].
    assert np.all(result.disparity[~valid] == -1.0)
    assert np.all(result.confidence[~valid] == 0.0)
    assert result.confidence.min() >= 0.0 and result.confidence.max() <= 1.0
    assert np.all(result.confidence[valid] > 0.0)
    # Nothing valid left of the valid window (no match possible there).
    assert not valid[:, : x - 4].any()
    # The box's depth edges are less confident than the box's inside.
    inside = result.confidence[100:140, 130:190].mean()
    edge = result.confidence[100:140, 104:110].mean()
    assert edge < inside


def test_sgbm_and_color_inputs() -> None:
    left, right, truth = textured_pair(seed=3)
    calibration = ideal_stereo(320, 240, 300.0, 0.12)
    sgbm = DisparityProcessor(calibration, replace(default_params(), algorithm='sgbm',
                                                   block_size=5))
    result = sgbm.process(left, right)
    assert np.median(np.abs(result.disparity - truth)[result.valid]) < 0.25
    bgr = DisparityProcessor(calibration, default_params()).process(
        cv2.cvtColor(left, cv2.COLOR_GRAY2BGR), cv2.cvtColor(right, cv2.COLOR_GRAY2BGR))
    assert bgr.rect_left.shape == (240, 320, 3)
    mono = DisparityProcessor(calibration, default_params()).process(left, right)
    np.testing.assert_array_equal(bgr.disparity, mono.disparity)


def test_downsampled_matching_returns_full_size_disparity() -> None:
    left, right, truth = textured_pair(640, 480, background_d=24, foreground_d=60)
    processor = DisparityProcessor(ideal_stereo(640, 480, 600.0, 0.12),
                                   replace(default_params(), max_match_width=320,
                                           max_depth_m=0.0))
    assert processor.downsample == 2
    assert processor.num_disparities == 48  # 72 px at 1 m, in half-size pixels: 36 -> 48
    result = processor.process(left, right)
    assert result.disparity.shape == (480, 640) and result.confidence.shape == (480, 640)
    assert result.delta_d == pytest.approx(1 / 8)
    assert result.max_disparity == 94.0 and result.valid_window[:2] == (102, 8)
    valid = result.valid
    assert valid.mean() > 0.6
    assert np.median(np.abs(result.disparity - truth)[valid]) < 0.5
    assert np.all(result.confidence[~valid] == 0.0)
    full = DisparityProcessor(ideal_stereo(640, 480, 600.0, 0.12),
                              replace(default_params(), max_match_width=0, max_depth_m=0.0))
    assert full.downsample == 1 and full.num_disparities == 80
    assert np.median(np.abs(full.process(left, right).disparity - truth)[valid]) < 0.25


def test_downsample_factor() -> None:
    from mocap_ros.core.disparity import downsample_factor

    assert downsample_factor(320, 240, 320) == 1
    assert downsample_factor(640, 480, 320) == 2
    assert downsample_factor(1280, 960, 320) == 4
    assert downsample_factor(2560, 1920, 320) == 4  # at most 4
    assert downsample_factor(642, 481, 320) == 1  # 2 does not divide 481
    assert downsample_factor(1280, 960, 0) == 1


def test_disparity_range_follows_min_depth_and_calibration() -> None:
    processor = DisparityProcessor(ideal_stereo(320, 240, 300.0, 0.12),
                                   replace(default_params(), min_depth_m=0.5,
                                           max_depth_m=0.0, max_match_width=0))
    assert processor.num_disparities == 80  # 72 px at 0.5 m
    assert processor.set_calibration(ideal_stereo(640, 480, 600.0, 0.12))
    assert processor.num_disparities == 160  # 144 px at 0.5 m needs 145 values
    fixed = DisparityProcessor(ideal_stereo(640, 480, 600.0, 0.12),
                               replace(default_params(), min_depth_m=0.0, num_disparities=32))
    assert fixed.num_disparities == 32 and fixed.min_disparity == 0


@pytest.mark.parametrize(('size', 'focal_px', 'max_match_width', 'expected'), [
    # f T = 36 px: 1 m is 36 px, 6 m 6 px; 31 values fit 32 (48 from 0).
    ((320, 240), 300.0, 320, (6, 32)),
    # Matched at half size: the same pixels as at 320x240.
    ((640, 480), 600.0, 320, (6, 32)),
    # At full size: 72 px at 1 m, 12 px at 6 m: 61 values fit 64 (80 from 0).
    ((640, 480), 600.0, 0, (12, 64)),
])
def test_far_limit_starts_the_range_at_the_farthest_depths_disparity(
        size: tuple[int, int], focal_px: float, max_match_width: int,
        expected: tuple[int, int]) -> None:
    processor = DisparityProcessor(ideal_stereo(*size, focal_px, 0.12),
                                   replace(default_params(), max_match_width=max_match_width))
    assert (processor.min_disparity, processor.num_disparities) == expected
    k = processor.downsample
    result = processor.process(*textured_pair(*size, background_d=12 * k, foreground_d=30 * k)[:2])
    assert result.min_disparity == expected[0] * k
    assert result.max_disparity == (expected[0] + expected[1] - 1) * k


def test_min_disparity_is_a_floor_under_the_far_limit() -> None:
    # f T / 6 m = 6 px, but the range never starts below min_disparity.
    processor = DisparityProcessor(ideal_stereo(320, 240, 300.0, 0.12),
                                   replace(default_params(), min_disparity=10))
    assert (processor.min_disparity, processor.num_disparities) == (10, 32)


@pytest.mark.parametrize('lr_check', ['internal', 'mirrored'])
def test_pixels_beyond_the_far_limit_are_invalid_and_nearer_ones_kept(lr_check: str) -> None:
    # A wall at 12 m (3 px) behind a box at 1.2 m (30 px), matched up to 6 m (6 px on).
    left, right, truth = textured_pair(background_d=3, foreground_d=30)
    params = replace(default_params(), lr_check=lr_check)
    limited = DisparityProcessor(ideal_stereo(320, 240, 300.0, 0.12), params).process(left, right)
    unlimited = DisparityProcessor(ideal_stereo(320, 240, 300.0, 0.12),
                                   replace(params, max_depth_m=0.0)).process(left, right)
    box = truth == 30
    wall = (truth == 3) & (np.arange(320) >= 64)[None, :]  # where both can match
    for result in (limited, unlimited):
        found = result.valid & box
        assert found.sum() > 0.8 * box.sum()
        assert np.median(np.abs(result.disparity[found] - 30.0)) < 0.25
        assert np.all(result.confidence[~result.valid] == 0.0)
    assert unlimited.valid[wall].mean() > 0.8
    assert np.median(np.abs(unlimited.disparity[wall & unlimited.valid] - 3.0)) < 0.25
    # Beyond the limit the matcher finds no minimum inside its range, and the uniqueness and
    # left-right checks drop the wall (3.2 % kept, internal; 1.7 %, mirrored). What they keep
    # has a wrong disparity, and some of it the box's (0.9 and 0.7 % of the wall).
    assert limited.valid[wall].mean() < 0.1
    at_box_depth = limited.valid & wall & (np.abs(limited.disparity - 30.0) < 2.0)
    assert at_box_depth.sum() < 0.02 * wall.sum()
    assert np.all(limited.disparity[~limited.valid] == limited.min_disparity - 1)


def test_rectification_maps_built_once_per_calibration() -> None:
    rig = ideal_stereo(320, 240, 300.0, 0.12)
    processor = DisparityProcessor(rig, default_params())
    assert not processor.set_calibration(ideal_stereo(320, 240, 300.0, 0.12))
    distorted = StereoCalibration(replace(rig.left, D=np.array([-0.1, 0.01, 0, 0, 0])),
                                  rig.right)
    assert processor.set_calibration(distorted)
    assert processor.calibration == distorted
    left, right, _ = textured_pair()
    result = processor.process(left, right)
    assert not np.array_equal(result.rect_left, left)  # rectified through the maps
    with pytest.raises(ValueError):
        processor.set_calibration(StereoCalibration(rig.right, rig.left))
    assert processor.calibration == distorted  # the old one stays in use


def test_distorted_rig_is_undistorted_before_matching() -> None:
    """Images distorted by a known lens model come out right once rectified."""
    left, right, truth = textured_pair(seed=5)
    rig = ideal_stereo(320, 240, 300.0, 0.12)
    D = np.array([-0.15, 0.02, 0.0, 0.0, 0.0])
    # Distort: sample the ideal image where each raw pixel's undistorted ray lands.
    grid = np.stack(np.meshgrid(np.arange(320.0), np.arange(240.0)), -1).reshape(-1, 1, 2)
    ideal = cv2.undistortPoints(grid, rig.left.K, D, P=rig.left.K).reshape(240, 320, 2)
    map_x, map_y = ideal[..., 0].astype(np.float32), ideal[..., 1].astype(np.float32)
    raw_left = cv2.remap(left, map_x, map_y, cv2.INTER_LINEAR)
    raw_right = cv2.remap(right, map_x, map_y, cv2.INTER_LINEAR)
    distorted = StereoCalibration(replace(rig.left, D=D), replace(rig.right, D=D))
    result = DisparityProcessor(distorted, default_params()).process(raw_left, raw_right)
    core = result.valid.copy()
    core[:40], core[-40:], core[:, :100], core[:, -40:] = False, False, False, False
    assert core.sum() > 10000
    assert np.median(np.abs(result.disparity - truth)[core]) < 0.3


@pytest.mark.parametrize('left, right, message', [
    (np.zeros((240, 320), np.uint8), np.zeros((120, 160), np.uint8), 'right image is 160x120'),
    (np.zeros((120, 160), np.uint8), np.zeros((120, 160), np.uint8), 'calibration is 320x240'),
    (np.zeros((240, 320), np.uint16), np.zeros((240, 320), np.uint16), 'uint8'),
    (np.zeros((0, 0), np.uint8), np.zeros((0, 0), np.uint8), 'empty'),
    (np.zeros((240, 320, 4), np.uint8), np.zeros((240, 320, 4), np.uint8), 'channels'),
])
def test_bad_images_raise_value_error(left, right, message) -> None:  # type: ignore[no-untyped-def]
    processor = DisparityProcessor(ideal_stereo(320, 240, 300.0, 0.12), default_params())
    with pytest.raises(ValueError, match=message):
        processor.process(left, right)


@pytest.mark.parametrize('change, message', [
    ({'num_disparities': 50}, 'multiple of 16'),
    ({'block_size': 8}, 'odd'),
    ({'block_size': 3}, 'block_size'),
    ({'algorithm': 'magic'}, 'algorithm'),
    ({'lr_check': 'yes'}, 'lr_check'),
    ({'prefilter_cap': 0}, 'prefilter_cap'),
    ({'uniqueness_ratio': -1}, 'uniqueness_ratio'),
    ({'max_match_width': -1}, 'max_match_width'),
    ({'min_depth_m': -1.0}, 'min_depth_m'),
    ({'max_depth_m': -1.0}, 'max_depth_m'),
    ({'max_depth_m': 1.0}, 'beyond min_depth_m'),
    ({'min_depth_m': 8.0}, 'beyond min_depth_m'),
    ({'match_threads': 3}, 'match_threads'),
    ({'block_size': 9.0}, 'block_size must be an integer, got 9.0'),
    ({'speckle_range': True}, 'speckle_range must be an integer'),
    ({'speckle_range': 0}, 'speckle_range 0 removes every disparity'),  # was accepted
    ({'min_depth_m': float('nan')}, 'min_depth_m must be a finite number'),
    ({'lr_check': False}, 'lr_check must be a string'),
])
def test_bad_params_raise_value_error(change, message) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match=message):
        DisparityProcessor(ideal_stereo(320, 240, 300.0, 0.12),
                           replace(default_params(), **change))


def test_images_the_matcher_cannot_work_on_are_refused_with_the_reason() -> None:
    with pytest.raises(ValueError, match='8x8 images are smaller than the 9 px matching window'):
        DisparityProcessor(ideal_stereo(8, 8, 300.0, 0.12), default_params())
    # 1 to 6 m at f 300 px and T 0.12 m: 32 disparities from 6 px. The window's first column
    # is 6 + 32 + 4 - 1 = 41 and its last is 10 from the right edge, so 52 px leave none.
    with pytest.raises(ValueError, match=r'disparities 6\.\.37 .* need them wider than 52 px'):
        DisparityProcessor(ideal_stereo(52, 40, 300.0, 0.12), default_params())
    processor = DisparityProcessor(ideal_stereo(56, 40, 300.0, 0.12), default_params())
    try:
        assert processor.valid_window()[2] > 0
        # A switch to an unusable calibration is refused, and the old one stays in use.
        with pytest.raises(ValueError, match='no column to match'):
            processor.set_calibration(ideal_stereo(52, 40, 300.0, 0.12))
        assert processor.calibration.size == (56, 40)
    finally:
        processor.close()


def test_uncalibrated_camera_is_rejected() -> None:
    rig = ideal_stereo(320, 240, 300.0, 0.12)
    with pytest.raises(ValueError, match='uncalibrated'):
        DisparityProcessor(StereoCalibration(replace(rig.left, K=np.zeros((3, 3))), rig.right),
                           default_params())


def test_pairing_by_stamp_when_streams_arrive_out_of_order() -> None:
    """The node's 4-stream exact-stamp pairing: right before left, infos interleaved."""
    sync: ExactTimeSynchronizer[str] = ExactTimeSynchronizer(4, queue_size=10)
    arrivals = [(1, 200), (3, 200), (1, 100), (0, 100), (2, 100), (3, 100), (0, 200),
                (2, 200), (3, 300), (0, 300), (1, 300), (2, 300)]
    complete = []
    for stream, stamp in arrivals:
        group = sync.add(stream, stamp, f'{stream}@{stamp}')
        if group is not None:
            complete.append(group)
    assert complete == [tuple(f'{s}@{t}' for s in range(4)) for t in (100, 200, 300)]


def _pair_messages(rig: StereoCalibration, left: np.ndarray, right: np.ndarray,
                   stamp_ns: int) -> list:  # type: ignore[type-arg]
    """The node's four inputs for one mono pair: left, right image, left, right camera_info."""
    from mocap_ros.ros.camera_info_msg import calibration_to_msg
    from mocap_ros.ros.image_conversion import array_to_image
    from mocap_ros.ros.stamps import ns_to_stamp

    stamp = ns_to_stamp(stamp_ns)
    return [array_to_image(left, 'mono8', stamp, 'l'), array_to_image(right, 'mono8', stamp, 'r'),
            calibration_to_msg(rig.left, stamp, 'l'), calibration_to_msg(rig.right, stamp, 'r')]


@contextlib.contextmanager
def _in_process_node(cli_args: list[str] | None = None) -> Iterator[Any]:
    """A DisparityNode in this process, for tests that call its callbacks directly.

    Destroyed on leaving, which waits for the pairs still matching in the background.
    """
    import rclpy

    from mocap_ros.nodes.disparity import DisparityNode

    rclpy.init()
    try:
        node = DisparityNode(cli_args)
        try:
            yield node
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_node_pairs_out_of_order_messages_in_process() -> None:
    """DisparityNode's subscription callbacks, called directly in a shuffled order."""
    from sensor_msgs.msg import Image

    rig = ideal_stereo(320, 240, 300.0, 0.12)
    left, right, _ = textured_pair()
    with _in_process_node() as node:
        pairs: list[int] = []
        node._publish = lambda result, header: pairs.append(header.stamp.nanosec)  # type: ignore[method-assign]

        a, b = (_pair_messages(rig, left, right, ns) for ns in (1000, 2000))
        for stream, msg in [(1, b[1]), (1, a[1]), (3, a[3]), (2, b[2]), (0, a[0]), (2, a[2]),
                            (3, b[3]), (0, b[0])]:
            node._on_message(stream, msg)
        assert pairs == [1000, 2000]
        # Bad input is skipped and counted, not published.
        bad = _pair_messages(rig, left, right, 3000)
        bad[1] = Image(header=bad[1].header, encoding='bgr8', width=320, height=240, step=960,
                       data=bytes(10))
        for stream, msg in enumerate(bad):
            node._on_message(stream, msg)
        assert pairs == [1000, 2000] and node.skipped == 1


def test_node_says_why_no_pair_is_matched() -> None:
    """Stamps that never match, or a stream that never comes, are a warning, not silence."""
    rig = ideal_stereo(320, 240, 300.0, 0.12)
    left, right, _ = textured_pair()
    with _in_process_node() as node:
        published: list[int] = []
        node._publish = lambda result, header: published.append(1)  # type: ignore[method-assign]
        assert node._take_stall_report() is None
        for k in range(1, 16):  # the right camera stamps 5 ms after the left one
            own, late = (_pair_messages(rig, left, right, k * 10**8 + offset)
                         for offset in (0, 5_000_000))
            for stream, msg in enumerate((own[0], late[1], own[2], late[3])):
                node._on_message(stream, msg)
        said = node._take_stall_report() or ''
        assert 'must carry the same stamp, or set approximate_sync' in said
        assert node._take_stall_report() is None  # nothing came since
        for k in range(20, 35):  # no right camera_info at all
            messages = _pair_messages(rig, left, right, k * 10**8)
            for stream in (0, 1, 2):
                node._on_message(stream, messages[stream])
        assert 'no right camera_info came with any of them' in (node._take_stall_report() or '')
        for stream, msg in enumerate(_pair_messages(rig, left, right, 40 * 10**8)):
            node._on_message(stream, msg)
        assert published == [1] and node._take_stall_report() is None


def test_node_publishes_the_rectified_image_before_it_matches(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """So attention can search the image for the face while the pair is matched."""
    events: list[str] = []
    match = DisparityProcessor.match

    def logged_match(self: DisparityProcessor, pair: RectifiedPair,
                     threads: int | None = None) -> DisparityResult:
        events.append('match')
        return match(self, pair, threads)

    monkeypatch.setattr(DisparityProcessor, 'match', logged_match)
    rig = ideal_stereo(320, 240, 300.0, 0.12)
    left, right, _ = textured_pair()
    with _in_process_node() as node:
        rect_publish = node._rect_pub.publish
        node._rect_pub.publish = lambda msg: (events.append('image_rect'), rect_publish(msg))  # type: ignore[method-assign]
        node._publish = lambda result, header: events.append(f'disparity {header.frame_id}')  # type: ignore[method-assign]
        for stream, msg in enumerate(_pair_messages(rig, left, right, 1000)):
            node._on_message(stream, msg)
        assert events == ['image_rect', 'match', 'disparity l']


def _feed_frames(node, rig: StereoCalibration, images: list[tuple[np.ndarray, np.ndarray]],  # type: ignore[no-untyped-def]
                 first_ns: int = 1000, period_ns: int = 1000) -> list[int]:
    """Hand the node each pair's four messages, back to back; return the stamps."""
    stamps = []
    for k, (left, right) in enumerate(images):
        stamps.append(first_ns + k * period_ns)
        for stream, msg in enumerate(_pair_messages(rig, left, right, stamps[-1])):
            node._on_message(stream, msg)
    return stamps


def test_node_matching_in_the_background_publishes_every_pair_in_order_as_inline() -> None:
    """background_match always: the same disparities as the processor's, in frame order."""
    import threading

    from mocap_ros.ros.stamps import stamp_to_ns

    rig = ideal_stereo(320, 240, 300.0, 0.12)
    images = [textured_pair(background_d=12 + k % 3)[:2] for k in range(8)]
    processor = DisparityProcessor(rig, replace(default_params(), match_threads=1))
    try:
        expected = [processor.process(left, right).disparity for left, right in images]
    finally:
        processor.close()
    published: list[tuple[int, np.ndarray, int]] = []
    with _in_process_node(['--ros-args', '-p', 'background_match:=always']) as node:
        node._publish = lambda result, header: published.append(  # type: ignore[method-assign]
            (stamp_to_ns(header.stamp), result.disparity, threading.get_ident()))
        stamps = _feed_frames(node, rig, images)
    assert [stamp for stamp, _, _ in published] == stamps
    assert all(thread != threading.get_ident() for _, _, thread in published)
    for (_, disparity, _), truth in zip(published, expected, strict=True):
        np.testing.assert_array_equal(disparity, truth)


def test_node_matching_in_the_background_finishes_each_pair_with_its_own_calibration() -> None:
    """A new camera_info waits for the pairs matching with the old one (none is skipped)."""
    rig = ideal_stereo(320, 240, 300.0, 0.12)
    # The right principal point 4 px further right: every disparity comes out 4 px smaller.
    K, P = rig.right.K.copy(), rig.right.P.copy()
    K[0, 2] += 4.0
    P[0, 2] += 4.0
    rigs = (rig, replace(rig, right=replace(rig.right, K=K, P=P)))
    left, right, _ = textured_pair()
    expected = []
    for rig in rigs:
        processor = DisparityProcessor(rig, replace(default_params(), match_threads=1))
        try:
            expected.append(processor.process(left, right).disparity)
        finally:
            processor.close()
    assert not np.array_equal(*expected)  # the two calibrations give different maps
    published: list[np.ndarray] = []
    with _in_process_node(['--ros-args', '-p', 'background_match:=always']) as node:
        node._publish = lambda result, header: published.append(  # type: ignore[method-assign]
            result.disparity)
        _feed_frames(node, rigs[0], [(left, right)] * 3)
        _feed_frames(node, rigs[1], [(left, right)] * 3, first_ns=10_000)
    assert node.processed == 6 and node.skipped == 0
    for k, disparity in enumerate(published):
        np.testing.assert_array_equal(disparity, expected[k // 3])


def test_node_matching_in_the_background_in_a_container_hands_over_every_pair_in_order() -> None:
    """Published from the worker thread, the outputs wake the shared executor (the bus's path)."""
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import CameraInfo, Image
    from stereo_msgs.msg import DisparityImage

    from mocap_ros.nodes.disparity import DisparityNode
    from mocap_ros.ros import qos
    from mocap_ros.ros.lean_executor import LeanExecutor
    from mocap_ros.ros.stamps import stamp_to_ns

    class LocalNode(Node):
        INTRA_PROCESS_SAFE = True

    rig = ideal_stereo(320, 240, 300.0, 0.12)
    left, right, _ = textured_pair()
    rclpy.init()
    try:
        executor = LeanExecutor(intra_process=True)
        node = DisparityNode(['--ros-args', '-p', 'background_match:=always'])
        camera = LocalNode('camera')
        pubs = [camera.create_publisher(kind, topic, qos.IMAGE_PUB_QOS) for kind, topic in (
            (Image, '/stereo/left/image_raw'), (Image, '/stereo/right/image_raw'),
            (CameraInfo, '/stereo/left/camera_info'), (CameraInfo, '/stereo/right/camera_info'))]
        received: list[int] = []
        viewer = LocalNode('viewer')
        viewer.create_subscription(DisparityImage, '/stereo/disparity',
                                   lambda msg: received.append(stamp_to_ns(msg.header.stamp)),
                                   qos.IMAGE_QOS)
        for member in (node, camera, viewer):
            executor.add_node(member)
        assert spin_executor_until(executor, lambda: all(
            pub.get_subscription_count() for pub in (*pubs, node._disparity_pub)), 10.0)
        executor.spin_once(timeout_sec=0.0)  # the bus routes what matched
        stamps = [1000 + 1000 * k for k in range(6)]
        for stamp_ns in stamps:
            for pub, msg in zip(pubs, _pair_messages(rig, left, right, stamp_ns), strict=True):
                pub.publish(msg)
            spin_executor_until(executor, lambda: False, 0.05)
        assert spin_executor_until(executor, lambda: len(received) == len(stamps), 10.0)
        assert received == stamps
        assert node._in_background and executor.bus is not None and executor.bus.handed_over
        executor.shutdown()
        for member in (node, camera, viewer):
            member.destroy_node()
    finally:
        rclpy.try_shutdown()


@pytest.mark.parametrize('shared', [True, False])
def test_node_on_auto_matches_in_the_background_only_when_busy_on_a_shared_executor(
        shared: bool) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from mocap_ros.nodes.disparity import DisparityNode

    rig = ideal_stereo(320, 240, 300.0, 0.12)
    left, right, _ = textured_pair()
    rclpy.init()
    try:
        executor = SingleThreadedExecutor()
        node = DisparityNode()
        executor.add_node(node)
        other = Node('another_node_of_the_process')
        if shared:
            executor.add_node(other)
        _feed_frames(node, rig, [(left, right)] * 3)
        assert not node._in_background  # too few frames to call the node busy
        _feed_frames(node, rig, [(left, right)] * 30, first_ns=10_000)  # back to back
        assert node._in_background == shared
        executor.shutdown()
        node.destroy_node()  # waits for the pairs still matching
        other.destroy_node()
        assert node.processed == 33 and node.skipped == 0
    finally:
        rclpy.try_shutdown()


def test_node_config_loads() -> None:
    assert config_path('disparity.yaml').is_file()
    assert set(load_defaults('disparity')) >= {f.name for f in fields(DisparityParams)}


@pytest.mark.parametrize('module', ['disparity', 'stereo_driver'])
def test_node_config_defaults_fit_their_param_specs(module: str) -> None:
    import importlib

    from mocap_ros.ros.params import check_value

    specs = importlib.import_module(f'mocap_ros.nodes.{module}').PARAMS
    defaults = load_defaults(module)
    assert {spec.name for spec in specs} == set(defaults)
    for spec in specs:
        check_value(spec, defaults[spec.name])
        if spec.min_value is not None and not isinstance(defaults[spec.name], bool):
            assert isinstance(defaults[spec.name], (int, float)), spec.name
