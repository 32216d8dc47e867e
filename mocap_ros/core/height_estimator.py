"""Person height and model scale ratio from the head point (paper section 3.4).

The head centre's height above the floor follows from the camera's placement (height above the
floor and downward pitch). A standing person's head centre sits at the model's
``hip_height_standing + head_center[z]`` (for 1.70 m) scaled by the ratio; a seated person's at
``seat_height + hip_above_seat + head_center[z]`` scaled likewise above the seat. The ratio is
the median of a window of per-frame ratios after rejecting outliers by the median absolute
deviation, and is only reported once enough samples agree; it is clamped to a plausible human
height range.
"""

from __future__ import annotations

import math
import statistics
from collections import deque
from typing import Literal

import numpy as np
import numpy.typing as npt

from mocap_ros.core.body_model import MODEL_HEIGHT_M, BodyDimensions
from mocap_ros.core.root_estimator import camera_up

FloatArray = npt.NDArray[np.float64]
Posture = Literal['standing', 'seated']

#: Median absolute deviation to standard deviation for normally distributed samples.
_MAD_TO_SIGMA = 1.4826


class HeightEstimator:
    """Robust running estimate of the person's height and the model scale ratio.

    Args:
        model: unscaled model dimensions (its ``height`` is the model height, 1.70 m).
        camera_height_m: optical centre height above the floor.
        camera_pitch_rad: downward pitch of the optical axis (0 = level).
        posture: ``'standing'`` or ``'seated'``.
        seat_height_m: seat height above the floor (seated posture only).
        window: number of recent samples the estimate uses.
        min_samples: accepted samples needed before the first estimate.
        outlier_mads: samples farther than this many (scaled) MADs from the median are ignored.
        min_height_m: lower clamp of the height estimate.
        max_height_m: upper clamp of the height estimate.
        max_distance_m: head points farther than this from the camera are rejected as absurd.

    """

    def __init__(
        self,
        model: BodyDimensions,
        camera_height_m: float,
        camera_pitch_rad: float = 0.0,
        posture: Posture = 'standing',
        seat_height_m: float = 0.45,
        window: int = 60,
        min_samples: int = 10,
        outlier_mads: float = 3.0,
        min_height_m: float = 1.0,
        max_height_m: float = 2.2,
        max_distance_m: float = math.inf,
    ) -> None:
        if posture not in ('standing', 'seated'):
            raise ValueError(f"posture must be 'standing' or 'seated', got {posture!r}")
        if window < 1 or not 1 <= min_samples <= window:
            raise ValueError(f'need window >= 1 and 1 <= min_samples <= window, got '
                             f'{window}, {min_samples}')
        if not 0.0 < min_height_m < max_height_m:
            raise ValueError(f'bad height range [{min_height_m}, {max_height_m}]')
        self._up = camera_up(camera_pitch_rad)
        self._camera_height = camera_height_m
        self._posture = posture
        self._seat_height = seat_height_m
        self._min_samples = min_samples
        self._outlier_mads = outlier_mads
        self._model_height = model.height
        self._min_ratio = min_height_m / model.height
        self._max_ratio = max_height_m / model.height
        head_above_hips = float(model.head_center[2])
        if posture == 'standing':
            self._model_head_height = model.hip_height_standing + head_above_hips
            self._base = 0.0
        else:
            self._model_head_height = model.hip_above_seat + head_above_hips
            self._base = seat_height_m
        self._max_distance = float(max_distance_m)
        self._samples: deque[float] = deque(maxlen=window)
        self._ratio: float | None = None
        self._unclamped: float | None = None
        self.rejected = 0

    def head_height(self, head_camera: FloatArray) -> float:
        """Height of a camera-frame point above the floor, in metres."""
        return self._camera_height + float(np.asarray(head_camera, dtype=np.float64) @ self._up)

    def sample_ratio(self, head_camera: FloatArray) -> float:
        """Scale ratio this one head point implies (not clamped)."""
        return (self.head_height(head_camera) - self._base) / self._model_head_height

    def add(self, head_camera: FloatArray) -> float | None:
        """Fold in one head point; return the current ratio (None before enough samples).

        Points that are not finite, behind the camera, farther than ``max_distance_m``, or
        imply a height far outside the plausible range are rejected outright (counted in
        :attr:`rejected`).
        """
        head = np.asarray(head_camera, dtype=np.float64)
        if (head.shape != (3,) or not np.all(np.isfinite(head)) or head[2] <= 0.0
                or float(np.linalg.norm(head)) > self._max_distance):
            self.rejected += 1
            return self._ratio
        ratio = self.sample_ratio(head)
        if not 0.5 * self._min_ratio <= ratio <= 1.5 * self._max_ratio:
            self.rejected += 1
            return self._ratio
        self._samples.append(ratio)
        self._ratio = self._estimate()
        return self._ratio

    def _estimate(self) -> float | None:
        if len(self._samples) < self._min_samples:
            return self._ratio
        # Pure Python: for a window of tens of samples it is several times cheaper than numpy's
        # per-call overhead, and this runs once per head point.
        values = list(self._samples)
        median = statistics.median(values)
        spread = _MAD_TO_SIGMA * statistics.median([abs(v - median) for v in values])
        # A floor on the spread: a few millimetres of quantised depth must not reject all.
        limit = self._outlier_mads * max(spread, 0.002)
        inliers = [v for v in values if abs(v - median) <= limit]
        if len(inliers) < self._min_samples:
            return self._ratio
        self._unclamped = float(statistics.median(inliers))
        return min(max(self._unclamped, self._min_ratio), self._max_ratio)

    @property
    def samples(self) -> int:
        """Head samples in the window."""
        return len(self._samples)

    @property
    def ratio(self) -> float | None:
        """Current scale ratio (height / model height), or None before the first estimate."""
        return self._ratio

    @property
    def height_m(self) -> float | None:
        """Current height estimate in metres, or None before the first estimate."""
        return None if self._ratio is None else self._ratio * self._model_height

    @property
    def clamped_from_m(self) -> float | None:
        """The height the samples say when the estimate was clamped to the range, else None.

        A clamped estimate most often means that the camera's height, pitch or the posture
        set for the estimator are not the rig's.
        """
        if self._unclamped is None or self._ratio is None or self._unclamped == self._ratio:
            return None
        return self._unclamped * self._model_height

    def reset(self) -> None:
        """Drop every sample and the estimate."""
        self._samples.clear()
        self._ratio = None
        self._unclamped = None


def ratio_from_height(height_m: float) -> float:
    """Scale ratio of a person ``height_m`` tall (paper equation 2)."""
    return height_m / MODEL_HEIGHT_M
