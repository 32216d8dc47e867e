"""Natural swivel prior (mocap_ros/core/swivel.py): known answers and an independent check."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from mocap_ros.core.arm_ik import circle_frames, elbow_circle
from mocap_ros.core.swivel import natural_elbow_direction, swivel_offset, swivel_step

L1, L2 = 0.30, 0.33
UP = np.array([0.0, 0.0, 1.0])  # these tests use a z-up frame: the module is frame-agnostic
HEAD = np.array([0.0, -0.18, 0.21])  # head centre relative to a left shoulder (x fwd, y left)


def _rotate(vector: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation (independent of the module's closed form)."""
    axis = axis / np.linalg.norm(axis)
    return (vector * math.cos(angle) + np.cross(axis, vector) * math.sin(angle)
            + axis * (axis @ vector) * (1.0 - math.cos(angle)))


def _circle(hand: np.ndarray) -> tuple[np.ndarray, float, float]:
    circle = elbow_circle(hand, L1, L2)
    return circle.axis, circle.center_offset, circle.radius


def _directions_on_circle(u: np.ndarray, count: int = 720) -> np.ndarray:
    ref = np.cross(u, [0.3, 0.5, 0.8])
    ref /= np.linalg.norm(ref)
    other = np.cross(u, ref)
    phi = np.linspace(-math.pi, math.pi, count, endpoint=False)
    return np.cos(phi)[:, None] * ref + np.sin(phi)[:, None] * other


def _flexion_gain(hand: np.ndarray, elbow: np.ndarray, head: np.ndarray) -> float:
    """Hand displacement towards the head for a small elbow flexion, by rotating the forearm."""
    axis = np.cross(elbow, hand - elbow)  # normal to the arm plane
    step = 1e-4
    moved = [elbow + _rotate(hand - elbow, axis, s * step) for s in (1.0, -1.0)]
    flexed = min(moved, key=lambda h: float(np.linalg.norm(h)))  # flexion brings it closer
    towards = (head - hand) / np.linalg.norm(head - hand)
    return float((flexed - hand) @ towards) / step


def test_hand_in_front_puts_the_elbow_out_and_down_away_from_the_head() -> None:
    hand = np.array([0.45, 0.0, 0.0])  # straight ahead at shoulder height
    u, b, r = _circle(hand)
    prior = natural_elbow_direction(hand, HEAD, UP, b, r)
    # Known answer: opposite to the head's offset normal to the arm axis, (0, -0.18, 0.21).
    expected = np.array([0.0, 0.18, -0.21]) / math.hypot(0.18, 0.21)
    np.testing.assert_allclose(prior.direction, expected, atol=1e-12)
    head_offset = HEAD - hand
    assert prior.confidence == pytest.approx(math.hypot(0.18, 0.21) / np.linalg.norm(head_offset))
    assert prior.direction @ u == pytest.approx(0.0, abs=1e-12)


def test_direction_maximises_the_flexion_towards_the_head() -> None:
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(60):
        direction = rng.normal(size=3)
        hand = direction / np.linalg.norm(direction) * rng.uniform(0.2, 0.6)
        u, b, r = _circle(hand)
        prior = natural_elbow_direction(hand, HEAD, UP, b, r)
        if prior.confidence < 0.1:
            continue
        checked += 1
        candidates = _directions_on_circle(u)
        gains = [_flexion_gain(hand, b * u + r * e, HEAD) for e in candidates]
        best = candidates[int(np.argmax(gains))]
        chosen_gain = _flexion_gain(hand, b * u + r * prior.direction, HEAD)
        assert chosen_gain >= max(gains) - 1e-6
        assert math.degrees(math.acos(min(1.0, float(best @ prior.direction)))) < 1.0
    assert checked > 40


