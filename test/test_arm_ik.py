"""Analytic arm IK (paper 3.2): every step checked against the geometry it should produce."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mocap_ros.core.arm_ik import (
    ReachLimits,
    bring_within_reach,
    choose_elbow_axis,
    circle_frames,
    elbow_circle,
    forearm_direction_in_upper_arm,
    heron_radius_squared,
    reach_limits,
    solve_arm_ik,
)
from mocap_ros.core.body_model import (
    R_BODY_SHOULDER,
    arm_forward_kinematics,
    load_body_model,
)
from mocap_ros.core.shoulder_angles import euler_xyz

MODEL = load_body_model()
DIMS = MODEL.dimensions
L1, L2 = DIMS.upper_arm_length, DIMS.forearm_length
LIMITS = reach_limits(L1, L2, float(MODEL.limits.lower[3]), float(MODEL.limits.upper[3]))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _random_targets(rng: np.random.Generator, count: int) -> np.ndarray:
    directions = np.array([_unit(v) for v in rng.normal(size=(count, 3))])
    distances = rng.uniform(LIMITS.d_min, LIMITS.d_max, size=count)
    return directions * distances[:, None]


def test_reach_limits_follow_the_law_of_cosines() -> None:
    theta_max = float(MODEL.limits.upper[3])
    assert LIMITS.d_max == pytest.approx(L1 + L2)
    assert LIMITS.d_min == pytest.approx(
        math.sqrt(L1**2 + L2**2 + 2 * L1 * L2 * math.cos(theta_max))
    )
    assert 0.0 < LIMITS.d_min < abs(L2 - L1) + 0.2


def test_heron_radius_equals_signed_b_radius_and_paper_formula_is_wrong() -> None:
    for d in np.linspace(LIMITS.d_min, LIMITS.d_max, 25):
        circle = elbow_circle(np.array([0.0, 0.0, d]), L1, L2)
        assert circle.radius**2 == pytest.approx(heron_radius_squared(d, L1, L2), abs=1e-12)
        # the paper's "/ 2d" instead of "/ 4 d^2" is off by a factor 2d
        paper = heron_radius_squared(d, L1, L2) * 4 * d * d / (2 * d)
        if circle.radius > 1e-3:
            assert abs(paper - circle.radius**2) > 1e-4


def test_b_must_be_signed_when_the_shoulder_angle_is_obtuse() -> None:
    # l2^2 > d^2 + l1^2: the elbow circle's centre lies behind the shoulder. (The default
    # elbow limit of 2.6 rad keeps d above this; a larger flexion limit would reach it.)
    d = 0.1
    assert abs(L1 - L2) < d and d**2 + L1**2 < L2**2
    circle = elbow_circle(np.array([0.0, 0.0, d]), L1, L2)
    assert circle.center_offset < 0.0
    for b in (circle.center_offset, math.sqrt(L1**2 - circle.radius**2)):  # signed, paper's
        elbow = np.array([circle.radius, 0.0, b])
        forearm = np.linalg.norm(np.array([0.0, 0.0, d]) - elbow)
        if b < 0:
            assert forearm == pytest.approx(L2, abs=1e-12)
        else:
            assert abs(forearm - L2) > 1e-3  # the unsigned b puts the hand off the target


def test_circle_frames_put_the_elbow_on_the_circle_and_the_hand_on_the_target() -> None:
    rng = np.random.default_rng(1)
    phis = rng.uniform(-math.pi, math.pi, size=7)
    for p in _random_targets(rng, 200):
        circle = elbow_circle(p, L1, L2)
        axis = choose_elbow_axis(circle.axis, _unit(rng.normal(size=3)), _unit(rng.normal(size=3)))
        frames = circle_frames(circle, axis, L1, np.cos(phis), np.sin(phis))
        u = p / np.linalg.norm(p)
        for k in range(len(phis)):
            elbow = frames.elbow[:, k]
            assert np.linalg.norm(elbow) == pytest.approx(L1, abs=1e-12)
            assert np.linalg.norm(p - elbow) == pytest.approx(L2, abs=1e-12)
            assert elbow @ u == pytest.approx(circle.center_offset, abs=1e-12)  # circle plane
            radial = elbow - (elbow @ u) * u
            assert np.linalg.norm(radial) == pytest.approx(circle.radius, abs=1e-12)
            rotation = frames.rotation(k)
            np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
            assert np.linalg.det(rotation) == pytest.approx(1.0, abs=1e-12)
            # elbow axis normal to the arm plane, forearm flexed about -x1 by theta4 >= 0
            assert rotation[:, 0] @ u == pytest.approx(0.0, abs=1e-12)
            forearm = forearm_direction_in_upper_arm(rotation, elbow, p)
            t4 = frames.theta4
            assert t4 >= 0.0
            np.testing.assert_allclose(forearm, [0.0, math.sin(t4), math.cos(t4)], atol=1e-10)


def test_rotating_by_phi_moves_the_elbow_by_phi_about_the_hand_axis() -> None:
    p = np.array([0.1, 0.3, 0.35])
    circle = elbow_circle(p, L1, L2)
    axis = choose_elbow_axis(circle.axis, np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    phis = np.array([0.0, 0.4])
    frames = circle_frames(circle, axis, L1, np.cos(phis), np.sin(phis))
    centre = circle.center_offset * circle.axis
    a, b = frames.elbow[:, 0] - centre, frames.elbow[:, 1] - centre
    angle = math.atan2(np.cross(a, b) @ circle.axis, a @ b)
    assert angle == pytest.approx(0.4, abs=1e-12)


def test_fk_of_ik_angles_reproduces_the_target() -> None:
    rng = np.random.default_rng(2)
    for p in _random_targets(rng, 200):
        rotation, theta4, elbow = solve_arm_ik(
            p, L1, L2, _unit(rng.normal(size=3)), _unit(rng.normal(size=3))
        )
        t1, t2, t3 = euler_xyz(rotation)
        pose = arm_forward_kinematics(DIMS, 'left', np.array([t1, t2, t3, theta4]))
        hand_body = DIMS.shoulder + R_BODY_SHOULDER @ p
        elbow_body = DIMS.shoulder + R_BODY_SHOULDER @ elbow
        np.testing.assert_allclose(pose.hand, hand_body, atol=1e-9)
        np.testing.assert_allclose(pose.elbow, elbow_body, atol=1e-9)


def test_elbow_axis_is_the_projection_of_the_previous_one() -> None:
    rng = np.random.default_rng(3)
    for _ in range(100):
        u = _unit(rng.normal(size=3))
        previous = _unit(rng.normal(size=3))
        axis = choose_elbow_axis(u, previous, _unit(rng.normal(size=3)))
        assert np.linalg.norm(axis) == pytest.approx(1.0)
        assert axis @ u == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose(axis, _unit(np.cross(np.cross(u, previous), u)), atol=1e-12)
        # no other axis normal to u is closer to the previous one
        other = np.cross(u, axis)
        for phi in np.linspace(-3.0, 3.0, 13):
            candidate = math.cos(phi) * axis + math.sin(phi) * other
            assert candidate @ previous <= axis @ previous + 1e-12


def test_elbow_axis_fallback_is_deterministic_and_keeps_the_upper_arm() -> None:
    u = np.array([1.0, 0.0, 0.0])
    previous_upper = _unit(np.array([0.2, 0.3, 0.9]))
    first = choose_elbow_axis(u, u.copy(), previous_upper)
    second = choose_elbow_axis(u, -u, previous_upper)
    np.testing.assert_array_equal(first, choose_elbow_axis(u, u.copy(), previous_upper))
    for axis in (first, second):
        assert np.linalg.norm(axis) == pytest.approx(1.0)
        assert axis @ u == pytest.approx(0.0, abs=1e-12)
        elbow_direction = np.cross(axis, u)  # e = x2 x u
        expected = _unit(previous_upper - (previous_upper @ u) * u)
        np.testing.assert_allclose(elbow_direction, expected, atol=1e-12)
    # previous upper arm parallel too: still a valid axis
    axis = choose_elbow_axis(u, u, u)
    assert axis @ u == pytest.approx(0.0, abs=1e-12)
    assert np.linalg.norm(axis) == pytest.approx(1.0)


@pytest.mark.parametrize(
    ('target', 'distance', 'clamped'),
    [
        (np.array([0.0, 0.0, 2.0]), LIMITS.d_max, True),
        (np.array([0.0, 0.0, 0.05]), LIMITS.d_min, True),
        (np.array([0.3, 0.1, 0.2]), math.sqrt(0.14), False),
        (np.array([1e300, -1e300, 1e300]), LIMITS.d_max, True),
        (np.array([1.7e308, 1.7e308, 0.0]), LIMITS.d_max, True),
    ],
)
def test_bring_within_reach(target: np.ndarray, distance: float, clamped: bool) -> None:
    result = bring_within_reach(target, LIMITS, np.array([0.0, 0.0, 1.0]))
    assert result is not None
    p, was_clamped = result
    assert was_clamped is clamped
    assert np.all(np.isfinite(p))
    assert np.linalg.norm(p) == pytest.approx(distance, rel=1e-12)
    direction = target / np.max(np.abs(target))
    if np.linalg.norm(direction) > 1e-100:
        np.testing.assert_allclose(_unit(p), _unit(direction), atol=1e-12)


def test_bring_within_reach_zero_uses_the_fallback_and_rejects_non_finite() -> None:
    result = bring_within_reach(np.zeros(3), LIMITS, np.array([0.0, 2.0, 0.0]))
    assert result is not None
    np.testing.assert_allclose(result[0], [0.0, LIMITS.d_min, 0.0])
    tiny = bring_within_reach(np.array([1e-300, 0.0, 0.0]), LIMITS, np.array([0.0, 2.0, 0.0]))
    assert tiny is not None  # on the shoulder to within 1e-9 of the reach: direction undefined
    np.testing.assert_allclose(tiny[0], [0.0, LIMITS.d_min, 0.0])
    result = bring_within_reach(np.zeros(3), LIMITS, np.zeros(3))  # no fallback either
    assert result is not None and np.linalg.norm(result[0]) == pytest.approx(LIMITS.d_min)
    for bad in ([np.nan, 0.0, 0.1], [np.inf, 0.0, 0.0], [0.0, -np.inf, 1.0]):
        assert bring_within_reach(np.array(bad), LIMITS, np.array([0.0, 0.0, 1.0])) is None
    assert bring_within_reach(np.zeros(4), LIMITS, np.array([0.0, 0.0, 1.0])) is None
    assert isinstance(LIMITS, ReachLimits)
