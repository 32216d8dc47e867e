"""Camera calibration in the ROS camera_info YAML format, and the stereo pair built from two.

The YAML layout is the one of ``camera_calibration_parsers`` (what ``camera_calibration`` writes
and ``camera_info_manager`` reads)::

    image_width: 320
    image_height: 240
    camera_name: stereo_left
    camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
    distortion_model: plumb_bob
    distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, t1, t2, k3]}
    rectification_matrix: {rows: 3, cols: 3, data: [...]}
    projection_matrix: {rows: 3, cols: 4, data: [fx', 0, cx', Tx, 0, fy', cy', 0, 0, 0, 1, 0]}

For a horizontal stereo pair the right camera's projection matrix holds ``Tx = -fx' * B`` with
``B`` the baseline in metres, as ROS' ``StereoCameraModel`` expects.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml

FloatArray = npt.NDArray[np.float64]

#: distortion model -> accepted numbers of coefficients. As in image_geometry, no coefficients
#: mean no distortion (drivers of already rectified streams publish an empty D), and the
#: polynomial models take every count OpenCV reads, whatever the model's name says.
_POLYNOMIAL_COUNTS = (0, 4, 5, 8, 12, 14)
DISTORTION_MODELS: dict[str, tuple[int, ...]] = {
    'plumb_bob': _POLYNOMIAL_COUNTS,
    'rational_polynomial': _POLYNOMIAL_COUNTS,
    'equidistant': (0, 4),
}

#: Other names drivers write for a model above (Kalibr and some camera SDKs: ``fisheye``).
DISTORTION_ALIASES: dict[str, str] = {'fisheye': 'equidistant'}


def distortion_model_name(name: str) -> str:
    """The model's name as in :data:`DISTORTION_MODELS` (empty: ``plumb_bob``)."""
    return DISTORTION_ALIASES.get(name, name) or 'plumb_bob'


# Relative tolerance for "the two rectified cameras share fx', fy', cy'".
_RECTIFIED_TOLERANCE = 1e-3


