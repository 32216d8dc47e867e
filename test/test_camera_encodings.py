"""Raw camera encodings decoded to mono8/BGR8 against images built from a known colour one."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from mocap_ros.core.camera_encodings import (
    CAMERA_ENCODINGS,
    PIXEL_LAYOUTS,
    ImageDataError,
    decode_camera_image,
    decoded_encoding,
)

DATA = Path(__file__).parent / 'data'
PATTERNS = ('rggb', 'bggr', 'gbrg', 'grbg')
#: Mean absolute error, grey levels, of bilinear demosaicing on the test image (3.1 measured);
#: a wrong pattern gives 25-34.
DEMOSAIC_TOLERANCE = 5.0
#: Of YUV 4:2:2 (1.1 measured: chroma shared by two pixels, rounding); wrong order gives 69.
YUV_TOLERANCE = 2.0


@pytest.fixture(scope='module')
def colour() -> np.ndarray:
    """A real photograph (NASA, public domain), 320x320 BGR."""
    image = cv2.imread(str(DATA / 'faces' / 'skimage_astronaut.png'))
    assert image is not None
    return cv2.resize(image, (320, 320), interpolation=cv2.INTER_AREA)


def mosaic(bgr: np.ndarray, pattern: str) -> np.ndarray:
    """The Bayer image a sensor with ``pattern`` (row-major 2x2, e.g. 'rggb') records."""
    channel = {'b': 0, 'g': 1, 'r': 2}
    out = np.empty(bgr.shape[:2], bgr.dtype)
    for letter, (dy, dx) in zip(pattern, ((0, 0), (0, 1), (1, 0), (1, 1)), strict=True):
        out[dy::2, dx::2] = bgr[dy::2, dx::2, channel[letter]]
    return out


def pack_yuv422(bgr: np.ndarray, order: str) -> np.ndarray:
    """BT.601 video-range YUV 4:2:2, two bytes per pixel: ``yuyv`` (Y U Y V) or ``uyvy``."""
    b, g, r = (bgr[..., i].astype(float) for i in range(3))
    y = 16 + 0.257 * r + 0.504 * g + 0.098 * b
    u = 128 - 0.148 * r - 0.291 * g + 0.439 * b
    v = 128 + 0.439 * r - 0.368 * g - 0.071 * b
    u_pair = (u[:, 0::2] + u[:, 1::2]) / 2
    v_pair = (v[:, 0::2] + v[:, 1::2]) / 2
    luma, chroma = (0, 1) if order == 'yuyv' else (1, 0)
    out = np.empty((*bgr.shape[:2], 2))
    out[:, :, luma] = y
    out[:, 0::2, chroma] = u_pair
    out[:, 1::2, chroma] = v_pair
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def error(a: np.ndarray, b: np.ndarray) -> float:
    inner = (slice(4, -4), slice(4, -4))  # demosaicing borders are extrapolated
    return float(np.abs(a.astype(int) - b.astype(int))[inner].mean())


@pytest.mark.parametrize('pattern', PATTERNS)
def test_a_bayer_mosaic_decodes_to_the_colour_image_it_was_taken_from(
        colour: np.ndarray, pattern: str) -> None:
    raw = mosaic(colour, pattern)
    decoded = decode_camera_image(raw, f'bayer_{pattern}8')
    assert decoded.shape == colour.shape and decoded.dtype == np.uint8
    assert error(decoded, colour) < DEMOSAIC_TOLERANCE
    for other in PATTERNS:
        if other != pattern:  # the check tells the patterns apart
            assert error(decode_camera_image(raw, f'bayer_{other}8'), colour) > 5 * (
                DEMOSAIC_TOLERANCE)


@pytest.mark.parametrize('pattern', PATTERNS)
def test_a_16_bit_bayer_mosaic_is_scaled_to_8_bits(colour: np.ndarray, pattern: str) -> None:
    raw = mosaic(colour, pattern).astype(np.uint16) * 256 + 77  # low byte: sensor noise
    decoded = decode_camera_image(raw, f'bayer_{pattern}16')
    assert decoded.dtype == np.uint8
    assert error(decoded, colour) < DEMOSAIC_TOLERANCE


@pytest.mark.parametrize(('order', 'encodings'), [('yuyv', ('yuyv', 'yuv422_yuy2')),
                                                   ('uyvy', ('uyvy', 'yuv422'))])
def test_packed_yuv422_decodes_in_its_byte_order(colour: np.ndarray, order: str,
                                                 encodings: tuple[str, ...]) -> None:
    packed = pack_yuv422(colour, order)
    for encoding in encodings:
        assert error(decode_camera_image(packed, encoding), colour) < YUV_TOLERANCE
    swapped = 'uyvy' if order == 'yuyv' else 'yuyv'
    assert error(decode_camera_image(packed, swapped), colour) > 10 * YUV_TOLERANCE


def test_alpha_is_dropped_and_rgba_becomes_bgr(colour: np.ndarray) -> None:
    alpha = np.full(colour.shape[:2], 9, np.uint8)
    bgra = np.dstack([colour, alpha])
    rgba = np.dstack([colour[:, :, ::-1], alpha])
    np.testing.assert_array_equal(decode_camera_image(bgra, 'bgra8'), colour)
    np.testing.assert_array_equal(decode_camera_image(rgba, 'rgba8'), colour)


def test_mono16_becomes_mono8_scaled_as_cv_bridge_scales_it() -> None:
    """x 255/65535, rounded: 257 n maps to n."""
    sixteen = np.array([[0, 128, 129, 65535], [4095, 32768, 257 * 100, 1000]], np.uint16)
    np.testing.assert_array_equal(decode_camera_image(sixteen, 'mono16'),
                                  np.array([[0, 0, 1, 255], [16, 128, 100, 4]], np.uint8))


def test_the_direct_encodings_come_back_as_they_are(colour: np.ndarray) -> None:
    grey = colour[:, :, 1].copy()
    assert decode_camera_image(colour, 'bgr8') is colour
    assert decode_camera_image(colour, 'rgb8') is colour
    assert decode_camera_image(grey, 'mono8') is grey


def test_decoded_encoding_names_what_decode_gives(colour: np.ndarray) -> None:
    samples = {'mono8': colour[:, :, 0].copy(), 'mono16': colour[:, :, 0].astype(np.uint16)}
    for encoding in CAMERA_ENCODINGS:
        dtype, channels = PIXEL_LAYOUTS[encoding]
        pixels = samples.get(encoding)
        if pixels is None:
            shape = colour.shape[:2] if channels == 1 else (*colour.shape[:2], channels)
            pixels = np.zeros(shape, dtype)
        out = decode_camera_image(pixels, encoding)
        assert out.dtype == np.uint8
        assert out.ndim == (2 if decoded_encoding(encoding) == 'mono8' else 3), encoding


@pytest.mark.parametrize(('pixels', 'encoding', 'message'), [
    (np.zeros((4, 4), np.uint8), '16UC1', "unsupported encoding '16UC1'"),
    (np.zeros((4, 4), np.uint8), 'BGR8', "unsupported encoding 'BGR8'"),
    (np.zeros((4, 4, 3), np.uint8), 'bayer_rggb8', r'uint8\[4, 4, 3\] array is not a bayer'),
    (np.zeros((4, 4), np.uint8), 'mono16', 'is not a mono16 image'),
    (np.zeros((4, 5, 2), np.uint8), 'yuyv', 'needs an even width, got 5'),
    (np.zeros((0, 4, 4), np.uint8), 'bgra8', 'is not a bgra8 image'),
])
def test_a_bad_array_or_encoding_is_refused_by_name(pixels: np.ndarray, encoding: str,
                                                    message: str) -> None:
    with pytest.raises(ImageDataError, match=message):
        decode_camera_image(pixels, encoding)
