"""Accuracy of a disparity map against ground truth (Middlebury's bad-pixel rates).

A pixel is scored where the matcher gave a disparity and the truth is known; it is bad when
the two differ by more than a threshold. Density is the share of known pixels scored. The
confidence map is judged by the same rate on its more and its less confident half: a useful
confidence puts the errors in the second.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

FloatImage = npt.NDArray[Any]
Mask = npt.NDArray[np.bool_]

#: Error thresholds, px, of the bad-pixel rates (Middlebury reports 0.5 to 4).
THRESHOLDS_PX = (1.0, 2.0)


@dataclass(frozen=True)
class DisparityScores:
    """Figures of one disparity map.

    Attributes:
        known: pixels with a true disparity.
        scored: of those, pixels with an estimate.
        density: scored / known.
        bad_rates: threshold (px) -> share of scored pixels off by more than it.
        mean_abs_error_px: mean |estimate - truth| over the scored pixels.
        rms_error_px: root mean square of the same.
        bad_2px_confident_half: the 2 px rate on the more confident half of the scored pixels.
        bad_2px_other_half: and on the less confident half.

    """

    known: int
    scored: int
    density: float
    bad_rates: dict[float, float]
    mean_abs_error_px: float
    rms_error_px: float
    bad_2px_confident_half: float | None
    bad_2px_other_half: float | None

    def as_dict(self) -> dict[str, Any]:
        """JSON-able figures (threshold keys as strings)."""
        out = asdict(self)
        out['bad_rates'] = {f'{k:g}px': v for k, v in self.bad_rates.items()}
        return out


def truth_from_image(values: FloatImage, scale: float) -> tuple[FloatImage, Mask]:
    """Turn a ground-truth image into disparities in px and a mask of the known pixels.

    Args:
        values: the file's values (e.g. a PNG's integers or a PFM's floats).
        scale: px per file unit (Middlebury 2005/2006 PNG: 1 at full size; KITTI: 1/256).

    Unknown pixels are 0 or not finite, as both conventions mark them.

    Raises:
        ValueError: not a single-channel image, or a scale that is not positive and finite.

    """
    if values.ndim != 2:
        raise ValueError(f'ground truth must be one channel, got shape {values.shape}')
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f'the truth scale must be a positive finite number, got {scale}')
    truth = values.astype(np.float32) * np.float32(scale)
    known = np.isfinite(truth) & (truth > 0)
    return np.where(known, truth, 0.0).astype(np.float32), known


def score_disparity(disparity: FloatImage, valid: Mask, truth: FloatImage, known: Mask,
                    confidence: FloatImage | None = None) -> DisparityScores:
    """Score ``disparity`` (px, valid where ``valid``) against ``truth`` where ``known``.

    Raises:
        ValueError: the arrays differ in shape, or no pixel is known.

    """
    shapes = {a.shape for a in (disparity, valid, truth, known)}
    if confidence is not None:
        shapes.add(confidence.shape)
    if len(shapes) != 1:
        raise ValueError(f'disparity, truth and confidence differ in size: {sorted(shapes)}')
    known_count = int(known.sum())
    if known_count == 0:
        raise ValueError('the ground truth has no known pixel')
    scored = valid & known
    errors = np.abs(disparity[scored].astype(np.float64) - truth[scored])
    count = int(errors.size)

    def rate(selected: npt.NDArray[np.float64], threshold: float) -> float:
        return float((selected > threshold).mean()) if selected.size else float('nan')

    confident = other = None
    if confidence is not None and count >= 2:
        order = np.argsort(-confidence[scored], kind='stable')
        half = count // 2
        confident = rate(errors[order[:half]], 2.0)
        other = rate(errors[order[half:]], 2.0)
    return DisparityScores(
        known=known_count, scored=count, density=count / known_count,
        bad_rates={t: rate(errors, t) for t in THRESHOLDS_PX},
        mean_abs_error_px=float(errors.mean()) if count else float('nan'),
        rms_error_px=float(np.sqrt((errors ** 2).mean())) if count else float('nan'),
        bad_2px_confident_half=confident, bad_2px_other_half=other,
    )
