"""sensor_msgs/CompressedImage, as image_transport's ``compressed`` plugin writes it, to pixels.

Labs record ``image_raw/compressed`` rather than ``image_raw``: a JPEG pair is a tenth of the
raw one. The plugin (compressed_image_transport) names what it did in ``format``:
``"<encoding>; <jpeg|png> compressed <stored encoding>"``, e.g. ``"rgb8; jpeg compressed
bgr8"``. Colour is stored as BGR(A), mono and Bayer mosaics as one channel, 16-bit images
(PNG only) at 16 bits. Older writers put only ``"jpeg"`` or ``"png"`` there. Depth images
(``compressedDepth``) are not camera images and are refused.

Decoded images come out as :func:`mocap_ros.core.camera_encodings.decode_camera_image` gives
raw ones: mono8, or BGR for every colour encoding (a Bayer mosaic is demosaiced with its
pattern).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import cv2
import numpy as np
import numpy.typing as npt

from mocap_ros.core.camera_encodings import (
    CAMERA_ENCODINGS,
    ImageDataError,
    decode_camera_image,
)

Image = npt.NDArray[Any]

#: Codecs of the ``compressed`` plugin read here.
CODECS = ('jpeg', 'png')


class CompressedFormat(NamedTuple):
    """A parsed ``format`` field.

    Attributes:
        encoding: the encoding of the image before compression ('' when not given).
        codec: ``jpeg`` or ``png`` ('' when not given: the data's own header decides).

    """

    encoding: str
    codec: str


def parse_format(text: str) -> CompressedFormat:
    """Parse a CompressedImage ``format`` field.

    Raises:
        ImageDataError: a compressedDepth image, or a codec other than JPEG and PNG.

    """
    text = text.strip()
    if 'compresseddepth' in text.lower():
        raise ImageDataError(f'format {text!r} is a compressed depth image, not a camera image')
    encoding, _, rest = text.partition(';') if ';' in text else ('', '', text)
    encoding = encoding.strip()
    words = rest.lower().split()
    codec = words[0] if words else ''
    if codec and codec not in CODECS:
        raise ImageDataError(f'format {text!r}: codec {codec!r} is not one read here '
                             f'({", ".join(CODECS)})')
    if encoding and encoding not in CAMERA_ENCODINGS:
        raise ImageDataError(f'format {text!r}: unsupported encoding {encoding!r} '
                             f'({", ".join(CAMERA_ENCODINGS)})')
    return CompressedFormat(encoding, codec)


_JPEG_START = b'\xff\xd8'
_JPEG_END = b'\xff\xd9'


def truncated_jpeg(buffer: npt.NDArray[np.uint8]) -> bool:
    """Whether ``buffer`` is a JPEG cut short (no end-of-image marker).

    libjpeg decodes such a file with its missing part grey, and says so only on stderr.
    Trailing zero bytes, the padding some writers add, are allowed.
    """
    if buffer.size < 4 or bytes(buffer[:2]) != _JPEG_START:
        return False
    end = np.flatnonzero(buffer)
    return end.size == 0 or bytes(buffer[max(end[-1] - 1, 0): end[-1] + 1]) != _JPEG_END


def decode_compressed(data: Any, format_text: str) -> Image:
    """Decode a CompressedImage's ``data`` to mono8 or BGR uint8.

    Args:
        data: the compressed bytes (bytes, ``array.array`` or a uint8 array).
        format_text: the message's ``format`` field.

    Raises:
        ImageDataError: an unreadable format, data OpenCV cannot decode, or decoded pixels that
            do not fit the named encoding.

    """
    parsed = parse_format(format_text)
    buffer = data if isinstance(data, np.ndarray) else np.frombuffer(bytes(data), np.uint8)
    if buffer.size == 0:
        raise ImageDataError('empty compressed image')
    if truncated_jpeg(buffer.reshape(-1)):
        raise ImageDataError(f'truncated JPEG: {buffer.size} bytes without the end-of-image '
                             'marker')
    decoded = cv2.imdecode(np.ascontiguousarray(buffer.reshape(-1), dtype=np.uint8),
                           cv2.IMREAD_UNCHANGED)
    if decoded is None or decoded.size == 0:
        raise ImageDataError(f'cannot decode the {parsed.codec or "compressed"} data '
                             f'({buffer.size} bytes, format {format_text!r})')
    return _to_camera_image(np.asarray(decoded), parsed.encoding)


def _to_camera_image(pixels: Image, encoding: str) -> Image:
    channels = 1 if pixels.ndim == 2 else pixels.shape[2]
    if encoding.startswith('bayer_') and channels == 1:
        # A mosaic is stored as one channel; its pattern is only in the encoding.
        depth = '8' if pixels.dtype == np.uint8 else '16'
        return decode_camera_image(pixels, encoding.rstrip('0123456789') + depth)
    if channels == 1:
        return decode_camera_image(pixels, 'mono16' if pixels.dtype == np.uint16 else 'mono8')
    if channels not in (3, 4):
        raise ImageDataError(f'a compressed image of {channels} channels is not a camera image')
    if pixels.dtype == np.uint16:
        pixels = np.asarray(cv2.convertScaleAbs(pixels, alpha=255.0 / 65535.0))
    if channels == 4:
        pixels = np.asarray(cv2.cvtColor(pixels, cv2.COLOR_BGRA2BGR))
    if encoding in ('mono8', 'mono16'):
        # Stored in colour although the camera was mono (a writer that always stores BGR).
        return np.asarray(cv2.cvtColor(pixels, cv2.COLOR_BGR2GRAY))
    return np.asarray(pixels, dtype=np.uint8)
