"""Upper-body pose solver (paper sections 3.2-3.3): hand targets to valid arm poses.

Per arm, in the left arm's canonical space and its shoulder frame ``w``:

1. analytic IK (:mod:`arm_ik`) with the elbow axis closest to the previous frame's; with an
   elbow prior (``elbow_prior='head'``, :mod:`swivel`) that elbow is then turned on its circle
   towards the natural swivel, by a first-order step within the swing bound;
2. the pose is valid when its angles lie within the joint limits (:mod:`shoulder_angles`) and
   no link collides (:mod:`collision`) with the body or the other arm;
3. without an elbow prior, a valid pose is replaced by one of its two nearest alternatives
   (``+-pi/100`` about the shoulder-hand axis) when that one is valid and puts the elbow lower
   (``'lowered'``, the paper's preference; the prior supersedes it);
4. an invalid pose is replaced by the nearest valid alternative of equation (1)
   (``'alternative'``); when there is none and the hand lies on or in the body's boxes, steps
   1-4 run again on the target moved out of them (``hand_on_body``, :mod:`body_clearance`);
   or else the arm keeps its last valid pose (``'held'``). Every
   alternative taken stays within the swing bound of the previous elbow, the prior's step
   included.

Speed: the IK pose and its two nearest alternatives are evaluated one at a time in plain
floats (numpy's per-call overhead would dominate for three 3-vectors); when the IK pose is
invalid, all ``N`` alternatives are placed, converted to angles and pre-tested against the
boxes and the other arm in one numpy batch. FCL only runs for the candidates actually
examined, for the pairs the conservative pre-test leaves open (:mod:`collision`).

Arm against arm: the left arm is solved against the body and the right arm's previous pose,
then the right arm against the body and the new left pose. If the right arm finds nothing
valid it keeps its previous pose, which the left arm was checked against, so every returned
pair of poses is within limits and collision-free (the invariant; it also holds initially:
the rest pose is verified, and after a scale change: collisions are invariant to uniform
scaling and the angles are kept).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from mocap_ros.core.alternatives import DEFAULT_ALTERNATIVES, alternative_angles
from mocap_ros.core.arm_ik import (
    ElbowCircle,
    bring_within_reach,
    choose_elbow_axis,
    circle_frames,
    elbow_circle,
    reach_limits,
)
from mocap_ros.core.body_clearance import box_distance, push_out_of_boxes
from mocap_ros.core.body_model import (
    SIDES,
    ArmPose,
    BodyDimensions,
    BodyModel,
    FloatArray,
    Side,
    angles_to_joint_positions,
    arm_forward_kinematics,
    rest_angles,
    shoulder_rotation,
)
from mocap_ros.core.collision import HIT, UNKNOWN, CollisionChecker, Vec3, segment_distance
from mocap_ros.core.meshes import BOX_LINKS, arm_link_transforms, side_rotation
from mocap_ros.core.shoulder_angles import (
    LIMIT_TOLERANCE,
    batch_angles_within_limits,
    shoulder_angles_from_columns,
)
from mocap_ros.core.swivel import natural_elbow_direction, swivel_offset, swivel_step

#: A target no valid pose reaches that lies within ``ON_BODY_FACTOR`` forearm radii of the
#: hips, torso or head box (a hand on the body) is tried again moved out of them, to each of
#: these multiples of the forearm's radius in turn, before the arm holds (:mod:`body_clearance`).
BODY_CLEARANCE_FACTORS = (1.5, 3.0)
ON_BODY_FACTOR = 1.0
STATUSES = ('direct', 'lowered', 'alternative', 'held', 'no_target', 'unreachable')
#: Elbow placement priors: ``'none'`` (the paper: continuity only) or ``'head'`` (the swivel
#: that points the flexing hand at the head, :mod:`swivel`).
ELBOW_PRIORS = ('none', 'head')

#: An arm held this long (or ``reacquire_after_s``, if shorter) may take any representation of
#: its angles again, not only the one continuous with its last pose: one whose continuous
#: angles stay outside the limits on every elbow position must not be held for ever.
CONTINUITY_HOLD_S = 0.5
#: Up in the shoulder frame ``w`` (``z_w`` points down).
_UP_W = np.array([0.0, 0.0, -1.0])
_LINKS = ('upper_arm', 'forearm')
_PREFIX = {'left': 'l', 'right': 'r'}
_OTHER: dict[Side, Side] = {'left': 'right', 'right': 'left'}


@dataclass(frozen=True)
class ArmResult:
    """Outcome for one arm.

    Attributes:
        pose: the arm in ``body`` (side-correct positions, canonical angles).
        status: ``'direct'`` (IK pose valid), ``'lowered'`` (a nearest alternative with a lower
            elbow), ``'alternative'`` (the IK pose was invalid), ``'held'`` (nothing valid: the
            last valid pose), ``'no_target'`` (no usable target: the last valid pose) or
            ``'unreachable'`` (the hand lies farther beyond the arm's reach than
            ``max_overreach_m``, no hand of this body: the last valid pose).
        alternative_index: index into equation (1)'s alternatives for ``'lowered'`` and
            ``'alternative'``, else ``None``.
        target_clamped: the target was moved radially to within the arm's reach.
        hand_on_body: the target lay on or in the model's hips, torso or head, no pose reached
            it, and the pose puts the hand at the nearest point it can touch the body from
            (``move_hands_out_of_body``; :mod:`body_clearance`).

    """

    pose: ArmPose
    status: str
    alternative_index: int | None
    target_clamped: bool
    hand_on_body: bool = False


@dataclass(frozen=True)
class UpperBodyResult:
    """Outcome for both arms."""

    left: ArmResult
    right: ArmResult

    def joint_positions(self) -> list[float]:
        """Joint positions ordered as :data:`body_model.JOINT_NAMES`."""
        return angles_to_joint_positions(self.left.pose.angles, self.right.pose.angles)


def _frozen_pose(pose: ArmPose) -> ArmPose:
    """Make the pose's arrays read-only: held poses are handed out again on later frames."""
    for array in (pose.angles, pose.shoulder, pose.elbow, pose.hand):
        array.setflags(write=False)
    return pose


