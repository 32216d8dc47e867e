"""Textures of the synthetic scene: clothing, background, skin and the face photo.

Clothing and background carry a high-contrast pattern at a few centimetres' scale, so that
block matching finds a disparity on them (plain cloth would leave holes). None of the pattern
colours is skin-like, so skin detection finds only the face and hands. Procedural textures
are tiles sampled by surface coordinates in metres (nearest texel, wrapping).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
ImageU8 = npt.NDArray[np.uint8]

#: Public-domain portrait (NASA, Eileen Collins, via scikit-image), cropped to the face.
FACE_IMAGE = Path(__file__).resolve().parent / 'data' / 'face_eileen_collins.png'


@dataclass(frozen=True)
class Texture:
    """A tiling BGR texture with a physical texel size.

    Attributes:
        image: ``(H, W, 3)`` BGR texels.
        texel_m: edge length of one texel on the surface, metres.

    """

    image: ImageU8
    texel_m: float

    def sample(self, surface: FloatArray) -> FloatArray:
        """Return float BGR colours ``(N, 3)`` at surface coordinates ``(N, 2)`` in metres."""
        height, width = self.image.shape[:2]
        column = np.floor(surface[:, 0] / self.texel_m).astype(np.int64) % width
        row = np.floor(surface[:, 1] / self.texel_m).astype(np.int64) % height
        return np.asarray(self.image[row, column], dtype=np.float64)


def _smooth_noise(rng: np.random.Generator, size: int, feature_px: float) -> FloatArray:
    """Return wrapping noise in ``[0, 1]`` with blobs about ``feature_px`` texels wide."""
    coarse = max(2, round(size / feature_px))
    grid = rng.random((coarse, coarse))
    # Tile 3x3 before the cubic upsampling, so the middle tile wraps without a seam.
    tiled = np.tile(grid, (3, 3))
    big = cv2.resize(tiled, (3 * size, 3 * size), interpolation=cv2.INTER_CUBIC)
    middle = big[size : 2 * size, size : 2 * size]
    low, high = float(middle.min()), float(middle.max())
    return np.asarray((middle - low) / max(high - low, 1e-9))


def _two_tone(
    rng: np.random.Generator,
    size: int,
    feature_px: float,
    dark: tuple[int, int, int],
    light: tuple[int, int, int],
    grain: float,
) -> ImageU8:
    mask = _smooth_noise(rng, size, feature_px) > 0.5
    detail = _smooth_noise(rng, size, feature_px / 4.0) - 0.5
    colours = np.where(mask[..., None], np.array(light, float), np.array(dark, float))
    colours = colours * (1.0 + grain * detail[..., None])
    return np.clip(colours, 0, 255).astype(np.uint8)


def shirt_texture(rng: np.random.Generator) -> Texture:
    """Long-sleeved shirt: flat navy and pale-blue blobs of about 2.5 cm (BGR)."""
    return Texture(_two_tone(rng, 256, 6.0, (110, 45, 25), (235, 215, 190), 0.0), 0.004)


def trousers_texture(rng: np.random.Generator) -> Texture:
    """Trousers: flat dark and mid grey-green blobs of about 3 cm."""
    return Texture(_two_tone(rng, 128, 6.0, (45, 55, 45), (140, 150, 135), 0.0), 0.005)


#: Wall colours (BGR): muted greens, greys and a steel blue, all far from skin hues. The
#: contrast is moderate: a busy, high-contrast wall next to a face 25 px wide makes the
#: Viola-Jones cascade miss it in about a fifth of the frames.
WALL_PALETTE: tuple[tuple[int, int, int], ...] = (
    (70, 100, 60),
    (110, 140, 100),
    (90, 95, 85),
    (140, 150, 130),
    (60, 75, 55),
    (130, 115, 95),
)


def background_texture(rng: np.random.Generator) -> Texture:
    """Back wall: a printed pattern of flat blobs of six colours, about 8 cm across.

    Flat colours (rather than smooth noise) keep the images compressible in bags while
    the blob edges still give block matching texture everywhere.
    """
    size = 512
    level = np.clip((_smooth_noise(rng, size, 8.0) * 3.0).astype(np.int64), 0, 2)
    split = _smooth_noise(rng, size, 8.0) > 0.5
    palette = np.array(WALL_PALETTE, dtype=np.uint8)
    return Texture(palette[level * 2 + split], 0.01)


def skin_texture(rng: np.random.Generator, skin_bgr: FloatArray) -> Texture:
    """Skin with a faint mottle (real skin has little texture)."""
    mottle = _smooth_noise(rng, 64, 3.0)[..., None] - 0.5
    image = np.clip(skin_bgr[None, None, :] * (1.0 + 0.12 * mottle), 0, 255)
    return Texture(image.astype(np.uint8), 0.004)


def load_face(path: Path = FACE_IMAGE) -> ImageU8:
    """Load the face photo (BGR) that is mapped onto the front of the head.

    Raises:
        FileNotFoundError: the image is missing or unreadable.

    """
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise FileNotFoundError(f'cannot read the face texture {path}')
    return np.asarray(image, dtype=np.uint8)


def face_skin_colour(face: ImageU8) -> FloatArray:
    """Median BGR of the cheeks of the face photo, so hands match the face's skin."""
    height, width = face.shape[:2]
    cheeks = np.concatenate(
        [
            face[int(0.5 * height) : int(0.62 * height), int(0.12 * width) : int(0.3 * width)],
            face[int(0.5 * height) : int(0.62 * height), int(0.7 * width) : int(0.88 * width)],
        ]
    )
    return np.asarray(np.median(cheeks.reshape(-1, 3), axis=0), dtype=np.float64)


def face_hair_colour(face: ImageU8) -> FloatArray:
    """Median BGR of the top rows of the face photo (the hair)."""
    top = face[: max(1, face.shape[0] // 12)]
    return np.asarray(np.median(top.reshape(-1, 3), axis=0), dtype=np.float64)
