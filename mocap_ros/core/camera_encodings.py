"""Raw camera images in their sensor_msgs encodings, decoded to mono8 or 8-bit colour.

Camera drivers publish ``image_raw`` in whatever the sensor gives: Bayer mosaics
(machine-vision cameras), packed YUV 4:2:2 (UVC webcams), BGRA (the ZED), 16-bit mono. In a
stereo_image_proc pipeline image_proc's debayer node turns those into ``image_mono`` and
``image_color`` before rectification; here the disparity node and the bag source read them
directly. The conversions are cv_bridge's: the Bayer and YUV codes it uses, alpha dropped,
16 bits to 8 scaled by 255/65535 and rounded.

An encoding's pixel array is what :data:`PIXEL_LAYOUTS` says: ``(h, w)`` for one channel,
``(h, w, c)`` otherwise (packed YUV: two bytes per pixel, ``(h, w, 2)``).
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

Image = npt.NDArray[Any]

#: Encodings passed on as they are.
DIRECT_ENCODINGS: tuple[str, ...] = ('mono8', 'bgr8', 'rgb8')

_BAYER_PATTERNS = ('rggb', 'bggr', 'gbrg', 'grbg')

# OpenCV names a Bayer pattern by the second row's second and third pixels, so ROS's RGGB is
# OpenCV's BG (as in cv_bridge).
_BAYER_TO_BGR = {
    'rggb': cv2.COLOR_BayerBG2BGR,
    'bggr': cv2.COLOR_BayerRG2BGR,
    'gbrg': cv2.COLOR_BayerGR2BGR,
    'grbg': cv2.COLOR_BayerGB2BGR,
}

# "yuv422" is UYVY and "yuv422_yuy2" is YUYV (sensor_msgs' older names of the two).
_YUV422_TO_BGR = {
    'uyvy': cv2.COLOR_YUV2BGR_UYVY,
    'yuv422': cv2.COLOR_YUV2BGR_UYVY,
    'yuyv': cv2.COLOR_YUV2BGR_YUYV,
    'yuv422_yuy2': cv2.COLOR_YUV2BGR_YUYV,
}

#: encoding -> (numpy dtype, channels) of its pixel array, for every encoding decoded here.
PIXEL_LAYOUTS: dict[str, tuple[type[np.generic], int]] = {
    'mono8': (np.uint8, 1),
    'bgr8': (np.uint8, 3),
    'rgb8': (np.uint8, 3),
    'bgra8': (np.uint8, 4),
    'rgba8': (np.uint8, 4),
    'mono16': (np.uint16, 1),
    **{f'bayer_{pattern}8': (np.uint8, 1) for pattern in _BAYER_PATTERNS},
    **{f'bayer_{pattern}16': (np.uint16, 1) for pattern in _BAYER_PATTERNS},
    **{name: (np.uint8, 2) for name in _YUV422_TO_BGR},
}

#: Every encoding :func:`decode_camera_image` reads.
CAMERA_ENCODINGS: tuple[str, ...] = tuple(PIXEL_LAYOUTS)


class ImageDataError(ValueError):
    """The encoding is not one read here, or the image's data does not fit it."""


def pixel_array(data: Any, width: int, height: int, step: int,
                layout: tuple[type[np.generic], int], bigendian: bool = False) -> Image:
    """Return the pixels of an Image message's fields as an ``(h, w[, c])`` array.

    Args:
        data: the message's data (bytes, ``array.array`` or a uint8 array); a view is taken.
        width: pixels per row.
        height: rows.
        step: bytes per row, padding included.
        layout: (dtype, channels) of the encoding, as in :data:`PIXEL_LAYOUTS`.
        bigendian: multi-byte pixels are big-endian.

    Raises:
        ImageDataError: an empty image, a step shorter than a row, or too little data.

    """
    dtype, channels = layout
    if height <= 0 or width <= 0:
        raise ImageDataError(f'empty image ({width}x{height})')
    itemsize = np.dtype(dtype).itemsize
    row = width * channels * itemsize
    if step < row:
        raise ImageDataError(f'step {step} is smaller than a row ({row} bytes)')
    buffer = data if isinstance(data, np.ndarray) else np.frombuffer(data, dtype=np.uint8)
    buffer = buffer.reshape(-1)
    if buffer.size < step * height:
        raise ImageDataError(f'truncated data: {buffer.size} bytes, expected {step * height} '
                             f'for {width}x{height}')
    rows = buffer[: step * height].reshape(height, step)[:, :row]
    array = np.ascontiguousarray(rows).view(dtype)
    if bigendian != (np.dtype(dtype).byteorder == '>') and itemsize > 1:
        array = array.byteswap()
    return array.reshape(height, width, channels) if channels > 1 else array.reshape(height, width)


