"""UpperBodySolver (paper 3.2-3.3): targets reproduced, invariants kept, statuses honest."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_collision import sampled_collisions  # independent point-sampling ground truth

from mocap_ros.core import pose_solver
from mocap_ros.core.alternatives import alternative_angles
from mocap_ros.core.arm_ik import choose_elbow_axis, circle_frames, elbow_circle, reach_limits
from mocap_ros.core.body_model import (
    JOINT_NAMES,
    MIRROR_BODY,
    R_BODY_SHOULDER,
    angles_to_joint_positions,
    arm_forward_kinematics,
    load_body_model,
    rest_angles,
    shoulder_rotation,
)
from mocap_ros.core.collision import CollisionChecker
from mocap_ros.core.pose_solver import ArmResult, UpperBodyResult, UpperBodySolver
from mocap_ros.core.shoulder_angles import angles_within_limits

MODEL = load_body_model()
DIMS = MODEL.dimensions
LIMITS = MODEL.limits
L1, L2 = DIMS.upper_arm_length, DIMS.forearm_length
MM = 1e-3


def valid_pose_targets(count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Angles (count, 2, 4) of valid poses and their hand positions (count, 2, 3)."""
    rng = np.random.default_rng(seed)
    checker = CollisionChecker(DIMS)
    angles, hands = [], []
    while len(angles) < count:
        left, right = rng.uniform(LIMITS.lower, LIMITS.upper, size=(2, 4))
        if checker.collides(left, right):
            continue
        angles.append((left, right))
        hands.append(
            (
                arm_forward_kinematics(DIMS, 'left', left).hand,
                arm_forward_kinematics(DIMS, 'right', right).hand,
            )
        )
    return np.array(angles), np.array(hands)


def settle_at_rest(solver: UpperBodySolver, dt: float = 1.0 / 30.0) -> None:
    """Reset, then solve the rest pose's own hands: the arms then have a pose to stay near."""
    solver.reset()
    rest = solver.solve(None, None, dt)
    settled = solver.solve(rest.left.pose.hand, rest.right.pose.hand, dt)
    assert settled.left.status != 'held' and settled.right.status != 'held'


def assert_valid(solver: UpperBodySolver, result: UpperBodyResult) -> None:
    """Every returned pose: finite, within limits, FK-consistent, collision-free."""
    dims = solver.dimensions
    for side, arm in (('left', result.left), ('right', result.right)):
        pose = arm.pose
        for value in (pose.angles, pose.shoulder, pose.elbow, pose.hand):
            assert np.all(np.isfinite(value))
        assert LIMITS.contains(pose.angles), pose.angles
        fk = arm_forward_kinematics(dims, side, pose.angles)
        np.testing.assert_allclose(fk.shoulder, pose.shoulder, atol=1e-9)
        np.testing.assert_allclose(fk.elbow, pose.elbow, atol=1e-9)
        np.testing.assert_allclose(fk.hand, pose.hand, atol=1e-9)
    left, right = result.left.pose.angles, result.right.pose.angles
    assert solver.checker.colliding_pairs(left, right) == []


def assert_elbow_on_circle(arm: ArmResult, target: np.ndarray) -> None:
    pose = arm.pose
    assert np.linalg.norm(pose.elbow - pose.shoulder) == pytest.approx(L1, abs=1e-9)
    assert np.linalg.norm(pose.hand - pose.elbow) == pytest.approx(L2, abs=1e-9)
    axis = target - pose.shoulder
    d = np.linalg.norm(axis)
    b = (d * d + L1 * L1 - L2 * L2) / (2 * d)
    assert (pose.elbow - pose.shoulder) @ axis / d == pytest.approx(b, abs=1e-9)


def test_initial_state_is_the_valid_rest_pose() -> None:
    solver = UpperBodySolver(MODEL)
    result = solver.solve(None, None)
    assert result.left.status == result.right.status == 'no_target'
    np.testing.assert_allclose(result.left.pose.angles, rest_angles())
    np.testing.assert_allclose(result.right.pose.angles, rest_angles())
    assert_valid(solver, result)
    assert sampled_collisions(DIMS, rest_angles(), rest_angles()) == set()


