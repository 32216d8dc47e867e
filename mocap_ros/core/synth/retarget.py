"""Real motion capture driving the body model: direction-based retarget of a BVH clip.

For every frame the subject's own body frame is built from its hips and shoulders (``y`` from
the right to the left shoulder, ``z`` along the spine made orthogonal to it, ``x = y x z``
forward, as ``body`` is). In that frame the directions of the upper arm (shoulder -> elbow)
and forearm (elbow -> hand centre) are turned into the canonical angles that point the
model's segments the same way: the model keeps its own (scaled) lengths, so the motion is
retargeted rather than copied. With the shoulder frame ``w`` of :mod:`body_model` the upper
arm direction is ``(s2, -s1 c2, c1 c2)``, which gives ``theta1, theta2`` up to the pair
``(theta1 + pi, pi - theta2)``; the forearm in the upper arm's frame gives ``theta4`` (its
angle to the upper arm) and ``theta3`` (where it points around the upper arm). Of the
solutions the one inside the joint limits and nearest the previous frame is kept; ``theta3``
is undefined with a straight elbow, so it then holds its previous value, and likewise theta1
with the arm straight out sideways (theta2 near pi/2, gimbal lock). Angles outside the
limits are clamped (the direction error reports what that costs).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from mocap_ros.core.body_model import (
    MIRROR_BODY,
    R_BODY_SHOULDER,
    BodyDimensions,
    JointLimits,
    Side,
    arm_forward_kinematics,
    rot_x,
    rot_y,
)

if TYPE_CHECKING:
    from mocap_ros.core.bvh import BvhClip

FloatArray = npt.NDArray[np.float64]

#: Below this ``sin(theta4)`` the humeral rotation is unobservable and fades to the last value.
_STRAIGHT_ELBOW_SIN = 0.15
#: Below this ``|cos(theta2)|`` the shoulder is near gimbal lock and theta1 holds its last value.
_GIMBAL_COS = 0.15
#: A bone (or the shoulder width, or the spine) shorter than this fraction of the subject's
#: shoulder-to-wrist length makes the skeleton degenerate: its directions are undefined.
_DEGENERATE_FRACTION = 0.01


def _unit(vectors: FloatArray) -> FloatArray:
    norms = np.linalg.norm(vectors, axis=-1, keepdims=True)
    return np.asarray(vectors / np.maximum(norms, 1e-12))


def _wrap_near(angle: float, target: float) -> float:
    """``angle + 2 pi k`` closest to ``target``."""
    return float(angle + 2.0 * np.pi * np.round((target - angle) / (2.0 * np.pi)))


def _limit_cost(angles: FloatArray, limits: JointLimits) -> float:
    below = np.maximum(limits.lower - angles, 0.0)
    above = np.maximum(angles - limits.upper, 0.0)
    return float(np.sum(below + above))


def arm_angles_from_directions(
    upper: FloatArray, forearm: FloatArray, limits: JointLimits, previous: FloatArray | None = None
) -> FloatArray:
    """Canonical angles pointing the model's upper arm and forearm along the given directions.

    Args:
        upper: shoulder -> elbow direction in canonical (left-arm) ``body`` coordinates.
        forearm: elbow -> hand direction, same frame.
        limits: joint limits; the result is clamped into them.
        previous: the previous frame's angles, for continuity (None: prefer small angles).

    Returns:
        ``theta1..theta4`` within ``limits``.

    """
    d1 = R_BODY_SHOULDER.T @ _unit(np.asarray(upper, dtype=np.float64))
    d2 = R_BODY_SHOULDER.T @ _unit(np.asarray(forearm, dtype=np.float64))
    reference = np.zeros(4) if previous is None else np.asarray(previous, dtype=np.float64)
    theta2 = float(np.arcsin(np.clip(d1[0], -1.0, 1.0)))
    theta1 = float(np.arctan2(-d1[1], d1[2]))
    centre = 0.5 * (limits.lower + limits.upper)
    best: tuple[float, float, FloatArray] | None = None
    for t1, t2 in ((theta1, theta2), (theta1 + np.pi, np.pi - theta2)):
        for base in (reference[0], centre[0]):
            t1w = _wrap_near(t1, base)
            if previous is not None:
                # Near theta2 = +-pi/2 theta1 and theta3 turn about the same axis: theta1 is
                # unobservable there, so hold it and let theta3 (from the forearm) take over.
                hold = 1.0 - float(np.clip(abs(np.cos(t2)) / _GIMBAL_COS, 0.0, 1.0))
                t1w = (1.0 - hold) * t1w + hold * _wrap_near(reference[0], t1w)
            in_upper = rot_x(t1w) @ rot_y(t2)
            f = in_upper.T @ d2  # forearm in frame 1 before the humeral rotation
            theta4 = float(np.arccos(np.clip(f[2], -1.0, 1.0)))
            raw3 = float(np.arctan2(-f[0], f[1]))
            weight = float(np.clip(np.sin(theta4) / _STRAIGHT_ELBOW_SIN, 0.0, 1.0))
            raw3 = _wrap_near(raw3, reference[2])
            theta3 = weight * raw3 + (1.0 - weight) * reference[2]
            candidate = np.array([t1w, t2, theta3, theta4])
            cost = _limit_cost(candidate, limits)
            distance = float(np.sum(np.abs(candidate - reference)))
            key = (cost, distance)
            if best is None or key < (best[0], best[1]):
                best = (cost, distance, candidate)
    assert best is not None
    return np.clip(best[2], limits.lower, limits.upper)


def subject_body_rotations(
    hips: FloatArray, left_shoulder: FloatArray, right_shoulder: FloatArray
) -> FloatArray:
    """``(F, 3, 3)`` rotations whose columns are the subject's body axes in world coordinates."""
    y = _unit(left_shoulder - right_shoulder)
    spine = 0.5 * (left_shoulder + right_shoulder) - hips
    z = _unit(spine - np.sum(spine * y, axis=-1, keepdims=True) * y)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1)