@dataclass(frozen=True)
class _ArmState:
    """Last valid pose of one arm plus what the next solve needs from it."""

    pose: ArmPose
    elbow_axis: FloatArray  # x2 in w
    upper_arm: FloatArray  # z1 in w
    hand_w: FloatArray  # hand relative to the shoulder, in w
    starts: FloatArray  # (3, 2) mesh axis segments (xyz, link), body frame
    directions: FloatArray  # (3, 2)
    segments: list[tuple[Vec3, Vec3]] = field(init=False)  # the same as plain floats

    def __post_init__(self) -> None:
        starts, directions = self.starts.T.tolist(), self.directions.T.tolist()
        segments = [(tuple(starts[k]), tuple(directions[k])) for k in range(2)]
        object.__setattr__(self, 'segments', segments)


class UpperBodySolver:
    """Solve both arms frame after frame, keeping every returned pose valid.

    Args:
        model: the body model (unscaled; see :meth:`set_scale`).
        alternatives: ``N`` of equation (1), positive and even.
        prefer_lower_elbow: apply the paper's lower-elbow preference in valid poses.
        max_elbow_swing: only alternatives rotating the elbow by at most this (radians) are
            tried; beyond it the arm holds instead of swinging its elbow around in one frame.
            The default (pi) tries all of equation (1), as the paper does.
        max_elbow_swing_rate: the same bound per second of the time between frames (the
            paper assumes bounded human motion); the tighter of the two applies.
        reacquire_after_s: once an arm has been held this long, it searches all of equation
            (1) again (inf = never): a held arm re-acquires its target instead of staying
            frozen while the nearest valid elbow lies beyond the swing bound. An arm with no
            valid pose yet (after :meth:`reset`) searches all of it from the first frame: the
            rest pose it holds was never seen, so there is no elbow to stay near.
        elbow_prior: ``'none'`` (the paper) or ``'head'``: each frame the elbow turns on its
            circle towards the swivel that points the flexing hand at the head
            (:func:`swivel.natural_elbow_direction`); ``prefer_lower_elbow`` then does not
            apply (the prior's ``swivel_gravity_weight`` is its counterpart).
        swivel_time_constant: seconds; the prior closes this fraction ``1 - exp(-dt / tau)``
            of the gap per frame (scaled by its confidence, within the swing bound); 0 jumps
            to the natural swivel at once (still within the swing bound).
        swivel_gravity_weight: weight of the elbow's height in the prior (0 = the head
            criterion alone).
        max_overreach_m: a hand farther than this beyond the arm's reach (at scale 1; it
            scales with the model) is no hand of this person (a false depth, another
            person's hand) and the arm holds (``'unreachable'``); nearer ones are pulled
            within reach, as the paper does. inf = always pulled.
        move_hands_out_of_body: a hand on or in the body's boxes that no pose reaches is
            moved out of them to where the model's hand can touch the body
            (``hand_on_body``); False: the arm holds its last valid pose, as in the paper.

    Raises:
        ValueError: bad ``alternatives``, swing bounds, ``reacquire_after_s`` or prior
            settings, or the rest pose is not valid for ``model``.

    """

    def __init__(
        self,
        model: BodyModel,
        alternatives: int = DEFAULT_ALTERNATIVES,
        prefer_lower_elbow: bool = True,
        max_elbow_swing: float = math.pi,
        max_elbow_swing_rate: float = math.inf,
        reacquire_after_s: float = math.inf,
        elbow_prior: str = 'none',
        swivel_time_constant: float = 0.2,
        swivel_gravity_weight: float = 0.0,
        max_overreach_m: float = math.inf,
        move_hands_out_of_body: bool = True,
    ) -> None:
        if not float(max_overreach_m) >= 0.0:
            raise ValueError(f'max_overreach_m must be >= 0, got {max_overreach_m!r}')
        self._max_overreach = float(max_overreach_m)
        self._move_out_of_body = bool(move_hands_out_of_body)
        if elbow_prior not in ELBOW_PRIORS:
            raise ValueError(f'elbow_prior must be one of {ELBOW_PRIORS}, got {elbow_prior!r}')
        if not float(swivel_time_constant) >= 0.0 or math.isinf(swivel_time_constant):
            raise ValueError(
                f'swivel_time_constant must be finite and >= 0, got {swivel_time_constant!r}'
            )
        if not float(swivel_gravity_weight) >= 0.0 or math.isinf(swivel_gravity_weight):
            raise ValueError(
                f'swivel_gravity_weight must be finite and >= 0, got {swivel_gravity_weight!r}'
            )
        self._head_prior = elbow_prior == 'head'
        self._swivel_tau = float(swivel_time_constant)
        self._swivel_gravity = float(swivel_gravity_weight)
        swing = float(max_elbow_swing)
        if not swing > 0.0:  # also rejects NaN
            raise ValueError(f'max_elbow_swing must be positive, got {max_elbow_swing!r}')
        if not float(max_elbow_swing_rate) > 0.0:
            raise ValueError(
                f'max_elbow_swing_rate must be positive, got {max_elbow_swing_rate!r}'
            )
        if not float(reacquire_after_s) >= 0.0:
            raise ValueError(f'reacquire_after_s must be >= 0, got {reacquire_after_s!r}')
        self._max_swing = swing
        self._swing_rate = float(max_elbow_swing_rate)
        self._reacquire_after = float(reacquire_after_s)
        self._held_time: dict[Side, float] = dict.fromkeys(SIDES, math.inf)
        self._dt = 1.0 / 30.0
        self._swing_bound = swing
        self._model = model
        self._limits = model.limits
        self._prefer_lower = bool(prefer_lower_elbow)
        # Equation (1) is ordered by |angle|, so a swing bound keeps a prefix of it.
        self._alternatives = alternative_angles(alternatives)
        self._abs_alternatives = np.abs(self._alternatives)
        self._alternative_list: list[float] = self._alternatives.tolist()
        self._within_swing = self._count_within(swing)
        phis = np.concatenate(([0.0], self._alternatives))
        self._cos = np.cos(phis)
        self._sin = np.sin(phis)
        self._cos_list: list[float] = self._cos.tolist()
        self._sin_list: list[float] = self._sin.tolist()
        self._lower = tuple(float(v) for v in model.limits.lower)
        self._upper = tuple(float(v) for v in model.limits.upper)
        #: Evaluate the IK pose and its two nearest alternatives in plain floats (tests
        #: switch it off to check that the numpy batch decides identically).
        self._scalar_fast_path = True
        self._ratio = 1.0
        self._states: dict[Side, _ArmState] = {}
        self._fcl_dirty: dict[Side, bool] = {}
        self._set_dimensions(model.dimensions)
        self.reset()

    # -- configuration ---------------------------------------------------------------------

    @property
    def dimensions(self) -> BodyDimensions:
        """Current (scaled) dimensions."""
        return self._dimensions

    @property
    def checker(self) -> CollisionChecker:
        """The collision checker of the current scale."""
        return self._checker

    def set_scale(self, ratio: float) -> None:
        """Scale the model to ``ratio`` times its height; rebuilds meshes and FCL once.

        The arms keep their angles (uniform scaling keeps them valid; should rounding make a
        touching pose collide, both arms go back to the rest pose).

        Raises:
            ValueError: ``ratio`` is not a positive finite number.

        """
        ratio = float(ratio)
        if not math.isfinite(ratio) or ratio <= 0.0:
            raise ValueError(f'scale ratio must be a positive finite number, got {ratio!r}')
        if ratio == self._ratio:
            return
        self._ratio = ratio
        self._set_dimensions(self._model.scaled(ratio).dimensions)
        self._states = {
            side: self._state_from_angles(side, self._states[side].pose.angles) for side in SIDES
        }
        self._fcl_dirty = {side: True for side in SIDES}
        left, right = (self._states[side].pose.angles for side in SIDES)
        if self._checker.collides(left, right):  # only rounding at a touching pose could do it
            self.reset()

    def reset(self) -> None:
        """Put both arms back to :func:`body_model.rest_angles`."""
        rest = rest_angles()
        self._states = {side: self._state_from_angles(side, rest) for side in SIDES}
        self._fcl_dirty = {side: True for side in SIDES}
        # Held "for ever": the rest pose is no observation, so the first search is the whole
        # circle (reacquire_after_s, even when inf).
        self._held_time = dict.fromkeys(SIDES, math.inf)

    def _set_dimensions(self, dimensions: BodyDimensions) -> None:
        checker = CollisionChecker(dimensions)
        rest = rest_angles()
        if not self._limits.contains(rest) or checker.collides(rest, rest):
            raise ValueError('the rest pose is outside the joint limits or collides')
        self._dimensions = dimensions
        self._checker = checker
        self._l1 = dimensions.upper_arm_length
        self._l2 = dimensions.forearm_length
        lower, upper = self._limits.lower, self._limits.upper
        self._reach = reach_limits(self._l1, self._l2, float(lower[3]), float(upper[3]))
        self._shoulder = dimensions.shoulder.astype(np.float64)
        self._shoulder_side = {
            'left': self._shoulder.copy(),
            'right': self._shoulder * np.array([1.0, -1.0, 1.0]),
        }
        self._box_bounds = [
            tuple(getattr(dimensions, f'{name}_box').bounds.tolist()) for name in BOX_LINKS
        ]
        forearm = float(checker.link_radii[1])
        self._body_clearances = [factor * forearm for factor in BODY_CLEARANCE_FACTORS]
        self._on_body_distance = ON_BODY_FACTOR * forearm
        # The head centre in w (on the midline, so the same for both arms' canonical frames).
        head, shoulder = dimensions.head_center, dimensions.shoulder
        self._head_w = np.array(
            [head[1] - shoulder[1], head[0] - shoulder[0], shoulder[2] - head[2]],
            dtype=np.float64,
        )

    @classmethod
    def from_params(cls, model: BodyModel, params: Mapping[str, Any]) -> UpperBodySolver:
        """Build the solver from pose_generator parameters (``config/pose_generator.yaml``).

        Raises:
            KeyError: a parameter is missing.
            ValueError: a value is out of range.

        """
        return cls(
            model,
            alternatives=int(params['alternatives']),
            prefer_lower_elbow=bool(params['prefer_lower_elbow']),
            max_elbow_swing_rate=float(params['max_elbow_swing_rate_rad_s']),
            reacquire_after_s=float(params['reacquire_after_s']),
            elbow_prior=str(params['elbow_prior']),
            swivel_time_constant=float(params['swivel_time_constant_s']),
            swivel_gravity_weight=float(params['swivel_gravity_weight']),
            max_overreach_m=float(params['max_hand_overreach_m']),
            move_hands_out_of_body=bool(params['move_hands_out_of_body']),
        )

    def _state_from_angles(self, side: Side, angles: FloatArray) -> _ArmState:
        pose = _frozen_pose(arm_forward_kinematics(self._dimensions, side, angles))
        rotation = shoulder_rotation(*(float(a) for a in angles[:3]))
        sign = np.array([1.0, 1.0 if side == 'left' else -1.0, 1.0])
        relative = (pose.hand - pose.shoulder) * sign
        starts, directions = self._checker.arm_segments(
            pose.shoulder, pose.elbow.reshape(3, 1), pose.hand
        )
        return _ArmState(
            pose=pose,
            elbow_axis=rotation[:, 0].copy(),
            upper_arm=rotation[:, 2].copy(),
            hand_w=np.array([relative[1], relative[0], -relative[2]]),
            starts=starts[:, :, 0].copy(),
            directions=directions[:, :, 0].copy(),
        )

    # -- solving ---------------------------------------------------------------------------

    def solve(
        self,
        left_hand: FloatArray | None,
        right_hand: FloatArray | None,
        dt: float = 1.0 / 30.0,
    ) -> UpperBodyResult:
        """Solve both arms for hand-centre targets in ``body``.

        Args:
            left_hand: ``(3,)`` left hand target, or ``None`` (the arm holds its pose).
            right_hand: ``(3,)`` right hand target, or ``None``.
            dt: seconds since the previous frame (bounds the elbow swing per frame with
                ``max_elbow_swing_rate``; a non-finite or negative value counts as 0).

        Returns:
            Both arms' results; never raises for bad targets, never returns an invalid pose.

        """
        dt = float(dt) if math.isfinite(dt) and dt > 0.0 else 0.0
        self._dt = dt
        self._swing_bound = min(self._max_swing, self._swing_rate * dt)
        self._within_swing = self._count_within(self._swing_bound)
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            left = self._solve_arm('left', left_hand)
            right = self._solve_arm('right', right_hand)
        return UpperBodyResult(left=left, right=right)

    def tracking(self, side: Side) -> bool:
        """Whether the next pose of ``side`` must be continuous with its last one.

        True unless the arm has been held for ``reacquire_after_s`` or
        :data:`CONTINUITY_HOLD_S`, or has no pose seen yet (after :meth:`reset`): such an arm
        may take any representation of its angles within the limits.
        """
        return self._held_time[side] < min(self._reacquire_after, CONTINUITY_HOLD_S)

    def _count_within(self, swing: float) -> int:
        """How many alternatives of equation (1) swing the elbow by at most ``swing``."""
        return int(np.count_nonzero(self._abs_alternatives <= swing + 1e-12))

    def _hold(self, side: Side, status: str, clamped: bool) -> ArmResult:
        return ArmResult(
            pose=self._states[side].pose,
            status=status,
            alternative_index=None,
            target_clamped=clamped,
        )

    def _target_in_w(self, side: Side, target: FloatArray | None) -> FloatArray | None:
        if target is None:
            return None
        try:
            values = np.asarray(target, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            return None
        if values.shape != (3,):
            return None
        x, y, z = values.tolist()
        if side == 'right':
            y = -y
        sx, sy, sz = self._shoulder.tolist()
        return np.array([y - sy, x - sx, sz - z])

    def _solve_arm(self, side: Side, target: FloatArray | None) -> ArmResult:
        state = self._states[side]
        target_w = self._target_in_w(side, target)
        if target_w is None:
            return self._hold(side, 'no_target', False)
        overreach = self._max_overreach * self._ratio
        if float(np.linalg.norm(target_w)) > self._reach.d_max + overreach:
            return self._hold(side, 'unreachable', False)
        reached = bring_within_reach(target_w, self._reach, state.hand_w)
        if reached is None:
            return self._hold(side, 'no_target', False)
        p, clamped = reached
        # A tracking arm takes only angles continuous with its last ones; one held for a while
        # (re-acquiring, or with no pose seen yet) any representation of its pose.
        reacquire = self._held_time[side] >= self._reacquire_after
        chosen, status, search = self._search(side, p, reacquire)
        on_body = False
        if chosen is None and self._move_out_of_body:
            for outside in self._out_of_body(side, p):
                chosen, status, search = self._search(side, outside, reacquire)
                if chosen is not None:
                    p, on_body = outside, True
                    break
        if chosen is None:
            self._held_time[side] += self._dt
            return self._hold(side, 'held', clamped)
        self._held_time[side] = 0.0
        pose = _frozen_pose(
            ArmPose(
                angles=chosen.angles,
                shoulder=self._shoulder_side[side].copy(),
                elbow=chosen.elbow,
                hand=search.hand_array,
            )
        )
        self._states[side] = _ArmState(
            pose=pose,
            elbow_axis=chosen.elbow_axis,
            upper_arm=chosen.upper_arm,
            hand_w=p,
            starts=chosen.starts,
            directions=chosen.directions,
        )
        self._fcl_dirty[side] = True
        return ArmResult(
            pose=pose,
            status=status,
            alternative_index=None if chosen.index == 0 else chosen.index - 1,
            target_clamped=clamped,
            hand_on_body=on_body,
        )

    def _search(
        self, side: Side, p: FloatArray, reacquire: bool
    ) -> tuple[_Candidate | None, str, _CandidateSearch]:
        """Steps 1-4 for a target ``p`` within reach: the pose taken (None: none valid)."""
        state = self._states[side]
        circle = elbow_circle(p, self._l1, self._l2)
        axis = choose_elbow_axis(circle.axis, state.elbow_axis, state.upper_arm)
        turned = 0.0
        if self._head_prior:
            axis, turned = self._toward_natural_swivel(p, circle, axis)
        search = _CandidateSearch(self, side, p, circle, axis, continuous=self.tracking(side))
        first = search.candidate(0)
        if first.valid:
            if self._prefer_lower and not self._head_prior:
                for k in search.lower_nearest():
                    candidate = search.candidate(k)
                    if candidate.valid:
                        return candidate, 'lowered', search
            return first, 'direct', search
        for k in self._alternatives_to_search(reacquire, turned):
            candidate = search.candidate(k)
            if candidate.valid:
                return candidate, 'alternative', search
        return None, 'held', search

    def _out_of_body(self, side: Side, p: FloatArray) -> Iterator[FloatArray]:
        """The target ``p`` (in ``w``) moved out of the body's boxes, in reach, clearest last.

        Yields one target per clearance of ``BODY_CLEARANCE_FACTORS``, each computed only when
        asked for; the on-body test runs once. Yields nothing when the target is not on the body
        (``ON_BODY_FACTOR`` forearm radii or more from every box: the pose failed for other
        reasons), and stops when a target is already that clear of the boxes or cannot be
        moved so.
        """
        sx, sy, sz = self._shoulder_side[side].tolist()
        sign_y = 1.0 if side == 'left' else -1.0
        px, py, pz = p.tolist()
        hand = (sx + py, sy + sign_y * px, sz - pz)
        if min(box_distance(hand, box) for box in self._box_bounds) >= self._on_body_distance:
            return
        for clearance in self._body_clearances:
            moved = push_out_of_boxes(hand, self._box_bounds, clearance)
            if moved is None or moved == hand:
                return
            hx, hy, hz = moved
            reached = bring_within_reach(
                np.array([sign_y * (hy - sy), hx - sx, sz - hz]), self._reach, p
            )
            if reached is None:
                return
            yield reached[0]

    def _toward_natural_swivel(
        self, target_w: FloatArray, circle: ElbowCircle, axis: FloatArray
    ) -> tuple[FloatArray, float]:
        """Turn the elbow axis ``axis`` towards the prior's swivel; return it and the turn."""
        prior = natural_elbow_direction(
            target_w,
            self._head_w,
            _UP_W,
            circle.center_offset,
            circle.radius,
            self._swivel_gravity,
        )
        if prior.confidence <= 0.0:
            return axis, 0.0
        # Plain floats: numpy's per-call overhead would dominate for 3-vectors.
        xx, xy, xz = axis.tolist()
        ux, uy, uz = circle.axis.tolist()
        e0 = (xy * uz - xz * uy, xz * ux - xx * uz, xx * uy - xy * ux)  # x0 x u, circle_frames
        offset = swivel_offset(prior.direction, e0, (xx, xy, xz))
        turn = swivel_step(offset, prior.confidence, self._dt, self._swivel_tau,
                           self._swing_bound)
        if turn == 0.0:
            return axis, 0.0
        c, s = math.cos(turn), math.sin(turn)
        tx, ty, tz = c * xx - s * e0[0], c * xy - s * e0[1], c * xz - s * e0[2]
        norm = math.sqrt(tx * tx + ty * ty + tz * tz)
        return np.array([tx / norm, ty / norm, tz / norm]), turn

    def _alternatives_to_search(self, reacquire: bool, turned: float) -> list[int]:
        """Candidate indices of equation (1) to try, nearest first.

        All of them to re-acquire; else those whose elbow, counting the prior's ``turned``
        already taken this frame, stays within the swing bound of the previous elbow.
        """
        count = len(self._alternatives)
        if reacquire:
            return list(range(1, count + 1))
        if turned == 0.0:
            return list(range(1, self._within_swing + 1))
        bound = self._swing_bound + 1e-12
        return [k for k in range(1, count + 1)
                if abs(turned + self._alternative_list[k - 1]) <= bound]

    def _sync_fcl(self, side: Side) -> None:
        """Move the FCL objects of ``side`` to its current (accepted) pose."""
        if not self._fcl_dirty[side]:
            return
        prefix = _PREFIX[side]
        transforms = arm_link_transforms(self._dimensions, side, self._states[side].pose.angles)
        for link in _LINKS:
            self._checker.set_link_transform(f'{prefix}_{link}', *transforms[link])
        self._fcl_dirty[side] = False


@dataclass(frozen=True)
class _Candidate:
    """One elbow position on the circle, evaluated. Index 0 = IK, k = alternative k - 1."""

    index: int
    valid: bool
    angles: FloatArray
    elbow: FloatArray  # body frame, side-correct
    elbow_axis: FloatArray  # x2 in w
    upper_arm: FloatArray  # z1 in w
    starts: FloatArray  # (3, 2)
    directions: FloatArray  # (3, 2)


_INVALID = np.zeros(0)


class _CandidateSearch:
    """Candidates on one arm's elbow circle, evaluated on demand.

    The IK pose and, in a valid pose, the two nearest alternatives are evaluated one at a
    time in plain floats (the common case: numpy's per-call overhead would dominate); when the
    IK pose is invalid, all alternatives are placed, converted and pre-tested in one numpy
    batch. FCL runs only for the candidates actually asked for, and only for the pairs the
    pre-test left open.
    """

    def __init__(
        self,
        solver: UpperBodySolver,
        side: Side,
        target_w: FloatArray,
        circle: ElbowCircle,
        elbow_axis: FloatArray,
        continuous: bool,
    ) -> None:
        self._solver = solver
        #: Only angles continuous with the previous frame's count (shoulder_angles).
        self.continuous = continuous
        self._side = side
        self._circle = circle
        self._other = solver._states[_OTHER[side]]
        self._previous = solver._states[side].pose.angles
        self._previous_tuple = tuple(self._previous.tolist())
        self._sign_y = 1.0 if side == 'left' else -1.0
        self._shoulder = solver._shoulder_side[side].tolist()
        sx, sy, sz = self._shoulder
        px, py, pz = target_w.tolist()
        self._hand = (sx + py, sy + self._sign_y * px, sz - pz)
        self.hand_array = np.array(self._hand)
        self._u = circle.axis.tolist()
        self._x0 = elbow_axis.tolist()
        ux, uy, uz = self._u
        xx, xy, xz = self._x0
        self._e0 = (xy * uz - xz * uy, xz * ux - xx * uz, xx * uy - xy * ux)  # x0 x u
        self._elbow_axis = elbow_axis
        self._forearm_local: FloatArray | None = None
        # Every candidate lies in the ball about the circle's centre through the shoulder, the
        # hand and the circle: far enough from the other arm, no pair needs a closer look.
        b, r = circle.center_offset, circle.radius
        center = (sx + b * uy, sy + self._sign_y * b * ux, sz - b * uz)
        ball = max(abs(b), abs(circle.distance - b), r)
        self._arms_apart = solver._checker.arms_apart(center, ball, self._other.segments)
        self._batch: _Batch | None = None
        self._scalar_done = False
        self._cache: dict[int, _Candidate] = {}

    def lower_nearest(self) -> list[int]:
        """Return the nearest alternatives (indices 1, 2) that lower the elbow, lowest first."""
        solver = self._solver
        b, r = self._circle.center_offset, self._circle.radius
        e0z, x0z = self._e0[2], self._x0[2]
        # body z = shoulder z - (elbow in w).z: lower elbow <=> larger w z.
        base = b * self._u[2] + r * e0z
        gains = []
        for k in range(1, min(2, solver._within_swing) + 1):
            c, s = solver._cos_list[k], solver._sin_list[k]
            gain = b * self._u[2] + r * (c * e0z + s * x0z) - base
            if gain > 1e-12:
                gains.append((gain, k))
        return [k for _, k in sorted(gains, reverse=True)]

    def candidate(self, k: int) -> _Candidate:
        """Evaluate candidate ``k`` (0 = the IK pose, ``k`` = alternative ``k - 1``)."""
        found = self._cache.get(k)
        if found is None:
            use_scalar = self._solver._scalar_fast_path and self._batch is None and k <= 2
            found = self._scalar(k) if use_scalar else self._from_batch(k)
            self._cache[k] = found
        return found

    # -- one candidate in plain floats ------------------------------------------------------

    def _scalar(self, k: int) -> _Candidate:
        solver = self._solver
        c, s = solver._cos_list[k], solver._sin_list[k]
        ux, uy, uz = self._u
        x0x, x0y, x0z = self._x0
        e0x, e0y, e0z = self._e0
        ex, ey, ez = c * e0x + s * x0x, c * e0y + s * x0y, c * e0z + s * x0z
        x2 = (c * x0x - s * e0x, c * x0y - s * e0y, c * x0z - s * e0z)
        circle = self._circle
        b, r, l1 = circle.center_offset, circle.radius, solver._l1
        ew = (b * ux + r * ex, b * uy + r * ey, b * uz + r * ez)
        z1 = (ew[0] / l1, ew[1] / l1, ew[2] / l1)
        ry, by = r / l1, b / l1
        y1 = (ry * ux - by * ex, ry * uy - by * ey, ry * uz - by * ez)
        lower, upper = solver._lower, solver._upper
        theta4 = circle.theta4
        if not lower[3] - LIMIT_TOLERANCE <= theta4 <= upper[3] + LIMIT_TOLERANCE:
            return self._invalid(k)
        shoulder_angles = shoulder_angles_from_columns(
            x2, y1, z1, lower, upper, self._previous_tuple, self.continuous
        )
        if shoulder_angles is None:
            return self._invalid(k)
        sx, sy, sz = self._shoulder
        sign_y = self._sign_y
        elbow = (sx + ew[1], sy + sign_y * ew[0], sz - ew[2])
        f = solver._checker.upper_arm_start_fraction
        ax, ay, az = elbow[0] - sx, elbow[1] - sy, elbow[2] - sz
        g = 1.0 - f
        hx, hy, hz = self._hand
        e = solver._checker.forearm_end_fraction
        segments = (
            ((sx + f * ax, sy + f * ay, sz + f * az), (g * ax, g * ay, g * az)),
            (elbow, (e * (hx - elbow[0]), e * (hy - elbow[1]), e * (hz - elbow[2]))),
        )
        checker = solver._checker
        unknown_body: list[tuple[int, int]] = []
        for link, (start, direction) in enumerate(segments):
            codes = checker.screen_link_scalar(link, start, direction)
            if HIT in codes:
                return self._invalid(k)
            if UNKNOWN in codes:
                unknown_body += [(link, box) for box, code in enumerate(codes) if code == UNKNOWN]
        unknown_arm: list[tuple[int, int]] = []
        if not self._arms_apart:
            radii = checker.pair_radius_scalar
            for link, (start, direction) in enumerate(segments):
                for other, (other_start, other_direction) in enumerate(self._other.segments):
                    gap = segment_distance(start, direction, other_start, other_direction)
                    if gap <= radii[link][other]:
                        unknown_arm.append((link, other))
        if (unknown_body or unknown_arm) and self._fcl_collides(
            np.array([x2, y1, z1]).T, theta4, elbow, unknown_body, unknown_arm
        ):
            return self._invalid(k)
        return _Candidate(
            index=k,
            valid=True,
            angles=np.array([*shoulder_angles, min(max(theta4, lower[3]), upper[3])]),
            elbow=np.array(elbow),
            elbow_axis=np.array(x2),
            upper_arm=np.array(z1),
            starts=np.array([segments[0][0], segments[1][0]]).T,
            directions=np.array([segments[0][1], segments[1][1]]).T,
        )

    @staticmethod
    def _invalid(k: int) -> _Candidate:
        return _Candidate(k, False, _INVALID, _INVALID, _INVALID, _INVALID, _INVALID, _INVALID)

    # -- all alternatives in one numpy batch -------------------------------------------------

    def _from_batch(self, k: int) -> _Candidate:
        if self._batch is None:
            self._batch = _Batch(self)
        batch = self._batch
        if not batch.passes[k]:
            return self._invalid(k)
        if batch.needs_fcl[k]:
            unknown_body = [
                (link, box)
                for link in range(2)
                for box in range(len(BOX_LINKS))
                if batch.unknown_body[link, k, box]
            ]
            unknown_arm = []
            if batch.unknown_arm is not None:
                unknown_arm = [
                    (a, b) for a in range(2) for b in range(2) if batch.unknown_arm[a, b, k]
                ]
            frames = batch.frames
            rotation = frames.rotation(k)
            elbow = tuple(batch.elbows[:, k].tolist())
            if self._fcl_collides(rotation, frames.theta4, elbow, unknown_body, unknown_arm):
                return self._invalid(k)
        return _Candidate(
            index=k,
            valid=True,
            angles=batch.angles[k].copy(),
            elbow=batch.elbows[:, k].copy(),
            elbow_axis=batch.frames.x1[:, k].copy(),
            upper_arm=batch.frames.z1[:, k].copy(),
            starts=batch.starts[:, :, k].copy(),
            directions=batch.directions[:, :, k].copy(),
        )

    # -- FCL ----------------------------------------------------------------------------------

    def _fcl_collides(
        self,
        rotation_w: FloatArray,
        theta4: float,
        elbow: tuple[float, ...],
        unknown_body: list[tuple[int, int]],
        unknown_arm: list[tuple[int, int]],
    ) -> bool:
        solver, side = self._solver, self._side
        checker = solver._checker
        prefix = _PREFIX[side]
        upper = rotation_w[[1, 0, 2]]  # R_BS @ wR1: swap rows x, y and negate z
        upper[2] *= -1.0
        if self._forearm_local is None:
            c, s = math.cos(theta4), math.sin(theta4)
            self._forearm_local = np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])
        forearm = upper @ self._forearm_local  # flexion about -x1
        solver._fcl_dirty[side] = True  # own objects will hold a candidate, not the state
        checker.set_link_transform(
            f'{prefix}_upper_arm', side_rotation(side, upper), solver._shoulder_side[side]
        )
        checker.set_link_transform(
            f'{prefix}_forearm', side_rotation(side, forearm), np.array(elbow)
        )
        for link, box in unknown_body:
            if checker.fcl_collide(f'{prefix}_{_LINKS[link]}', BOX_LINKS[box]):
                return True
        if unknown_arm:
            other = _OTHER[side]
            solver._sync_fcl(other)
            for link, other_link in unknown_arm:
                own = f'{prefix}_{_LINKS[link]}'
                if checker.fcl_collide(own, f'{_PREFIX[other]}_{_LINKS[other_link]}'):
                    return True
        return False