def test_fk_of_solution_reproduces_reachable_targets() -> None:
    _, hands = valid_pose_targets(300, seed=11)
    solver = UpperBodySolver(MODEL)
    solved = 0
    for left, right in hands:
        result = solver.solve(left, right)
        assert_valid(solver, result)
        for side, arm, target in (('left', result.left, left), ('right', result.right, right)):
            if arm.status == 'held' or arm.hand_on_body:
                continue  # on the body: moved out of it (test_a_hand_inside_the_torso_...)
            solved += 1
            assert not arm.target_clamped
            fk = arm_forward_kinematics(DIMS, side, arm.pose.angles)
            assert np.linalg.norm(fk.hand - target) < MM
            assert np.linalg.norm(arm.pose.hand - target) < MM
            assert_elbow_on_circle(arm, target)
    assert solved > 0.9 * 2 * len(hands)


def test_returned_poses_never_collide_by_independent_sampling() -> None:
    rng = np.random.default_rng(12)
    solver = UpperBodySolver(MODEL)
    statuses: set[str] = set()
    for _ in range(250):  # many targets near or inside the body
        left = DIMS.shoulder + rng.normal(size=3) * 0.25
        right = MIRROR_BODY @ DIMS.shoulder + rng.normal(size=3) * 0.25
        result = solver.solve(left, right)
        statuses |= {result.left.status, result.right.status}
        assert_valid(solver, result)
        assert sampled_collisions(DIMS, result.left.pose.angles, result.right.pose.angles) == set()
    assert {'direct', 'lowered', 'alternative', 'held'} <= statuses


def test_arms_reaching_across_each_other_stay_apart() -> None:
    solver = UpperBodySolver(MODEL)
    for s in np.linspace(0.0, 1.0, 60):  # hands sweep across the midline, in front
        left = np.array([0.3, 0.25 - 0.5 * s, 0.35])
        right = np.array([0.3, -0.25 + 0.5 * s, 0.35])
        result = solver.solve(left, right)
        assert_valid(solver, result)
        assert sampled_collisions(DIMS, result.left.pose.angles, result.right.pose.angles) == set()


def test_mirrored_targets_give_the_same_canonical_angles() -> None:
    _, hands = valid_pose_targets(100, seed=13)
    for left, _ in hands:
        if left[1] < 0.2:  # keep the arms apart so that they cannot interact
            continue
        a, b = UpperBodySolver(MODEL), UpperBodySolver(MODEL)
        on_left = a.solve(left, None).left
        on_right = b.solve(None, MIRROR_BODY @ left).right
        assert on_left.status == on_right.status
        np.testing.assert_allclose(on_left.pose.angles, on_right.pose.angles, atol=1e-12)
        np.testing.assert_allclose(
            MIRROR_BODY @ on_left.pose.elbow, on_right.pose.elbow, atol=1e-12
        )


def test_smooth_path_gives_bounded_angle_change() -> None:
    solver = UpperBodySolver(MODEL)
    shoulder = DIMS.shoulder
    previous: UpperBodyResult | None = None
    for t in np.linspace(0.0, 2 * math.pi, 400):  # a hand circle in front of the body
        left = shoulder + np.array([0.3 + 0.1 * math.cos(t), 0.05, -0.15 + 0.15 * math.sin(t)])
        right = MIRROR_BODY @ left
        result = solver.solve(left, right)
        assert_valid(solver, result)
        for arm in (result.left, result.right):
            assert arm.status != 'held'
        if previous is not None:
            for now, before in ((result.left, previous.left), (result.right, previous.right)):
                assert np.max(np.abs(now.pose.angles - before.pose.angles)) < 0.15
                assert np.linalg.norm(now.pose.elbow - before.pose.elbow) < 0.03  # no flips
        previous = result


