"""Moving a hand target out of the model's body (hips, torso and head boxes).

A hand resting on the belly or touching the face lies on the real body's surface; the model's
boxes, placed from the head alone and of one person's proportions, then often hold that point,
or hold it so closely that no elbow on the circle keeps the forearm out of them. No pose
reaches such a target, so the arm would keep its last valid pose while the hand moves on over
the body. The nearest point at ``clearance`` from every box is where the model's hand can
touch the body instead: the solver tries it, as it brings an unreachable target within reach.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Vec3 = tuple[float, float, float]
#: A box as ``(x_min, x_max, y_min, y_max, z_min, z_max)``.
Bounds = Sequence[float]


def box_distance(point: Vec3, bounds: Bounds) -> float:
    """Euclidean distance from ``point`` to the box; negative inside (minus the depth)."""
    outside = 0.0
    depth = math.inf
    for axis in range(3):
        low, high = bounds[2 * axis], bounds[2 * axis + 1]
        value = point[axis]
        gap = max(low - value, value - high, 0.0)
        outside += gap * gap
        depth = min(depth, value - low, high - value)
    if outside > 0.0 or depth <= 0.0:
        return math.sqrt(outside)
    return -depth


def _nearest_on_box(point: Vec3, bounds: Bounds) -> Vec3:
    x, y, z = point
    return (
        min(max(x, bounds[0]), bounds[1]),
        min(max(y, bounds[2]), bounds[3]),
        min(max(z, bounds[4]), bounds[5]),
    )


def push_out_of_boxes(point: Vec3, boxes: Sequence[Bounds], clearance: float) -> Vec3 | None:
    """Return the point nearest to ``point`` at least ``clearance`` from every box.

    Candidates are the point moved along one axis to ``clearance`` beyond a face of a box, and
    the point moved away from a box's nearest surface point to ``clearance`` (for a point
    outside that box). Adjacent boxes (hips and torso) share an inner face: a candidate beyond
    it lies in the neighbour and is discarded, so the point leaves the union of the boxes. The
    nearest candidate is the nearest clear point but in a gap narrower than twice the clearance
    between two boxes (the neck), whose clear points the candidates may miss: there the point
    moved can be a few centimetres farther than needed.

    Args:
        point: the target, in the boxes' frame.
        boxes: the boxes' bounds.
        clearance: the distance to keep from every box, >= 0.

    Returns:
        The moved point, ``point`` itself when it is already clear, or None when no candidate
        is clear of every box.

    """
    if all(box_distance(point, box) >= clearance for box in boxes):
        return point
    candidates: list[tuple[float, Vec3]] = []
    for box in boxes:
        for axis in range(3):
            for bound, sign in ((box[2 * axis], -1.0), (box[2 * axis + 1], 1.0)):
                moved = list(point)
                moved[axis] = bound + sign * clearance
                candidates.append((abs(moved[axis] - point[axis]),
                                   (moved[0], moved[1], moved[2])))
        nearest = _nearest_on_box(point, box)
        offset = [point[k] - nearest[k] for k in range(3)]
        norm = math.sqrt(sum(v * v for v in offset))
        if norm > 1e-9:
            scale = clearance / norm
            candidates.append((abs(clearance - norm),
                               (nearest[0] + offset[0] * scale, nearest[1] + offset[1] * scale,
                                nearest[2] + offset[2] * scale)))
    # Nearest first (a stable sort keeps the listed order among equals): the first clear one.
    candidates.sort(key=lambda item: item[0])
    for _, candidate in candidates:
        if all(box_distance(candidate, box) >= clearance - 1e-9 for box in boxes):
            return candidate
    return None
