"""sensor_msgs/Image <-> numpy, for the encodings the pipeline uses (a small cv_bridge).

The arrays keep the message's layout: a raw camera encoding (Bayer, YUV 4:2:2, ...) comes out
as its pixel array, which :func:`mocap_ros.core.camera_encodings.decode_camera_image` turns
into mono8 or BGR8.
"""

from __future__ import annotations

from array import array as byte_array

import numpy as np
import numpy.typing as npt
from builtin_interfaces.msg import Time
from sensor_msgs.msg import Image

from mocap_ros.core.camera_encodings import PIXEL_LAYOUTS, ImageDataError, pixel_array

#: encoding -> (numpy dtype, channels): the cameras' encodings, depth and disparity.
ENCODINGS: dict[str, tuple[type[np.generic], int]] = {
    **PIXEL_LAYOUTS,
    '16UC1': (np.uint16, 1),
    '32FC1': (np.float32, 1),
}


#: The message cannot be read as an image (encoding, size or data length).
ImageConversionError = ImageDataError


def image_to_array(msg: Image) -> npt.NDArray[np.generic]:
    """Return a view of the message data as an ``(h, w)`` or ``(h, w, c)`` array.

    Raises:
        ImageConversionError: unsupported encoding, empty image, or inconsistent size.
    """
    layout = ENCODINGS.get(msg.encoding)
    if layout is None:
        raise ImageConversionError(
            f'unsupported encoding {msg.encoding!r} (supported: {", ".join(ENCODINGS)})'
        )
    return pixel_array(msg.data, int(msg.width), int(msg.height), int(msg.step), layout,
                       bool(msg.is_bigendian))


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
