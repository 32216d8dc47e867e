"""sensor_msgs/Image <-> numpy, for the encodings the pipeline uses (a small cv_bridge)."""

from __future__ import annotations

from array import array as byte_array

import numpy as np
import numpy.typing as npt
from builtin_interfaces.msg import Time
from sensor_msgs.msg import Image

#: encoding -> (numpy dtype, channels)
ENCODINGS: dict[str, tuple[type[np.generic], int]] = {
    'mono8': (np.uint8, 1),
    'bgr8': (np.uint8, 3),
    'rgb8': (np.uint8, 3),
    'mono16': (np.uint16, 1),
    '16UC1': (np.uint16, 1),
    '32FC1': (np.float32, 1),
}


class ImageConversionError(ValueError):
    """The message cannot be read as an image (encoding, size or data length)."""


def image_to_array(msg: Image) -> npt.NDArray[np.generic]:
    """Return a view of the message data as an ``(h, w)`` or ``(h, w, c)`` array.

    Raises:
        ImageConversionError: unsupported encoding, empty image, or inconsistent size.
    """
    if msg.encoding not in ENCODINGS:
        raise ImageConversionError(
            f'unsupported encoding {msg.encoding!r} (supported: {", ".join(ENCODINGS)})'
        )
    dtype, channels = ENCODINGS[msg.encoding]
    height, width = int(msg.height), int(msg.width)
    if height == 0 or width == 0:
        raise ImageConversionError(f'empty image ({width}x{height})')
    itemsize = np.dtype(dtype).itemsize
    row = width * channels * itemsize
    if msg.step < row:
        raise ImageConversionError(f'step {msg.step} is smaller than a row ({row} bytes)')
    data = msg.data
    buffer = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data
    if buffer.size < msg.step * height:
        raise ImageConversionError(
            f'data holds {buffer.size} bytes, expected {msg.step * height} for {width}x{height}'
        )
    rows = buffer[: msg.step * height].reshape(height, msg.step)[:, :row]
    array = np.ascontiguousarray(rows).view(dtype)
    if msg.is_bigendian != (np.dtype(dtype).byteorder == '>') and itemsize > 1:
        array = array.byteswap()
    return array.reshape(height, width, channels) if channels > 1 else array.reshape(height, width)


def array_to_image(
    array: npt.NDArray[np.generic], encoding: str, stamp: Time, frame_id: str
) -> Image:
    """Build an Image message from an array (copied once into the message).

    Raises:
        ImageConversionError: the array's dtype or shape does not fit ``encoding``.
    """
    if encoding not in ENCODINGS:
        raise ImageConversionError(f'unsupported encoding {encoding!r}')
    dtype, channels = ENCODINGS[encoding]
    expected_ndim = 3 if channels > 1 else 2
    if array.dtype != dtype or array.ndim != expected_ndim or (
        channels > 1 and array.shape[2] != channels
    ):
        raise ImageConversionError(
            f'array {array.dtype}{list(array.shape)} does not fit encoding {encoding}'
        )
    contiguous = np.ascontiguousarray(array)
    msg = Image()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(contiguous.shape[0]), int(contiguous.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = False
    # Not strides[0]: numpy calls a one-row array contiguous whatever its row stride.
    msg.step = int(contiguous.shape[1]) * channels * contiguous.itemsize
    # rclpy stores array.array('B') as is; bytes would be converted element by element. The
    # array reads the pixels through the buffer protocol: one copy (tobytes() made two).
    data = byte_array('B')
    data.frombytes(contiguous.reshape(-1).data.cast('B'))
    msg.data = data
    return msg
