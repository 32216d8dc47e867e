"""Natural swivel of the elbow on its circle: where a person puts the elbow for a hand target.

The elbow may lie anywhere on the circle about the shoulder-hand axis (:mod:`arm_ik`); its
angle on that circle is the *swivel*. People do not choose it at random. Kim, Miller, Byl,
Abrams and Rosen ("Redundancy resolution of the human arm and an upper limb exoskeleton",
IEEE Trans. Biomed. Eng. 59(6), 2012) found in motion capture of reaching that the swivel is
chosen so that *flexing the elbow brings the hand towards the head*: the head lies in the
plane of the upper arm and forearm, on the far side of the shoulder-hand axis from the elbow
(predicted and measured swivel within about 5 degrees).

Closed form. With ``u`` the unit shoulder-hand axis, ``e`` the unit direction from the
circle's centre to the elbow (normal to ``u``), ``d`` the shoulder-hand distance and ``b`` the
centre's offset along ``u``, flexing the elbow moves the hand along
``-((d - b) e + r u)`` (the forearm turns about the elbow axis ``u x e``). Its component
along the unit hand-to-head direction ``v`` is largest for ``e`` opposite to ``v``'s part
normal to ``u``. An optional gravity term (the paper's lower-elbow preference as a cost:
the elbow's height ``b u_z + r e_z`` times a weight) is linear in ``e`` too, so the combined
optimum stays closed-form: ``e`` opposite to the normal part of
``(d - b) v + gravity_weight * r * up``.

Confidence: the criterion says nothing when the head lies on the shoulder-hand axis (a
hanging arm, an arm stretched at the head): the normal part vanishes. The returned weight is
the sine of the angle between the arm axis and the direction that was projected (1 = well
defined, 0 = undefined), so a caller can let continuity decide there.

Frame-agnostic: every vector is relative to the shoulder in one orthonormal frame; only
``up`` says which way is up in it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mocap_ros.core.body_model import FloatArray

#: Below this norm (relative) a direction counts as zero.
_TINY = 1e-12


@dataclass(frozen=True)
class SwivelPrior:
    """The natural elbow placement on one elbow circle.

    Attributes:
        direction: ``(3,)`` unit direction from the circle's centre to the natural elbow,
            normal to the shoulder-hand axis (zeros when ``confidence`` is 0).
        confidence: in ``[0, 1]``: how well the criterion defines the swivel here.

    """

    direction: FloatArray
    confidence: float


def natural_elbow_direction(
    hand: FloatArray,
    head: FloatArray,
    up: FloatArray,
    center_offset: float,
    radius: float,
    gravity_weight: float = 0.0,
) -> SwivelPrior:
    """Return the elbow direction on its circle that points the flexing hand at the head.

    Args:
        hand: ``(3,)`` hand target relative to the shoulder (within reach, not zero).
        head: ``(3,)`` head centre relative to the shoulder.
        up: ``(3,)`` unit vector pointing up in the same frame.
        center_offset: ``b``, the signed distance from the shoulder to the circle's centre.
        radius: ``r``, the circle's radius.
        gravity_weight: weight of the elbow's height against the flexion towards the head
            (0 = Kim et al.'s criterion alone; larger lowers the elbow, as the paper's
            preference does).

    Returns:
        The direction and its confidence.

    """
    hx, hy, hz = np.asarray(hand, dtype=np.float64).reshape(3).tolist()
    d = math.sqrt(hx * hx + hy * hy + hz * hz)
    zero = SwivelPrior(direction=np.zeros(3), confidence=0.0)
    if not d > _TINY:
        return zero
    ux, uy, uz = hx / d, hy / d, hz / d
    headx, heady, headz = np.asarray(head, dtype=np.float64).reshape(3).tolist()
    vx, vy, vz = headx - hx, heady - hy, headz - hz
    norm_v = math.sqrt(vx * vx + vy * vy + vz * vz)
    if not norm_v > _TINY:
        return zero
    lever = d - center_offset  # hand's distance from the circle's plane: the flexion lever
    upx, upy, upz = np.asarray(up, dtype=np.float64).reshape(3).tolist()
    g = gravity_weight * radius
    cx = lever * vx / norm_v + g * upx
    cy = lever * vy / norm_v + g * upy
    cz = lever * vz / norm_v + g * upz
    norm_c = math.sqrt(cx * cx + cy * cy + cz * cz)
    if not norm_c > _TINY:
        return zero
    along = cx * ux + cy * uy + cz * uz
    nx, ny, nz = cx - along * ux, cy - along * uy, cz - along * uz
    normal = math.sqrt(nx * nx + ny * ny + nz * nz)
    confidence = min(normal / norm_c, 1.0)
    if not normal > _TINY * norm_c:
        return zero
    return SwivelPrior(
        direction=np.array([-nx / normal, -ny / normal, -nz / normal]), confidence=confidence
    )


def swivel_offset(
    direction: Sequence[float] | FloatArray,
    elbow_direction: Sequence[float] | FloatArray,
    elbow_axis: Sequence[float] | FloatArray,
) -> float:
    """Signed rotation about the hand axis that takes the current elbow to ``direction``.

    Uses :func:`arm_ik.circle_frames`' convention: rotating by ``phi`` moves the elbow
    direction ``e0`` to ``cos(phi) e0 + sin(phi) x0``, ``x0`` the elbow axis.

    Args:
        direction: ``(3,)`` unit target direction normal to the hand axis.
        elbow_direction: ``e0``, the current elbow's unit direction from the circle's centre.
        elbow_axis: ``x0``, the current unit elbow axis.

    Returns:
        The angle in ``(-pi, pi]``.

    """
    dx, dy, dz = (float(v) for v in direction)
    ex, ey, ez = (float(v) for v in elbow_direction)
    xx, xy, xz = (float(v) for v in elbow_axis)
    return math.atan2(dx * xx + dy * xy + dz * xz, dx * ex + dy * ey + dz * ez)


def swivel_step(offset: float, confidence: float, dt: float, time_constant: float,
                max_step: float) -> float:
    """How far the elbow turns towards the natural swivel in one frame.

    A first-order approach (``offset * (1 - exp(-dt / time_constant))``), scaled by the
    prior's confidence, bounded by ``max_step`` either way.

    Args:
        offset: signed angle to the natural swivel (:func:`swivel_offset`).
        confidence: the prior's confidence in ``[0, 1]``.
        dt: seconds since the previous frame (>= 0).
        time_constant: seconds (> 0; ``0`` jumps straight to the natural swivel).
        max_step: largest turn this frame (>= 0, radians).

    """
    if not (math.isfinite(offset) and dt > 0.0 and confidence > 0.0):
        return 0.0
    gain = 1.0 if time_constant <= 0.0 else -math.expm1(-dt / time_constant)
    step = offset * gain * min(confidence, 1.0)
    return max(-max_step, min(max_step, step))
