"""3D points from pixel coordinates and disparity with a rectified stereo calibration.

The frame is the left rectified camera's optical frame: x right, y down, z forward, metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class Point3:
    """A 3D point in metres."""

    x: float
    y: float
    z: float

    def as_array(self) -> npt.NDArray[np.float64]:
        """Return ``[x, y, z]``."""
        return np.array([self.x, self.y, self.z], dtype=np.float64)


@dataclass(frozen=True)
class StereoCamera:
    """Rectified stereo calibration of the left camera.

    Attributes:
        fx: horizontal focal length in pixels (the ``f`` of the disparity image).
        fy: vertical focal length in pixels (``P[1, 1]`` of the rectified left camera).
        cx: principal point column in pixels (``P[0, 2]``).
        cy: principal point row in pixels (``P[1, 2]``).
        baseline_m: distance between the two rectified optical centres (``T``), metres.

    """

    fx: float
    fy: float
    cx: float
    cy: float
    baseline_m: float

    def __post_init__(self) -> None:
        if not (self.fx > 0.0 and self.fy > 0.0 and self.baseline_m > 0.0):
            raise ValueError(
                f'focal lengths and baseline must be positive (fx={self.fx}, fy={self.fy}, '
                f'T={self.baseline_m})'
            )

    def scaled(self, factor: float) -> StereoCamera:
        """Return the calibration of the same rig with images resized by ``factor``."""
        return StereoCamera(
            fx=self.fx * factor,
            fy=self.fy * factor,
            cx=(self.cx + 0.5) * factor - 0.5,
            cy=(self.cy + 0.5) * factor - 0.5,
            baseline_m=self.baseline_m,
        )

    def depth(self, disparity_px: float) -> float:
        """Return ``Z = f T / d``; ``disparity_px`` must be positive."""
        if not disparity_px > 0.0:
            raise ValueError(f'disparity must be positive, got {disparity_px}')
        return self.fx * self.baseline_m / disparity_px

    def disparity(self, depth_m: float) -> float:
        """Return the disparity ``f T / Z`` of a point at depth ``depth_m`` (> 0)."""
        if not depth_m > 0.0:
            raise ValueError(f'depth must be positive, got {depth_m}')
        return self.fx * self.baseline_m / depth_m


def triangulate(
    u: float, v: float, disparity_px: float, camera: StereoCamera, depth_offset_m: float = 0.0
) -> Point3:
    """Return the 3D point seen at pixel ``(u, v)`` with disparity ``disparity_px``.

    ``Z = fx T / d + depth_offset_m``, ``X = (u - cx) Z / fx``, ``Y = (v - cy) Z / fy``: the
    offset moves the point along its viewing ray, from the visible surface to a point behind
    it (the centre of the head behind the face).

    Raises:
        ValueError: the disparity is not positive.

    """
    z = camera.depth(disparity_px) + depth_offset_m
    return Point3(x=(u - camera.cx) * z / camera.fx, y=(v - camera.cy) * z / camera.fy, z=z)


def depth_step_m(depth_m: float, focal_baseline: float) -> float:
    """Depth spanned by one pixel of disparity at ``depth_m``: ``Z^2 / (f T)``, for small steps.

    Args:
        depth_m: the depth (m).
        focal_baseline: ``f T``, focal length in pixels times baseline in metres (> 0).

    Raises:
        ValueError: ``focal_baseline`` is not positive.

    """
    if not focal_baseline > 0.0:
        raise ValueError(f'f T must be positive, got {focal_baseline}')
    return depth_m * depth_m / focal_baseline


def project(point: Point3, camera: StereoCamera) -> tuple[float, float, float]:
    """Return ``(u, v, d)`` of a point in front of the camera (the inverse of triangulate)."""
    if not point.z > 0.0:
        raise ValueError(f'point must be in front of the camera, z={point.z}')
    u = camera.cx + camera.fx * point.x / point.z
    v = camera.cy + camera.fy * point.y / point.z
    return u, v, camera.fx * camera.baseline_m / point.z
