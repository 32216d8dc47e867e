"""Collision detection between the model's links (paper section 3.3) with python-fcl.

Checked pairs: each arm's upper arm and forearm against the hips, torso and head, and every
pair of a left-arm link with a right-arm link. Adjacent links are not paired: upper arm and
forearm of one arm share the elbow, and the upper-arm mesh starts away from the shoulder joint
so that it does not touch the torso there.

FCL's triangle-mesh test reports intersecting surfaces, not volumes: a limb wholly inside a box
would pass. A cheap conservative pre-test in numpy decides most pairs before FCL and also
closes that gap. A limb prism lies inside the capsule of its vertex radius around its axis
segment and contains the cylinder of the limb radius, so:

* the segment misses the box grown by the vertex radius: the pair is free;
* the segment passes through the box itself: the pair collides (volumes overlap);
* two limb segments farther apart than the sum of their vertex radii: the pair is free;
* anything else goes to FCL (BVH models built once per scale; only transforms change).
"""

from __future__ import annotations

import math

import fcl
import numpy as np
import numpy.typing as npt

from mocap_ros.core.body_model import BodyDimensions, FloatArray
from mocap_ros.core.meshes import (
    ARM_LINKS,
    BOX_LINKS,
    Transform,
    TriangleMesh,
    box_transform,
    link_meshes,
    link_transforms,
    prism_vertex_radius,
)

CodeArray = npt.NDArray[np.int8]

#: Pre-test outcomes.
FREE, HIT, UNKNOWN = 0, 1, 2

ARM_BODY_PAIRS: tuple[tuple[str, str], ...] = tuple(
    (f'{prefix}_{link}', box) for prefix in ('l', 'r') for link in ARM_LINKS for box in BOX_LINKS
)
ARM_ARM_PAIRS: tuple[tuple[str, str], ...] = tuple(
    (f'l_{a}', f'r_{b}') for a in ARM_LINKS for b in ARM_LINKS
)
CHECKED_PAIRS = ARM_BODY_PAIRS + ARM_ARM_PAIRS


def _bvh(mesh: TriangleMesh) -> fcl.BVHModel:
    model = fcl.BVHModel()
    model.beginModel(len(mesh.vertices), len(mesh.triangles))
    model.addSubModel(mesh.vertices, mesh.triangles)
    model.endModel()
    return model


def segments_hit_boxes(
    start: FloatArray, direction: FloatArray, low: FloatArray, high: FloatArray
) -> npt.NDArray[np.bool_]:
    """Slab test: whether segments ``start + t direction``, ``t in [0, 1]``, meet boxes.

    Component-major: axis 0 of every argument is x, y, z; the other axes broadcast. Touching
    counts as meeting. Call under ``np.errstate(divide='ignore', invalid='ignore',
    over='ignore')``: a zero direction component gives infinite slab parameters (NaN on a
    face, which ``fmin``/``fmax`` ignore, i.e. the axis does not constrain).
    """
    inverse = 1.0 / direction
    t_low = (low - start) * inverse
    t_high = (high - start) * inverse
    near = np.fmin(t_low, t_high)
    far = np.fmax(t_low, t_high)
    enter = np.fmax(np.fmax(np.fmax(near[0], near[1]), near[2]), 0.0)
    leave = np.fmin(np.fmin(np.fmin(far[0], far[1]), far[2]), 1.0)
    result: npt.NDArray[np.bool_] = enter <= leave
    return result


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    result: FloatArray = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    return result


def segment_distances(
    p0: FloatArray, d0: FloatArray, p1: FloatArray, d1: FloatArray
) -> FloatArray:
    """Closest distance between segments ``p0 + s d0`` and ``p1 + t d1`` (s, t in [0, 1]).

    Component-major (axis 0 is x, y, z), broadcasting over the other axes; both segments must
    have non-zero length (Ericson, Real-Time Collision Detection, 5.1.9).
    """
    r = p0 - p1
    a = _dot(d0, d0)
    e = _dot(d1, d1)
    b = _dot(d0, d1)
    c = _dot(d0, r)
    f = _dot(d1, r)
    denominator = a * e - b * b
    parallel = denominator <= 1e-12 * a * e
    s = np.clip((b * f - c * e) / np.where(parallel, 1.0, denominator), 0.0, 1.0)
    s = np.where(parallel, 0.0, s)
    t = (b * s + f) / e
    s = np.where(
        t < 0.0, np.clip(-c / a, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / a, 0.0, 1.0), s)
    )
    t = np.clip(t, 0.0, 1.0)
    gap = r + s * d0 - t * d1
    distances: FloatArray = np.sqrt(_dot(gap, gap))
    return distances