def test_gravity_weight_lowers_the_elbow_towards_the_lowest_point() -> None:
    hand = np.array([0.25, 0.25, 0.15])  # forward, out and up: the head term puts it high
    u, b, r = _circle(hand)
    heights = [
        float(natural_elbow_direction(hand, HEAD, UP, b, r, weight).direction @ UP)
        for weight in (0.0, 0.5, 1.0, 4.0, 1e6)
    ]
    assert all(a > b for a, b in itertools.pairwise(heights))
    lowest = -(UP - (UP @ u) * u)
    lowest /= np.linalg.norm(lowest)
    assert heights[-1] == pytest.approx(float(lowest @ UP), abs=1e-5)


def test_no_confidence_where_the_head_lies_on_the_arm_axis() -> None:
    for hand in (np.array([0.0, -0.09, 0.105]), np.array([0.0, 0.18, -0.21])):  # on the line
        _, b, r = _circle(hand)
        prior = natural_elbow_direction(hand, HEAD, UP, b, r)
        assert prior.confidence == pytest.approx(0.0, abs=1e-9)
    hand = np.array([0.1, -0.3, 0.1])
    _, b, r = _circle(hand)
    assert natural_elbow_direction(hand, hand, UP, b, r).confidence == 0.0  # hand on the head
    zero = np.zeros(3)
    assert natural_elbow_direction(zero, HEAD, UP, 0.0, 0.0).confidence == 0.0
    # With gravity the lowest point still defines it when the head is on the axis.
    hand = np.array([0.0, -0.18, 0.0])  # horizontal, medial; a head further along that line
    _, b, r = _circle(hand)
    on_axis = np.array([0.0, -0.5, 0.0])
    assert natural_elbow_direction(hand, on_axis, UP, b, r).confidence == 0.0
    prior = natural_elbow_direction(hand, on_axis, UP, b, r, 1.0)
    assert prior.confidence > 0.5
    np.testing.assert_allclose(prior.direction, [0.0, 0.0, -1.0], atol=1e-12)


def test_swivel_offset_rotates_the_elbow_onto_the_direction_as_circle_frames_do() -> None:
    rng = np.random.default_rng(5)
    for _ in range(20):
        hand = rng.normal(size=3)
        hand *= rng.uniform(0.2, 0.6) / np.linalg.norm(hand)
        circle = elbow_circle(hand, L1, L2)
        u = circle.axis
        axis = np.cross(u, rng.normal(size=3))
        axis /= np.linalg.norm(axis)
        elbow_direction = np.cross(axis, u)
        target = _directions_on_circle(u, 7)[rng.integers(7)]
        offset = swivel_offset(target, elbow_direction, axis)
        frames = circle_frames(circle, axis, L1, np.array([math.cos(offset)]),
                               np.array([math.sin(offset)]))
        placed = frames.elbow[:, 0] - circle.center_offset * u
        np.testing.assert_allclose(placed / np.linalg.norm(placed), target, atol=1e-9)


def test_swivel_step_is_first_order_bounded_and_scaled_by_confidence() -> None:
    dt, tau = 1.0 / 30.0, 0.2
    gap = 1.0
    for _ in range(30):  # a constant target: the gap decays as exp(-t / tau)
        gap -= swivel_step(gap, 1.0, dt, tau, math.inf)
    assert gap == pytest.approx(math.exp(-30 * dt / tau), rel=1e-9)
    assert swivel_step(2.0, 1.0, dt, tau, 0.05) == 0.05
    assert swivel_step(-2.0, 1.0, dt, tau, 0.05) == -0.05
    assert swivel_step(0.3, 1.0, dt, 0.0, 1.0) == 0.3  # tau 0: straight there
    half = swivel_step(0.3, 0.5, dt, tau, 1.0)
    assert half == pytest.approx(0.5 * swivel_step(0.3, 1.0, dt, tau, 1.0))
    for args in ((0.3, 0.0, dt), (0.3, 1.0, 0.0), (math.nan, 1.0, dt)):
        assert swivel_step(*args, tau, 1.0) == 0.0
