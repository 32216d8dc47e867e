"""UpperBodySolver with the natural-swivel elbow prior (elbow_prior='head')."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from test_collision import sampled_collisions  # independent point-sampling ground truth
from test_pose_solver import assert_valid, valid_pose_targets

from mocap_ros.core.body_model import MIRROR_BODY, load_body_model, shoulder_rotation
from mocap_ros.core.pose_solver import UpperBodySolver
from mocap_ros.core.swivel import natural_elbow_direction

MODEL = load_body_model()
DIMS = MODEL.dimensions
DT = 1.0 / 30.0
UP = np.array([0.0, 0.0, 1.0])  # body frame


def _natural_elbow_in_body(dims, hand: np.ndarray, weight: float) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Where the prior puts the left elbow, computed in ``body`` (the solver works in w)."""
    shoulder = dims.shoulder
    p = hand - shoulder
    d = float(np.linalg.norm(p))
    l1, l2 = dims.upper_arm_length, dims.forearm_length
    b = (d * d + l1 * l1 - l2 * l2) / (2.0 * d)
    r = math.sqrt(l1 * l1 - b * b)
    prior = natural_elbow_direction(p, dims.head_center - shoulder, UP, b, r, weight)
    return np.asarray(shoulder + b * p / d + r * prior.direction)


def _elbow_axis_w(angles: np.ndarray) -> np.ndarray:
    return np.asarray(shoulder_rotation(*angles[:3])[:, 0])


def _swivel_change(previous_axis: np.ndarray, angles: np.ndarray, hand_w: np.ndarray) -> float:
    """Rotation about the hand axis from the continuity elbow (previous axis projected)."""
    u = hand_w / np.linalg.norm(hand_w)
    base = previous_axis - (previous_axis @ u) * u
    base /= np.linalg.norm(base)
    axis = _elbow_axis_w(angles)
    return abs(math.atan2(float(np.cross(base, axis) @ u), float(base @ axis)))


def _hand_w(pose) -> np.ndarray:  # type: ignore[no-untyped-def]
    rel = (pose.hand - pose.shoulder) * np.array([1.0, 1.0 if pose.shoulder[1] > 0 else -1.0, 1.0])
    return np.array([rel[1], rel[0], -rel[2]])


@pytest.mark.parametrize('weight', [0.0, 1.0])
def test_elbow_settles_on_the_natural_swivel_for_a_still_hand(weight: float) -> None:
    solver = UpperBodySolver(MODEL, elbow_prior='head', swivel_gravity_weight=weight,
                             max_elbow_swing_rate=15.0)
    hand = np.array([0.25, 0.35, 0.45])  # forward and out at chest height: valid, clear
    expected = _natural_elbow_in_body(DIMS, hand, weight)
    for _ in range(90):  # 3 s: 15 time constants
        result = solver.solve(hand, MIRROR_BODY @ hand, DT)
        assert_valid(solver, result)
    assert result.left.status == 'direct'
    np.testing.assert_allclose(result.left.pose.elbow, expected, atol=1e-4)
    np.testing.assert_allclose(result.right.pose.elbow, MIRROR_BODY @ expected, atol=1e-4)
    np.testing.assert_allclose(result.left.pose.hand, hand, atol=1e-9)


def test_prior_follows_the_scaled_body() -> None:
    solver = UpperBodySolver(MODEL, elbow_prior='head', swivel_gravity_weight=1.0)
    solver.set_scale(1.2)
    hand = np.array([0.3, 0.42, 0.55])
    for _ in range(90):
        result = solver.solve(hand, None, DT)
    expected = _natural_elbow_in_body(solver.dimensions, hand, 1.0)
    np.testing.assert_allclose(result.left.pose.elbow, expected, atol=1e-4)


def test_prior_differs_from_the_paper_and_never_lowers() -> None:
    paper = UpperBodySolver(MODEL, prefer_lower_elbow=True)
    prior = UpperBodySolver(MODEL, elbow_prior='head', prefer_lower_elbow=True)
    hand = np.array([0.25, 0.4, 0.5])
    for _ in range(60):
        a, b = paper.solve(hand, None, DT).left, prior.solve(hand, None, DT).left
        assert b.status != 'lowered'
    assert a.status in ('direct', 'lowered')
    assert np.linalg.norm(a.pose.elbow - b.pose.elbow) > 0.05  # the paper keeps it low


