"""Built-in gestures: joint limits, collisions, smoothness, and the paper's two regimes."""

from __future__ import annotations

import numpy as np
import pytest

from mocap_ros.core.body_model import arm_forward_kinematics, load_body_model
from mocap_ros.core.synth.gestures import (
    GESTURES,
    gesture_names,
    get_gesture,
    sample,
    within_limits,
)

MODEL = load_body_model()
RATE_HZ = 60.0


def _times(name: str) -> np.ndarray:
    return np.arange(0.0, 2.0 * GESTURES[name].period, 1.0 / RATE_HZ)


def _hand_clearance(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Per frame, the smallest distance of either hand centre outside the torso box."""
    box = MODEL.dimensions.torso_box.bounds
    low, high = box[0::2], box[1::2]
    out = []
    for a, b in zip(left, right, strict=True):
        hands = [arm_forward_kinematics(MODEL.dimensions, s, x).hand
                 for s, x in (('left', a), ('right', b))]
        gaps = [np.linalg.norm(np.maximum(np.maximum(low - h, h - high), 0.0)) for h in hands]
        out.append(min(gaps))
    return np.array(out)


def test_the_paper_gestures_are_built_in() -> None:
    assert set(gesture_names()) >= {
        'slow_wave', 'reach', 'both_arms_up', 'hands_near_body', 'fast_large'
    }
    with pytest.raises(ValueError, match='known gestures: rest, slow_wave'):
        get_gesture('moonwalk')


@pytest.mark.parametrize('name', sorted(GESTURES))
def test_gesture_stays_within_joint_limits(name: str) -> None:
    left, right = sample(GESTURES[name], _times(name))
    assert within_limits(MODEL.limits, left, right)
    assert np.all(np.isfinite(left)) and np.all(np.isfinite(right))


@pytest.mark.parametrize('name', sorted(GESTURES))
def test_gesture_is_collision_free(name: str) -> None:
    collision = pytest.importorskip('mocap_ros.core.collision')
    checker = collision.CollisionChecker(MODEL.dimensions)
    left, right = sample(GESTURES[name], _times(name)[::2])
    pairs = enumerate(zip(left, right, strict=True))
    hits = [(k, checker.colliding_pairs(a, b)) for k, (a, b) in pairs if checker.collides(a, b)]
    assert hits == []


@pytest.mark.parametrize('name', sorted(GESTURES))
def test_gesture_is_smooth_and_periodic(name: str) -> None:
    gesture = GESTURES[name]
    left, right = sample(gesture, _times(name))
    steps = np.abs(np.diff(np.concatenate([left, right], axis=1), axis=0))
    assert steps.max() < 0.12  # rad per 1/60 s: under 7.2 rad/s even for the fast moves
    start, end = gesture(0.0), gesture(gesture.period)
    assert np.allclose(start[0], end[0]) and np.allclose(start[1], end[1])


def test_fast_large_is_fast_and_large() -> None:
    left, right = sample(GESTURES['fast_large'], _times('fast_large'))
    for angles in (left, right):
        assert np.ptp(angles[:, 0]) > 1.5 and np.ptp(angles[:, 3]) > 1.5
    speed = np.abs(np.diff(left, axis=0)).max(axis=0) * RATE_HZ
    slow = np.abs(np.diff(sample(GESTURES['slow_wave'], _times('slow_wave'))[0], axis=0))
    assert speed.max() > 3.0 * slow.max() * RATE_HZ


def test_hands_near_the_body_versus_far_from_it() -> None:
    near = _hand_clearance(*sample(GESTURES['hands_near_body'], _times('hands_near_body')))
    far = _hand_clearance(*sample(GESTURES['slow_wave'], _times('slow_wave')))
    assert np.median(near) < 0.16
    assert np.min(far) > 0.2
    fast = _hand_clearance(*sample(GESTURES['fast_large'], _times('fast_large')))
    assert np.min(fast) < 0.15  # the fast sweeps pass close to the torso at times