@dataclass(frozen=True)
class RetargetedMotion:
    """Canonical arm angles of a clip at its frame times; callable as a gesture.

    Attributes:
        times: ``(F,)`` seconds from the first frame.
        left: ``(F, 4)`` canonical angles of the left arm.
        right: ``(F, 4)`` canonical angles of the right arm.

    """

    times: FloatArray
    left: FloatArray
    right: FloatArray

    @property
    def duration(self) -> float:
        """Time of the last frame, seconds."""
        return float(self.times[-1])

    def __call__(self, time_s: float) -> tuple[FloatArray, FloatArray]:
        """Angles at ``time_s``, interpolated linearly (held at both ends)."""
        t = float(np.clip(time_s, self.times[0], self.times[-1]))
        left = np.array([np.interp(t, self.times, self.left[:, k]) for k in range(4)])
        right = np.array([np.interp(t, self.times, self.right[:, k]) for k in range(4)])
        return left, right


@dataclass(frozen=True)
class SubjectArms:
    """World positions ``(F, 3)`` of the joints the retarget uses."""

    hips: FloatArray
    left_shoulder: FloatArray
    right_shoulder: FloatArray
    left_elbow: FloatArray
    right_elbow: FloatArray
    left_hand: FloatArray
    right_hand: FloatArray

    def directions(self, side: Side) -> tuple[FloatArray, FloatArray]:
        """Canonical body-frame ``(F, 3)`` unit directions of upper arm and forearm of ``side``."""
        rotations = subject_body_rotations(self.hips, self.left_shoulder, self.right_shoulder)
        shoulder, elbow, hand = (
            (self.left_shoulder, self.left_elbow, self.left_hand)
            if side == 'left'
            else (self.right_shoulder, self.right_elbow, self.right_hand)
        )
        upper = np.einsum('fji,fj->fi', rotations, elbow - shoulder)
        forearm = np.einsum('fji,fj->fi', rotations, hand - elbow)
        if side == 'right':
            upper, forearm = upper @ MIRROR_BODY, forearm @ MIRROR_BODY
        return _unit(upper), _unit(forearm)


def retarget_arms(arms: SubjectArms, limits: JointLimits) -> tuple[FloatArray, FloatArray]:
    """Canonical ``(F, 4)`` angles of the left and right arm for every frame.

    Each frame takes the solution nearest the previous frame's. The first frame has none, so
    a pass from the last frame back to the first chooses it: the representation the motion
    keeps later. Started from small angles instead, an arm whose first pose lies near a limit
    of one representation (``(theta1 + pi, pi - theta2, theta3 + pi)`` is the same arm) had
    to switch to the other within a few frames, every angle jumping by about pi.
    """
    out = []
    sides: tuple[Side, Side] = ('left', 'right')
    for side in sides:
        upper, forearm = arms.directions(side)
        backward = _follow(upper[::-1], forearm[::-1], limits, None)
        out.append(_follow(upper, forearm, limits, backward[-1]))
    return out[0], out[1]


