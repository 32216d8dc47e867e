"""Model scaling from the head point (paper 3.4): geometry, noise, outliers, clamping."""

from __future__ import annotations

import numpy as np
import pytest

from mocap_ros.core.body_model import load_body_model
from mocap_ros.core.height_estimator import HeightEstimator, ratio_from_height
from mocap_ros.core.root_estimator import camera_up

MODEL = load_body_model().dimensions
HEAD_STANDING = MODEL.hip_height_standing + MODEL.head_center[2]  # 1.59 m for 1.70 m


def _head_point(head_height: float, camera_height: float, pitch: float, depth: float,
                lateral: float = 0.0) -> np.ndarray:
    """Camera-frame point at ``head_height`` above the floor, ``depth`` ahead horizontally."""
    up = camera_up(pitch)
    forward = np.array([0.0, -np.sin(pitch), np.cos(pitch)])  # horizontal forward in camera
    right = np.array([1.0, 0.0, 0.0])
    return (head_height - camera_height) * up + depth * forward + lateral * right


@pytest.mark.parametrize('pitch', [0.0, 0.25])
@pytest.mark.parametrize('height', [1.55, 1.70, 1.92])
def test_standing_height_exact(pitch: float, height: float) -> None:
    estimator = HeightEstimator(MODEL, camera_height_m=1.2, camera_pitch_rad=pitch,
                                min_samples=5)
    head_h = HEAD_STANDING * height / 1.70
    result = None
    for k in range(5):
        result = estimator.add(_head_point(head_h, 1.2, pitch, 2.0 + 0.1 * k, 0.1 * k))
    assert result == pytest.approx(ratio_from_height(height), abs=1e-9)
    assert estimator.height_m == pytest.approx(height, abs=1e-9)


def test_seated_height() -> None:
    estimator = HeightEstimator(MODEL, camera_height_m=1.0, posture='seated', seat_height_m=0.45,
                                min_samples=3)
    ratio = 1.1
    head_h = 0.45 + ratio * (MODEL.hip_above_seat + MODEL.head_center[2])
    for _ in range(3):
        estimator.add(_head_point(head_h, 1.0, 0.0, 2.0))
    assert estimator.ratio == pytest.approx(ratio)


def test_no_estimate_before_min_samples() -> None:
    estimator = HeightEstimator(MODEL, camera_height_m=1.2, min_samples=10)
    point = _head_point(HEAD_STANDING, 1.2, 0.0, 2.0)
    for _ in range(9):
        assert estimator.add(point) is None
    assert estimator.add(point) == pytest.approx(1.0)


def test_robust_to_noise_and_outliers() -> None:
    rng = np.random.default_rng(1)
    estimator = HeightEstimator(MODEL, camera_height_m=1.3, camera_pitch_rad=0.1, window=100)
    truth = 1.80
    head_h = HEAD_STANDING * truth / 1.70
    for k in range(400):
        point = _head_point(head_h, 1.3, 0.1, 2.5) + rng.normal(scale=0.015, size=3)
        if k % 5 == 0:  # 20 % gross outliers: hands or background mistaken for the head
            point = point + np.array([0.0, rng.uniform(-0.8, 0.8), rng.uniform(-1.0, 2.0)])
        if k % 50 == 7:
            point = np.array([np.nan, 0.0, 1.0])
        if k % 50 == 9:
            point = np.array([0.0, 0.0, -1.0])
        estimator.add(point)
    assert estimator.height_m == pytest.approx(truth, abs=0.01)
    assert estimator.rejected >= 16


def test_clamped_to_plausible_range() -> None:
    tall = HeightEstimator(MODEL, camera_height_m=1.2, min_samples=3)
    short = HeightEstimator(MODEL, camera_height_m=1.2, min_samples=3)
    for _ in range(3):
        tall.add(_head_point(HEAD_STANDING * 2.6 / 1.70, 1.2, 0.0, 3.0))
        short.add(_head_point(HEAD_STANDING * 0.8 / 1.70, 1.2, 0.0, 3.0))
    assert tall.height_m == pytest.approx(2.2)
    assert short.height_m == pytest.approx(1.0)
    # What the samples said, for the model scaler's warning (a wrong rig setting, mostly).
    assert tall.clamped_from_m == pytest.approx(2.6)
    assert short.clamped_from_m == pytest.approx(0.8)
    inside = HeightEstimator(MODEL, camera_height_m=1.2, min_samples=3)
    for _ in range(3):
        inside.add(_head_point(HEAD_STANDING * 1.9 / 1.70, 1.2, 0.0, 3.0))
    assert inside.height_m == pytest.approx(1.9) and inside.clamped_from_m is None
    tall.reset()
    assert tall.clamped_from_m is None


def test_bad_configuration() -> None:
    with pytest.raises(ValueError):
        HeightEstimator(MODEL, 1.0, posture='lying')  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        HeightEstimator(MODEL, 1.0, window=5, min_samples=6)
