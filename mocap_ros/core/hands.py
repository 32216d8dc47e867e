"""Hands (paper section 2.1): the two biggest skin regions in the silhouette apart from the face.

Labels are the person's anatomical sides. The person faces the camera, so at acquisition the
person's LEFT hand is the blob on the image's RIGHT (larger ``u``), or, with one blob, the side
of the face it is on. Once tracked, labels follow the regions, not the image sides: every frame
each hand's constant-velocity prediction is matched to the coarse candidate blobs within its
search window (:mod:`mocap_ros.core.tracking`), jointly for both hands at minimum total
distance. When the hands touch or cross they form one blob; both hands may then share it, each
held at its prediction clamped into the blob with its velocity kept, so each continues on its
own path and takes the right blob again when they part. (Hands that meet and go back the way
they came are therefore swapped: the constant-velocity model cannot tell that from crossing.)

"Apart from the face" excludes a box around it that also covers skin-coloured hair above and
the neck below (:func:`head_exclusion_box`); a hand inside that box is not seen until it
leaves it.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np
import numpy.typing as npt

from mocap_ros.core.face import Box
from mocap_ros.core.tracking import (
    Blob,
    CoarseBlobs,
    Region,
    RegionTrack,
    TrackParams,
    build_pyramid,
    choose_levels,
    coarse_blobs,
    refine,
    window_region,
)

Side = Literal['left', 'right']
SIDES: tuple[Side, Side] = ('left', 'right')
UInt8Image = npt.NDArray[np.uint8]


@dataclass(frozen=True)
class HandParams:
    """Settings of :class:`HandTracker` (sizes relative to the face, so any resolution fits).

    Attributes:
        min_area_face_frac: smallest hand blob, as a fraction of the face box area.
        max_motion_face_widths: search radius around the prediction, in face widths per frame.
        face_exclusion: the face box grown by this factor in width is not a hand...
        hair_exclusion: ...nor this many face heights above it (hair)...
        neck_exclusion: ...nor this many below it (neck), see :func:`head_exclusion_box`.
        density_threshold: coarse pixels above this (0..255) are skin evidence.
        coarse_face_px: the pyramid is as deep as keeps the face this wide at the coarse level.
        max_levels: deepest pyramid level.
        max_candidates: biggest candidate blobs considered per frame.
        miss_cost: cost of leaving a tracked hand unmatched (1 = a match at the gate radius).
        share_cost: extra cost of two hands sharing one blob.
        max_merged_frames: a hand sharing the other's blob for longer than this is dropped
            (it went out of sight rather than crossed).
        track: constant-velocity track settings.

    """

    min_area_face_frac: float = 0.05
    max_motion_face_widths: float = 1.5
    face_exclusion: float = 1.8
    hair_exclusion: float = 0.6
    neck_exclusion: float = 0.6
    density_threshold: int = 64
    coarse_face_px: float = 8.0
    max_levels: int = 3
    max_candidates: int = 6
    miss_cost: float = 1.0
    share_cost: float = 0.5
    max_merged_frames: int = 15
    track: TrackParams = field(default_factory=TrackParams)


@dataclass(frozen=True)
class Hand:
    """A hand found this frame.

    Attributes:
        side: the person's anatomical side.
        region: its pixels at full resolution.
        centroid: ``(u, v)`` reported for it (the region's centroid, or while merged with the
            other hand, its clamped prediction).
        merged: whether it shares one blob with the other hand this frame.

    """

    side: Side
    region: Region
    centroid: tuple[float, float]
    merged: bool


def head_exclusion_box(face: Box, grow: float, hair: float, neck: float) -> Box:
    """Return the box around the face where skin is not a hand: face, hair and neck.

    The face box grown ``grow`` times in width, extended ``hair`` face heights above (skin
    coloured hair) and ``neck`` face heights below (the neck is skin inside the silhouette).
    """
    margin = 0.5 * (grow - 1.0) * face.w
    top = face.y - hair * face.h
    return Box(face.x - margin, top, face.w + 2.0 * margin, face.y + face.h * (1.0 + neck) - top)


def hand_evidence(skin: UInt8Image, silhouette: UInt8Image, exclude: Box) -> UInt8Image:
    """Return the skin pixels inside the silhouette and outside ``exclude``."""
    evidence: UInt8Image = cv2.bitwise_and(skin, silhouette)  # type: ignore[assignment]
    slices = exclude.clipped_slices(skin.shape[1], skin.shape[0])
    if slices is not None:
        evidence[slices] = 0
    return evidence


def _distance_to_box(point: tuple[float, float], box: Box) -> float:
    du = max(box.x - point[0], 0.0, point[0] - (box.x + box.w - 1.0))
    dv = max(box.y - point[1], 0.0, point[1] - (box.y + box.h - 1.0))
    return float(np.hypot(du, dv))


class HandTracker:
    """Finds, labels and tracks both hands over frames."""

    def __init__(self, params: HandParams) -> None:
        self.params = params
        self.tracks: dict[Side, RegionTrack] = {s: RegionTrack(params.track) for s in SIDES}
        self.acquired: set[Side] = set()
        self._merged_frames: dict[Side, int] = {s: 0 for s in SIDES}

    def reset(self) -> None:
        """Drop both hands (the person was lost)."""
        for track in self.tracks.values():
            track.active = False

    def coast(self) -> None:
        """No evidence this frame (no silhouette): both hands coast and are not found."""
        self.acquired = set()
        for track in self.tracks.values():
            if track.active:
                track.coast()

    def update(self, evidence: UInt8Image, face: Box) -> dict[Side, Hand | None]:
        """Return both hands for this frame from the hand evidence mask.

        ``self.acquired`` afterwards holds the sides (re-)acquired by detection this frame.
        """
        p = self.params
        face_w = max(face.w, 1.0)
        levels = choose_levels(face_w, p.coarse_face_px, p.max_levels)
        candidates = coarse_blobs(
            build_pyramid(evidence, levels), p.min_area_face_frac * face.area,
            p.density_threshold,
        )
        blobs = candidates.blobs[: p.max_candidates]
        gate = p.max_motion_face_widths * face_w
        result: dict[Side, Hand | None] = {'left': None, 'right': None}
        assignment = self._assign(blobs, gate)
        used: set[int] = set()
        for side, blob in assignment.items():
            track = self.tracks[side]
            if blob is None:
                track.coast()
                continue
            used.add(blob.label)
            shared = sum(1 for b in assignment.values() if b is blob) > 1
            result[side] = self._measure(side, track, evidence, candidates, blob, shared)
        self.acquired = set()
        lost = [s for s in SIDES if not self.tracks[s].active]
        if lost:
            free = [b for b in blobs if b.label not in used]
            self._acquire(lost, free, face, evidence, candidates, result)
        return result

    def _assign(self, blobs: list[Blob], gate: float) -> dict[Side, Blob | None]:
        p = self.params
        active = [s for s in SIDES if self.tracks[s].active]
        if not active:
            return {}
        predictions = {s: self.tracks[s].predict() for s in active}
        options: dict[Side, list[tuple[Blob | None, float]]] = {}
        for side in active:
            choices: list[tuple[Blob | None, float]] = [(None, p.miss_cost)]
            for blob in blobs:
                distance = _distance_to_box(predictions[side], blob.bbox)
                if distance <= gate:
                    centre = np.hypot(*np.subtract(predictions[side], blob.centroid))
                    choices.append((blob, 0.5 * (distance + float(centre) / 2.0) / gate))
            options[side] = choices
        best: dict[Side, Blob | None] = {}
        best_cost = np.inf
        for combo in itertools.product(*(options[s] for s in active)):
            cost = sum(c for _, c in combo)
            matched = [b.label for b, _ in combo if b is not None]
            if len(matched) != len(set(matched)):
                cost += p.share_cost
            if cost < best_cost:
                best_cost = cost
                best = {s: b for s, (b, _) in zip(active, combo, strict=True)}
        return best

    def _measure(
        self,
        side: Side,
        track: RegionTrack,
        evidence: UInt8Image,
        candidates: CoarseBlobs,
        blob: Blob,
        shared: bool,
    ) -> Hand | None:
        if not shared:
            self._merged_frames[side] = 0
        elif self._merged_frames[side] >= self.params.max_merged_frames:
            track.coast()
            return None
        if shared:
            self._merged_frames[side] += 1
            u, v = track.predict()
            box = blob.bbox
            clamped = (
                float(np.clip(u, box.x, box.x + box.w - 1.0)),
                float(np.clip(v, box.y, box.y + box.h - 1.0)),
            )
            w, h = track.size
            window = Box(clamped[0] + 0.5 - 0.5 * w, clamped[1] + 0.5 - 0.5 * h, w, h)
            region = window_region(evidence, window)
            if region is None:
                track.coast()
                return None
            track.hold(clamped)
            return Hand(side=side, region=region, centroid=clamped, merged=True)
        region = refine(evidence, candidates, blob)
        if region is None:
            track.coast()
            return None
        track.update(region.centroid, (region.bbox.w, region.bbox.h))
        return Hand(side=side, region=region, centroid=region.centroid, merged=False)

    def _acquire(
        self,
        lost: list[Side],
        free: list[Blob],
        face: Box,
        evidence: UInt8Image,
        candidates: CoarseBlobs,
        result: dict[Side, Hand | None],
    ) -> None:
        face_u = face.center[0]
        if len(lost) == 2:
            picked = free[:2]
            if len(picked) == 2:
                # Person's left hand is on the image's right.
                right, left = sorted(picked, key=lambda b: b.centroid[0])
                pairs: list[tuple[Side, Blob]] = [('left', left), ('right', right)]
            elif len(picked) == 1:
                side: Side = 'left' if picked[0].centroid[0] > face_u else 'right'
                pairs = [(side, picked[0])]
            else:
                pairs = []
        else:
            side = lost[0]
            other = self.tracks['right' if side == 'left' else 'left']
            other_u = other.position[0]
            # A re-acquired hand must lie on its own side of the tracked one.
            fitting = [
                b for b in free if (b.centroid[0] > other_u) == (side == 'left')
            ]
            pairs = [(side, fitting[0])] if fitting else []
        for side, blob in pairs:
            region = refine(evidence, candidates, blob)
            if region is None:
                continue
            self.tracks[side].start(region.centroid, (region.bbox.w, region.bbox.h))
            self._merged_frames[side] = 0
            self.acquired.add(side)
            result[side] = Hand(side=side, region=region, centroid=region.centroid, merged=False)
