"""Conversions between the renderer's plain stereo intrinsics and the camera_info model."""

from __future__ import annotations

import numpy as np

from mocap_ros.core.camera_info import CameraCalibration, StereoCalibration
from mocap_ros.core.synth.renderer import StereoIntrinsics


def calibration_from_intrinsics(
    intrinsics: StereoIntrinsics, names: tuple[str, str] = ('stereo_left', 'stereo_right')
) -> StereoCalibration:
    """Return the rectified, distortion-free pair the renderer images were drawn with."""
    K = np.array(
        [[intrinsics.fx, 0.0, intrinsics.cx], [0.0, intrinsics.fy, intrinsics.cy], [0.0, 0.0, 1.0]]
    )
    left_p, right_p = intrinsics.projection_matrices()

    def camera(name: str, P: np.ndarray) -> CameraCalibration:
        return CameraCalibration(
            intrinsics.width,
            intrinsics.height,
            name,
            K.copy(),
            np.zeros(5),
            'plumb_bob',
            np.eye(3),
            P,
        )

    return StereoCalibration(camera(names[0], left_p), camera(names[1], right_p))


def intrinsics_from_calibration(stereo: StereoCalibration) -> StereoIntrinsics:
    """Return the renderer intrinsics of a rectified pair (its rectified projection).

    Raises:
        ValueError: the pair is not a valid rectified horizontal pair.

    """
    stereo.validate()
    P = stereo.left.P
    return StereoIntrinsics(
        fx=float(P[0, 0]),
        fy=float(P[1, 1]),
        cx=float(P[0, 2]),
        cy=float(P[1, 2]),
        baseline=stereo.baseline_m,
        width=stereo.left.width,
        height=stereo.left.height,
    )
