"""Upper-body pose solver (paper sections 3.2-3.3): hand targets to valid arm poses.

Per arm, in the left arm's canonical space and its shoulder frame ``w``:

1. analytic IK (:mod:`arm_ik`) with the elbow axis closest to the previous frame's;
2. the pose is valid when its angles lie within the joint limits (:mod:`shoulder_angles`) and
   no link collides (:mod:`collision`) with the body or the other arm;
3. a valid pose is replaced by one of its two nearest alternatives (``+-pi/100`` about the
   shoulder-hand axis) when that one is valid and puts the elbow lower (``'lowered'``);
4. an invalid pose is replaced by the nearest valid alternative of equation (1)
   (``'alternative'``), or else the arm keeps its last valid pose (``'held'``).

All ``N + 1`` elbow positions (the IK one and the alternatives) are placed, converted to
angles and pre-tested against the boxes and the other arm in one vectorised batch; FCL only
runs for candidates the pre-test cannot decide, and only as far down the list as needed.

Arm against arm: the left arm is solved against the body and the right arm's previous pose,
then the right arm against the body and the new left pose. If the right arm finds nothing
valid it keeps its previous pose, which the left arm was checked against, so every returned
pair of poses is within limits and collision-free (the invariant; it also holds initially:
the rest pose is verified, and after a scale change: collisions are invariant to uniform
scaling and the angles are kept).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mocap_ros.core.alternatives import DEFAULT_ALTERNATIVES, alternative_angles
from mocap_ros.core.arm_ik import (
    CircleFrames,
    bring_within_reach,
    choose_elbow_axis,
    circle_frames,
    elbow_circle,
    reach_limits,
)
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
from mocap_ros.core.collision import CollisionChecker
from mocap_ros.core.meshes import BOX_LINKS, arm_link_transforms, side_rotation
from mocap_ros.core.shoulder_angles import batch_angles_within_limits

STATUSES = ('direct', 'lowered', 'alternative', 'held', 'no_target')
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
            last valid pose) or ``'no_target'`` (no usable target: the last valid pose).
        alternative_index: index into equation (1)'s alternatives for ``'lowered'`` and
            ``'alternative'``, else ``None``.
        target_clamped: the target was moved radially to within the arm's reach.

    """

    pose: ArmPose
    status: str
    alternative_index: int | None
    target_clamped: bool


@dataclass(frozen=True)
class UpperBodyResult:
    """Outcome for both arms."""

    left: ArmResult
    right: ArmResult

    def joint_positions(self) -> list[float]:
        """Joint positions ordered as :data:`body_model.JOINT_NAMES`."""
        return angles_to_joint_positions(self.left.pose.angles, self.right.pose.angles)


@dataclass(frozen=True)
class _ArmState:
    """Last valid pose of one arm plus what the next solve needs from it."""

    pose: ArmPose
    elbow_axis: FloatArray  # x2 in w
    upper_arm: FloatArray  # z1 in w
    hand_w: FloatArray  # hand relative to the shoulder, in w
    starts: FloatArray  # (3, 2) mesh axis segments (xyz, link), body frame
    directions: FloatArray  # (3, 2)


