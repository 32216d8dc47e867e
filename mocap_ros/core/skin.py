"""Skin colour (paper section 2.1): a Gaussian in CrCb learned from the face, kept up to date.

Chrominance (Cr, Cb of YCrCb) separates skin from most backgrounds largely independently of
brightness. Until a face has been seen the model is a fixed prior covering the classic skin box
(Cr 133..173, Cb 77..127); each detected face then pulls the model towards the colour of its
central pixels with a learning rate, so the model follows the person's skin tone and the
lighting without hand tuning. Segmentation is one ``cv2.calcBackProject`` through a CrCb
lookup table built from the Gaussian, and a luma gate that rejects too dark pixels, whose
chrominance is mostly noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from mocap_ros.core.face import Box

UInt8Image = npt.NDArray[np.uint8]
FloatArray = npt.NDArray[np.float64]

#: Prior: the classic CrCb skin box as a Gaussian (mean, per-axis standard deviation); its
#: 3-sigma ellipse spans about the box (Cr 133..173, Cb 77..127).
PRIOR_MEAN_CRCB = (153.0, 102.0)
PRIOR_STD_CRCB = (7.0, 8.5)
_TRIM_SIGMA2 = 9.0


@dataclass(frozen=True)
class SkinParams:
    """Settings of :class:`SkinModel`.

    Attributes:
        learning_rate: weight of each new face in the running model (0..1).
        max_sigma: Mahalanobis distance in CrCb up to which a pixel is skin.
        min_luma: darker pixels (Y below this, 0..255) are never skin.
        min_std: floor of the model's standard deviation per axis (CrCb levels), so a very
            uniform face does not make the model too narrow for the hands.
        max_std_of_prior: ceiling of the learned standard deviation per axis, as a multiple
            of the prior's (0: none). A face seen through sensor noise or a Bayer camera's
            demosaicing (chroma noise three times the face's own spread) would otherwise widen
            the model until clothing and walls pass for skin.
        chroma_blur_px: side of the Gaussian window that smooths the image before its
            chrominance is read (odd; 0 or 1: none): sensor noise then no longer scatters
            clothing pixels into the skin colour, where the pyramid of the hand search merged
            them into a blob bigger than the hand.
        face_core: side of the central part of the face box learned from, as a fraction.
        bins: histogram bins per chroma axis of the lookup table.

    """

    learning_rate: float = 0.1
    max_sigma: float = 3.0
    min_luma: int = 40
    min_std: float = 4.0
    max_std_of_prior: float = 1.0
    chroma_blur_px: int = 3
    face_core: float = 0.5
    bins: int = 64


def to_ycrcb(bgr: UInt8Image) -> UInt8Image:
    """Return the YCrCb image of a bgr8 image."""
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2YCrCb)  # type: ignore[return-value]


class SkinModel:
    """Running Gaussian skin model in CrCb with a fixed prior."""

    def __init__(self, params: SkinParams) -> None:
        """Start from the prior.

        Raises:
            ValueError: ``chroma_blur_px`` is even (above 1).

        """
        if params.chroma_blur_px > 1 and params.chroma_blur_px % 2 == 0:
            raise ValueError(f'skin_chroma_blur_px {params.chroma_blur_px} must be odd (or 0)')
        self.params = params
        self.mean: FloatArray = np.array(PRIOR_MEAN_CRCB, dtype=np.float64)
        self.cov: FloatArray = np.diag(np.square(PRIOR_STD_CRCB)).astype(np.float64)
        self.faces_learned = 0
        self._lut = self._build_lut()

    def ycrcb(self, bgr: UInt8Image) -> UInt8Image:
        """The YCrCb image :meth:`segment` and :meth:`learn` take, smoothed as configured."""
        ycrcb = to_ycrcb(bgr)
        side = self.params.chroma_blur_px
        if side > 1:
            ycrcb = cv2.GaussianBlur(ycrcb, (side, side), 0)  # type: ignore[assignment]
        return ycrcb

    @property
    def learned(self) -> bool:
        """Whether the model has learned from at least one face (else it is the prior)."""
        return self.faces_learned > 0

    def segment(self, ycrcb: UInt8Image) -> UInt8Image:
        """Return the skin mask (255 skin, 0 not) of a YCrCb image or crop."""
        chroma = cv2.calcBackProject([ycrcb], [1, 2], self._lut, [0, 256, 0, 256], 255.0)
        bright = cv2.inRange(ycrcb, (self.params.min_luma, 0, 0), (255, 255, 255))
        return cv2.bitwise_and(chroma, bright)  # type: ignore[return-value]

    def learn(self, ycrcb: UInt8Image, face: Box) -> bool:
        """Update the model from the central pixels of ``face``; return False if too few."""
        p = self.params
        height, width = ycrcb.shape[:2]
        slices = face.scaled_about_center(p.face_core).clipped_slices(width, height)
        if slices is None:
            return False
        pixels = ycrcb[slices].reshape(-1, 3).astype(np.float64)
        chroma = pixels[pixels[:, 0] >= p.min_luma, 1:]
        if chroma.shape[0] < 16:
            return False
        mean, cov = _robust_gaussian(chroma)
        cov = cov + np.eye(2) * p.min_std**2
        if p.max_std_of_prior > 0.0:
            cov = _capped(cov, p.max_std_of_prior * np.asarray(PRIOR_STD_CRCB))
        rate = 1.0 if not self.learned else p.learning_rate
        self.mean = (1.0 - rate) * self.mean + rate * mean
        self.cov = (1.0 - rate) * self.cov + rate * cov
        self.faces_learned += 1
        self._lut = self._build_lut()
        return True

    def _build_lut(self) -> npt.NDArray[np.float32]:
        p = self.params
        centres = (np.arange(p.bins, dtype=np.float64) + 0.5) * (256.0 / p.bins)
        cr, cb = np.meshgrid(centres - self.mean[0], centres - self.mean[1], indexing='ij')
        inverse = np.linalg.inv(self.cov)
        d2 = inverse[0, 0] * cr * cr + 2.0 * inverse[0, 1] * cr * cb + inverse[1, 1] * cb * cb
        lut: npt.NDArray[np.float32] = (d2 <= p.max_sigma**2).astype(np.float32)
        return lut


def _capped(cov: FloatArray, max_std: FloatArray) -> FloatArray:
    """``cov`` with each axis's standard deviation at most ``max_std`` (correlation kept)."""
    shrink = np.minimum(1.0, max_std / np.sqrt(np.diag(cov)))
    capped: FloatArray = cov * np.outer(shrink, shrink)
    return capped


def _robust_gaussian(samples: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Mean and covariance of ``samples`` after trimming 3-sigma outliers once (eyes, hair)."""
    mean = samples.mean(axis=0)
    cov = np.cov(samples, rowvar=False) + np.eye(2) * 1e-6
    delta = samples - mean
    d2 = np.einsum('ij,jk,ik->i', delta, np.linalg.inv(cov), delta)
    kept = samples[d2 <= _TRIM_SIGMA2]
    if kept.shape[0] >= 16:
        mean = kept.mean(axis=0)
        cov = np.cov(kept, rowvar=False) + np.eye(2) * 1e-6
    return mean, cov