def test_targets_inside_the_torso_hold_the_last_valid_pose_as_in_the_paper() -> None:
    solver = UpperBodySolver(MODEL, move_hands_out_of_body=False)
    first = solver.solve(np.array([0.35, 0.3, 0.3]), np.array([0.35, -0.3, 0.3]))
    inside = DIMS.torso_box.center
    result = solver.solve(inside, inside)
    assert result.left.status == result.right.status == 'held'
    assert not result.left.hand_on_body and not result.right.hand_on_body
    np.testing.assert_array_equal(result.left.pose.angles, first.left.pose.angles)
    np.testing.assert_array_equal(result.right.pose.angles, first.right.pose.angles)


def _box_distance(point: np.ndarray, bounds: np.ndarray) -> float:
    gap = np.maximum(np.maximum(bounds[0::2] - point, point - bounds[1::2]), 0.0)
    return float(np.linalg.norm(gap))


@pytest.mark.parametrize('target', [
    DIMS.torso_box.center,  # deep inside
    np.array([DIMS.torso_box.bounds[1] - 0.01, 0.03, 0.35]),  # on the belly, 1 cm in
    np.array([DIMS.head_box.bounds[1] - 0.03, 0.0, 0.66]),  # a hand on the face, 3 cm in
])
def test_a_hand_inside_the_body_is_moved_out_to_touch_it(target: np.ndarray) -> None:
    solver = UpperBodySolver(MODEL)
    radius = float(solver.checker.link_radii[1])
    first = solver.solve(np.array([0.35, 0.3, 0.3]), np.array([0.35, -0.3, 0.3]))
    result = solver.solve(target, first.right.pose.hand)
    assert_valid(solver, result)
    assert sampled_collisions(DIMS, result.left.pose.angles, result.right.pose.angles) == set()
    arm = result.left
    assert arm.status != 'held' and arm.hand_on_body and not result.right.hand_on_body
    fk = arm_forward_kinematics(DIMS, 'left', arm.pose.angles)
    np.testing.assert_allclose(fk.hand, arm.pose.hand, atol=1e-9)
    boxes = [box.bounds for box in (DIMS.hips_box, DIMS.torso_box, DIMS.head_box)]
    nearest = min(_box_distance(arm.pose.hand, bounds) for bounds in boxes)
    # Out of the body, and no farther than the last clearance tried: the hand touches it.
    factors = pose_solver.BODY_CLEARANCE_FACTORS
    assert factors[0] * radius - 1e-6 <= nearest <= factors[-1] * radius + 1e-6
    assert np.linalg.norm(arm.pose.hand - target) < 0.25
    # A hand outside the body that a pose reaches is taken as it is.
    reachable = solver.solve(np.array([0.35, 0.3, 0.3]), first.right.pose.hand).left
    assert not reachable.hand_on_body


@pytest.mark.parametrize(
    'bad',
    [None, [np.nan, 0.0, 0.0], [np.inf, 1.0, 1.0], [1.0, 2.0], 'abc', [[1.0, 2.0, 3.0]] * 2],
)
def test_unusable_targets_hold_with_no_target(bad: object) -> None:
    solver = UpperBodySolver(MODEL)
    first = solver.solve(np.array([0.35, 0.3, 0.3]), None)
    result = solver.solve(bad, bad)  # type: ignore[arg-type]
    assert result.left.status == result.right.status == 'no_target'
    np.testing.assert_array_equal(result.left.pose.angles, first.left.pose.angles)


def test_out_of_reach_and_too_close_targets_are_clamped() -> None:
    solver = UpperBodySolver(MODEL)
    limits = reach_limits(L1, L2, float(LIMITS.lower[3]), float(LIMITS.upper[3]))
    direction = np.array([0.6, 0.3, -0.4]) / np.linalg.norm([0.6, 0.3, -0.4])
    result = solver.solve(DIMS.shoulder + 5.0 * direction, None).left
    assert result.target_clamped and result.status != 'held'
    np.testing.assert_allclose(result.pose.hand, DIMS.shoulder + limits.d_max * direction)
    result = solver.solve(DIMS.shoulder + 0.01 * direction, None).left
    assert result.target_clamped
    if result.status != 'held':
        np.testing.assert_allclose(result.pose.hand, DIMS.shoulder + limits.d_min * direction)
        assert result.pose.angles[3] == pytest.approx(LIMITS.upper[3])


