"""Joint angles from the shoulder rotation (paper section 3.3) and the joint-limit check.

``wR1 = Rx(theta1) @ Ry(theta2) @ Rz(theta3)``, so ``R[0,2] = sin theta2``,
``R[1,2] = -sin theta1 cos theta2``, ``R[2,2] = cos theta1 cos theta2``,
``R[0,1] = -cos theta2 sin theta3`` and ``R[0,0] = cos theta2 cos theta3``.

Every rotation has two Euler solutions, ``(t1, t2, t3)`` and ``(t1 + pi, pi - t2, t3 + pi)``,
and each angle may be shifted by ``2 pi``. The limits (``theta2`` reaches beyond ``pi/2`` and
``theta1`` below ``-pi``) are not a fundamental domain, so a rotation is within the limits when
ANY equivalent representation is; the one returned is the closest to the previous frame's
angles, which keeps the published angles continuous. At the singularity ``cos theta2 = 0``
only ``theta1 + sign(theta2) theta3`` is defined: ``theta1`` is kept from the previous frame
(or moved the least the limits require) and ``theta3`` solved.

Continuity: when the representation continuous with the previous frame leaves the limits, the
other branch (or a ``2 pi`` shift) may still lie within them, but reaching it means turning
the joints by about ``pi`` while the arm itself hardly moves: a robot that follows the angles
would swing its arm half a turn. With ``continuous=True`` such a representation does not count:
one within limits must be at most :data:`BRANCH_JUMP_MARGIN` farther from the previous angles
(by :func:`angle_jump`) than the nearest representation regardless of limits, else the rotation
is not within limits, and the solver looks for another elbow position (the paper's search).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from mocap_ros.core.body_model import FloatArray, JointLimits

BoolArray = npt.NDArray[np.bool_]

TWO_PI = 2.0 * math.pi
#: Angles this far outside a limit still count as within it (then clipped onto it).
LIMIT_TOLERANCE = 1e-9
#: Below this ``|cos theta2|`` the rotation is treated as gimbal-locked.
GIMBAL_COS = 1e-9

#: How much farther than the continuous representation (by :func:`angle_jump`, rad) one within
#: limits may be from the previous angles. A branch flip costs ``pi |cos theta2|`` or
#: ``|pi - 2 theta2|``: over 0.35 rad unless within 6 degrees of the singularity, where the
#: flip barely moves the arm.
BRANCH_JUMP_MARGIN = 0.35

# t1 + pi, (pi - t2 is negated after the shift: -(t2 - pi)), t3 + pi
_BRANCH_SHIFT = np.array([[math.pi], [-math.pi], [math.pi]])


def wrap_into_limits(
    angle: FloatArray,
    lower: float | FloatArray,
    upper: float | FloatArray,
    reference: float | FloatArray,
) -> tuple[FloatArray, BoolArray]:
    """Shift ``angle`` by a multiple of ``2 pi`` into ``[lower, upper]``, nearest ``reference``.

    Args:
        angle: angles (any shape).
        lower: lower limit(s), broadcasting against ``angle``.
        upper: upper limit(s).
        reference: angle(s) the result should be closest to.

    Returns:
        ``(values clipped onto the limits, whether a representation within limits exists)``.

    """
    k_low = np.ceil((lower - LIMIT_TOLERANCE - angle) / TWO_PI)
    k_high = np.floor((upper + LIMIT_TOLERANCE - angle) / TWO_PI)
    k = np.minimum(np.maximum(np.rint((reference - angle) / TWO_PI), k_low), k_high)
    values = np.minimum(np.maximum(angle + TWO_PI * k, lower), upper)
    return values, k_low <= k_high


def angle_jump(
    angles: tuple[float, float, float], previous: tuple[float, ...]
) -> float:
    """How far the arm moves turning the shoulder joints from ``previous`` to ``angles``, rad.

    The largest of ``|d theta2|``, ``c |d theta1|``, ``c |d theta3|`` and
    ``|d theta1 + sign(theta2) d theta3|``, with ``c`` the smaller ``|cos theta2|`` of the two:
    ``theta1`` moves the upper arm by ``|cos theta2|`` per radian, and near the singularity
    only the sum turns the arm. Large for a branch flip, small for motion through the
    singularity, where ``theta1`` and ``theta3`` turn fast in opposite directions.
    """
    d1 = angles[0] - previous[0]
    d2 = angles[1] - previous[1]
    d3 = angles[2] - previous[2]
    c = min(abs(math.cos(angles[1])), abs(math.cos(previous[1])))
    sign = 1.0 if previous[1] >= 0.0 else -1.0
    return max(abs(d2), c * abs(d1), c * abs(d3), abs(d1 + sign * d3))


def _nearest_turn(angle: float, reference: float) -> float:
    """``angle`` shifted by a multiple of ``2 pi`` nearest ``reference``."""
    return angle + TWO_PI * round((reference - angle) / TWO_PI)


def euler_xyz(rotation: FloatArray) -> tuple[float, float, float]:
    """Principal solution ``(t1, t2, t3)`` of ``R = Rx Ry Rz``, ``t2`` in ``[-pi/2, pi/2]``.

    ``t2 = atan2(R[0,2], hypot(R[0,0], R[0,1]))`` is ``asin(R[0,2])`` without its loss of
    precision near ``+-pi/2``. Meaningless (but finite) at the singularity.
    """
    R = np.asarray(rotation, dtype=np.float64)
    t2 = math.atan2(R[0, 2], math.hypot(R[0, 0], R[0, 1]))
    t1 = math.atan2(-R[1, 2], R[2, 2])
    t3 = math.atan2(-R[0, 1], R[0, 0])
    return t1, t2, t3


def _gimbal_angles(
    columns: tuple[FloatArray, FloatArray, FloatArray],
    limits: JointLimits,
    previous: FloatArray,
) -> FloatArray | None:
    """Angles of a gimbal-locked rotation (``R[0,2] = +-1``) within limits, or ``None``."""
    _, y_axis, z_axis = columns
    sign = 1.0 if z_axis[0] >= 0.0 else -1.0
    lo, hi = limits.lower, limits.upper
    t2, ok2 = wrap_into_limits(np.array([sign * math.pi / 2]), lo[1], hi[1], previous[1])
    if not ok2[0]:
        return None
    # R = Rx(t1 + sign * t3) @ Ry(sign * pi/2); the combined angle from rows 1, 2 of column 1:
    # Rx(s) @ Ry(+-pi/2) has column 1 = (0, cos s, sin s).
    combined = math.atan2(y_axis[2], y_axis[1])
    # Feasible t1: t3 = sign * (combined - t1) (mod 2 pi) must lie in [lo3, hi3].
    if sign > 0:
        start, stop = combined - hi[2], combined - lo[2]
    else:
        start, stop = combined + lo[2], combined + hi[2]
    best: tuple[float, float] | None = None
    k_first = math.floor((lo[0] - stop) / TWO_PI)
    k_last = math.ceil((hi[0] - start) / TWO_PI)
    for k in range(k_first, k_last + 1):
        low = max(start + TWO_PI * k, lo[0])
        high = min(stop + TWO_PI * k, hi[0])
        if low > high:
            continue
        t1 = min(max(float(previous[0]), low), high)
        cost = abs(t1 - float(previous[0]))
        if best is None or cost < best[1]:
            best = (t1, cost)
    if best is None:
        return None
    t1 = best[0]
    t3, ok3 = wrap_into_limits(np.array([sign * (combined - t1)]), lo[2], hi[2], previous[2])
    if not ok3[0]:
        return None
    return np.array([t1, float(t2[0]), float(t3[0])])


def batch_angles_within_limits(
    x_axis: FloatArray,
    y_axis: FloatArray,
    z_axis: FloatArray,
    theta4: float,
    limits: JointLimits,
    previous: FloatArray,
    continuous: bool = False,
) -> tuple[FloatArray, BoolArray]:
    """Vectorised :func:`angles_within_limits` for ``K`` shoulder rotations.

    Args:
        x_axis: ``(3, K)`` first columns of ``wR1`` (component-major).
        y_axis: ``(3, K)`` second columns.
        z_axis: ``(3, K)`` third columns.
        theta4: elbow flexion shared by all.
        limits: joint limits.
        previous: ``(4,)`` angles of the previous frame.
        continuous: only representations continuous with ``previous`` count (module
            docstring).

    Returns:
        ``(angles (K, 4), within limits (K,))``; rows that are not within limits hold
        meaningless finite values.

    """
    lo, hi = limits.lower, limits.upper
    count = x_axis.shape[1]
    r00, r01 = x_axis[0], y_axis[0]
    cos2 = np.hypot(r00, r01)
    # Both Euler branches, one row per (branch, angle): t1, t2, t3, t1+pi, pi-t2, t3+pi.
    raw = np.empty((6, count))
    np.arctan2(-z_axis[1], z_axis[2], out=raw[0])
    np.arctan2(z_axis[0], cos2, out=raw[1])
    np.arctan2(-r01, r00, out=raw[2])
    raw[3:] = raw[:3]
    raw[3:] += _BRANCH_SHIFT
    raw[4] *= -1.0
    low6 = np.concatenate((lo[:3], lo[:3])).reshape(6, 1)
    high6 = np.concatenate((hi[:3], hi[:3])).reshape(6, 1)
    ref6 = np.concatenate((previous[:3], previous[:3])).reshape(6, 1)
    values, ok = wrap_into_limits(raw, low6, high6, ref6)
    distance = np.abs(values - ref6)
    cost_a = distance[0] + distance[1] + distance[2]
    cost_b = distance[3] + distance[4] + distance[5]
    ok_a = ok[0] & ok[1] & ok[2]
    ok_b = ok[3] & ok[4] & ok[5]
    if continuous:
        free = raw + TWO_PI * np.rint((ref6 - raw) / TWO_PI)
        allowed = BRANCH_JUMP_MARGIN + np.minimum(_batch_jump(free[:3], previous),
                                                  _batch_jump(free[3:], previous))
        ok_a &= _batch_jump(values[:3], previous) <= allowed
        ok_b &= _batch_jump(values[3:], previous) <= allowed
    use_b = ok_b & (~ok_a | (cost_b < cost_a))
    angles = np.empty((count, 4))
    angles[:, :3] = np.where(use_b, values[3:], values[:3]).T
    within = ok_a | ok_b
    theta4_ok = lo[3] - LIMIT_TOLERANCE <= theta4 <= hi[3] + LIMIT_TOLERANCE
    angles[:, 3] = min(max(theta4, lo[3]), hi[3])
    if not theta4_ok:
        within[:] = False
    singular = cos2 < GIMBAL_COS
    if singular.any():
        for k in np.flatnonzero(singular):
            shoulder = _gimbal_angles((x_axis[:, k], y_axis[:, k], z_axis[:, k]), limits, previous)
            within[k] = shoulder is not None and theta4_ok
            if shoulder is not None:
                angles[k, :3] = shoulder
    return angles, within


def _batch_jump(angles: FloatArray, previous: FloatArray) -> FloatArray:
    """:func:`angle_jump` of ``(3, K)`` shoulder angles from ``previous``."""
    d1 = angles[0] - previous[0]
    d3 = angles[2] - previous[2]
    c = np.minimum(np.abs(np.cos(angles[1])), abs(math.cos(float(previous[1]))))
    sign = 1.0 if previous[1] >= 0.0 else -1.0
    jump = np.maximum(np.abs(angles[1] - previous[1]), c * np.abs(d1))
    np.maximum(jump, c * np.abs(d3), out=jump)
    return np.asarray(np.maximum(jump, np.abs(d1 + sign * d3)))


def _wrap_scalar(angle: float, lower: float, upper: float, reference: float) -> float | None:
    """Scalar :func:`wrap_into_limits`; ``None`` when no representation is within limits."""
    if lower <= angle <= upper and angle - TWO_PI < lower and angle + TWO_PI > upper:
        return angle  # the only representation within limits (the common case)
    k_low = math.ceil((lower - LIMIT_TOLERANCE - angle) / TWO_PI)
    k_high = math.floor((upper + LIMIT_TOLERANCE - angle) / TWO_PI)
    if k_low > k_high:
        return None
    k = min(max(round((reference - angle) / TWO_PI), k_low), k_high)
    return min(max(angle + TWO_PI * k, lower), upper)


def shoulder_angles_from_columns(
    x_axis: tuple[float, float, float],
    y_axis: tuple[float, float, float],
    z_axis: tuple[float, float, float],
    lower: tuple[float, ...],
    upper: tuple[float, ...],
    previous: tuple[float, ...],
    continuous: bool = False,
) -> tuple[float, float, float] | None:
    """Pure-Python ``(theta1, theta2, theta3)`` within limits nearest ``previous``, or ``None``.

    The same result as :func:`batch_angles_within_limits` for one rotation, without numpy's
    per-call overhead (the solver's hot path).

    Args:
        x_axis: first column of ``wR1``.
        y_axis: second column.
        z_axis: third column.
        lower: lower limits (at least theta1..theta3).
        upper: upper limits.
        previous: previous angles (at least theta1..theta3).
        continuous: only a representation continuous with ``previous`` counts (module
            docstring).

    """
    r00, r01, r02 = x_axis[0], y_axis[0], z_axis[0]
    cos2 = math.hypot(r00, r01)
    if cos2 < GIMBAL_COS:
        columns = (np.array(x_axis), np.array(y_axis), np.array(z_axis))
        limits = JointLimits(np.array(lower, dtype=np.float64), np.array(upper, dtype=np.float64))
        found = _gimbal_angles(columns, limits, np.array(previous, dtype=np.float64))
        return None if found is None else (float(found[0]), float(found[1]), float(found[2]))
    t1 = math.atan2(-z_axis[1], z_axis[2])
    t2 = math.atan2(r02, cos2)
    t3 = math.atan2(-r01, r00)
    p1, p2, p3 = previous[0], previous[1], previous[2]
    branches = ((t1, t2, t3), (t1 + math.pi, math.pi - t2, t3 + math.pi))
    allowed: float | None = None  # computed when a jump exceeds the margin (seldom)
    best: tuple[float, float, float] | None = None
    best_cost = math.inf
    for a1, a2, a3 in branches:
        v1 = _wrap_scalar(a1, lower[0], upper[0], p1)
        if v1 is None:
            continue
        v2 = _wrap_scalar(a2, lower[1], upper[1], p2)
        if v2 is None:
            continue
        v3 = _wrap_scalar(a3, lower[2], upper[2], p3)
        if v3 is None:
            continue
        if continuous:
            jump = angle_jump((v1, v2, v3), previous)
            if jump > BRANCH_JUMP_MARGIN:
                if allowed is None:
                    allowed = BRANCH_JUMP_MARGIN + min(
                        angle_jump((_nearest_turn(a1, p1), _nearest_turn(a2, p2),
                                    _nearest_turn(a3, p3)), previous)
                        for a1, a2, a3 in branches)
                if jump > allowed:
                    continue
        cost = abs(v1 - p1) + abs(v2 - p2) + abs(v3 - p3)
        if cost < best_cost:
            best, best_cost = (v1, v2, v3), cost
    return best


def angles_within_limits(
    rotation: FloatArray,
    theta4: float,
    limits: JointLimits,
    previous: FloatArray,
    continuous: bool = False,
) -> FloatArray | None:
    """Return ``(theta1..theta4)`` of ``wR1`` and ``theta4`` within ``limits``, or ``None``.

    Args:
        rotation: ``wR1``, a 3x3 rotation matrix.
        theta4: elbow flexion.
        limits: joint limits (canonical, left arm).
        previous: ``(4,)`` angles of the previous frame; of the equivalent representations
            within limits, the one closest to these is returned.
        continuous: only a representation continuous with ``previous`` counts (module
            docstring).

    Returns:
        The angles, or ``None`` when no representation lies within the limits.

    """
    R = np.asarray(rotation, dtype=np.float64)
    lower = tuple(float(v) for v in limits.lower)
    upper = tuple(float(v) for v in limits.upper)
    if not lower[3] - LIMIT_TOLERANCE <= theta4 <= upper[3] + LIMIT_TOLERANCE:
        return None
    columns = R.T.tolist()
    shoulder = shoulder_angles_from_columns(
        tuple(columns[0]),
        tuple(columns[1]),
        tuple(columns[2]),
        lower,
        upper,
        tuple(float(v) for v in np.asarray(previous, dtype=np.float64)),
        continuous,
    )
    if shoulder is None:
        return None
    return np.array([*shoulder, min(max(theta4, lower[3]), upper[3])])