@dataclass(frozen=True, eq=False)
class CameraCalibration:
    """Intrinsics, distortion and rectification of one camera (sensor_msgs/CameraInfo content).

    Attributes:
        width: image width in pixels.
        height: image height in pixels.
        camera_name: name written in the YAML file.
        K: 3x3 intrinsic matrix of the raw image.
        D: distortion coefficients of ``distortion_model``.
        distortion_model: ``plumb_bob``, ``rational_polynomial`` or ``equidistant``.
        R: 3x3 rectification rotation.
        P: 3x4 projection matrix of the rectified image.

    """

    width: int
    height: int
    camera_name: str
    K: FloatArray
    D: FloatArray
    distortion_model: str
    R: FloatArray
    P: FloatArray

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CameraCalibration):
            return NotImplemented
        return (
            (self.width, self.height, self.distortion_model)
            == (other.width, other.height, other.distortion_model)
            and self.D.shape == other.D.shape
            and all(
                np.array_equal(a, b)
                for a, b in zip((self.K, self.D, self.R, self.P),
                                (other.K, other.D, other.R, other.P), strict=True)
            )
        )

    def __hash__(self) -> int:
        return hash((self.width, self.height, self.K.tobytes(), self.P.tobytes()))

    def validate(self) -> None:
        """Raise ValueError when the calibration is missing, uncalibrated or malformed."""
        name = self.camera_name or 'camera'
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f'{name}: image size {self.width}x{self.height} is not positive')
        for label, matrix, shape in (('K', self.K, (3, 3)), ('R', self.R, (3, 3)),
                                     ('P', self.P, (3, 4))):
            if matrix.shape != shape:
                raise ValueError(f'{name}: {label} has shape {matrix.shape}, expected {shape}')
            if not np.all(np.isfinite(matrix)):
                raise ValueError(f'{name}: {label} holds non-finite values')
        if not np.any(self.K) or not np.any(self.P):
            raise ValueError(f'{name}: camera is uncalibrated (K or P is all zeros)')
        for label, matrix in (('K', self.K), ('P', self.P[:, :3])):
            fx, fy, cx, cy = matrix[0, 0], matrix[1, 1], matrix[0, 2], matrix[1, 2]
            if fx <= 0 or fy <= 0:
                raise ValueError(f'{name}: {label} focal lengths must be positive ({fx}, {fy})')
            if matrix[2, 2] != 1.0 or matrix[1, 0] or matrix[2, 0] or matrix[2, 1]:
                raise ValueError(f'{name}: {label} is not an intrinsic matrix: {matrix.tolist()}')
            if not (-self.width <= cx <= 2 * self.width and -self.height <= cy <= 2 * self.height):
                raise ValueError(f'{name}: {label} principal point ({cx}, {cy}) is far outside '
                                 f'the {self.width}x{self.height} image')
        if self.distortion_model not in DISTORTION_MODELS:
            raise ValueError(f'{name}: unsupported distortion model {self.distortion_model!r} '
                             f'(supported: {", ".join(DISTORTION_MODELS)})')
        if self.D.ndim != 1 or self.D.size not in DISTORTION_MODELS[self.distortion_model]:
            raise ValueError(f'{name}: {self.distortion_model} needs '
                             f'{DISTORTION_MODELS[self.distortion_model]} coefficients, '
                             f'got {self.D.size}')
        if not np.all(np.isfinite(self.D)):
            raise ValueError(f'{name}: distortion holds non-finite values')
        if not np.allclose(self.R @ self.R.T, np.eye(3), atol=1e-5) or np.linalg.det(self.R) < 0:
            raise ValueError(f'{name}: rectification matrix R is not a rotation')

    def scaled(self, width: int, height: int) -> CameraCalibration:
        """Return the calibration for the same camera delivering ``width`` x ``height`` images.

        Raises:
            ValueError: the new size changes the aspect ratio.

        """
        sx, sy = width / self.width, height / self.height
        if abs(sx - sy) > 1e-6 * max(sx, sy):
            raise ValueError(f'{self.camera_name}: cannot scale {self.width}x{self.height} to '
                             f'{width}x{height} (aspect ratio changes)')
        scale = np.diag([sx, sy, 1.0])
        # Pixel centres: x' + 0.5 = s (x + 0.5), so principal points shift by (s - 1) / 2.
        shift = np.array([[0.0, 0.0, (sx - 1) / 2], [0.0, 0.0, (sy - 1) / 2], [0.0, 0.0, 0.0]])
        K = scale @ self.K + shift @ self.K
        P = scale @ self.P + shift @ self.P
        return CameraCalibration(width, height, self.camera_name, K, self.D.copy(),
                                 self.distortion_model, self.R.copy(), P)

    @property
    def is_rectified(self) -> bool:
        """Whether raw images are already rectified (no distortion, R = I, P[:, :3] = K)."""
        return (
            not np.any(self.D)
            and np.array_equal(self.R, np.eye(3))
            and np.allclose(self.P[:, :3], self.K, rtol=0.0, atol=1e-9)
        )