def test_lowered_elbow_is_lower_than_the_direct_one() -> None:
    _, hands = valid_pose_targets(80, seed=14)
    lowered = 0
    for left, right in hands:
        plain = UpperBodySolver(MODEL, prefer_lower_elbow=False).solve(left, right)
        preferring = UpperBodySolver(MODEL).solve(left, right)
        for a, b in ((plain.left, preferring.left), (plain.right, preferring.right)):
            if a.status == 'direct' and b.status == 'lowered':
                lowered += 1
                assert b.pose.elbow[2] < a.pose.elbow[2]
                assert b.alternative_index in (0, 1)
                np.testing.assert_allclose(b.pose.hand, a.pose.hand)
                # exactly pi/100 about the shoulder-hand axis
                axis = (a.pose.hand - a.pose.shoulder) / np.linalg.norm(
                    a.pose.hand - a.pose.shoulder
                )
                va = a.pose.elbow - a.pose.shoulder
                vb = b.pose.elbow - b.pose.shoulder
                va, vb = va - (va @ axis) * axis, vb - (vb @ axis) * axis
                angle = math.acos(
                    np.clip(va @ vb / (np.linalg.norm(va) * np.linalg.norm(vb)), -1, 1)
                )
                assert angle == pytest.approx(math.pi / 100, abs=1e-9)
            if a.status == 'direct' and b.status == 'direct':
                assert b.pose.elbow[2] == pytest.approx(a.pose.elbow[2])
    assert lowered > 10


def _left_candidates_valid(
    target: np.ndarray, previous_left: np.ndarray, right: np.ndarray, phis: np.ndarray,
    continuous: bool,
) -> tuple[list[bool], np.ndarray]:
    """Recompute the left arm's candidates from scratch: validity and body-frame elbows."""
    checker = CollisionChecker(DIMS)
    p = R_BODY_SHOULDER.T @ (target - DIMS.shoulder)
    previous_rotation = shoulder_rotation(*previous_left[:3])
    circle = elbow_circle(p, L1, L2)
    axis = choose_elbow_axis(circle.axis, previous_rotation[:, 0], previous_rotation[:, 2])
    frames = circle_frames(circle, axis, L1, np.cos(phis), np.sin(phis))
    valid = []
    for k in range(len(phis)):
        angles = angles_within_limits(frames.rotation(k), frames.theta4, LIMITS, previous_left,
                                      continuous)
        valid.append(angles is not None and not checker.collides(angles, right))
    elbows = DIMS.shoulder[:, None] + R_BODY_SHOULDER @ frames.elbow
    return valid, elbows.T


def test_alternative_is_the_nearest_valid_one_of_equation_1() -> None:
    _, hands = valid_pose_targets(200, seed=15)
    solver = UpperBodySolver(MODEL, prefer_lower_elbow=False)
    phis = np.concatenate(([0.0], alternative_angles(20)))
    seen = held = 0
    for left, right in hands:
        before = solver.solve(None, None)
        tracking = solver.tracking('left')
        result = solver.solve(left, right).left
        if result.status not in ('alternative', 'held'):
            continue
        valid, elbows = _left_candidates_valid(
            left, before.left.pose.angles, before.right.pose.angles, phis, tracking
        )
        if result.status == 'held':
            held += 1
            assert not any(valid)
            continue
        seen += 1
        index = result.alternative_index
        assert index is not None and 0 <= index < 20
        assert valid[index + 1] and not any(valid[: index + 1])  # the nearest valid one
        np.testing.assert_allclose(result.pose.elbow, elbows[index + 1], atol=1e-9)
        assert_elbow_on_circle(result, left)
        assert np.linalg.norm(result.pose.hand - left) < MM
    assert seen > 5


