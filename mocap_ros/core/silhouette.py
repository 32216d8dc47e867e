"""Relevant disparities and the person's silhouette (paper section 2.1, Fig. 2c-d).

Only disparities within the band that ``reach_m`` (a stretched arm) in front of and behind the
face correspond to can belong to the person; the silhouette is the connected component of that
band mask that holds the face. Connected components run on a mask downsampled by
``2 ** levels`` (as deep as keeps the face ``coarse_face_px`` wide, at most
``downsample_levels``, so the cost does not grow with the resolution) and closed
morphologically, which both speeds them up and bridges
the small holes that invalid disparities leave inside the body.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from mocap_ros.core.face import Box

UInt8Image = npt.NDArray[np.uint8]


#: A component joining the silhouette must have a disparity this many times the face's (10 %
#: nearer): a hand held towards the camera, not something at the person's depth beside them.
ATTACH_NEARER = 1.1


@dataclass(frozen=True)
class SilhouetteParams:
    """Settings of the band and the silhouette.

    Attributes:
        reach_m: depth either side of the face that the person can occupy (arm reach).
        min_depth_m: the band's near limit never comes closer to the camera than this.
        downsample_levels: the component search runs at ``1 / 2 ** levels`` resolution, with
            ``levels`` at most this...
        coarse_face_px: ...and the face at least this wide there.
        close_px: side of the closing kernel at that resolution (0 or 1: no closing).
        attach_gap_face_widths: a band component this close to the face's (in face widths),
        attach_max_area_faces: no larger than this many face boxes (0: none joins) and
            :data:`ATTACH_NEARER` nearer than the face joins the silhouette: a hand whose
            forearm points at the camera, a surface so slanted that the block matcher leaves
            it unmatched, is cut off from the body; an object beside the person is not nearer.

    """

    reach_m: float = 1.0
    min_depth_m: float = 0.3
    downsample_levels: int = 2
    coarse_face_px: float = 12.0
    close_px: int = 3
    attach_gap_face_widths: float = 1.5
    attach_max_area_faces: float = 3.0


@dataclass(frozen=True)
class Silhouette:
    """The person's silhouette.

    Attributes:
        mask: full-resolution mask, 255 inside (band pixels of the face's component).
        band: ``(d_min, d_max)`` disparity band in pixels.
        bbox: bounding box of the silhouette.
        area_px: silhouette pixels at full resolution.

    """

    mask: UInt8Image
    band: tuple[float, float]
    bbox: Box
    area_px: int


def disparity_band(
    face_depth_m: float, focal_px: float, baseline_m: float, reach_m: float, min_depth_m: float
) -> tuple[float, float]:
    """Return ``(d_min, d_max)``: disparities of depths ``Z_face -/+ reach_m``.

    ``d_min = f T / (Z + reach)``, ``d_max = f T / max(Z - reach, min_depth_m)``.
    """
    if not (face_depth_m > 0.0 and focal_px > 0.0 and baseline_m > 0.0):
        raise ValueError('face depth, focal length and baseline must be positive')
    ft = focal_px * baseline_m
    return ft / (face_depth_m + reach_m), ft / max(face_depth_m - reach_m, min_depth_m)


def band_mask(disparity: npt.NDArray[np.float32], band: tuple[float, float]) -> UInt8Image:
    """Return 255 where ``d_min <= disparity <= d_max`` (non-finite is never inside)."""
    return cv2.inRange(disparity, band[0], band[1])  # type: ignore[return-value]


def extract_silhouette(
    disparity: npt.NDArray[np.float32],
    band: tuple[float, float],
    face: Box,
    params: SilhouetteParams,
) -> Silhouette | None:
    """Return the connected component of the band mask that holds the face, or None.

    The component chosen is the one covering most of the face box at the coarse resolution.
    """
    full = band_mask(disparity, band)
    height, width = full.shape
    levels = 0
    if params.downsample_levels > 0 and face.w > params.coarse_face_px:
        levels = int(min(params.downsample_levels, np.log2(face.w / params.coarse_face_px)))
    scale = 2**levels
    small = full
    for _ in range(levels):
        small = cv2.pyrDown(small)  # type: ignore[assignment]
    if levels:
        # A coarse pixel is in the band when most of its footprint is.
        small = cv2.threshold(small, 127, 255, cv2.THRESH_BINARY)[1]  # type: ignore[assignment]
    if params.close_px > 1:
        kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (params.close_px,) * 2)
        small = cv2.morphologyEx(small, cv2.MORPH_CLOSE, kernel)  # type: ignore[assignment]
    count, labels, stats, _ = cv2.connectedComponentsWithStats(small, connectivity=8)
    if count <= 1:
        return None
    face_small = Box(face.x / scale, face.y / scale, face.w / scale, face.h / scale)
    slices = face_small.clipped_slices(small.shape[1], small.shape[0])
    if slices is None:
        return None
    votes = np.bincount(labels[slices].ravel(), minlength=count)
    votes[0] = 0
    label = int(np.argmax(votes))
    if votes[label] == 0:
        return None
    component = (labels == label).astype(np.uint8) * 255
    joined = _attached(np.asarray(labels, np.int32), np.asarray(stats, np.int32), label,
                       component, face_small, params, disparity, band, scale)
    if joined:
        component[np.isin(labels, joined)] = 255
    chosen = [label, *joined]
    x0 = int(min(stats[k, cv2.CC_STAT_LEFT] for k in chosen))
    y0 = int(min(stats[k, cv2.CC_STAT_TOP] for k in chosen))
    x1 = int(max(stats[k, cv2.CC_STAT_LEFT] + stats[k, cv2.CC_STAT_WIDTH] for k in chosen))
    y1 = int(max(stats[k, cv2.CC_STAT_TOP] + stats[k, cv2.CC_STAT_HEIGHT] for k in chosen))
    x, y, w, h = x0, y0, x1 - x0, y1 - y0
    area = int(sum(stats[k, cv2.CC_STAT_AREA] for k in chosen))
    if levels:
        # The coarse rim loses partly covered pixels; grown by one coarse pixel and cut by the
        # full-resolution band mask, the component gets them back.
        component = cv2.dilate(component, np.ones((3, 3), np.uint8))
        component = cv2.resize(
            component, (width, height), interpolation=cv2.INTER_NEAREST
        )
    mask: UInt8Image = cv2.bitwise_and(component, full)  # type: ignore[assignment]
    bbox = Box(float(x * scale), float(y * scale), float(w * scale), float(h * scale))
    return Silhouette(mask=mask, band=band, bbox=bbox, area_px=area * scale**2)


def _attached(labels: npt.NDArray[np.int32], stats: npt.NDArray[np.int32], label: int,
              component: UInt8Image, face: Box, params: SilhouetteParams,
              disparity: npt.NDArray[np.float32], band: tuple[float, float],
              scale: int) -> list[int]:
    """Labels of the small, nearer band components within the attach gap of ``label``.

    ``face`` is at the coarse resolution of ``labels``, ``scale`` full pixels a coarse one.
    """
    gap = int(np.ceil(params.attach_gap_face_widths * face.w))
    max_area = params.attach_max_area_faces * face.w * face.h
    if gap <= 0 or max_area <= 0.0:
        return []
    small = [k for k in range(1, len(stats))
             if k != label and stats[k, cv2.CC_STAT_AREA] <= max_area]
    if not small:
        return []
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * gap + 1,) * 2)
    near = cv2.dilate(component, kernel) > 0
    touching = set(np.unique(labels[near]).tolist())
    candidates = [k for k in small if k in touching]
    if not candidates:
        return []
    coarse = disparity[::scale, ::scale][: labels.shape[0], : labels.shape[1]]
    face_slices = face.clipped_slices(labels.shape[1], labels.shape[0])
    face_disparity = _band_median(coarse[face_slices] if face_slices else coarse[:0], band)
    if face_disparity is None:
        return []
    return [k for k in candidates
            if (d := _band_median(coarse[labels == k], band)) is not None
            and d >= ATTACH_NEARER * face_disparity]


def _band_median(values: npt.NDArray[np.float32], band: tuple[float, float]) -> float | None:
    inside = values[(values >= band[0]) & (values <= band[1])]
    return float(np.median(inside)) if inside.size else None
