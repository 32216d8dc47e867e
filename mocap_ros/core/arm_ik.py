"""Analytic inverse kinematics of one arm (paper section 3.2), in the shoulder frame ``w``.

All vectors here are in the left arm's shoulder frame ``w`` (see :mod:`body_model`): the
target ``p`` is the hand centre relative to the shoulder joint. The four steps of the paper:

1. bring ``p`` within reach: ``d = |p|`` must lie in ``[d_min, l1 + l2]``, where ``d_min``
   is the distance at the largest elbow flexion the limits allow (the paper only clamps the
   outer bound);
2. the elbow circle: centre ``b * p/d`` on the shoulder-hand axis, radius ``r``, with
   ``r^2 = (d+l1+l2)(-d+l1+l2)(d-l1+l2)(d+l1-l2) / (4 d^2)`` (Heron; the paper prints
   ``/ 2d``, which is not even dimensionally a squared length) and the *signed*
   ``b = (d^2 + l1^2 - l2^2) / (2d)`` (the paper's ``b = sqrt(l1^2 - r^2)`` loses the sign
   when the angle at the shoulder is obtuse, i.e. when ``l2^2 > d^2 + l1^2``);
3. the elbow axis closest to the previous one, ``x2 = normalize((p x x2_prev) x p)``, i.e. the
   previous axis projected on the plane normal to ``p``, and the elbow
   ``l1 = b p/d + r (x2 x p) / |x2 x p|``;
4. the frames: ``x1 = x2``, ``z1 = l1/|l1|``, ``y1 = z1 x x1``; the forearm direction in frame
   1 is ``R1^T (p - l1) / l2 = (0, sin theta4, cos theta4)`` (the paper writes ``wR1`` without
   the transpose and the normalisation), which is the flexion about ``-x1`` of
   :func:`body_model.arm_forward_kinematics`.

Rotating the elbow by ``phi`` about the shoulder-hand axis rotates ``x2`` by the same angle,
which is how :func:`circle_frames` places the alternatives of equation (1) in one batch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mocap_ros.core.body_model import FloatArray

#: Below this (relative to the reach) a target is treated as lying on the shoulder.
_ZERO_DISTANCE = 1e-9
#: Below this the previous elbow axis is taken as parallel to the shoulder-hand axis.
_PARALLEL = 1e-6
#: Finite targets larger than this (metres) are rescaled before taking norms.
_HUGE = 1e6


@dataclass(frozen=True)
class ReachLimits:
    """Shoulder-to-hand distances the arm can realise within the elbow limits."""

    d_min: float
    d_max: float


def reach_limits(
    upper_arm_length: float, forearm_length: float, theta4_lower: float, theta4_upper: float
) -> ReachLimits:
    """Return the distance range ``[d(theta4_upper), d(theta4_lower)]``.

    ``d(theta4)^2 = l1^2 + l2^2 + 2 l1 l2 cos(theta4)`` decreases on ``[0, pi]``.

    Args:
        upper_arm_length: ``l1``.
        forearm_length: ``l2``.
        theta4_lower: smallest elbow flexion (0 = straight).
        theta4_upper: largest elbow flexion.

    """
    l1, l2 = upper_arm_length, forearm_length

    def distance(theta4: float) -> float:
        theta = min(max(theta4, 0.0), math.pi)
        return math.sqrt(max(l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * math.cos(theta), 0.0))

    return ReachLimits(d_min=distance(theta4_upper), d_max=distance(theta4_lower))


def bring_within_reach(
    target: FloatArray, limits: ReachLimits, fallback_direction: FloatArray
) -> tuple[FloatArray, bool] | None:
    """Step 1: move ``target`` radially so that its distance lies in the reach limits.

    Args:
        target: ``(3,)`` hand target relative to the shoulder, in ``w``.
        limits: the reach limits.
        fallback_direction: unit direction used when the target lies on the shoulder
            (typically the previous hand direction).

    Returns:
        ``(target within reach, whether it was moved)``, or ``None`` when the target is not
        three finite numbers.

    """
    values = np.asarray(target, dtype=np.float64).reshape(-1)
    if values.shape != (3,):
        return None
    x, y, z = values.tolist()
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        return None
    largest = max(abs(x), abs(y), abs(z))
    if largest > _HUGE:  # keep the norm finite for targets near the float range
        x, y, z = x / largest, y / largest, z / largest
    d = math.sqrt(x * x + y * y + z * z)
    if d <= _ZERO_DISTANCE * limits.d_max:
        fx, fy, fz = np.asarray(fallback_direction, dtype=np.float64).tolist()
        norm = math.sqrt(fx * fx + fy * fy + fz * fz)
        if not math.isfinite(norm) or norm < 1e-12:
            fx, fy, fz, norm = 0.0, 0.0, 1.0, 1.0
        scale = limits.d_min / norm
        return np.array([fx * scale, fy * scale, fz * scale]), True
    if largest > _HUGE or d > limits.d_max:
        scale = limits.d_max / d
    elif d < limits.d_min:
        scale = limits.d_min / d
    else:
        return np.array([x, y, z]), False
    return np.array([x * scale, y * scale, z * scale]), True


@dataclass(frozen=True)
class ElbowCircle:
    """Step 2: where the elbow may lie for a target within reach.

    Attributes:
        axis: unit shoulder-to-hand direction ``p / d``.
        distance: ``d = |p|``.
        center_offset: signed distance ``b`` from the shoulder to the circle's centre along
            ``axis`` (negative when the angle at the shoulder is obtuse).
        radius: ``r``.
        theta4: the elbow flexion, the same everywhere on the circle.

    """

    axis: FloatArray
    distance: float
    center_offset: float
    radius: float
    theta4: float


def heron_radius_squared(d: float, l1: float, l2: float) -> float:
    """Squared circle radius from Heron's formula (the paper's expression, corrected)."""
    return (d + l1 + l2) * (-d + l1 + l2) * (d - l1 + l2) * (d + l1 - l2) / (4.0 * d * d)


def elbow_circle(target: FloatArray, l1: float, l2: float) -> ElbowCircle:
    """Step 2 for a target within reach (``0 < d <= l1 + l2``).

    Args:
        target: ``(3,)`` target in ``w``, already brought within reach.
        l1: upper-arm length.
        l2: forearm length.

    """
    x, y, z = np.asarray(target, dtype=np.float64).tolist()
    d = math.sqrt(x * x + y * y + z * z)
    b = (d * d + l1 * l1 - l2 * l2) / (2.0 * d)
    r = math.sqrt(max(l1 * l1 - b * b, 0.0))  # equals the Heron radius, better conditioned
    theta4 = math.atan2(r * d, (d - b) * b - r * r)
    return ElbowCircle(
        axis=np.array([x / d, y / d, z / d]),
        distance=d,
        center_offset=b,
        radius=r,
        theta4=theta4,
    )


def _normalized(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    norm = math.sqrt(x * x + y * y + z * z)
    if norm < 1e-300:
        return 0.0, 0.0, 0.0, 0.0
    return x / norm, y / norm, z / norm, norm


def choose_elbow_axis(
    axis: FloatArray, previous_elbow_axis: FloatArray, previous_upper_arm: FloatArray
) -> FloatArray:
    """Step 3: the elbow axis nearest the previous one, normal to the shoulder-hand axis.

    ``normalize((p x x2_prev) x p)`` is the projection of ``x2_prev`` on the plane normal to
    ``p``. When ``p`` is (nearly) parallel to ``x2_prev`` that projection vanishes; the axis is
    then chosen so that the elbow stays in the direction of the previous upper arm
    (``x2 = u x z1_prev``, projected), and failing that, deterministically from the fixed axes.

    Args:
        axis: unit shoulder-to-hand direction ``u``.
        previous_elbow_axis: ``x2`` of the previous pose, in ``w``.
        previous_upper_arm: ``z1`` of the previous pose (unit upper-arm direction), in ``w``.

    Returns:
        ``(3,)`` unit elbow axis normal to ``axis``.

    """
    ux, uy, uz = np.asarray(axis, dtype=np.float64).tolist()
    px, py, pz = np.asarray(previous_elbow_axis, dtype=np.float64).tolist()
    dot = px * ux + py * uy + pz * uz
    x, y, z, norm = _normalized(px - dot * ux, py - dot * uy, pz - dot * uz)
    if norm > _PARALLEL:
        return np.array([x, y, z])
    # Keep the elbow where the upper arm pointed: elbow direction e = x2 x u, so x2 = u x e.
    fallbacks = [np.asarray(previous_upper_arm, dtype=np.float64).tolist()]
    fallbacks += [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]
    for ex, ey, ez in fallbacks:
        dot = ex * ux + ey * uy + ez * uz
        ex, ey, ez = ex - dot * ux, ey - dot * uy, ez - dot * uz
        x, y, z, norm = _normalized(uy * ez - uz * ey, uz * ex - ux * ez, ux * ey - uy * ex)
        if norm > _PARALLEL:
            return np.array([x, y, z])
    raise AssertionError('unreachable: one of three orthogonal axes is not parallel to u')


@dataclass(frozen=True)
class CircleFrames:
    """Step 4 for ``K`` elbow positions on one circle, all in ``w``, component-major.

    Attributes:
        x1: ``(3, K)`` elbow axes (first columns of ``wR1``).
        y1: ``(3, K)`` second columns of ``wR1``.
        z1: ``(3, K)`` unit upper-arm directions (third columns of ``wR1``).
        elbow: ``(3, K)`` elbow positions ``l1 * z1`` relative to the shoulder.
        theta4: elbow flexion shared by all of them.

    """

    x1: FloatArray
    y1: FloatArray
    z1: FloatArray
    elbow: FloatArray
    theta4: float

    def rotation(self, k: int) -> FloatArray:
        """Return ``wR1`` of candidate ``k`` (columns ``x1, y1, z1``)."""
        return np.array([self.x1[:, k], self.y1[:, k], self.z1[:, k]]).T


def circle_frames(
    circle: ElbowCircle,
    elbow_axis: FloatArray,
    upper_arm_length: float,
    cos_phi: FloatArray,
    sin_phi: FloatArray,
) -> CircleFrames:
    """Place the elbow at ``K`` rotations ``phi`` about the hand axis (steps 3-4, vectorised).

    With ``u`` the hand axis, ``x0`` the chosen elbow axis and ``e0 = x0 x u`` the unit
    direction from the circle's centre to the elbow, a rotation by ``phi`` about ``u`` gives
    ``e = cos(phi) e0 + sin(phi) x0`` and ``x2 = cos(phi) x0 - sin(phi) e0``; then
    ``z1 = (b u + r e) / l1`` and ``y1 = z1 x x2 = (r u - b e) / l1``.

    Args:
        circle: the elbow circle.
        elbow_axis: ``x0``, unit and normal to ``circle.axis`` (phi = 0).
        upper_arm_length: ``l1``.
        cos_phi: ``(K,)`` cosines of the rotations.
        sin_phi: ``(K,)`` sines of the rotations.

    """
    ux, uy, uz = circle.axis.tolist()
    xx, xy, xz = np.asarray(elbow_axis, dtype=np.float64).tolist()
    e0 = np.array([[xy * uz - xz * uy], [xz * ux - xx * uz], [xx * uy - xy * ux]])
    x0 = np.array([[xx], [xy], [xz]])
    u = np.array([[ux], [uy], [uz]])
    e = e0 * cos_phi + x0 * sin_phi
    x2 = x0 * cos_phi - e0 * sin_phi
    b, r, l1 = circle.center_offset, circle.radius, upper_arm_length
    elbow = b * u + r * e
    return CircleFrames(
        x1=x2,
        y1=(r / l1) * u - (b / l1) * e,
        z1=elbow * (1.0 / l1),
        elbow=elbow,
        theta4=circle.theta4,
    )


def forearm_direction_in_upper_arm(
    rotation: FloatArray, elbow: FloatArray, target: FloatArray
) -> FloatArray:
    """Return ``R1^T (p - l1) / |p - l1|``, the forearm direction in frame 1.

    For a solution of the four steps this is ``(0, sin theta4, cos theta4)``.
    """
    forearm = np.asarray(target, dtype=np.float64) - np.asarray(elbow, dtype=np.float64)
    local: FloatArray = np.asarray(rotation, dtype=np.float64).T @ forearm
    return local / float(np.linalg.norm(local))


def solve_arm_ik(
    target: FloatArray,
    upper_arm_length: float,
    forearm_length: float,
    previous_elbow_axis: FloatArray,
    previous_upper_arm: FloatArray,
) -> tuple[FloatArray, float, FloatArray]:
    """Solve steps 2-4 for one target within reach, elbow axis nearest the previous one.

    Args:
        target: ``(3,)`` target in ``w``, ``0 < |target| <= l1 + l2``.
        upper_arm_length: ``l1``.
        forearm_length: ``l2``.
        previous_elbow_axis: ``x2`` of the previous pose.
        previous_upper_arm: ``z1`` of the previous pose.

    Returns:
        ``(wR1, theta4, elbow)`` with the elbow relative to the shoulder, in ``w``.

    """
    circle = elbow_circle(target, upper_arm_length, forearm_length)
    axis = choose_elbow_axis(circle.axis, previous_elbow_axis, previous_upper_arm)
    frames = circle_frames(circle, axis, upper_arm_length, np.ones(1), np.zeros(1))
    return frames.rotation(0), frames.theta4, frames.elbow[:, 0]