class UpperBodySolver:
    """Solve both arms frame after frame, keeping every returned pose valid.

    Args:
        model: the body model (unscaled; see :meth:`set_scale`).
        alternatives: ``N`` of equation (1), positive and even.
        prefer_lower_elbow: apply the paper's lower-elbow preference in valid poses.

    Raises:
        ValueError: bad ``alternatives``, or the rest pose is not valid for ``model``.

    """

    def __init__(
        self,
        model: BodyModel,
        alternatives: int = DEFAULT_ALTERNATIVES,
        prefer_lower_elbow: bool = True,
    ) -> None:
        self._model = model
        self._limits = model.limits
        self._prefer_lower = bool(prefer_lower_elbow)
        self._alternatives = alternative_angles(alternatives)
        phis = np.concatenate(([0.0], self._alternatives))
        self._cos = np.cos(phis)
        self._sin = np.sin(phis)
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

        The arms keep their angles (uniform scaling keeps them valid).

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

    def reset(self) -> None:
        """Put both arms back to :func:`body_model.rest_angles`."""
        rest = rest_angles()
        self._states = {side: self._state_from_angles(side, rest) for side in SIDES}
        self._fcl_dirty = {side: True for side in SIDES}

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

    def _state_from_angles(self, side: Side, angles: FloatArray) -> _ArmState:
        pose = arm_forward_kinematics(self._dimensions, side, angles)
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
        self, left_hand: FloatArray | None, right_hand: FloatArray | None
    ) -> UpperBodyResult:
        """Solve both arms for hand-centre targets in ``body``.

        Args:
            left_hand: ``(3,)`` left hand target, or ``None`` (the arm holds its pose).
            right_hand: ``(3,)`` right hand target, or ``None``.

        Returns:
            Both arms' results; never raises for bad targets, never returns an invalid pose.

        """
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            left = self._solve_arm('left', left_hand)
            right = self._solve_arm('right', right_hand)
        return UpperBodyResult(left=left, right=right)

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
        reached = bring_within_reach(target_w, self._reach, state.hand_w)
        if reached is None:
            return self._hold(side, 'no_target', False)
        p, clamped = reached
        circle = elbow_circle(p, self._l1, self._l2)
        axis = choose_elbow_axis(circle.axis, state.elbow_axis, state.upper_arm)
        frames = circle_frames(circle, axis, self._l1, self._cos, self._sin)
        angles, within = batch_angles_within_limits(
            frames.x1, frames.y1, frames.z1, frames.theta4, self._limits, state.pose.angles
        )
        # Body frame (side-correct): body = shoulder + R_BS @ w, R_BS swaps x, y and negates z.
        sign_y = 1.0 if side == 'left' else -1.0
        shoulder = self._shoulder_side[side]
        sx, sy, sz = shoulder.tolist()
        elbow_w = frames.elbow
        elbows = np.empty_like(elbow_w)
        elbows[0] = elbow_w[1] + sx
        np.multiply(elbow_w[0], sign_y, out=elbows[1])
        elbows[1] += sy
        np.subtract(sz, elbow_w[2], out=elbows[2])
        px, py, pz = p.tolist()
        hand = np.array([sx + py, sy + sign_y * px, sz - pz])
        other = self._states[_OTHER[side]]
        checker = self._checker
        starts, directions = checker.arm_segments(shoulder, elbows, hand)
        hit, unknown_body = checker.screen_body(starts, directions)  # (K,), (link, K, box)
        needs_fcl = unknown_body[0].any(axis=1) | unknown_body[1].any(axis=1)
        # Every candidate lies in the ball around the circle's centre through the shoulder,
        # the hand and the circle: far from the other arm, no per-candidate test is needed.
        b, r = circle.center_offset, circle.radius
        ux, uy, uz = circle.axis.tolist()
        center = (sx + b * uy, sy + sign_y * b * ux, sz - b * uz)
        ball = max(abs(b), abs(circle.distance - b), r)
        if checker.arms_apart(center, ball, other.starts, other.directions):
            unknown_arm = None
        else:
            unknown_arm = checker.screen_arms(starts, directions, other.starts, other.directions)
            needs_fcl |= unknown_arm[0, 0] | unknown_arm[0, 1] | unknown_arm[1, 0]
            needs_fcl |= unknown_arm[1, 1]
        passes = (within & ~hit).tolist()
        search = _CandidateSearch(
            self, side, frames, elbows, passes, needs_fcl.tolist(), unknown_body, unknown_arm
        )

        chosen: int | None = None
        status = 'held'
        if search.valid(0):
            chosen, status = 0, 'direct'
            if self._prefer_lower:
                z0, z1, z2 = elbows[2, :3].tolist()
                for k, z in sorted(((1, z1), (2, z2)), key=lambda item: item[1]):
                    if z < z0 - 1e-12 and search.valid(k):
                        chosen, status = k, 'lowered'
                        break
        else:
            for k in range(1, len(passes)):
                if search.valid(k):
                    chosen, status = k, 'alternative'
                    break
        if chosen is None:
            return self._hold(side, 'held', clamped)
        pose = ArmPose(
            angles=angles[chosen].copy(),
            shoulder=shoulder,
            elbow=elbows[:, chosen].copy(),
            hand=hand,
        )
        self._states[side] = _ArmState(
            pose=pose,
            elbow_axis=frames.x1[:, chosen].copy(),
            upper_arm=frames.z1[:, chosen].copy(),
            hand_w=p,
            starts=starts[:, :, chosen].copy(),
            directions=directions[:, :, chosen].copy(),
        )
        self._fcl_dirty[side] = True
        return ArmResult(
            pose=pose,
            status=status,
            alternative_index=None if chosen == 0 else chosen - 1,
            target_clamped=clamped,
        )

    def _sync_fcl(self, side: Side) -> None:
        """Move the FCL objects of ``side`` to its current (accepted) pose."""
        if not self._fcl_dirty[side]:
            return
        prefix = _PREFIX[side]
        transforms = arm_link_transforms(self._dimensions, side, self._states[side].pose.angles)
        for link in _LINKS:
            self._checker.set_link_transform(f'{prefix}_{link}', *transforms[link])
        self._fcl_dirty[side] = False