@dataclass(frozen=True)
class StereoCalibration:
    """A horizontal stereo pair: left and right calibrations sharing one rectified geometry."""

    left: CameraCalibration
    right: CameraCalibration

    def validate(self) -> None:
        """Raise ValueError unless both cameras are calibrated and form a rectified pair."""
        self.left.validate()
        self.right.validate()
        if (self.left.width, self.left.height) != (self.right.width, self.right.height):
            raise ValueError(
                f'left and right image sizes differ: {self.left.width}x{self.left.height} vs '
                f'{self.right.width}x{self.right.height}'
            )
        pl, pr = self.left.P, self.right.P
        for label, a, b in (('fx', pl[0, 0], pr[0, 0]), ('fy', pl[1, 1], pr[1, 1]),
                            ('cy', pl[1, 2], pr[1, 2])):
            if abs(a - b) > _RECTIFIED_TOLERANCE * max(abs(a), abs(b), 1.0):
                raise ValueError(f'left and right projection matrices are not one rectified '
                                 f'pair: {label} {a} vs {b}')
        swapped = ' (the left and right files swapped?)' if pr[0, 3] == 0.0 else ''
        if pl[0, 3] != 0.0 or pl[1, 3] != 0.0:
            raise ValueError('the left projection matrix must have Tx = Ty = 0 '
                             f'(got {pl[0, 3]}, {pl[1, 3]}){swapped}')
        if pr[1, 3] != 0.0:
            raise ValueError('vertical stereo (right P[1,3] != 0) is not supported')
        if not pr[0, 3] < 0.0:
            raise ValueError(f'right projection Tx = {pr[0, 3]} must be negative (-fx * baseline, '
                             'right camera to the right of the left one)'
                             + (': the left and right cameras swapped?' if pr[0, 3] > 0 else ''))

    @property
    def focal_px(self) -> float:
        """Rectified focal length in pixels (right P[0,0])."""
        return float(self.right.P[0, 0])

    @property
    def baseline_m(self) -> float:
        """Baseline in metres, from the right projection matrix (-Tx / fx)."""
        return float(-self.right.P[0, 3] / self.right.P[0, 0])

    @property
    def cx_offset_px(self) -> float:
        """``cx_left - cx_right`` of the rectified cameras, subtracted from matched disparities."""
        return float(self.left.P[0, 2] - self.right.P[0, 2])

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of both images."""
        return self.left.width, self.left.height

    def scaled(self, width: int, height: int) -> StereoCalibration:
        """Both calibrations for another image size of the same aspect ratio."""
        return StereoCalibration(self.left.scaled(width, height), self.right.scaled(width, height))


def _matrix(data: Mapping[str, Any], key: str, rows: int, cols: int | None) -> FloatArray:
    try:
        entry = data[key]
        values = np.asarray(entry['data'], dtype=np.float64)
        n_rows, n_cols = int(entry['rows']), int(entry['cols'])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f'{key}: missing or malformed ({exc})') from exc
    if values.size != n_rows * n_cols:
        raise ValueError(f'{key}: {values.size} values for {n_rows}x{n_cols}')
    if cols is None:  # distortion: any 1xN or Nx1
        return values.reshape(-1)
    if (n_rows, n_cols) != (rows, cols):
        raise ValueError(f'{key}: is {n_rows}x{n_cols}, expected {rows}x{cols}')
    return values.reshape(rows, cols)


def calibration_from_dict(data: Mapping[str, Any]) -> CameraCalibration:
    """Parse the camera_info YAML mapping (not validated: call ``validate``).

    Raises:
        ValueError: a key is missing or malformed.

    """
    if not isinstance(data, Mapping):
        raise ValueError('camera_info YAML is not a mapping')
    try:
        width, height = int(data['image_width']), int(data['image_height'])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f'image_width/image_height missing or malformed ({exc})') from exc
    return CameraCalibration(
        width=width,
        height=height,
        camera_name=str(data.get('camera_name', '')),
        K=_matrix(data, 'camera_matrix', 3, 3),
        D=_matrix(data, 'distortion_coefficients', 1, None),
        distortion_model=distortion_model_name(str(data.get('distortion_model', 'plumb_bob'))),
        R=_matrix(data, 'rectification_matrix', 3, 3),
        P=_matrix(data, 'projection_matrix', 3, 4),
    )


def calibration_to_dict(calibration: CameraCalibration) -> dict[str, Any]:
    """Return the camera_info YAML mapping of ``calibration``."""

    def entry(matrix: FloatArray, rows: int, cols: int) -> dict[str, Any]:
        return {'rows': rows, 'cols': cols, 'data': [float(v) for v in matrix.reshape(-1)]}

    return {
        'image_width': int(calibration.width),
        'image_height': int(calibration.height),
        'camera_name': calibration.camera_name,
        'camera_matrix': entry(calibration.K, 3, 3),
        'distortion_model': calibration.distortion_model,
        'distortion_coefficients': entry(calibration.D, 1, int(calibration.D.size)),
        'rectification_matrix': entry(calibration.R, 3, 3),
        'projection_matrix': entry(calibration.P, 3, 4),
    }


def load_camera_info(path: str | Path) -> CameraCalibration:
    """Read and validate a camera_info YAML file.

    Raises:
        ValueError: the file is missing, not YAML, incomplete or not a valid calibration.

    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except UnicodeDecodeError as exc:
        raise ValueError(f'cannot read camera_info {path}: not a YAML text file') from exc
    except (OSError, yaml.YAMLError) as exc:
        # PyYAML's messages span several lines (a caret under the place); one line is enough.
        detail = ' '.join(str(exc).split())
        if isinstance(exc, yaml.YAMLError) and path.read_text(encoding='utf-8').startswith(
                '%YAML:1.0'):
            detail = ('an OpenCV FileStorage file, not a camera_info YAML: write one with '
                      'mocap_calibrate, or as camera_calibration_parsers does')
        raise ValueError(f'cannot read camera_info {path}: {detail}') from exc
    if isinstance(data, str) and data.lstrip().startswith(('<?xml', '<opencv_storage')):
        raise ValueError(f'cannot read camera_info {path}: an OpenCV FileStorage XML file, not a '
                         'camera_info YAML: write one with mocap_calibrate, or as '
                         'camera_calibration_parsers does')
    try:
        calibration = calibration_from_dict(data)
        calibration.validate()
    except ValueError as exc:
        raise ValueError(f'{path}: {exc}') from exc
    return calibration