def test_set_scale_keeps_angles_and_scales_positions() -> None:
    solver = UpperBodySolver(MODEL)
    first = solver.solve(np.array([0.35, 0.3, 0.3]), np.array([0.35, -0.3, 0.3]))
    solver.set_scale(1.2)
    assert solver.dimensions.upper_arm_length == pytest.approx(1.2 * L1)
    held = solver.solve(None, None)
    np.testing.assert_allclose(held.left.pose.angles, first.left.pose.angles)
    np.testing.assert_allclose(held.left.pose.hand, 1.2 * first.left.pose.hand, atol=1e-12)
    assert_valid(solver, held)
    result = solver.solve(np.array([0.4, 0.35, 0.35]), np.array([0.4, -0.35, 0.35]))
    assert_valid(solver, result)
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError):
            solver.set_scale(bad)


def test_reset_and_joint_positions() -> None:
    solver = UpperBodySolver(MODEL)
    result = solver.solve(np.array([0.35, 0.3, 0.3]), np.array([0.3, -0.3, 0.2]))
    positions = result.joint_positions()
    assert len(positions) == len(JOINT_NAMES)
    assert positions == angles_to_joint_positions(
        result.left.pose.angles, result.right.pose.angles
    )
    left = result.left.pose.angles
    assert positions[JOINT_NAMES.index('l_y_shoulder')] == pytest.approx(left[2])
    assert positions[JOINT_NAMES.index('l_p_shoulder')] == pytest.approx(left[0])
    assert positions[JOINT_NAMES.index('l_elbow')] == pytest.approx(left[3])
    solver.reset()
    again = solver.solve(None, None)
    np.testing.assert_allclose(again.left.pose.angles, rest_angles())
    np.testing.assert_allclose(again.right.pose.angles, rest_angles())


def test_bad_alternative_counts_are_rejected() -> None:
    for bad in (0, 3, -2):
        with pytest.raises(ValueError):
            UpperBodySolver(MODEL, alternatives=bad)
    values = alternative_angles(20)
    assert values[0] == pytest.approx(math.pi / 100) and values[1] == pytest.approx(-math.pi / 100)
    n = 10
    for i in range(n):
        assert values[2 * i] == pytest.approx(math.pi / 100 ** ((n - i) / n))
        assert values[2 * i + 1] == -values[2 * i]
    assert np.all(np.diff(np.abs(values[0::2])) > 0)  # nearest first
    assert alternative_angles(2).tolist() == pytest.approx([math.pi / 100, -math.pi / 100])


def test_scalar_fast_path_decides_exactly_like_the_batch() -> None:
    rng = np.random.default_rng(16)
    fast, batch = UpperBodySolver(MODEL), UpperBodySolver(MODEL)
    batch._scalar_fast_path = False
    _, hands = valid_pose_targets(150, seed=17)
    noise = [
        (
            DIMS.shoulder + rng.normal(size=3) * 0.25,
            MIRROR_BODY @ DIMS.shoulder + rng.normal(size=3) * 0.25,
        )
        for _ in range(150)
    ]
    sweep = [  # hands crossing in front: arm against arm
        (np.array([0.3, 0.25 - 0.5 * t, 0.35]), np.array([0.3, -0.25 + 0.5 * t, 0.35]))
        for t in np.linspace(0.0, 1.0, 60)
    ]
    frames = list(hands) + noise + sweep
    statuses = set()
    for left, right in frames:
        a, b = fast.solve(left, right), batch.solve(left, right)
        for x, y in ((a.left, b.left), (a.right, b.right)):
            assert x.status == y.status
            assert x.alternative_index == y.alternative_index
            np.testing.assert_allclose(x.pose.angles, y.pose.angles, atol=1e-9)
            np.testing.assert_allclose(x.pose.elbow, y.pose.elbow, atol=1e-9)
            statuses.add(x.status)
    assert {'direct', 'lowered', 'alternative', 'held'} <= statuses


