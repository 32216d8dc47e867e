"""Face detection (paper section 4): Viola-Jones with OpenCV's bundled frontal-face cascade.

When the head is tracked the cascade searches only a window around the predicted face, resized
so the face is about ``roi_face_px`` wide and with a narrow band of window sizes, which costs a
fraction of a whole-image search. When the head is lost the whole image is searched, resized so
the smallest face of interest (``min_face_frac`` of the image width) maps to the cascade's
24-pixel window, and only every ``full_search_every`` frames, so a person-free scene is cheap.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

CASCADE_FILE = 'haarcascade_frontalface_default.xml'
#: The cascade's training window (pixels): no smaller face can be found.
CASCADE_WINDOW_PX = 24


@dataclass(frozen=True)
class Box:
    """An axis-aligned image rectangle in pixels (``x``, ``y`` top-left, ``w``, ``h`` size)."""

    x: float
    y: float
    w: float
    h: float

    @property
    def center(self) -> tuple[float, float]:
        """Return the centre ``(u, v)`` in pixel coordinates (pixel centres at integers)."""
        return self.x + 0.5 * self.w - 0.5, self.y + 0.5 * self.h - 0.5

    @property
    def area(self) -> float:
        """Return ``w * h``."""
        return self.w * self.h

    def shifted(self, du: float, dv: float) -> Box:
        """Return the box moved by ``(du, dv)``."""
        return Box(self.x + du, self.y + dv, self.w, self.h)

    def scaled_about_center(self, factor: float) -> Box:
        """Return the box grown (``factor`` > 1) or shrunk about its centre."""
        w, h = self.w * factor, self.h * factor
        return Box(self.x + 0.5 * (self.w - w), self.y + 0.5 * (self.h - h), w, h)

    def clipped_slices(self, width: int, height: int) -> tuple[slice, slice] | None:
        """Return ``(rows, cols)`` slices of the box inside a ``width`` x ``height`` image."""
        x0, y0 = max(0, int(np.floor(self.x))), max(0, int(np.floor(self.y)))
        x1 = min(width, int(np.ceil(self.x + self.w)))
        y1 = min(height, int(np.ceil(self.y + self.h)))
        if x1 <= x0 or y1 <= y0:
            return None
        return slice(y0, y1), slice(x0, x1)

    def iou(self, other: Box) -> float:
        """Return the intersection over union with ``other``."""
        ix = max(0.0, min(self.x + self.w, other.x + other.w) - max(self.x, other.x))
        iy = max(0.0, min(self.y + self.h, other.y + other.h) - max(self.y, other.y))
        inter = ix * iy
        union = self.area + other.area - inter
        return inter / union if union > 0.0 else 0.0


@dataclass(frozen=True)
class FaceParams:
    """Settings of :class:`FaceDetector`.

    Attributes:
        scale_factor: cascade pyramid step.
        min_neighbors: cascade detections needed to accept a face.
        min_face_frac: smallest face searched while lost, as a fraction of the image width.
        full_search_every: while lost, search the whole image only every this many frames.
        roi_margin: the tracked search window is the predicted face grown by this factor.
        roi_face_px: the tracked window is resized so the face is about this wide.
        size_tolerance: faces in the tracked window may be this factor smaller or larger.

    """

    scale_factor: float = 1.1
    min_neighbors: int = 4
    min_face_frac: float = 0.075
    full_search_every: int = 3
    roi_margin: float = 2.0
    roi_face_px: float = 30.0
    size_tolerance: float = 1.3


def load_cascade() -> cv2.CascadeClassifier:
    """Return OpenCV's bundled frontal-face Haar cascade.

    Raises:
        FileNotFoundError: the cascade file is missing from this OpenCV.

    """
    path = str(cv2.data.haarcascades) + CASCADE_FILE  # type: ignore[attr-defined]
    cascade = cv2.CascadeClassifier(path)
    if cascade.empty():
        raise FileNotFoundError(f'cannot load the face cascade {path}')
    return cascade


def _largest(boxes: Sequence[Sequence[int]], scale: float, dx: float, dy: float) -> Box | None:
    if len(boxes) == 0:
        return None
    x, y, w, h = (float(v) for v in max(boxes, key=lambda b: int(b[2]) * int(b[3])))
    return Box(dx + x / scale, dy + y / scale, w / scale, h / scale)


class FaceDetector:
    """Viola-Jones face search, near the tracked face or over the whole image."""

    def __init__(self, params: FaceParams) -> None:
        self.params = params
        self._cascade = load_cascade()
        self._lost_frames = 0

    def detect_full(self, grey: npt.NDArray[np.uint8]) -> Box | None:
        """Search the whole image; return the largest face or None."""
        p = self.params
        height, width = grey.shape[:2]
        scale = min(1.0, CASCADE_WINDOW_PX / max(1.0, p.min_face_frac * width))
        image: cv2.typing.MatLike = grey
        if scale < 1.0:
            size = (max(1, round(width * scale)), max(1, round(height * scale)))
            image = cv2.resize(grey, size, interpolation=cv2.INTER_AREA)
            scale = size[0] / width
        boxes = self._cascade.detectMultiScale(
            image, p.scale_factor, p.min_neighbors, minSize=(CASCADE_WINDOW_PX,) * 2
        )
        return _largest(boxes, scale, 0.0, 0.0)

    def detect_near(self, grey: npt.NDArray[np.uint8], predicted: Box) -> Box | None:
        """Search a window around ``predicted`` for a face of about its size."""
        p = self.params
        height, width = grey.shape[:2]
        slices = predicted.scaled_about_center(p.roi_margin).clipped_slices(width, height)
        if slices is None:
            return None
        rows, cols = slices
        roi = grey[rows, cols]
        face_px = max(predicted.w, 1.0)
        # The smallest accepted face must still fill the cascade window.
        target_px = max(p.roi_face_px, CASCADE_WINDOW_PX * p.size_tolerance)
        scale = target_px / face_px
        size = (max(1, round(roi.shape[1] * scale)), max(1, round(roi.shape[0] * scale)))
        scale_x = size[0] / roi.shape[1]
        min_px = int(np.floor(face_px * scale_x / p.size_tolerance))
        max_px = int(np.ceil(face_px * scale_x * p.size_tolerance))
        if min(size) < min_px:
            return None
        interpolation = cv2.INTER_AREA if scale < 1.0 else cv2.INTER_LINEAR
        image = cv2.resize(roi, size, interpolation=interpolation)
        boxes = self._cascade.detectMultiScale(
            image, p.scale_factor, p.min_neighbors, minSize=(min_px, min_px),
            maxSize=(max_px, max_px),
        )
        return _largest(boxes, scale_x, float(cols.start), float(rows.start))

    def find(self, grey: npt.NDArray[np.uint8], predicted: Box | None) -> Box | None:
        """Return the face for this frame: near ``predicted`` if given, else a full search.

        While lost, the full search runs on the first lost frame and then every
        ``full_search_every`` frames; in between None is returned without searching.
        """
        if predicted is not None:
            self._lost_frames = 0
            return self.detect_near(grey, predicted)
        due = self._lost_frames % max(1, self.params.full_search_every) == 0
        self._lost_frames += 1
        if not due:
            return None
        face = self.detect_full(grey)
        if face is not None:
            self._lost_frames = 0
        return face