def save_camera_info(calibration: CameraCalibration, path: str | Path) -> None:
    """Write ``calibration`` as a camera_info YAML file (parent folders are created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump(calibration_to_dict(calibration), sort_keys=False,
                          default_flow_style=None)
    path.write_text(text, encoding='utf-8')


def load_stereo_calibration(left_path: str | Path, right_path: str | Path) -> StereoCalibration:
    """Read both camera_info files and validate them as one rectified stereo pair.

    Raises:
        ValueError: either file is invalid, or the two do not form a pair.

    """
    stereo = StereoCalibration(load_camera_info(left_path), load_camera_info(right_path))
    try:
        stereo.validate()
    except ValueError as exc:
        raise ValueError(f'{left_path} + {right_path}: {exc}') from exc
    return stereo


def ideal_stereo(width: int, height: int, focal_px: float, baseline_m: float,
                 names: tuple[str, str] = ('stereo_left', 'stereo_right')) -> StereoCalibration:
    """Return a rectified, distortion-free pair with the principal point at the centre."""
    K = np.array([[focal_px, 0.0, (width - 1) / 2], [0.0, focal_px, (height - 1) / 2],
                  [0.0, 0.0, 1.0]])
    P_left = np.hstack([K, np.zeros((3, 1))])
    P_right = P_left.copy()
    P_right[0, 3] = -focal_px * baseline_m

    def camera(name: str, P: FloatArray) -> CameraCalibration:
        return CameraCalibration(width, height, name, K.copy(), np.zeros(5), 'plumb_bob',
                                 np.eye(3), P)

    return StereoCalibration(camera(names[0], P_left), camera(names[1], P_right))


def roi_of(info: Any) -> tuple[int, int, int, int]:
    """(x_offset, y_offset, width, height) of a CameraInfo's ROI (rclpy or rosbags message)."""
    roi = info.roi
    return int(roi.x_offset), int(roi.y_offset), int(roi.width), int(roi.height)


def binning_and_roi(binning_x: int, binning_y: int,
                    roi: tuple[int, int, int, int] = (0, 0, 0, 0)) -> FloatArray:
    """The 3x3 map from full-sensor pixels to those of an image cropped to ``roi``, then binned.

    CameraInfo gives K and P of the full sensor; a driver delivering a region of interest
    (x_offset, y_offset, width, height) and/or binned pixels says so in ``roi`` and
    ``binning_x``/``binning_y`` (0 or 1: none). Left-multiplied onto K or P it gives the
    delivered image's, as image_geometry computes them (the offset first, then the binning).
    """
    bx, by = max(int(binning_x), 1), max(int(binning_y), 1)
    return np.array([[1.0 / bx, 0.0, -roi[0] / bx], [0.0, 1.0 / by, -roi[1] / by],
                     [0.0, 0.0, 1.0]])


