"""Shoulder angles from wR = Rx Ry Rz: branches, wrapping, limits, continuity, gimbal lock."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from mocap_ros.core.body_model import load_body_model, shoulder_rotation
from mocap_ros.core.shoulder_angles import (
    angle_jump,
    angles_within_limits,
    batch_angles_within_limits,
    euler_xyz,
)

MODEL = load_body_model()
LIMITS = MODEL.limits
LOW, HIGH = LIMITS.lower, LIMITS.upper


def _equivalents(t1: float, t2: float, t3: float) -> list[tuple[float, float, float]]:
    """Brute force: every representation of the same rotation with shifts of up to 2 turns."""
    out = []
    for a1, a2, a3 in ((t1, t2, t3), (t1 + math.pi, math.pi - t2, t3 + math.pi)):
        for k1, k2, k3 in itertools.product(range(-2, 3), repeat=3):
            out.append((a1 + 2 * math.pi * k1, a2 + 2 * math.pi * k2, a3 + 2 * math.pi * k3))
    return out


def _inside(angles: tuple[float, float, float]) -> bool:
    return all(LOW[i] - 1e-9 <= angles[i] <= HIGH[i] + 1e-9 for i in range(3))


def test_paper_matrix_entries() -> None:
    t1, t2, t3 = 0.3, -0.7, 1.1
    R = shoulder_rotation(t1, t2, t3)
    c, s = np.cos, np.sin
    assert R[0, 2] == pytest.approx(s(t2))
    assert R[1, 2] == pytest.approx(-s(t1) * c(t2))
    assert R[2, 2] == pytest.approx(c(t1) * c(t2))
    assert R[0, 1] == pytest.approx(-c(t2) * s(t3))
    assert R[0, 0] == pytest.approx(c(t2) * c(t3))
    assert R[1, 0] == pytest.approx(s(t1) * s(t2) * c(t3) + c(t1) * s(t3))


def test_euler_round_trip() -> None:
    rng = np.random.default_rng(4)
    for t in rng.uniform(-math.pi, math.pi, size=(500, 3)):
        R = shoulder_rotation(*t)
        back = shoulder_rotation(*euler_xyz(R))
        np.testing.assert_allclose(back, R, atol=1e-12)


def test_within_limits_matches_brute_force_and_is_nearest_previous() -> None:
    rng = np.random.default_rng(5)
    for _ in range(600):
        truth = rng.uniform(-2 * math.pi, 2 * math.pi, size=3)
        previous = np.append(rng.uniform(LOW[:3], HIGH[:3]), 1.0)
        R = shoulder_rotation(*truth)
        found = angles_within_limits(R, 1.0, LIMITS, previous)
        t1, t2, t3 = euler_xyz(R)
        inside = [a for a in _equivalents(t1, t2, t3) if _inside(a)]
        if not inside:
            assert found is None
            continue
        assert found is not None
        assert LIMITS.contains(found)
        np.testing.assert_allclose(shoulder_rotation(*found[:3]), R, atol=1e-9)
        best = min(sum(abs(a[i] - previous[i]) for i in range(3)) for a in inside)
        assert sum(abs(found[i] - previous[i]) for i in range(3)) == pytest.approx(best, abs=1e-9)


def test_second_euler_branch_is_recovered() -> None:
    truth = np.array([0.4, 2.5, -0.3, 0.5])  # theta2 beyond pi/2: not asin's branch
    found = angles_within_limits(shoulder_rotation(*truth[:3]), 0.5, LIMITS, truth)
    assert found is not None
    np.testing.assert_allclose(found, truth, atol=1e-12)
    t2 = euler_xyz(shoulder_rotation(*truth[:3]))[1]
    assert abs(t2) <= math.pi / 2


def test_theta1_below_minus_pi_is_recovered_by_wrapping() -> None:
    truth = np.array([-3.2, 0.3, 0.2, 1.0])
    found = angles_within_limits(shoulder_rotation(*truth[:3]), 1.0, LIMITS, truth)
    assert found is not None
    np.testing.assert_allclose(found, truth, atol=1e-12)
    t1, _, _ = euler_xyz(shoulder_rotation(*truth[:3]))
    assert t1 > 0  # atan2 reports +3.08: only the wrap brings it within limits


def test_out_of_limits_rotation_is_rejected() -> None:
    # theta1 = 2.0 > 1.1; the other branch needs theta3 = pi, beyond 2.0
    assert angles_within_limits(shoulder_rotation(2.0, 0.0, 0.0), 1.0, LIMITS, np.zeros(4)) is None
    # elbow beyond its limits
    assert angles_within_limits(np.eye(3), -0.1, LIMITS, np.zeros(4)) is None
    assert angles_within_limits(np.eye(3), 3.0, LIMITS, np.zeros(4)) is None
    assert angles_within_limits(np.eye(3), 2.6 + 1e-12, LIMITS, np.zeros(4)) is not None


def test_gimbal_lock_keeps_previous_theta1() -> None:
    R = shoulder_rotation(0.3, math.pi / 2, 0.4)
    previous = np.array([0.1, 1.5, 0.0, 1.0])
    found = angles_within_limits(R, 1.0, LIMITS, previous)
    assert found is not None
    assert found[0] == pytest.approx(0.1)
    assert found[2] == pytest.approx(0.6)  # t1 + t3 is what the rotation fixes
    np.testing.assert_allclose(shoulder_rotation(*found[:3]), R, atol=1e-12)
    # previous theta1 forces theta3 out of limits: theta1 moves the least needed
    previous = np.array([-3.0, 1.5, 0.0, 1.0])
    found = angles_within_limits(R, 1.0, LIMITS, previous)
    assert found is not None and LIMITS.contains(found)
    np.testing.assert_allclose(shoulder_rotation(*found[:3]), R, atol=1e-12)
    assert found[2] == pytest.approx(HIGH[2])


@pytest.mark.parametrize('continuous', [False, True])
def test_batch_agrees_with_scalar(continuous: bool) -> None:
    rng = np.random.default_rng(6)
    previous = np.array([0.2, 0.5, -0.1, 1.0])
    rotations = [shoulder_rotation(*t) for t in rng.uniform(-4, 4, size=(300, 3))]
    # Near the previous angles too, where the continuity test decides.
    rotations += [shoulder_rotation(*t) for t in previous[:3] + rng.normal(0, 0.4, (300, 3))]
    rotations.append(shoulder_rotation(0.2, math.pi / 2, -0.5))
    stack = np.array(rotations)
    angles, within = batch_angles_within_limits(
        stack[:, :, 0].T, stack[:, :, 1].T, stack[:, :, 2].T, 1.0, LIMITS, previous, continuous
    )
    for k, R in enumerate(rotations):
        found = angles_within_limits(R, 1.0, LIMITS, previous, continuous)
        assert within[k] == (found is not None)
        if found is not None:
            np.testing.assert_allclose(angles[k], found, atol=1e-12)


def test_a_tracking_arm_does_not_flip_to_the_other_branch_at_a_limit() -> None:
    # theta3 just beyond its lower limit: the other branch (t1 + pi, pi - t2, t3 + pi) is
    # within the limits, the same arm, but every joint turns by about pi to reach it.
    previous = np.array([0.35, 1.15, LOW[2] + 0.02, 1.0])
    beyond = (0.36, 1.13, LOW[2] - 0.03)
    R = shoulder_rotation(*beyond)
    flipped = angles_within_limits(R, 1.0, LIMITS, previous)
    assert flipped is not None
    np.testing.assert_allclose(flipped[:3], [beyond[0] - math.pi, math.pi - beyond[1],
                                             beyond[2] + math.pi], atol=1e-9)
    assert angle_jump(tuple(flipped[:3]), tuple(previous)) > 1.0
    assert angles_within_limits(R, 1.0, LIMITS, previous, continuous=True) is None
    # Inside the limits the continuous angles are returned as before.
    inside = (0.36, 1.13, LOW[2] + 0.01)
    np.testing.assert_allclose(
        angles_within_limits(shoulder_rotation(*inside), 1.0, LIMITS, previous,
                             continuous=True)[:3], inside, atol=1e-9)


def test_angle_jump_is_small_through_the_singularity_and_large_for_a_flip() -> None:
    # Through theta2 = pi/2, theta1 and theta3 turn fast and in opposite directions while the
    # arm moves little: theta1 + theta3 is what the rotation fixes there.
    before = (0.2, math.pi / 2 - 0.02, -0.3)
    after = (0.9, math.pi / 2 + 0.01, -1.0)
    assert angle_jump(after, before) < 0.05
    t1, t2, t3 = 0.3, 1.0, -1.5
    assert angle_jump((t1 - math.pi, math.pi - t2, t3 + math.pi), (t1, t2, t3)) == (
        pytest.approx(math.pi * math.cos(1.0)))