def _follow(upper: FloatArray, forearm: FloatArray, limits: JointLimits,
            previous: FloatArray | None) -> FloatArray:
    """Angles of consecutive frames, each nearest the one before (``previous`` before all)."""
    angles = np.empty((upper.shape[0], 4))
    for f in range(upper.shape[0]):
        previous = arm_angles_from_directions(upper[f], forearm[f], limits, previous)
        angles[f] = previous
    return angles


#: ``(left, right) -> colliding link pairs``, e.g. ``CollisionChecker.colliding_pairs``.
CollisionQuery = Callable[[FloatArray, FloatArray], list[tuple[str, str]]]


def avoid_collisions(
    left: FloatArray,
    right: FloatArray,
    colliding_pairs: CollisionQuery,
    limits: JointLimits,
    step: float = 0.05,
    max_offset: float = 1.0,
) -> tuple[FloatArray, FloatArray, int]:
    """Raise the arms sideways (theta2) in frames where the retargeted model collides.

    The model's torso and limbs are not the subject's, so a hand on the belly can put the
    model's forearm through its torso. Each colliding arm is abducted by the smallest multiple
    of ``step`` (up to ``max_offset``) that frees the pose; the rest of the pose is kept.

    Returns:
        ``(left, right, adjusted)``: corrected ``(F, 4)`` copies and how many frames changed.

    """
    left, right = left.copy(), right.copy()
    adjusted = 0
    for f in range(left.shape[0]):
        pairs = colliding_pairs(left[f], right[f])
        if not pairs:
            continue
        sides = {name[:2] for pair in pairs for name in pair}
        for offset in np.arange(step, max_offset + 1e-9, step):
            trial_left, trial_right = left[f].copy(), right[f].copy()
            if 'l_' in sides:
                trial_left[1] += offset
            if 'r_' in sides:
                trial_right[1] += offset
            trial_left = np.clip(trial_left, limits.lower, limits.upper)
            trial_right = np.clip(trial_right, limits.lower, limits.upper)
            if not colliding_pairs(trial_left, trial_right):
                left[f], right[f] = trial_left, trial_right
                adjusted += 1
                break
    return left, right, adjusted


def check_subject_skeleton(clip: BvhClip, positions: FloatArray) -> None:
    """Refuse a skeleton whose arm bones, shoulders or spine collapse to a point.

    A zero-length upper arm or forearm has no direction, coinciding shoulders give no body
    frame: the retarget would turn them into angles of exactly 0, silently wrong ground truth.
    A length counts as zero below 1 % of the longer arm's shoulder-to-wrist length, in any
    frame (translation channels may move joints).

    Args:
        clip: the clip the positions come from.
        positions: ``(F, J, 3)`` from :meth:`BvhClip.positions`.

    Raises:
        ValueError: the skeleton lacks a joint role, or is degenerate (the message names the
            bone).

    """
    names = clip.joint_names
    index = {role: clip.role(role) for role in (
        'hips', 'left_shoulder', 'right_shoulder', 'left_elbow', 'right_elbow', 'left_wrist',
        'right_wrist')}

    def lengths(a: str, b: str) -> FloatArray:
        return np.asarray(np.linalg.norm(positions[:, index[b]] - positions[:, index[a]], axis=1))

    bones = {
        f'{side} {what}': (a, b, lengths(a, b))
        for side in ('left', 'right')
        for what, a, b in (('upper arm', f'{side}_shoulder', f'{side}_elbow'),
                           ('forearm', f'{side}_elbow', f'{side}_wrist'))
    }
    arm = max(
        float(np.median(bones[f'{side} upper arm'][2] + bones[f'{side} forearm'][2]))
        for side in ('left', 'right')
    )
    limit = _DEGENERATE_FRACTION * arm

    def refuse(subject: str, zero: str, almost: str, values: FloatArray) -> None:
        shortest = float(np.min(values))
        if shortest > limit:
            return
        when = f' in frame {int(np.argmin(values))}' if np.ptp(values) > limit else ''
        if arm <= 0.0:
            state = f'{zero}{when}, and both arms have zero length'
        elif shortest <= 1e-9 * arm:
            state = f'{zero}{when}'
        else:
            state = (f'{almost}{when} ({100.0 * shortest / arm:.2g} % of the shoulder-to-wrist '
                     'length)')
        raise ValueError(f'{subject} {state}: the skeleton is degenerate')

    for what, (a, b, values) in bones.items():
        refuse(f'the {what} ({names[index[a]]} -> {names[index[b]]})', 'has zero length',
               'has almost zero length', values)
    shoulders = ' and '.join(names[index[f'{side}_shoulder']] for side in ('left', 'right'))
    refuse(f'the shoulders ({shoulders})', 'coincide', 'almost coincide',
           lengths('left_shoulder', 'right_shoulder'))
    middle = 0.5 * (positions[:, index['left_shoulder']] + positions[:, index['right_shoulder']])
    refuse(f'the hips ({names[index["hips"]]}) and the middle of the shoulders', 'coincide',
           'almost coincide',
           np.asarray(np.linalg.norm(middle - positions[:, index['hips']], axis=1)))


