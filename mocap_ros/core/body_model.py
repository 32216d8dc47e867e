"""Upper-body kinematic model (paper section 3.1): dimensions, frames, joint conventions, FK.

Frames (REP 103):
    ``body``: root at the hips, x forward, y left, z up.
    Shoulder frame ``w`` of each arm, fixed to the torso at the shoulder joint, with axes
    ``x_w = y_body`` (lateral), ``y_w = x_body`` (forward), ``z_w = -z_body`` (down); with all
    angles zero the arm hangs straight down, the elbow axis is lateral and the elbow flexes the
    forearm forward.

Arm joints (paper section 3.2/3.3):
    The shoulder rotation is ``R_w1 = Rx(theta1) @ Ry(theta2) @ Rz(theta3)`` (the paper's
    parameterisation of ``wR``); the upper arm runs along ``z_1`` for ``l1``; the elbow rotates
    the forearm about ``-x_1`` by ``theta4`` (0 = straight, positive = flexion), and the forearm
    runs along its ``z_2`` for ``l2`` to the hand centre, the point the tracker measures.

Left and right:
    Everything is solved for the left arm. The right arm is the mirror image through the
    sagittal plane (``y_body -> -y_body``); a mirrored pose has the same four canonical angles,
    so both arms share one set of joint limits. In the URDF the right arm's roll and yaw axes
    are negated, which is the same statement in joint-axis form.

Published joints (REP 155): ``<s>_y_shoulder = theta3``, ``<s>_p_shoulder = theta1``,
``<s>_r_shoulder = theta2``, ``<s>_elbow = theta4`` for ``s`` in ``l``, ``r``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np
import numpy.typing as npt
import yaml

FloatArray = npt.NDArray[np.float64]
Side = Literal['left', 'right']
SIDES: tuple[Side, Side] = ('left', 'right')

MODEL_HEIGHT_M = 1.70

JOINT_NAMES: tuple[str, ...] = (
    'l_y_shoulder',
    'l_p_shoulder',
    'l_r_shoulder',
    'l_elbow',
    'r_y_shoulder',
    'r_p_shoulder',
    'r_r_shoulder',
    'r_elbow',
)

#: Rotation from the shoulder frame ``w`` to ``body`` (columns: w axes in body coordinates).
R_BODY_SHOULDER: FloatArray = np.array(
    [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]], dtype=np.float64
)

#: Mirror through the sagittal plane, in body coordinates.
MIRROR_BODY: FloatArray = np.diag([1.0, -1.0, 1.0])

#: Rotation from ``body`` to a camera optical frame (x right, y down, z forward) for a person
#: standing upright facing a level camera: body x = -camera z, body y = camera x,
#: body z = -camera y. Columns are the body axes in camera coordinates.
R_CAMERA_BODY_FACING: FloatArray = np.array(
    [[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]], dtype=np.float64
)


def side_sign(side: Side) -> float:
    """Return +1 for the left side and -1 for the right (the sign of y in ``body``)."""
    return 1.0 if side == 'left' else -1.0


def to_canonical(side: Side, vector: FloatArray) -> FloatArray:
    """Map a body-frame vector of ``side`` into the left-arm (canonical) space."""
    return vector if side == 'left' else MIRROR_BODY @ vector


def rot_x(angle: float) -> FloatArray:
    """Rotation about x by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> FloatArray:
    """Rotation about y by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> FloatArray:
    """Rotation about z by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def shoulder_rotation(theta1: float, theta2: float, theta3: float) -> FloatArray:
    """Return the paper's ``wR = Rx(theta1) Ry(theta2) Rz(theta3)``."""
    return rot_x(theta1) @ rot_y(theta2) @ rot_z(theta3)


@dataclass(frozen=True)
class JointLimits:
    """Closed intervals of the four canonical arm angles, in radians."""

    lower: FloatArray
    upper: FloatArray

    def contains(self, angles: FloatArray, tolerance: float = 1e-9) -> bool:
        """Return whether every angle lies within its interval."""
        return bool(
            np.all(angles >= self.lower - tolerance) and np.all(angles <= self.upper + tolerance)
        )


