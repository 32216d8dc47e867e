"""Stereo rectification maps, computed once per calibration from each camera's K, D, R and P."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from mocap_ros.core.camera_info import CameraCalibration, StereoCalibration

# OpenCV's stubs type every result as a generic array.
Image = npt.NDArray[Any]


class _CameraMaps:
    """Remap tables of one camera, or nothing when its images are already rectified."""

    def __init__(self, camera: CameraCalibration) -> None:
        self.identity = camera.is_rectified
        self.map1: npt.NDArray[Any] = np.empty(0)
        self.map2: npt.NDArray[Any] = np.empty(0)
        if self.identity:
            return
        size = (camera.width, camera.height)
        new_k = camera.P[:, :3]
        fisheye = camera.distortion_model == 'equidistant'
        # An empty D means no distortion.
        distortion = camera.D if camera.D.size else np.zeros(4 if fisheye else 5)
        if fisheye:
            self.map1, self.map2 = cv2.fisheye.initUndistortRectifyMap(
                camera.K, distortion, camera.R, new_k, size, cv2.CV_16SC2)
        else:
            # Fixed-point maps: remap with them is about twice as fast as with float maps.
            self.map1, self.map2 = cv2.initUndistortRectifyMap(
                camera.K, distortion, camera.R, new_k, size, cv2.CV_16SC2)

    def apply(self, image: Image) -> Image:
        if self.identity:
            return image
        return cv2.remap(image, self.map1, self.map2, cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT)


class StereoRectifier:
    """Rectifies left/right images of one calibration with maps built at construction.

    Attributes:
        calibration: the validated calibration the maps belong to.
        focal_px: rectified focal length (right P[0,0]).
        baseline_m: baseline from the right P (-Tx / fx).

    """

    def __init__(self, calibration: StereoCalibration) -> None:
        """Validate ``calibration`` and build both cameras' maps.

        Raises:
            ValueError: the calibration is not a valid rectified stereo pair.

        """
        calibration.validate()
        self.calibration = calibration
        self.focal_px = calibration.focal_px
        self.baseline_m = calibration.baseline_m
        self._left = _CameraMaps(calibration.left)
        self._right = _CameraMaps(calibration.right)

    @property
    def is_identity(self) -> bool:
        """Whether both inputs are already rectified (images pass through untouched)."""
        return self._left.identity and self._right.identity

    def rectify_left(self, image: Image) -> Image:
        """Rectify a left image (any channel count)."""
        return self._left.apply(image)

    def rectify_right(self, image: Image) -> Image:
        """Rectify a right image (any channel count)."""
        return self._right.apply(image)

    def rectify(self, left: Image, right: Image) -> tuple[Image, Image]:
        """Rectify both images of a pair."""
        return self._left.apply(left), self._right.apply(right)