def test_max_elbow_swing_limits_the_alternatives_tried() -> None:
    everything = alternative_angles(20)
    limited = UpperBodySolver(MODEL, max_elbow_swing=0.2)
    full = UpperBodySolver(MODEL)
    _, hands = valid_pose_targets(200, seed=18)
    beyond = 0
    for left, right in hands:
        settle_at_rest(limited)  # the bound applies to an arm that has a pose to stay near
        full.reset()
        a, b = limited.solve(left, right), full.solve(left, right)
        for arm in (a.left, a.right):
            if arm.alternative_index is not None:
                assert abs(everything[arm.alternative_index]) <= 0.2
        for arm in (b.left, b.right):
            if arm.alternative_index is not None and abs(everything[arm.alternative_index]) > 0.2:
                beyond += 1
    assert beyond > 0  # the full search did use wider swings on the same frames
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError):
            UpperBodySolver(MODEL, max_elbow_swing=bad)
    only_direct = UpperBodySolver(MODEL, max_elbow_swing=0.01)  # below pi/100: no alternatives
    result = only_direct.solve(np.array([0.35, 0.3, 0.3]), None).left
    assert result.status in ('direct', 'held')


def test_swing_rate_bounds_alternatives_and_a_held_arm_reacquires() -> None:
    _, hands = valid_pose_targets(200, seed=15)
    full = UpperBodySolver(MODEL, prefer_lower_elbow=False)
    for left, right in hands:
        full.reset()
        result = full.solve(left, right)
        index = result.left.alternative_index
        if result.left.status == 'alternative' and index is not None and index >= 2:
            break
    else:
        pytest.fail('no target needing a wide alternative among 200')
    swing = float(np.abs(alternative_angles(20)[index]))
    dt = 1.0 / 30.0
    bounded = UpperBodySolver(
        MODEL, prefer_lower_elbow=False, max_elbow_swing_rate=0.5 * swing / dt,
        reacquire_after_s=2.5 * dt,
    )
    # An arm with no valid pose yet has no elbow to stay near: it searches the whole circle.
    first = bounded.solve(left, right, dt).left
    assert first.status == 'alternative' and first.alternative_index == index
    settle_at_rest(bounded, dt)
    statuses = [bounded.solve(left, right, dt).left.status for _ in range(5)]
    # Too wide a swing for one frame: held until 2.5 frames of hold have passed, then taken.
    assert statuses == ['held', 'held', 'held', 'alternative', 'direct']
    np.testing.assert_allclose(bounded.solve(left, right, dt).left.pose.hand, left, atol=MM)


def test_an_arm_tracks_once_posed_and_stops_tracking_when_held_long_enough() -> None:
    solver = UpperBodySolver(MODEL, reacquire_after_s=0.25, move_hands_out_of_body=False)
    assert not solver.tracking('left')  # the rest pose was never seen
    _, hands = valid_pose_targets(1, seed=3)
    left, right = hands[0]
    assert solver.solve(left, right).left.status in ('direct', 'lowered')
    assert solver.tracking('left') and solver.tracking('right')
    inside_torso = np.array([0.0, 0.0, 0.3])  # every elbow position collides
    statuses = [solver.solve(inside_torso, right, dt=0.1).left.status for _ in range(3)]
    assert statuses == ['held'] * 3
    assert not solver.tracking('left') and solver.tracking('right')


def test_a_hand_far_beyond_reach_is_ignored_and_a_near_one_pulled_in() -> None:
    solver = UpperBodySolver(MODEL, max_overreach_m=0.35)
    _, hands = valid_pose_targets(1, seed=3)
    left, right = hands[0]
    before = solver.solve(left, right)
    shoulder = before.left.pose.shoulder
    reach = L1 + L2
    outward = (left - shoulder) / np.linalg.norm(left - shoulder)
    # 1.5 m further along the camera's line of sight: a false depth.
    far = solver.solve(shoulder + outward * (reach + 1.5), right).left
    assert far.status == 'unreachable' and not far.target_clamped
    np.testing.assert_array_equal(far.pose.angles, before.left.pose.angles)
    near = solver.solve(shoulder + outward * (reach + 0.2), right).left
    assert near.status in ('direct', 'lowered', 'alternative') and near.target_clamped
    scaled = UpperBodySolver(MODEL, max_overreach_m=0.35)
    scaled.set_scale(1.2)  # the allowance scales with the body
    scaled.solve(left * 1.2, right * 1.2)
    shoulder = scaled.solve(None, None).left.pose.shoulder
    assert scaled.solve(shoulder + outward * (1.2 * reach + 0.4), None).left.status != (
        'unreachable')
