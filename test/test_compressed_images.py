"""CompressedImage data, as image_transport's compressed plugin writes it, decoded to pixels."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mocap_ros.core.camera_encodings import ImageDataError, decode_camera_image
from mocap_ros.core.compressed_images import decode_compressed, parse_format


def smooth_bgr(height: int = 48, width: int = 64) -> np.ndarray:
    ys, xs = np.mgrid[0:height, 0:width]
    return np.dstack([xs * 4, ys * 5, (xs + ys) * 2]).astype(np.uint8)


def encoded(image: np.ndarray, codec: str) -> bytes:
    ok, data = cv2.imencode(codec, image)
    assert ok
    return data.tobytes()


def test_format_fields_of_the_plugin_and_of_older_writers() -> None:
    assert parse_format('rgb8; jpeg compressed bgr8') == ('rgb8', 'jpeg')
    assert parse_format('mono8; png compressed ') == ('mono8', 'png')
    assert parse_format('jpeg') == ('', 'jpeg')
    assert parse_format('') == ('', '')
    with pytest.raises(ImageDataError, match='compressed depth image'):
        parse_format('16UC1; compressedDepth png')
    with pytest.raises(ImageDataError, match="codec 'tiff' is not one read here"):
        parse_format('bgr8; tiff compressed bgr8')
    with pytest.raises(ImageDataError, match="unsupported encoding '32FC1'"):
        parse_format('32FC1; png compressed 32FC1')


def test_colour_jpeg_and_png_come_out_bgr() -> None:
    image = smooth_bgr()
    jpeg = decode_compressed(encoded(image, '.jpg'), 'rgb8; jpeg compressed bgr8')
    assert jpeg.shape == image.shape and jpeg.dtype == np.uint8
    assert np.abs(jpeg.astype(int) - image).mean() < 3.0  # lossy, but the channels in order
    png = decode_compressed(np.frombuffer(encoded(image, '.png'), np.uint8), 'png')
    np.testing.assert_array_equal(png, image)
    bgra = cv2.cvtColor(image, cv2.COLOR_BGR2BGRA)
    np.testing.assert_array_equal(
        decode_compressed(encoded(bgra, '.png'), 'bgra8; png compressed bgra8'), image)


def test_mono_bayer_and_16_bit_images() -> None:
    gray = smooth_bgr()[:, :, 1]
    np.testing.assert_array_equal(decode_compressed(encoded(gray, '.png'), 'mono8; png '
                                                    'compressed '), gray)
    mosaic = smooth_bgr()[:, :, 0]
    np.testing.assert_array_equal(
        decode_compressed(encoded(mosaic, '.png'), 'bayer_rggb8; png compressed bayer_rggb8'),
        decode_camera_image(mosaic, 'bayer_rggb8'))
    deep = (gray.astype(np.uint16) * 257)
    np.testing.assert_array_equal(
        decode_compressed(encoded(deep, '.png'), 'mono16; png compressed mono16'), gray)
    # A writer that stored a mono camera in colour: back to one channel.
    colour = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)
    np.testing.assert_array_equal(decode_compressed(encoded(colour, '.png'), 'mono8; png '
                                                    'compressed bgr8'), gray)


def test_undecodable_data_is_an_error() -> None:
    with pytest.raises(ImageDataError, match='empty compressed image'):
        decode_compressed(b'', 'jpeg')
    with pytest.raises(ImageDataError, match=r'cannot decode the jpeg data \(9 bytes'):
        decode_compressed(b'not jpeg!', 'bgr8; jpeg compressed bgr8')
    with pytest.raises(ImageDataError, match='truncated JPEG: 200 bytes'):
        decode_compressed(encoded(smooth_bgr(), '.jpg')[:200], 'jpeg')


def test_a_jpeg_cut_short_is_refused_and_one_padded_with_zeros_is_not() -> None:
    # Cut in half, libjpeg decoded it with the lower half grey and said so only on stderr.
    whole = encoded(smooth_bgr(), '.jpg')
    with pytest.raises(ImageDataError, match='truncated JPEG'):
        decode_compressed(whole[: len(whole) // 2], 'bgr8; jpeg compressed bgr8')
    padded = decode_compressed(whole + bytes(16), 'bgr8; jpeg compressed bgr8')
    np.testing.assert_array_equal(padded, decode_compressed(whole, 'bgr8; jpeg compressed bgr8'))