def decoded_encoding(encoding: str) -> str:
    """Return the encoding :func:`decode_camera_image` gives for ``encoding``.

    ``mono8``, ``bgr8`` and ``rgb8`` stay as they are, ``mono16`` becomes ``mono8`` and every
    colour encoding (Bayer, YUV 4:2:2, with alpha) ``bgr8``.

    Raises:
        ImageDataError: not one of :data:`CAMERA_ENCODINGS`.

    """
    if encoding in DIRECT_ENCODINGS:
        return encoding
    if encoding == 'mono16':
        return 'mono8'
    if encoding in PIXEL_LAYOUTS:
        return 'bgr8'
    raise _unsupported(encoding)


def _unsupported(encoding: str) -> ImageDataError:
    return ImageDataError(f'unsupported encoding {encoding!r} (supported: '
                          f'{", ".join(CAMERA_ENCODINGS)})')


def decode_camera_image(pixels: Image, encoding: str) -> Image:
    """Return ``pixels`` of ``encoding`` as uint8 in :func:`decoded_encoding` (``encoding``).

    Args:
        pixels: the image's pixel array in the layout :data:`PIXEL_LAYOUTS` gives.
        encoding: its sensor_msgs encoding.

    Returns:
        The array itself for the direct encodings, else a new one.

    Raises:
        ImageDataError: unknown encoding, an array that does not fit it, or an odd width for
            packed YUV (two pixels share their chroma).

    """
    layout = PIXEL_LAYOUTS.get(encoding)
    if layout is None:
        raise _unsupported(encoding)
    dtype, channels = layout
    ndim = 2 if channels == 1 else 3
    if (pixels.dtype != dtype or pixels.ndim != ndim
            or (channels > 1 and pixels.shape[2] != channels) or pixels.size == 0):
        raise ImageDataError(f'a {pixels.dtype}{list(pixels.shape)} array is not a {encoding} '
                            'image')
    if encoding in DIRECT_ENCODINGS:
        return pixels
    if encoding == 'mono16':
        return to_8_bits(pixels)
    if encoding == 'bgra8':
        return np.asarray(cv2.cvtColor(pixels, cv2.COLOR_BGRA2BGR))
    if encoding == 'rgba8':
        return np.asarray(cv2.cvtColor(pixels, cv2.COLOR_RGBA2BGR))
    if encoding.startswith('bayer_'):
        pattern = encoding[len('bayer_'):].rstrip('0123456789')
        bgr = cv2.cvtColor(np.ascontiguousarray(pixels), _BAYER_TO_BGR[pattern])
        return to_8_bits(bgr) if bgr.dtype == np.uint16 else np.asarray(bgr)
    if pixels.shape[1] % 2:
        raise ImageDataError(f'a {encoding} image needs an even width, got {pixels.shape[1]}')
    return np.asarray(cv2.cvtColor(np.ascontiguousarray(pixels), _YUV422_TO_BGR[encoding]))


def to_8_bits(image: Image) -> Image:
    """16-bit pixels to 8 bits, scaled by 255/65535 and rounded (as cv_bridge)."""
    return np.asarray(cv2.convertScaleAbs(image, alpha=255.0 / 65535.0))