@dataclass(frozen=True)
class Box:
    """Axis-aligned box in ``body``: ``[x_min, x_max, y_min, y_max, z_min, z_max]``."""

    bounds: FloatArray

    @property
    def center(self) -> FloatArray:
        """Centre of the box."""
        return np.asarray(0.5 * (self.bounds[0::2] + self.bounds[1::2]))

    @property
    def size(self) -> FloatArray:
        """Edge lengths along x, y, z."""
        return np.asarray(self.bounds[1::2] - self.bounds[0::2])


@dataclass(frozen=True)
class BodyDimensions:
    """Dimensions of the model; lengths in metres, left side (the right mirrors it)."""

    height: float
    hip_height_standing: float
    hip_above_seat: float
    shoulder: FloatArray
    head_center: FloatArray
    upper_arm_length: float
    forearm_length: float
    upper_arm_radius: float
    forearm_radius: float
    upper_arm_mesh_start: float
    forearm_mesh_end: float
    hips_box: Box
    torso_box: Box
    head_box: Box

    def scaled(self, ratio: float) -> BodyDimensions:
        """Return the dimensions of a person ``ratio`` times the model's height."""
        if not np.isfinite(ratio) or ratio <= 0.0:
            raise ValueError(f'scale ratio must be a positive finite number, got {ratio!r}')
        return replace(
            self,
            height=self.height * ratio,
            hip_height_standing=self.hip_height_standing * ratio,
            hip_above_seat=self.hip_above_seat * ratio,
            shoulder=self.shoulder * ratio,
            head_center=self.head_center * ratio,
            upper_arm_length=self.upper_arm_length * ratio,
            forearm_length=self.forearm_length * ratio,
            upper_arm_radius=self.upper_arm_radius * ratio,
            forearm_radius=self.forearm_radius * ratio,
            upper_arm_mesh_start=self.upper_arm_mesh_start * ratio,
            forearm_mesh_end=self.forearm_mesh_end * ratio,
            hips_box=Box(self.hips_box.bounds * ratio),
            torso_box=Box(self.torso_box.bounds * ratio),
            head_box=Box(self.head_box.bounds * ratio),
        )

    def shoulder_position(self, side: Side) -> FloatArray:
        """Shoulder joint centre of ``side`` in ``body``."""
        return to_canonical(side, self.shoulder)

    @property
    def reach(self) -> float:
        """Longest shoulder-to-hand distance, ``l1 + l2``."""
        return self.upper_arm_length + self.forearm_length


@dataclass(frozen=True)
class BodyModel:
    """The kinematic model: dimensions plus joint limits."""

    dimensions: BodyDimensions
    limits: JointLimits

    def scaled(self, ratio: float) -> BodyModel:
        """Return the model scaled to ``ratio`` times the model height (angles unchanged)."""
        return replace(self, dimensions=self.dimensions.scaled(ratio))


@dataclass(frozen=True)
class ArmPose:
    """One arm solved in ``body``: canonical angles and the joint positions they give."""

    angles: FloatArray  # theta1..theta4, canonical (left-arm) convention
    shoulder: FloatArray
    elbow: FloatArray
    hand: FloatArray


def arm_forward_kinematics(
    dimensions: BodyDimensions, side: Side, angles: FloatArray
) -> ArmPose:
    """Place the arm of ``side`` given its canonical angles ``theta1..theta4``.

    Args:
        dimensions: body dimensions (already scaled).
        side: which arm.
        angles: ``(theta1, theta2, theta3, theta4)`` in radians.

    Returns:
        The arm pose with shoulder, elbow and hand in ``body``.

    """
    theta1, theta2, theta3, theta4 = (float(a) for a in angles)
    upper = R_BODY_SHOULDER @ shoulder_rotation(theta1, theta2, theta3)
    elbow_offset = upper @ np.array([0.0, 0.0, dimensions.upper_arm_length])
    forearm_dir = upper @ np.array([0.0, np.sin(theta4), np.cos(theta4)])
    shoulder = dimensions.shoulder  # canonical (left) shoulder
    elbow = shoulder + elbow_offset
    hand = elbow + dimensions.forearm_length * forearm_dir
    return ArmPose(
        angles=np.array([theta1, theta2, theta3, theta4]),
        shoulder=to_canonical(side, shoulder),
        elbow=to_canonical(side, elbow),
        hand=to_canonical(side, hand),
    )


