"""Moving a point out of the body's boxes (mocap_ros.core.body_clearance)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mocap_ros.core.body_clearance import box_distance, push_out_of_boxes
from mocap_ros.core.body_model import load_body_model

DIMS = load_body_model().dimensions
BOXES = [tuple(box.bounds.tolist()) for box in (DIMS.hips_box, DIMS.torso_box, DIMS.head_box)]
UNIT = (0.0, 1.0, 0.0, 1.0, 0.0, 1.0)


@pytest.mark.parametrize(('point', 'expected'), [
    ((0.5, 0.5, 0.5), -0.5),
    ((0.9, 0.5, 0.2), -0.1),
    ((1.0, 0.5, 0.5), 0.0),
    ((1.3, 0.5, 0.5), 0.3),
    ((1.3, 1.4, 0.5), 0.5),
    ((-0.3, -0.4, -1.2), 1.3),
])
def test_box_distance_is_signed(point: tuple[float, float, float], expected: float) -> None:
    assert box_distance(point, UNIT) == pytest.approx(expected)


def test_a_clear_point_stays_where_it_is() -> None:
    point = (2.0, 0.5, 0.5)
    assert push_out_of_boxes(point, [UNIT], 0.1) is point


def test_a_point_inside_leaves_by_the_nearest_face() -> None:
    assert push_out_of_boxes((0.9, 0.5, 0.4), [UNIT], 0.1) == pytest.approx((1.1, 0.5, 0.4))
    assert push_out_of_boxes((0.5, 0.5, 0.05), [UNIT], 0.2) == pytest.approx((0.5, 0.5, -0.2))


def test_a_point_near_a_box_moves_away_from_its_nearest_surface_point() -> None:
    moved = push_out_of_boxes((1.03, 1.04, 0.5), [UNIT], 0.1)
    assert moved == pytest.approx((1.06, 1.08, 0.5))
    assert box_distance(moved, UNIT) == pytest.approx(0.1)


def test_the_point_leaves_the_union_of_adjacent_boxes() -> None:
    # Just inside the hips under the torso: their shared face leads into the torso.
    hips, torso = DIMS.hips_box.bounds, DIMS.torso_box.bounds
    point = (0.0, 0.0, float(hips[5]) - 0.01)
    clearance = 0.04
    moved = push_out_of_boxes(point, BOXES, clearance)
    assert moved is not None
    assert all(box_distance(moved, box) >= clearance - 1e-9 for box in BOXES)
    assert moved[2] < torso[5]  # not over the top of the torso either: out by the front
    assert math.dist(moved, point) == pytest.approx(float(hips[1]) + clearance)


def test_every_moved_point_is_clear_and_no_farther_than_needed() -> None:
    rng = np.random.default_rng(5)
    clearance = 0.04
    neck = (float(DIMS.torso_box.bounds[5]) - 2 * clearance,
            float(DIMS.head_box.bounds[4]) + 2 * clearance)
    for point in rng.uniform((-0.3, -0.3, -0.2), (0.3, 0.3, 0.9), size=(300, 3)):
        start = (float(point[0]), float(point[1]), float(point[2]))
        moved = push_out_of_boxes(start, BOXES, clearance)
        assert moved is not None
        assert all(box_distance(moved, box) >= clearance - 1e-9 for box in BOXES)
        if moved is start or neck[0] < start[2] < neck[1]:
            continue  # the gap between torso and head (documented: may be a little farther)
        # No clear point on a ray out of the point is nearer than the one chosen.
        for direction in rng.normal(size=(20, 3)):
            direction /= np.linalg.norm(direction)
            for step in np.linspace(0.0, math.dist(moved, start), 8, endpoint=False)[1:]:
                probe = tuple((point + step * direction).tolist())
                assert any(box_distance(probe, box) < clearance for box in BOXES)