class _CandidateSearch:
    """Lazy validity of the candidates of one arm solve (FCL only when asked)."""

    def __init__(
        self,
        solver: UpperBodySolver,
        side: Side,
        frames: CircleFrames,
        elbows: FloatArray,
        passes: list[bool],
        needs_fcl: list[bool],
        unknown_body: npt.NDArray[np.bool_],
        unknown_arm: npt.NDArray[np.bool_] | None,
    ) -> None:
        self._solver = solver
        self._side = side
        self._frames = frames
        self._elbows = elbows
        self._passes = passes
        self._needs_fcl = needs_fcl
        self._unknown_body = unknown_body
        self._unknown_arm = unknown_arm
        self._forearm_local: FloatArray | None = None

    def valid(self, k: int) -> bool:
        """Whether candidate ``k`` is within limits and collision-free."""
        if not self._passes[k]:
            return False
        if not self._needs_fcl[k]:
            return True
        return not self._fcl_collides(k)

    def _fcl_collides(self, k: int) -> bool:
        solver, side = self._solver, self._side
        checker = solver._checker
        prefix = _PREFIX[side]
        frames = self._frames
        rotation = frames.rotation(k)
        upper = np.array([rotation[1], rotation[0], -rotation[2]])  # R_BS @ wR1
        if self._forearm_local is None:
            c, s = math.cos(frames.theta4), math.sin(frames.theta4)
            self._forearm_local = np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])
        forearm = upper @ self._forearm_local  # flexion about -x1
        solver._fcl_dirty[side] = True  # own objects will hold a candidate, not the state
        checker.set_link_transform(
            f'{prefix}_upper_arm', side_rotation(side, upper), solver._shoulder_side[side]
        )
        checker.set_link_transform(
            f'{prefix}_forearm', side_rotation(side, forearm), self._elbows[:, k].copy()
        )
        other = _OTHER[side]
        other_prefix = _PREFIX[other]
        synced = False
        for link_index, link in enumerate(_LINKS):
            own = f'{prefix}_{link}'
            for box_index, box in enumerate(BOX_LINKS):
                if self._unknown_body[link_index, k, box_index] and checker.fcl_collide(own, box):
                    return True
            if self._unknown_arm is None:
                continue
            for other_index, other_link in enumerate(_LINKS):
                if not self._unknown_arm[link_index, other_index, k]:
                    continue
                if not synced:
                    solver._sync_fcl(other)
                    synced = True
                if checker.fcl_collide(own, f'{other_prefix}_{other_link}'):
                    return True
        return False