def angles_to_joint_positions(left: FloatArray, right: FloatArray) -> list[float]:
    """Order both arms' canonical angles as :data:`JOINT_NAMES` (y, p, r, elbow per side)."""
    out: list[float] = []
    for angles in (left, right):
        theta1, theta2, theta3, theta4 = (float(a) for a in angles)
        out.extend([theta3, theta1, theta2, theta4])
    return out


def joint_positions_to_angles(
    positions: list[float] | FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Inverse of :func:`angles_to_joint_positions`: canonical angles of (left, right)."""
    values = np.asarray(positions, dtype=np.float64)
    if values.shape != (8,):
        raise ValueError(f'expected 8 joint positions, got shape {values.shape}')
    arms = []
    for k in (0, 4):
        yaw, pitch, roll, elbow = values[k : k + 4]
        arms.append(np.array([pitch, roll, yaw, elbow]))
    return arms[0], arms[1]


def rest_angles() -> FloatArray:
    """Seated rest pose: upper arm hanging, elbow flexed 90 degrees, forearm forward."""
    return np.array([0.0, 0.0, 0.0, np.pi / 2])


def _vector(data: dict[str, object], key: str, length: int) -> FloatArray:
    value = np.asarray(data[key], dtype=np.float64)
    if value.shape != (length,) or not np.all(np.isfinite(value)):
        raise ValueError(f'{key}: expected {length} finite numbers, got {data[key]!r}')
    return value


def _positive(data: dict[str, object], key: str) -> float:
    value = float(data[key])  # type: ignore[arg-type]
    if not np.isfinite(value) or value <= 0.0:
        raise ValueError(f'{key}: expected a positive number, got {data[key]!r}')
    return value


def body_model_from_dict(data: dict[str, object]) -> BodyModel:
    """Build a :class:`BodyModel` from the mapping stored in ``config/body_model.yaml``.

    Raises:
        ValueError: a key is missing or a value is malformed (the message names it).

    """
    try:
        limits_data = data['joint_limits_rad']
        if not isinstance(limits_data, dict):
            raise ValueError('joint_limits_rad: expected a mapping theta1..theta4')
        bounds = np.array(
            [limits_data[f'theta{k}'] for k in range(1, 5)], dtype=np.float64
        ).reshape(4, 2)
        if not np.all(np.isfinite(bounds)) or np.any(bounds[:, 0] > bounds[:, 1]):
            raise ValueError(f'joint_limits_rad: malformed intervals {bounds.tolist()}')
        dimensions = BodyDimensions(
            height=_positive(data, 'model_height_m'),
            hip_height_standing=_positive(data, 'hip_height_standing_m'),
            hip_above_seat=_positive(data, 'hip_above_seat_m'),
            shoulder=_vector(data, 'shoulder_m', 3),
            head_center=_vector(data, 'head_center_m', 3),
            upper_arm_length=_positive(data, 'upper_arm_length_m'),
            forearm_length=_positive(data, 'forearm_length_m'),
            upper_arm_radius=_positive(data, 'upper_arm_radius_m'),
            forearm_radius=_positive(data, 'forearm_radius_m'),
            upper_arm_mesh_start=_positive(data, 'upper_arm_mesh_start_m'),
            forearm_mesh_end=_positive(data, 'forearm_mesh_end_m'),
            hips_box=Box(_vector(data, 'hips_box_m', 6)),
            torso_box=Box(_vector(data, 'torso_box_m', 6)),
            head_box=Box(_vector(data, 'head_box_m', 6)),
        )
    except KeyError as exc:
        raise ValueError(f'body model: missing key {exc.args[0]!r}') from exc
    except (TypeError, ValueError) as exc:
        raise ValueError(f'body model: {exc}') from exc
    return BodyModel(dimensions=dimensions, limits=JointLimits(bounds[:, 0], bounds[:, 1]))


def load_body_model(path: Path | None = None) -> BodyModel:
    """Load the body model from YAML (default: the package's ``config/body_model.yaml``).

    Raises:
        ValueError: the file is missing, not YAML, or malformed.

    """
    if path is None:
        from mocap_ros.config_paths import config_path

        path = config_path('body_model.yaml')
    try:
        data = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f'cannot read body model {path}: {exc}') from exc
    if not isinstance(data, dict):
        raise ValueError(f'body model {path}: expected a mapping at the top level')
    return body_model_from_dict(data)