def test_swing_bound_holds_with_the_prior_step_included() -> None:
    rate = 3.0  # rad/s: 0.1 rad a frame
    solver = UpperBodySolver(MODEL, elbow_prior='head', swivel_time_constant=0.0,
                             max_elbow_swing_rate=rate)
    rng = np.random.default_rng(21)
    previous = {'left': _elbow_axis_w(solver.solve(None, None, DT).left.pose.angles)}
    statuses = set()
    for step in range(400):
        t = step * DT
        # A smooth path through the workspace, past the body, plus jumps now and then.
        hand = DIMS.shoulder + 0.28 * np.array(
            [math.sin(0.9 * t) + 0.6, math.cos(1.3 * t) * 0.8, math.sin(0.5 * t)]
        )
        if step % 97 == 0:
            hand = DIMS.shoulder + rng.normal(size=3) * 0.25
        result = solver.solve(hand, MIRROR_BODY @ hand, DT)
        assert_valid(solver, result)
        arm = result.left
        statuses.add(arm.status)
        if arm.status in ('direct', 'alternative'):
            change = _swivel_change(previous['left'], arm.pose.angles, _hand_w(arm.pose))
            assert change <= rate * DT + 1e-9
        previous['left'] = _elbow_axis_w(arm.pose.angles)
    assert {'direct', 'alternative'} <= statuses


def test_poses_stay_valid_near_and_inside_the_body() -> None:
    rng = np.random.default_rng(22)
    solver = UpperBodySolver(MODEL, elbow_prior='head', swivel_gravity_weight=1.0,
                             max_elbow_swing_rate=15.0, reacquire_after_s=0.25)
    statuses: set[str] = set()
    for _ in range(200):
        left = DIMS.shoulder + rng.normal(size=3) * 0.25
        right = MIRROR_BODY @ DIMS.shoulder + rng.normal(size=3) * 0.25
        for _ in range(3):  # a few frames each, so the prior acts
            result = solver.solve(left, right, DT)
            statuses |= {result.left.status, result.right.status}
            assert_valid(solver, result)
        assert sampled_collisions(DIMS, result.left.pose.angles, result.right.pose.angles) == set()
    assert {'direct', 'alternative', 'held'} <= statuses
    assert 'lowered' not in statuses


def test_scalar_fast_path_decides_exactly_like_the_batch_with_the_prior() -> None:
    rng = np.random.default_rng(23)
    options = {'elbow_prior': 'head', 'swivel_gravity_weight': 1.0, 'max_elbow_swing_rate': 15.0}
    fast, batch = UpperBodySolver(MODEL, **options), UpperBodySolver(MODEL, **options)
    batch._scalar_fast_path = False
    _, hands = valid_pose_targets(100, seed=24)
    noise = [(DIMS.shoulder + rng.normal(size=3) * 0.25,
              MIRROR_BODY @ DIMS.shoulder + rng.normal(size=3) * 0.25) for _ in range(100)]
    statuses = set()
    for left, right in list(hands) + noise:
        a, b = fast.solve(left, right, DT), batch.solve(left, right, DT)
        for x, y in ((a.left, b.left), (a.right, b.right)):
            assert x.status == y.status
            np.testing.assert_allclose(x.pose.angles, y.pose.angles, atol=1e-9)
            statuses.add(x.status)
    assert {'direct', 'alternative'} <= statuses


def test_still_hand_gives_a_smooth_settling_without_jumps() -> None:
    solver = UpperBodySolver(MODEL, elbow_prior='head', swivel_gravity_weight=1.0,
                             max_elbow_swing_rate=15.0)
    hand = np.array([0.3, 0.45, 0.6])
    previous = solver.solve(hand, None, DT).left.pose.elbow
    steps = []
    for _ in range(60):
        elbow = solver.solve(hand, None, DT).left.pose.elbow
        steps.append(float(np.linalg.norm(elbow - previous)))
        previous = elbow
    # First order: each step a fixed fraction smaller than the one before, never a jump.
    assert steps[0] < 0.05
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(steps))
    assert steps[-1] < 1e-4


@pytest.mark.parametrize('options', [
    {'elbow_prior': 'kim'}, {'swivel_time_constant': -0.1}, {'swivel_time_constant': math.nan},
    {'swivel_time_constant': math.inf}, {'swivel_gravity_weight': -1.0},
    {'swivel_gravity_weight': math.nan},
])
def test_bad_prior_settings_are_rejected(options: dict[str, object]) -> None:
    with pytest.raises(ValueError):
        UpperBodySolver(MODEL, **options)  # type: ignore[arg-type]