def roi_in_sensor(width: int, height: int,
                  roi: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    """(x, y, width, height) of a CameraInfo's region of interest; all zeros: the whole sensor.

    Raises:
        ValueError: the region leaves the ``width`` x ``height`` sensor or is empty.

    """
    x, y, roi_width, roi_height = (int(v) for v in roi)
    if roi_width == 0 and roi_height == 0 and x == 0 and y == 0:
        roi_width, roi_height = int(width), int(height)
    if x < 0 or y < 0 or roi_width <= 0 or roi_height <= 0 or x + roi_width > width \
            or y + roi_height > height:
        raise ValueError(f'CameraInfo roi {(x, y, roi_width, roi_height)} is not inside the '
                         f'{width}x{height} sensor')
    return x, y, roi_width, roi_height


def delivered_projection(width: int, height: int, p: Any, binning_x: int = 0,
                         binning_y: int = 0, roi: tuple[int, int, int, int] = (0, 0, 0, 0),
                         ) -> tuple[FloatArray, tuple[int, int] | None]:
    """P of the image a CameraInfo describes, and that image's (width, height).

    P is given for the full sensor; with binning or a region of interest it is mapped as
    image_geometry maps it (:func:`binning_and_roi`). A CameraInfo without a size (0 x 0) has
    no sensor to check the region against: its offsets are taken as they are, and the size is
    None.

    Raises:
        ValueError: p does not hold 12 values, or the region leaves the sensor.

    """
    values = np.asarray(p, dtype=np.float64).reshape(-1)
    if values.size != 12:
        raise ValueError(f'CameraInfo p holds {values.size} values, expected 12')
    P: FloatArray = values.reshape(3, 4)
    bx, by = max(int(binning_x), 1), max(int(binning_y), 1)
    size: tuple[int, int] | None = None
    if int(width) <= 0 or int(height) <= 0:
        x, y, roi_width, roi_height = (int(v) for v in roi)
    else:
        x, y, roi_width, roi_height = roi_in_sensor(int(width), int(height), roi)
        size = (roi_width // bx, roi_height // by)
    if (bx, by) != (1, 1) or x or y:
        P = binning_and_roi(bx, by, (x, y, roi_width, roi_height)) @ P
    return P, size


def calibration_from_fields(width: int, height: int, camera_name: str, distortion_model: str,
                            d: Any, k: Any, r: Any, p: Any, binning_x: int = 0,
                            binning_y: int = 0,
                            roi: tuple[int, int, int, int] = (0, 0, 0, 0)) -> CameraCalibration:
    """Build (without validating) from sensor_msgs/CameraInfo fields (d, k, r, p flat).

    With binning or a region of interest the result is the calibration of the delivered
    image (see :func:`binning_and_roi`; a ROI of zeros is the whole sensor).

    Raises:
        ValueError: k, r or p have the wrong number of values, or the ROI leaves the sensor.

    """
    def matrix(values: Any, rows: int, cols: int, label: str) -> FloatArray:
        array = np.asarray(values, dtype=np.float64).reshape(-1)
        if array.size != rows * cols:
            raise ValueError(f'CameraInfo {label} holds {array.size} values, expected '
                             f'{rows * cols}')
        return array.reshape(rows, cols)

    K, P = matrix(k, 3, 3, 'k'), matrix(p, 3, 4, 'p')
    width, height = int(width), int(height)
    x, y, roi_width, roi_height = roi_in_sensor(width, height, roi)
    bx, by = max(int(binning_x), 1), max(int(binning_y), 1)
    if (bx, by) != (1, 1) or (x, y, roi_width, roi_height) != (0, 0, width, height):
        reduce = binning_and_roi(bx, by, (x, y, roi_width, roi_height))
        K, P = reduce @ K, reduce @ P
        width, height = roi_width // bx, roi_height // by
    return CameraCalibration(width, height, camera_name, K,
                             np.asarray(d, dtype=np.float64).reshape(-1),
                             distortion_model_name(distortion_model), matrix(r, 3, 3, 'r'), P)