def point_segment_distance(
    point: tuple[float, float, float],
    start: tuple[float, float, float],
    direction: tuple[float, float, float],
) -> float:
    """Distance from a point to the segment ``start + t direction``, ``t in [0, 1]``."""
    wx, wy, wz = point[0] - start[0], point[1] - start[1], point[2] - start[2]
    dx, dy, dz = direction
    length2 = dx * dx + dy * dy + dz * dz
    t = 0.0 if length2 <= 0.0 else min(max((wx * dx + wy * dy + wz * dz) / length2, 0.0), 1.0)
    gx, gy, gz = wx - t * dx, wy - t * dy, wz - t * dz
    return math.sqrt(gx * gx + gy * gy + gz * gz)


Vec3 = tuple[float, float, float]


def segment_meets_box(start: Vec3, direction: Vec3, low: Vec3, high: Vec3) -> bool:
    """Scalar slab test of one segment ``start + t direction``, ``t in [0, 1]``, and one box."""
    t_enter, t_leave = 0.0, 1.0
    for i in range(3):
        p, d = start[i], direction[i]
        if d == 0.0:
            if p < low[i] or p > high[i]:
                return False
            continue
        a = (low[i] - p) / d
        b = (high[i] - p) / d
        if a > b:
            a, b = b, a
        if a > t_enter:
            t_enter = a
        if b < t_leave:
            t_leave = b
        if t_enter > t_leave:
            return False
    return True


def segment_distance(p0: Vec3, d0: Vec3, p1: Vec3, d1: Vec3) -> float:
    """Scalar :func:`segment_distances` for one pair of segments of non-zero length."""
    rx, ry, rz = p0[0] - p1[0], p0[1] - p1[1], p0[2] - p1[2]
    a = d0[0] * d0[0] + d0[1] * d0[1] + d0[2] * d0[2]
    e = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
    b = d0[0] * d1[0] + d0[1] * d1[1] + d0[2] * d1[2]
    c = d0[0] * rx + d0[1] * ry + d0[2] * rz
    f = d1[0] * rx + d1[1] * ry + d1[2] * rz
    denominator = a * e - b * b
    s = 0.0 if denominator <= 1e-12 * a * e else min(max((b * f - c * e) / denominator, 0.0), 1.0)
    t = (b * s + f) / e
    if t < 0.0:
        t, s = 0.0, min(max(-c / a, 0.0), 1.0)
    elif t > 1.0:
        t, s = 1.0, min(max((b - c) / a, 0.0), 1.0)
    gx = rx + s * d0[0] - t * d1[0]
    gy = ry + s * d0[1] - t * d1[1]
    gz = rz + s * d0[2] - t * d1[2]
    return math.sqrt(gx * gx + gy * gy + gz * gz)


