"""Face detection (paper section 4): Viola-Jones with OpenCV's bundled frontal-face cascade.

When the head is tracked the cascade searches only a window around the predicted face, resized
so the face is about ``roi_face_px`` wide and with a narrow band of window sizes, which costs a
fraction of a whole-image search. When the head is lost, every frame the cascade looks around the
few biggest skin-coloured blobs at least a face wide (:func:`skin_face_candidates`), which
finds a face that comes into view within a frame or two at the cost of a tracked search per
blob; and every ``full_search_every`` frames it searches the whole image, resized so the
smallest face of interest maps to the cascade's 24-pixel window, in case the skin model misses
the face. The smallest face of interest is ``min_face_frac`` of the image width, or, when the
camera's focal length is known, the face at ``max_distance_m`` if that is smaller: at 320x240
the fraction gives the cascade's 24 pixels, but at 1920x1080 it would be 144 pixels, and a
face 2 m from a 1080p camera is about 100. The whole-image search costs tens of
milliseconds on a textured 320x240 scene, hence its low rate.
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
#: Width of the cascade's face box on an adult head, metres (brow to chin, cheek to cheek).
FACE_BOX_WIDTH_M = 0.15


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
        tracked_min_neighbors: the same near a tracked face: the window and the size band
            around the prediction already rule out most false faces, and a face at the edge
            of the cascade's reach (JPEG-compressed, turned a little) is kept instead of being
            lost for a few frames every time the count dips.
        min_face_frac: smallest face searched while lost, as a fraction of the image width.
        max_distance_m: with a known focal length, faces down to the size of one this far
            away are searched while lost, if smaller than ``min_face_frac`` (0: the fraction
            alone).
        max_face_frac: largest face searched while lost, as a fraction of the image width.
        full_search_every: while lost, search the whole image only every this many frames.
        skin_candidates: while lost, skin blobs searched for a face per frame (0: none).
        candidate_tolerance: size tolerance of the search around a skin blob (its width is
            only roughly the face's).
        roi_margin: the tracked search window is the predicted face grown by this factor.
        roi_face_px: the tracked window is resized so the face is about this wide; a wider
            face not found so is searched for again at its own size.
        size_tolerance: faces in the tracked window may be this factor smaller or larger.

    """

    scale_factor: float = 1.1
    min_neighbors: int = 4
    tracked_min_neighbors: int = 2
    min_face_frac: float = 0.075
    max_distance_m: float = 4.0
    max_face_frac: float = 0.5
    full_search_every: int = 10
    skin_candidates: int = 3
    candidate_tolerance: float = 1.6
    roi_margin: float = 2.0
    roi_face_px: float = 36.0
    # 1.3 lost the head of a steady, noise-free face every 20 frames: successive detections
    # drifted out of the narrower size band.
    size_tolerance: float = 1.5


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
        """Load the cascade.

        Raises:
            ValueError: the smallest face searched is larger than the largest.

        """
        if params.min_face_frac > params.max_face_frac:
            raise ValueError(f'face_min_width_frac {params.min_face_frac} is larger than '
                             f'face_max_width_frac {params.max_face_frac}')
        self.params = params
        self._cascade = load_cascade()
        self._lost_frames = 0

    def search_whole_image_next(self) -> None:
        """Make the next lost search cover the whole image, whatever ``full_search_every``."""
        self._lost_frames = 0

    def smallest_face_px(self, width: int, focal_px: float | None = None) -> float:
        """The smallest face width searched while lost in an image ``width`` wide, px."""
        p = self.params
        smallest = p.min_face_frac * width
        if focal_px is not None and focal_px > 0.0 and p.max_distance_m > 0.0:
            smallest = min(smallest, focal_px * FACE_BOX_WIDTH_M / p.max_distance_m)
        return max(float(CASCADE_WINDOW_PX), smallest)

    def detect_full(self, grey: npt.NDArray[np.uint8], focal_px: float | None = None
                    ) -> Box | None:
        """Search the whole image; return the largest face or None.

        ``focal_px`` (the rectified camera's fx) sets the smallest face searched with
        ``max_distance_m``.
        """
        p = self.params
        height, width = grey.shape[:2]
        scale = min(1.0, CASCADE_WINDOW_PX / self.smallest_face_px(width, focal_px))
        image: cv2.typing.MatLike = grey
        if scale < 1.0:
            size = (max(1, round(width * scale)), max(1, round(height * scale)))
            image = cv2.resize(grey, size, interpolation=cv2.INTER_AREA)
            scale = size[0] / width
        max_px = max(CASCADE_WINDOW_PX, int(p.max_face_frac * width * scale))
        boxes = self._cascade.detectMultiScale(
            image, p.scale_factor, p.min_neighbors, minSize=(CASCADE_WINDOW_PX,) * 2,
            maxSize=(max_px, max_px),
        )
        return _largest(boxes, scale, 0.0, 0.0)

    def detect_near(
        self, grey: npt.NDArray[np.uint8], predicted: Box, tolerance: float | None = None,
        min_neighbors: int | None = None,
    ) -> Box | None:
        """Search a window around ``predicted`` for a face of about its size.

        ``tolerance`` overrides ``size_tolerance``: faces this factor smaller or larger;
        ``min_neighbors`` overrides the parameter of that name.
        """
        p = self.params
        size_tolerance = p.size_tolerance if tolerance is None else tolerance
        height, width = grey.shape[:2]
        slices = predicted.scaled_about_center(p.roi_margin).clipped_slices(width, height)
        if slices is None:
            return None
        rows, cols = slices
        roi = grey[rows, cols]
        face_px = max(predicted.w, 1.0)
        neighbors = p.min_neighbors if min_neighbors is None else min_neighbors
        # The smallest accepted face must still fill the cascade window.
        target_px = max(p.roi_face_px, CASCADE_WINDOW_PX * size_tolerance)
        face = self._search(roi, face_px, target_px / face_px, size_tolerance, neighbors)
        if face is None and face_px > target_px:
            # Shrunk, a large face is found poorly (2 of 30 tracked searches of a 100 px face,
            # synthetic 1280x720). The cascade's own pyramid scans it more densely, at about
            # three times the cost, so only when the quick search failed.
            face = self._search(roi, face_px, 1.0, size_tolerance, neighbors)
        return None if face is None else face.shifted(float(cols.start), float(rows.start))

    def _search(self, roi: npt.NDArray[np.uint8], face_px: float, scale: float,
                size_tolerance: float, neighbors: int) -> Box | None:
        """Search ``roi`` resized by ``scale`` for a face ``face_px`` wide (within tolerance).

        Returns:
            the largest face found, in ``roi``'s pixels, or None.

        """
        image: cv2.typing.MatLike = roi
        scale_x = 1.0
        if scale != 1.0:
            size = (max(1, round(roi.shape[1] * scale)), max(1, round(roi.shape[0] * scale)))
            scale_x = size[0] / roi.shape[1]
            interpolation = cv2.INTER_AREA if scale < 1.0 else cv2.INTER_LINEAR
            image = cv2.resize(roi, size, interpolation=interpolation)
        min_px = int(np.floor(face_px * scale_x / size_tolerance))
        max_px = int(np.ceil(face_px * scale_x * size_tolerance))
        if min(image.shape[:2]) < min_px:
            return None
        boxes = self._cascade.detectMultiScale(
            image, self.params.scale_factor, neighbors, minSize=(min_px, min_px),
            maxSize=(max_px, max_px),
        )
        return _largest(boxes, scale_x, 0.0, 0.0)

    def find(
        self,
        grey: npt.NDArray[np.uint8],
        predicted: Box | None,
        skin: npt.NDArray[np.uint8] | None = None,
        focal_px: float | None = None,
    ) -> Box | None:
        """Return the face for this frame: near ``predicted`` if given, else by a lost search.

        While lost, the face is looked for around the skin blobs of ``skin`` (a 0/255 mask, if
        given) every frame, and over the whole image on the first lost frame and then every
        ``full_search_every`` frames; ``focal_px`` as for :meth:`detect_full`.
        """
        p = self.params
        if predicted is not None:
            self._lost_frames = 0
            return self.detect_near(grey, predicted, min_neighbors=p.tracked_min_neighbors)
        due = self._lost_frames % max(1, p.full_search_every) == 0
        self._lost_frames += 1
        face = None
        if skin is not None and p.skin_candidates > 0:
            min_px = self.smallest_face_px(grey.shape[1], focal_px)
            for box in skin_face_candidates(skin, min_px, p.skin_candidates):
                face = self.detect_near(grey, box, p.candidate_tolerance)
                if face is not None:
                    break
        if face is None and due:
            face = self.detect_full(grey, focal_px)
        if face is not None:
            self._lost_frames = 0
        return face


def skin_face_candidates(
    skin: npt.NDArray[np.uint8], min_face_px: float, max_count: int
) -> list[Box]:
    """Return square boxes on the tops of the biggest skin blobs at least a face wide.

    The blobs are found at half resolution; a face blob usually continues into the neck, so
    the box is as wide as the blob and as tall as it is wide, from the blob's top.
    """
    height, width = skin.shape
    small = cv2.resize(skin, ((width + 1) // 2, (height + 1) // 2), interpolation=cv2.INTER_AREA)
    binary = cv2.threshold(small, 96, 255, cv2.THRESH_BINARY)[1]
    count, _, stats, _ = cv2.connectedComponentsWithStats(binary, connectivity=8)
    boxes: list[tuple[int, Box]] = []
    for label in range(1, count):
        x, y, w, h, area = (int(v) for v in stats[label])
        # A face is at least min_face_px wide and not much wider than tall.
        if 2 * w < 0.7 * min_face_px or 2 * h < 0.7 * min_face_px or w > 2.5 * h:
            continue
        side = 2.0 * w
        boxes.append((area, Box(2.0 * x, 2.0 * y, side, side)))
    boxes.sort(key=lambda item: -item[0])
    return [box for _, box in boxes[:max_count]]
