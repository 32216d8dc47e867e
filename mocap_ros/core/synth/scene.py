"""Where the synthetic person stands relative to the stereo rig, and the ground truth it gives.

World (only used to place things): floor at height 0, the left camera ``camera_height`` above
it, the person ``distance`` metres in front of the camera (horizontally, to the hips), facing
it. The camera may be pitched down by ``camera_pitch`` radians. A seated person's hips are
``seat_height + hip_above_seat`` above the floor, a standing person's ``hip_height_standing``
(both scaled with the person's height). Ground truth is expressed in the left optical frame
(``stereo_left_optical_frame``: x right, y down, z forward).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from mocap_ros.core.body_model import (
    MODEL_HEIGHT_M,
    R_CAMERA_BODY_FACING,
    BodyModel,
    angles_to_joint_positions,
    arm_forward_kinematics,
    load_body_model,
    rot_x,
    rot_z,
)

FloatArray = npt.NDArray[np.float64]
Posture = Literal['seated', 'standing']

#: Frame id of the ground-truth points (the left rectified optical frame).
OPTICAL_FRAME = 'stereo_left_optical_frame'


@dataclass(frozen=True)
class ScenePlacement:
    """Placement of the person and the camera.

    Attributes:
        person_height: the person's height, metres (the model scale is this / 1.70 m).
        distance: horizontal distance from the left camera to the hips, metres.
        posture: ``'seated'`` or ``'standing'``.
        seat_height: seat above the floor for a seated person, metres.
        camera_height: left camera above the floor, metres; None puts it 0.45 m (scaled)
            above the hips. The default 1.0 m is that for the seated 1.70 m model: the view
            then spans from the hands hanging down to the hands raised over the head.
        camera_pitch: downward tilt of the camera, radians.
        lateral_offset: the person's hips along the camera's x axis, metres. The default
            0.2 m centres the person in the part of the left image where block matching gives
            disparities (it leaves as many columns empty as the largest disparity searched),
            so a hand stretched out to the person's right still has depth.
        yaw: the person's turn about the vertical (positive turns the person's front to
            their left, i.e. to the camera's right), radians.

    """

    person_height: float = MODEL_HEIGHT_M
    distance: float = 2.0
    posture: Posture = 'seated'
    seat_height: float = 0.45
    camera_height: float | None = 1.0
    camera_pitch: float = 0.0
    lateral_offset: float = 0.2
    yaw: float = 0.0

    def __post_init__(self) -> None:
        """Check the values (a bad placement would render an empty or nonsensical scene)."""
        for name in ('person_height', 'distance', 'seat_height'):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be a positive number, got {value!r}')
        if not 0.5 <= self.person_height <= 2.5:
            raise ValueError(f'person_height must be within 0.5..2.5 m, got {self.person_height}')
        if self.posture not in ('seated', 'standing'):
            raise ValueError(f"posture must be 'seated' or 'standing', got {self.posture!r}")
        if abs(self.camera_pitch) > 1.0:
            raise ValueError(f'camera_pitch must be within +-1 rad, got {self.camera_pitch}')

    @property
    def scale(self) -> float:
        """Model scale ratio (paper eq. 2): person height / model height."""
        return self.person_height / MODEL_HEIGHT_M


@dataclass(frozen=True)
class FrameTruth:
    """Ground truth of one frame; points in the left optical frame, metres.

    Attributes:
        stamp_ns: capture stamp of the frame.
        left_angles: canonical ``theta1..theta4`` of the left arm.
        right_angles: canonical ``theta1..theta4`` of the right arm.
        joint_positions: the 8 angles in :data:`~mocap_ros.core.body_model.JOINT_NAMES` order.
        head: head centre.
        left_hand: left hand centre.
        right_hand: right hand centre.
        left_elbow: left elbow joint.
        right_elbow: right elbow joint.
        model_scale: person height / 1.70 m.

    """

    stamp_ns: int
    left_angles: FloatArray
    right_angles: FloatArray
    joint_positions: list[float]
    head: FloatArray
    left_hand: FloatArray
    right_hand: FloatArray
    left_elbow: FloatArray
    right_elbow: FloatArray
    model_scale: float


class Scene:
    """The scaled body model placed in front of the camera."""

    def __init__(self, placement: ScenePlacement | None = None, model: BodyModel | None = None):
        """Scale the model to the person and compute the body pose in the camera.

        Args:
            placement: where person and camera are (defaults if None).
            model: the 1.70 m body model (loaded from config if None).

        """
        self.placement = placement or ScenePlacement()
        self.base_model = model or load_body_model()
        self.model = self.base_model.scaled(self.placement.scale)
        self.dimensions = self.model.dimensions
        self.rotation, self.translation = self._camera_from_body()

    def _camera_from_body(self) -> tuple[FloatArray, FloatArray]:
        p, d = self.placement, self.model.dimensions
        hip_height = (
            p.seat_height + d.hip_above_seat if p.posture == 'seated' else d.hip_height_standing
        )
        camera_height = hip_height + 0.45 * p.scale if p.camera_height is None else p.camera_height
        # Level camera frame: optical axes, with the camera's forward horizontal.
        rotation_level = R_CAMERA_BODY_FACING @ rot_z(p.yaw)
        translation_level = np.array([p.lateral_offset, camera_height - hip_height, p.distance])
        # A camera pitched down by phi: p_camera = Rx(phi) p_level (x right, y down, z fwd).
        pitch = rot_x(p.camera_pitch)
        return pitch @ rotation_level, pitch @ translation_level

    @property
    def camera_from_body(self) -> tuple[FloatArray, FloatArray]:
        """``(R, t)`` with ``p_camera = R @ p_body + t`` (left optical frame)."""
        return self.rotation, self.translation

    def to_camera(self, point_body: FloatArray) -> FloatArray:
        """Map a ``body`` point into the left optical frame."""
        return np.asarray(self.rotation @ point_body + self.translation)

    def truth(self, left: FloatArray, right: FloatArray, stamp_ns: int = 0) -> FrameTruth:
        """Ground truth of the pose with the given canonical arm angles."""
        left = np.asarray(left, dtype=np.float64)
        right = np.asarray(right, dtype=np.float64)
        left_pose = arm_forward_kinematics(self.dimensions, 'left', left)
        right_pose = arm_forward_kinematics(self.dimensions, 'right', right)
        return FrameTruth(
            stamp_ns=int(stamp_ns),
            left_angles=left,
            right_angles=right,
            joint_positions=angles_to_joint_positions(left, right),
            head=self.to_camera(self.dimensions.head_center),
            left_hand=self.to_camera(left_pose.hand),
            right_hand=self.to_camera(right_pose.hand),
            left_elbow=self.to_camera(left_pose.elbow),
            right_elbow=self.to_camera(right_pose.elbow),
            model_scale=self.placement.scale,
        )
