"""Body root pose from the head point (paper section 3.1: a seated person facing the camera).

The tracker measures only the head and hands, so the root (``body`` at the hips) is inferred:
the person sits upright (``z_body`` = world up) and faces the camera: by default square to it
(``x_body`` is the camera's optical axis reversed, made horizontal: the person sits parallel to
the image plane, wherever in the image), or, with ``facing='camera'``, turned toward it
(``x_body`` points from the head horizontally toward the camera). The head centre sits at the
model's
``head_center`` above the hips. The head position is smoothed exponentially before the root is
derived from it, so the root moves smoothly; a large jump (another person, a tracking switch)
restarts the smoothing instead of gliding across the room.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mocap_ros.core.body_model import BodyDimensions

FloatArray = npt.NDArray[np.float64]


def camera_up(camera_pitch_rad: float) -> FloatArray:
    """World up in camera optical coordinates for a camera pitched down by ``camera_pitch_rad``.

    A level camera has up = ``-y``; pitching the optical axis down by ``p`` tilts up toward the
    camera: ``(0, -cos p, -sin p)``.
    """
    return np.array([0.0, -np.cos(camera_pitch_rad), -np.sin(camera_pitch_rad)])


@dataclass(frozen=True)
class RootPose:
    """Pose of ``body`` in the camera frame: ``p_camera = rotation @ p_body + translation``."""

    rotation: FloatArray
    translation: FloatArray

    def to_body(self, point_camera: FloatArray) -> FloatArray:
        """Express a camera-frame point in ``body``."""
        return np.asarray(self.rotation.T @ (np.asarray(point_camera) - self.translation))

    def to_camera(self, point_body: FloatArray) -> FloatArray:
        """Express a ``body`` point in the camera frame."""
        return np.asarray(self.rotation @ np.asarray(point_body) + self.translation)


def facing_rotation(head_camera: FloatArray, up: FloatArray) -> FloatArray | None:
    """Rotation ``R_camera_body`` of an upright person at ``head_camera`` facing the camera.

    Returns:
        The rotation (columns: body x, y, z in camera coordinates), or None when the head lies
        on the camera's vertical through its centre (no horizontal direction to the camera).

    """
    toward_camera = -np.asarray(head_camera, dtype=np.float64)
    horizontal = toward_camera - float(toward_camera @ up) * up
    norm = float(np.linalg.norm(horizontal))
    if not np.isfinite(norm) or norm < 1e-6:
        return None
    x_body = horizontal / norm
    y_body = np.cross(up, x_body)
    return np.column_stack([x_body, y_body, up])


#: How the person's body is turned relative to the camera.
FACINGS = ('optical_axis', 'camera')


class RootEstimator:
    """Smoothed root pose of the person from successive head points.

    Args:
        camera_pitch_rad: downward pitch of the camera's optical axis (0 = level).
        smoothing: weight of the previous head estimate in ``[0, 1)`` (0 = no smoothing).
        reset_distance_m: a head point this far from the smoothed one restarts the smoothing.
        facing: ``'optical_axis'`` (square to the camera) or ``'camera'`` (turned toward it).

    """

    def __init__(
        self,
        camera_pitch_rad: float = 0.0,
        smoothing: float = 0.0,
        reset_distance_m: float = 0.5,
        facing: str = 'optical_axis',
    ) -> None:
        if facing not in FACINGS:
            raise ValueError(f'facing must be one of {FACINGS}, got {facing!r}')
        self._toward_camera = facing == 'camera'
        if not 0.0 <= smoothing < 1.0:
            raise ValueError(f'smoothing must lie in [0, 1), got {smoothing!r}')
        if not reset_distance_m > 0.0:
            raise ValueError(f'reset_distance_m must be positive, got {reset_distance_m!r}')
        self._up = camera_up(camera_pitch_rad)
        self._smoothing = smoothing
        self._reset_distance = reset_distance_m
        self._head: FloatArray | None = None
        self._rotation: FloatArray | None = None
        self.resets = 0

    @property
    def up(self) -> FloatArray:
        """World up in camera coordinates."""
        return self._up.copy()

    def reset(self) -> None:
        """Forget the smoothed head (the next point is taken as is)."""
        self._head = None
        self._rotation = None

    def update(self, head_camera: FloatArray, dimensions: BodyDimensions) -> RootPose:
        """Fold in one head point and return the root pose for it.

        Args:
            head_camera: head centre in the camera optical frame (finite).
            dimensions: current (scaled) body dimensions, for the head-centre offset.

        Raises:
            ValueError: the head point is not three finite numbers.

        """
        head = np.asarray(head_camera, dtype=np.float64)
        if head.shape != (3,) or not np.all(np.isfinite(head)):
            raise ValueError(f'head point must be 3 finite numbers, got {head_camera!r}')
        if self._head is None or np.linalg.norm(head - self._head) > self._reset_distance:
            if self._head is not None:
                self.resets += 1
            self._head = head.copy()
        else:
            self._head = self._smoothing * self._head + (1.0 - self._smoothing) * head
        rotation = (
            facing_rotation(self._head, self._up)
            if self._toward_camera
            else _default_rotation(self._up)
        )
        if rotation is None:
            # Straight above or below the camera: keep the last yaw, or face the camera axis.
            rotation = self._rotation if self._rotation is not None else _default_rotation(
                self._up
            )
        self._rotation = rotation
        translation = self._head - rotation @ dimensions.head_center
        return RootPose(rotation=rotation.copy(), translation=translation)


def _default_rotation(up: FloatArray) -> FloatArray:
    rotation = facing_rotation(np.array([0.0, 0.0, 1.0]), up)
    if rotation is None:  # the camera looks straight down; any yaw will do
        rotation = facing_rotation(np.array([0.0, -1.0, 0.0]), up)
    assert rotation is not None
    return rotation