class CollisionChecker:
    """Collision model of one body scale: meshes, FCL objects and the numpy pre-tests.

    Args:
        dimensions: body dimensions (already scaled). Build a new checker when they change.

    """

    def __init__(self, dimensions: BodyDimensions) -> None:
        self.dimensions = dimensions
        self.meshes = link_meshes(dimensions)
        self._request = fcl.CollisionRequest()
        self._objects: dict[str, fcl.CollisionObject] = {}
        for name, mesh in self.meshes.items():
            self._objects[name] = fcl.CollisionObject(_bvh(mesh), fcl.Transform())
        for name in BOX_LINKS:
            rotation, translation = box_transform(getattr(dimensions, f'{name}_box'))
            self._objects[name].setTransform(fcl.Transform(rotation, translation))
        self.upper_arm_start_fraction = (
            dimensions.upper_arm_mesh_start / dimensions.upper_arm_length
        )
        self.forearm_end_fraction = 1.0 - dimensions.forearm_mesh_end / dimensions.forearm_length
        #: Vertex radii of the upper-arm and forearm prisms (they bound the meshes).
        self.link_radii = np.array(
            [
                prism_vertex_radius(dimensions.upper_arm_radius),
                prism_vertex_radius(dimensions.forearm_radius),
            ]
        )
        boxes = np.array([getattr(dimensions, f'{name}_box').bounds for name in BOX_LINKS])
        low, high = boxes[:, 0::2].T, boxes[:, 1::2].T  # (xyz, 3 boxes)
        grow = self.link_radii[None, :, None]  # (1, link, 1)
        # (xyz, link, 1 pose, 6 boxes): the three boxes grown by the link's radius, then raw.
        self._low = np.concatenate(
            (low[:, None] - grow, np.broadcast_to(low[:, None], (3, 2, 3))), axis=2
        )[:, :, None]
        self._high = np.concatenate(
            (high[:, None] + grow, np.broadcast_to(high[:, None], (3, 2, 3))), axis=2
        )[:, :, None]
        self._pair_radius = (self.link_radii[:, None] + self.link_radii[None, :])[:, :, None]
        # The same boxes as tuples for the scalar pre-test: per link, (grown, raw) per box.
        self._scalar_boxes: list[list[tuple[Vec3, Vec3, Vec3, Vec3]]] = []
        for link in range(2):
            g = float(self.link_radii[link])
            boxes_of_link = []
            for k in range(len(BOX_LINKS)):
                lo = (float(low[0, k]), float(low[1, k]), float(low[2, k]))
                hi = (float(high[0, k]), float(high[1, k]), float(high[2, k]))
                grown_lo = (lo[0] - g, lo[1] - g, lo[2] - g)
                grown_hi = (hi[0] + g, hi[1] + g, hi[2] + g)
                boxes_of_link.append((grown_lo, grown_hi, lo, hi))
            self._scalar_boxes.append(boxes_of_link)
        self._largest_radius = float(self.link_radii.max())
        self.pair_radius_scalar = [
            [float(self.link_radii[a] + self.link_radii[b]) for b in range(2)] for a in range(2)
        ]

    # -- segments and pre-tests ------------------------------------------------------------

    def arm_segments(
        self, shoulder: FloatArray, elbows: FloatArray, hand: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Axis segments of the meshes of ``K`` poses of one arm (body frame, side-correct).

        Args:
            shoulder: ``(3,)`` shoulder joint.
            elbows: ``(3, K)`` elbows (component-major).
            hand: ``(3,)`` hand centre, the same for all poses.

        Returns:
            ``(starts, directions)``, each ``(3, 2, K)``: link 0 the upper arm (from the mesh
            start to the elbow), link 1 the forearm (elbow to its mesh end, short of the hand).

        """
        count = elbows.shape[1]
        shoulder_c = shoulder.reshape(3, 1)
        upper = elbows - shoulder_c
        starts = np.empty((3, 2, count))
        directions = np.empty((3, 2, count))
        starts[:, 0] = shoulder_c + self.upper_arm_start_fraction * upper
        starts[:, 1] = elbows
        directions[:, 0] = (1.0 - self.upper_arm_start_fraction) * upper
        directions[:, 1] = self.forearm_end_fraction * (hand.reshape(3, 1) - elbows)
        return starts, directions

    def screen_body(
        self, starts: FloatArray, directions: FloatArray
    ) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
        """Pre-test ``K`` arm poses against the hips, torso and head.

        Args:
            starts: ``(3, 2, K)`` from :meth:`arm_segments`.
            directions: ``(3, 2, K)``.

        Returns:
            ``(hit (K,), unknown (2, K, 3))``: a link's axis passes through a box (the pose
            collides); the (link, pose, box) pairs FCL must decide. Call under
            ``np.errstate(divide='ignore', invalid='ignore', over='ignore')``.

        """
        met = segments_hit_boxes(starts[..., None], directions[..., None], self._low, self._high)
        near, inside = met[..., :3], met[..., 3:]
        hit = inside[0].any(axis=1) | inside[1].any(axis=1)
        return hit, near & ~inside

    def screen_link_scalar(self, link: int, start: Vec3, direction: Vec3) -> tuple[int, ...]:
        """Scalar :meth:`screen_body` for one link (0 upper arm, 1 forearm) of one pose.

        Returns:
            One code (:data:`FREE`, :data:`HIT`, :data:`UNKNOWN`) per box of :data:`BOX_LINKS`.

        """
        x0, y0, z0 = start
        x1, y1, z1 = x0 + direction[0], y0 + direction[1], z0 + direction[2]
        x_lo, x_hi = (x0, x1) if x0 <= x1 else (x1, x0)
        y_lo, y_hi = (y0, y1) if y0 <= y1 else (y1, y0)
        z_lo, z_hi = (z0, z1) if z0 <= z1 else (z1, z0)
        codes = []
        for grown_lo, grown_hi, lo, hi in self._scalar_boxes[link]:
            if (  # the segment's bounding box misses the grown box: free
                x_hi < grown_lo[0]
                or x_lo > grown_hi[0]
                or y_hi < grown_lo[1]
                or y_lo > grown_hi[1]
                or z_hi < grown_lo[2]
                or z_lo > grown_hi[2]
                or not segment_meets_box(start, direction, grown_lo, grown_hi)
            ):
                codes.append(FREE)
            elif segment_meets_box(start, direction, lo, hi):
                codes.append(HIT)
            else:
                codes.append(UNKNOWN)
        return tuple(codes)

    def screen_arms(
        self,
        starts: FloatArray,
        directions: FloatArray,
        other_starts: FloatArray,
        other_directions: FloatArray,
    ) -> npt.NDArray[np.bool_]:
        """Pre-test ``K`` poses of one arm against the other arm's pose.

        Args:
            starts: ``(3, 2, K)`` segments of the arm being solved.
            directions: ``(3, 2, K)``.
            other_starts: ``(3, 2)`` segments of the other arm (same link order).
            other_directions: ``(3, 2)``.

        Returns:
            ``(2, 2, K)`` (own link, other link, pose): whether FCL must decide the pair (the
            others are free).

        """
        distances = segment_distances(
            starts[:, :, None],
            directions[:, :, None],
            other_starts[:, None, :, None],
            other_directions[:, None, :, None],
        )
        unknown: npt.NDArray[np.bool_] = distances <= self._pair_radius
        return unknown

    def arms_apart(
        self,
        center: Vec3,
        radius: float,
        other_segments: list[tuple[Vec3, Vec3]],
    ) -> bool:
        """Whether every pose inside the ball ``(center, radius)`` is clear of the other arm.

        Args:
            center: centre of a ball holding every link axis of the arm being solved.
            radius: its radius (the links' own radii are added here).
            other_segments: ``(start, direction)`` of the other arm's upper arm and forearm.

        """
        clearance = radius + 2.0 * self._largest_radius
        for start, direction in other_segments:
            if point_segment_distance(center, start, direction) <= clearance:
                return False
        return True

    # -- FCL ------------------------------------------------------------------------------

    def set_link_transform(self, name: str, rotation: FloatArray, translation: FloatArray) -> None:
        """Move link ``name`` (see :data:`meshes.LINK_NAMES`) to ``x_body = R x + t``."""
        self._objects[name].setTransform(fcl.Transform(rotation, translation))

    def fcl_collide(self, name_a: str, name_b: str) -> bool:
        """FCL triangle test between two links at their current transforms."""
        result = fcl.CollisionResult()
        return bool(
            fcl.collide(self._objects[name_a], self._objects[name_b], self._request, result)
        )

    # -- whole poses ----------------------------------------------------------------------

    def colliding_pairs(
        self, left_angles: FloatArray, right_angles: FloatArray, use_pretest: bool = True
    ) -> list[tuple[str, str]]:
        """Return the checked pairs that collide for a pose of both arms.

        Args:
            left_angles: canonical angles of the left arm.
            right_angles: canonical angles of the right arm.
            use_pretest: with ``False`` only FCL decides (surface intersections only).

        """
        transforms = link_transforms(self.dimensions, left_angles, right_angles)
        for name in ('l_upper_arm', 'l_forearm', 'r_upper_arm', 'r_forearm'):
            self.set_link_transform(name, *transforms[name])
        segments = {name: self._link_segment(name, transforms[name]) for name in transforms}
        out = []
        for a, b in CHECKED_PAIRS:
            code = self._pair_code(a, b, segments) if use_pretest else UNKNOWN
            if code == HIT or (code == UNKNOWN and self.fcl_collide(a, b)):
                out.append((a, b))
        return out

    def collides(self, left_angles: FloatArray, right_angles: FloatArray) -> bool:
        """Whether any checked pair collides for a pose of both arms."""
        return bool(self.colliding_pairs(left_angles, right_angles))

    def _link_segment(self, name: str, transform: Transform) -> tuple[FloatArray, FloatArray]:
        rotation, translation = transform
        axis = rotation[:, 2]
        if name.endswith('upper_arm'):
            start = self.dimensions.upper_arm_mesh_start
            length = self.dimensions.upper_arm_length - start
            return translation + start * axis, length * axis
        if name.endswith('forearm'):
            length = self.dimensions.forearm_length - self.dimensions.forearm_mesh_end
            return translation, length * axis
        return translation, np.zeros(3)  # boxes: unused

    def _pair_code(
        self, a: str, b: str, segments: dict[str, tuple[FloatArray, FloatArray]]
    ) -> int:
        link_a = 0 if a.endswith('upper_arm') else 1
        start, direction = segments[a]
        if b in BOX_LINKS:
            box = BOX_LINKS.index(b)
            starts = np.broadcast_to(start.reshape(3, 1, 1), (3, 2, 1))
            directions = np.broadcast_to(direction.reshape(3, 1, 1), (3, 2, 1))
            with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
                met = segments_hit_boxes(
                    starts[..., None], directions[..., None], self._low, self._high
                )
            if met[link_a, 0, 3 + box]:
                return HIT
            return UNKNOWN if met[link_a, 0, box] else FREE
        link_b = 0 if b.endswith('upper_arm') else 1
        other_start, other_direction = segments[b]
        distance = float(segment_distances(start, direction, other_start, other_direction))
        return FREE if distance > self.link_radii[link_a] + self.link_radii[link_b] else UNKNOWN
