"""Stereo calibration from chessboard pairs (OpenCV), producing rectified camera_info data.

Each camera is calibrated on its own first; ``cv2.stereoCalibrate`` then finds the rotation
and translation between them (keeping those intrinsics fixed, or refining them), and
``cv2.stereoRectify`` gives the rectification rotations R and projections P that the disparity
stage needs. Object points are in metres, so the baseline comes out in metres.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from mocap_ros.core.camera_info import CameraCalibration, StereoCalibration

# OpenCV's stubs type every result as a generic array.
Image = npt.NDArray[Any]
Corners = npt.NDArray[Any]

_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
_STEREO_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-6)


@dataclass(frozen=True)
class Board:
    """A chessboard target.

    Attributes:
        columns: inner corners per row.
        rows: inner corners per column.
        square_m: side of one square, metres.

    """

    columns: int = 9
    rows: int = 6
    square_m: float = 0.025

    def object_points(self) -> npt.NDArray[np.float32]:
        """Corner positions on the board plane (z = 0), row by row, metres."""
        grid = np.mgrid[0: self.columns, 0: self.rows].T.reshape(-1, 2)
        points = np.zeros((self.columns * self.rows, 3), np.float32)
        points[:, :2] = grid * self.square_m
        return points


@dataclass(frozen=True)
class PairDetection:
    """Whether the board was found in each image of one pair."""

    name: str
    left_found: bool
    right_found: bool

    @property
    def usable(self) -> bool:
        """Both views show the board."""
        return self.left_found and self.right_found


@dataclass(frozen=True)
class StereoCalibrationResult:
    """Outcome of :func:`calibrate_stereo`.

    Attributes:
        calibration: both cameras, with rectification R and P.
        rms_left: reprojection RMS of the left camera alone, px.
        rms_right: reprojection RMS of the right camera alone, px.
        rms_stereo: reprojection RMS of the stereo fit, px.
        rotation: right camera orientation relative to the left (3x3).
        translation_m: right camera position term of the stereo fit (3,), metres.
        detections: per-pair board detection.

    """

    calibration: StereoCalibration
    rms_left: float
    rms_right: float
    rms_stereo: float
    rotation: npt.NDArray[np.float64]
    translation_m: npt.NDArray[np.float64]
    detections: tuple[PairDetection, ...]

    @property
    def baseline_m(self) -> float:
        """Distance between the two optical centres, metres."""
        return float(np.linalg.norm(self.translation_m))

    @property
    def pairs_used(self) -> int:
        """Pairs with the board found in both images."""
        return sum(d.usable for d in self.detections)


def to_gray(image: Image) -> Image:
    """Return a single-channel view or conversion of a BGR or grey image."""
    if image.ndim == 2:
        return image
    return np.asarray(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), dtype=np.uint8)


def find_corners(image: Image, board: Board) -> Corners | None:
    """Find the board's inner corners to sub-pixel accuracy, or None if it is not visible."""
    gray = to_gray(image)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(gray, (board.columns, board.rows), flags=flags)
    if not found:
        return None
    half = subpixel_half_window(np.asarray(corners, dtype=np.float32), board)
    refined = cv2.cornerSubPix(gray, corners, (half, half), (-1, -1), _SUBPIX_CRITERIA)
    return np.asarray(refined, dtype=np.float32)


def subpixel_half_window(corners: Corners, board: Board) -> int:
    """Half the side of the corner refinement window: a third of the closest corners' spacing.

    A window reaching the next corner pulls each corner towards it. The fixed 23 px window of
    OpenCV's samples, on their pairs shrunk to 320x240 (squares 14 px apart), gave a stereo
    RMS of 1.78 px against 0.17 with this one, and 0.45 against 0.20 at their own 640x480.
    """
    grid = corners.reshape(board.rows, board.columns, 2)
    along_rows = np.linalg.norm(np.diff(grid, axis=1), axis=2)
    along_columns = np.linalg.norm(np.diff(grid, axis=0), axis=2)
    spacing = float(min(along_rows.min(), along_columns.min()))
    return int(np.clip(0.35 * spacing, 2, 11))


def calibrate_stereo(
    pairs: Sequence[tuple[str, Image, Image]],
    board: Board,
    fix_intrinsics: bool = True,
    names: tuple[str, str] = ('stereo_left', 'stereo_right'),
) -> StereoCalibrationResult:
    """Calibrate a stereo rig from chessboard pairs.

    Args:
        pairs: (name, left image, right image), all of one size.
        board: the chessboard used.
        fix_intrinsics: keep each camera's own calibration in the stereo fit (True), or
            refine the intrinsics jointly with the extrinsics (False).
        names: camera names written into the calibrations.

    Raises:
        ValueError: no pairs, differing image sizes, or fewer than 3 pairs with the board
            found in both images.

    """
    if not pairs:
        raise ValueError('no image pairs given')
    height, width = pairs[0][1].shape[:2]
    detections: list[PairDetection] = []
    left_points: list[Corners] = []
    right_points: list[Corners] = []
    for name, left, right in pairs:
        for side, image in (('left', left), ('right', right)):
            if image.shape[:2] != (height, width):
                raise ValueError(f'{name}: {side} image is {image.shape[1]}x{image.shape[0]}, '
                                 f'the first pair is {width}x{height}')
        left_corners = find_corners(left, board)
        right_corners = find_corners(right, board)
        detections.append(PairDetection(name, left_corners is not None,
                                        right_corners is not None))
        if left_corners is not None and right_corners is not None:
            left_points.append(left_corners)
            right_points.append(right_corners)
    if len(left_points) < 3:
        raise ValueError(f'the {board.columns}x{board.rows} board was found in both images of '
                         f'only {len(left_points)} of {len(pairs)} pairs (need at least 3)')
    objects = [board.object_points()] * len(left_points)
    size = (width, height)
    rms_left, K1, D1, _, _ = cv2.calibrateCamera(objects, left_points, size, None, None)
    rms_right, K2, D2, _, _ = cv2.calibrateCamera(objects, right_points, size, None, None)
    flags = cv2.CALIB_FIX_INTRINSIC if fix_intrinsics else cv2.CALIB_USE_INTRINSIC_GUESS
    rms, K1, D1, K2, D2, R, T, _, _ = cv2.stereoCalibrate(
        objects, left_points, right_points, K1, D1, K2, D2, size, flags=flags,
        criteria=_STEREO_CRITERIA)
    R1, R2, P1, P2, _, _, _ = cv2.stereoRectify(
        K1, D1, K2, D2, size, R, T, flags=cv2.CALIB_ZERO_DISPARITY, alpha=0)

    def camera(name: str, K: Any, D: Any, R_rect: Any, P: Any) -> CameraCalibration:
        return CameraCalibration(width, height, name, np.asarray(K, np.float64),
                                 np.asarray(D, np.float64).reshape(-1), 'plumb_bob',
                                 np.asarray(R_rect, np.float64), np.asarray(P, np.float64))

    stereo = StereoCalibration(camera(names[0], K1, D1, R1, P1), camera(names[1], K2, D2, R2, P2))
    stereo.validate()
    return StereoCalibrationResult(
        calibration=stereo, rms_left=float(rms_left), rms_right=float(rms_right),
        rms_stereo=float(rms), rotation=np.asarray(R, np.float64),
        translation_m=np.asarray(T, np.float64).reshape(3), detections=tuple(detections))