def subject_arms_from_clip(clip: BvhClip) -> SubjectArms:
    """Extract the retarget's joints from a BVH clip (z-up metres, hand centres).

    Raises:
        ValueError: the skeleton lacks one of the joint roles, or is degenerate (see
            :func:`check_subject_skeleton`).

    """
    from mocap_ros.core.bvh import hand_centre_positions

    positions = clip.positions(z_up=True)
    check_subject_skeleton(clip, positions)

    def joint(role: str) -> FloatArray:
        return np.asarray(positions[:, clip.role(role)])

    return SubjectArms(
        hips=joint('hips'),
        left_shoulder=joint('left_shoulder'),
        right_shoulder=joint('right_shoulder'),
        left_elbow=joint('left_elbow'),
        right_elbow=joint('right_elbow'),
        left_hand=hand_centre_positions(clip, 'left', positions),
        right_hand=hand_centre_positions(clip, 'right', positions),
    )


@dataclass(frozen=True)
class TrunkMotion:
    """How far a clip's trunk moves, which the retarget leaves out.

    The model stands still, upright and facing the camera; only the arms' angles relative to
    the subject's trunk are kept.

    Attributes:
        travel_m: largest horizontal distance of the hips from where they start.
        turn_rad: largest turn of the trunk about the vertical from its start.
        lean_rad: largest angle of the spine (hips to mid-shoulders) from the vertical.

    """

    travel_m: float
    turn_rad: float
    lean_rad: float


def trunk_motion(arms: SubjectArms) -> TrunkMotion:
    """Measure what of the trunk's motion the retarget drops (z-up positions in metres)."""
    hips = arms.hips
    travel = np.linalg.norm(hips[:, :2] - hips[0, :2], axis=1)
    rotations = subject_body_rotations(hips, arms.left_shoulder, arms.right_shoulder)
    forward = rotations[:, :2, 0]  # body x, horizontal part
    heading = np.unwrap(np.arctan2(forward[:, 1], forward[:, 0]))
    spine = 0.5 * (arms.left_shoulder + arms.right_shoulder) - hips
    lean = np.arccos(np.clip(_unit(spine)[:, 2], -1.0, 1.0))
    return TrunkMotion(travel_m=float(np.max(travel)),
                       turn_rad=float(np.max(np.abs(heading - heading[0]))),
                       lean_rad=float(np.max(lean)))


def retarget_clip(
    clip: BvhClip,
    limits: JointLimits,
    frame_time: float | None = None,
    colliding_pairs: CollisionQuery | None = None,
) -> RetargetedMotion:
    """Retarget a whole clip onto the model.

    Args:
        clip: the parsed BVH clip.
        limits: the model's joint limits.
        frame_time: seconds per frame; None uses the clip's ``Frame Time``.
        colliding_pairs: if given, colliding frames are corrected by :func:`avoid_collisions`.

    Raises:
        ValueError: the skeleton lacks a needed joint or is degenerate, or the clip has no
            frames.

    """
    if clip.frame_count == 0:
        raise ValueError('the BVH clip has no frames')
    step = clip.frame_time if frame_time is None else frame_time
    if not np.isfinite(step) or step <= 0.0:
        raise ValueError(f'frame time must be positive, got {step!r}')
    left, right = retarget_arms(subject_arms_from_clip(clip), limits)
    if colliding_pairs is not None:
        left, right, _ = avoid_collisions(left, right, colliding_pairs, limits)
    times = np.arange(clip.frame_count, dtype=np.float64) * float(step)
    return RetargetedMotion(times, left, right)


def model_directions(
    dimensions: BodyDimensions, angles: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Canonical body-frame unit directions of the model's upper arm and forearm."""
    pose = arm_forward_kinematics(dimensions, 'left', angles)
    return _unit(pose.elbow - pose.shoulder), _unit(pose.hand - pose.elbow)