class _Batch:
    """Every candidate of a search placed, converted to angles and pre-tested at once."""

    def __init__(self, search: _CandidateSearch) -> None:
        solver = search._solver
        circle = search._circle
        frames = circle_frames(circle, search._elbow_axis, solver._l1, solver._cos, solver._sin)
        self.frames = frames
        self.angles, within = batch_angles_within_limits(
            frames.x1, frames.y1, frames.z1, frames.theta4, solver._limits, search._previous,
            search.continuous,
        )
        # Body frame (side-correct): body = shoulder + R_BS @ w, R_BS swaps x, y and negates z.
        sx, sy, sz = search._shoulder
        sign_y = search._sign_y
        elbow_w = frames.elbow
        elbows = np.empty_like(elbow_w)
        elbows[0] = elbow_w[1] + sx
        np.multiply(elbow_w[0], sign_y, out=elbows[1])
        elbows[1] += sy
        np.subtract(sz, elbow_w[2], out=elbows[2])
        self.elbows = elbows
        checker = solver._checker
        shoulder = solver._shoulder_side[search._side]
        self.starts, self.directions = checker.arm_segments(shoulder, elbows, search.hand_array)
        hit, self.unknown_body = checker.screen_body(self.starts, self.directions)
        needs_fcl = self.unknown_body[0].any(axis=1) | self.unknown_body[1].any(axis=1)
        self.unknown_arm: npt.NDArray[np.bool_] | None = None
        if not search._arms_apart:
            other = search._other
            unknown_arm = checker.screen_arms(
                self.starts, self.directions, other.starts, other.directions
            )
            needs_fcl |= unknown_arm[0, 0] | unknown_arm[0, 1] | unknown_arm[1, 0]
            needs_fcl |= unknown_arm[1, 1]
            self.unknown_arm = unknown_arm
        self.passes: list[bool] = (within & ~hit).tolist()
        self.needs_fcl: list[bool] = needs_fcl.tolist()
