"""Where stereo pairs come from: cameras, video files, image folders, synthetic (bags: bag_source).

Every source returns :class:`StereoFrame` (left, right, stamp_ns) from :meth:`read`, ``None``
at the end of a finite source, and raises :class:`FrameError` for one unusable frame (the
caller skips it). A source that cannot be opened raises :class:`SourceError` (a ValueError)
from its constructor, with a message that names what is missing.

Stamps: cameras, video files and image folders stamp a pair with the wall-clock time at
which it was captured (read); the synthetic scene gives its own stamps; a bag
(:mod:`mocap_ros.core.bag_source`) keeps its recorded header stamps.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np
import numpy.typing as npt

from mocap_ros.core.camera_encodings import (
    to_8_bits,
)
from mocap_ros.core.camera_info import (
    StereoCalibration,
)
from mocap_ros.core.compressed_images import truncated_jpeg
from mocap_ros.core.image_pairs import pair_image_files

# OpenCV's stubs type every result as a generic array.
Image = npt.NDArray[Any]


class SourceError(ValueError):
    """The source cannot be opened or read at all (missing device, file, bag or topic)."""


class FrameError(Exception):
    """One frame is unusable (truncated, odd size, undecodable); later frames may be fine.

    Attributes:
        notable: the source changed state with it (a camera opened again, or lost): worth
            saying each time, not only as often as skipped frames are.
    """

    def __init__(self, message: str, notable: bool = False) -> None:
        super().__init__(message)
        self.notable = notable


class StereoFrame(NamedTuple):
    """One captured pair.

    Attributes:
        left: left image, uint8 (h, w) mono or (h, w, 3) BGR.
        right: right image, same shape.
        stamp_ns: capture stamp, integer nanoseconds.
        play_offset_s: for recordings replayed with their own timing, when to play this frame
            (seconds after the first one, already divided by the rate factor); else None.

    """

    left: Image
    right: Image
    stamp_ns: int
    play_offset_s: float | None = None


def check_pair(left: Any, right: Any) -> None:
    """Raise FrameError unless both images are non-empty uint8 arrays of one shape."""
    for side, image in (('left', left), ('right', right)):
        if not isinstance(image, np.ndarray) or image.size == 0:
            raise FrameError(f'{side} image is empty')
        if image.dtype != np.uint8 or image.ndim not in (2, 3):
            raise FrameError(f'{side} image is {image.dtype}{list(image.shape)}, expected uint8 '
                             'mono or BGR')
    if left.shape != right.shape:
        raise FrameError(f'left {list(left.shape)} and right {list(right.shape)} differ')


def split_side_by_side(frame: Image) -> tuple[Image, Image]:
    """Split one side-by-side frame (left half = left camera) into two images.

    Raises:
        FrameError: the frame is empty or its width is odd.

    """
    if frame is None or frame.size == 0:
        raise FrameError('empty side-by-side frame')
    width = frame.shape[1]
    if width % 2:
        raise FrameError(f'side-by-side frame width {width} is odd')
    half = width // 2
    return frame[:, :half], frame[:, half:]


class StereoSource(ABC):
    """Base of all sources.

    Attributes:
        rate_hz: nominal frame rate.
        finite: whether the source ends (files, folders, bags without looping).
        calibration: calibration carried by the source itself (bag camera_info, synthetic
            rig), or None when it must come from camera_info files.
        end_note: once ``read`` returned None, anything the user should know of the end
            (two video files of different lengths), else empty.
        notes: what the user should know of how the source was opened (a bag's compressed
            topics, pairing by nearest stamp), for the log.
        warnings: what in the source looks wrong and was worked round (a bag's unstamped
            images, left frames without a right one, a calibration that changes), for the log.

    """

    rate_hz: float = 30.0
    finite: bool = False
    calibration: StereoCalibration | None = None
    end_note: str = ''
    notes: Sequence[str] = ()
    warnings: Sequence[str] = ()

    @abstractmethod
    def read(self) -> StereoFrame | None:
        """Return the next pair, or None at the end.

        Raises:
            FrameError: this frame is unusable.

        """

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release devices and files."""

    def __iter__(self) -> Iterator[StereoFrame]:
        """Yield the pairs, skipping unusable frames, until the end."""
        while True:
            try:
                frame = self.read()
            except FrameError:
                continue
            if frame is None:
                return
            yield frame

    def __enter__(self) -> StereoSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _open_capture(target: str, what: str) -> cv2.VideoCapture:
    device: int | str = int(target) if target.strip().isdigit() else target
    capture = cv2.VideoCapture(device)
    if not capture.isOpened():
        capture.release()
        raise SourceError(f'cannot open {what} {target!r}')
    return capture


#: Failed camera grabs in a row after which the devices are opened again.
CAMERA_REOPEN_AFTER = 60


class CameraSource(StereoSource):
    """Two V4L2 devices, or one side-by-side device (``right_device`` empty), via OpenCV."""

    def __init__(self, left_device: str, right_device: str, width: int, height: int,
                 fps: float, fourcc: str = '') -> None:
        """Open the device(s) and request the size, rate and pixel format.

        Args:
            left_device: left (or side-by-side) device, an index or a path.
            right_device: right device; empty when the left one delivers both.
            width: image width per camera, px.
            height: image height, px.
            fps: frame rate asked for.
            fourcc: pixel format asked for, e.g. ``MJPG``: two webcams on one USB bus often
                have the bandwidth for both only compressed (empty: the driver's default).

        Raises:
            SourceError: a device cannot be opened, or ``fourcc`` is not four characters.

        """
        if fourcc and len(fourcc) != 4:
            raise SourceError(f'camera fourcc {fourcc!r} is not four characters (e.g. MJPG)')
        self.side_by_side = not right_device
        self.rate_hz = fps
        self._devices = [left_device] if self.side_by_side else [left_device, right_device]
        self._settings = (2 * width if self.side_by_side else width, height, fps, fourcc)
        self._failed_grabs = 0
        self._captures = self._open()

    def _open(self) -> list[cv2.VideoCapture]:
        captures: list[cv2.VideoCapture] = []
        try:
            for device in self._devices:
                captures.append(_open_capture(device, 'camera'))
        except SourceError:
            for capture in captures:
                capture.release()
            raise
        frame_width, height, fps, fourcc = self._settings
        for capture in captures:
            if fourcc:  # before the size: a driver offers the sizes of its current format
                capture.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter.fourcc(*fourcc))
            capture.set(cv2.CAP_PROP_FRAME_WIDTH, frame_width)
            capture.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
            capture.set(cv2.CAP_PROP_FPS, fps)
        return captures

    def read(self) -> StereoFrame | None:
        """Grab both cameras first, then decode, so the two exposures are close in time.

        Raises:
            FrameError: a grab failed. After :data:`CAMERA_REOPEN_AFTER` failures in a row the
                devices are opened again (a camera unplugged and plugged back in), and again
                after each further :data:`CAMERA_REOPEN_AFTER` while they still fail.

        """
        # No captures: the last reopening failed, so this read fails too, towards the next.
        grabbed = [capture.grab() for capture in self._captures] or [False]
        stamp_ns = time.time_ns()
        if not all(grabbed):
            self._failed_grabs += 1
            failed = self._failed_grabs
            if failed % CAMERA_REOPEN_AFTER:
                lost = '' if self._captures else '; the device could not be opened again'
                raise FrameError(f'camera grab failed ({failed} in a row{lost})')
            self.close()
            try:
                self._captures = self._open()
            except SourceError as exc:
                self._captures = []
                raise FrameError(f'camera grab failed {failed} times in a row, and the '
                                 f'device cannot be opened again ({exc}): is it '
                                 'connected?', notable=True) from exc
            raise FrameError(f'camera grab failed {failed} times in a row: the device was '
                             'opened again', notable=True)
        self._failed_grabs = 0
        frames = [capture.retrieve()[1] for capture in self._captures]
        if self.side_by_side:
            left, right = split_side_by_side(frames[0])
        else:
            left, right = frames
        check_pair(left, right)
        return StereoFrame(left, right, stamp_ns)

    def close(self) -> None:
        """Release the devices."""
        for capture in self._captures:
            capture.release()


class VideoSource(StereoSource):
    """Two video files, or one side-by-side file (``right_path`` empty)."""

    def __init__(self, left_path: str, right_path: str, loop: bool,
                 rate_hz: float = 0.0) -> None:
        """Open the file(s); the rate is the file's own unless ``rate_hz`` > 0.

        Raises:
            SourceError: a file is missing or cannot be decoded.

        """
        self.side_by_side = not right_path
        self.loop = loop
        self.finite = not loop
        paths = [left_path] if self.side_by_side else [left_path, right_path]
        for path in paths:
            if not Path(path).is_file():
                raise SourceError(f'video file not found: {path!r}')
        self._captures = [_open_capture(path, 'video file') for path in paths]
        self._frames_read = 0
        rates = [float(capture.get(cv2.CAP_PROP_FPS) or 0.0) for capture in self._captures]
        file_rate = rates[0]
        self.rate_hz = rate_hz if rate_hz > 0 else (file_rate if file_rate > 0 else 30.0)
        self.warnings: list[str] = []
        if len(rates) == 2 and min(rates) > 0 and abs(rates[0] - rates[1]) > 0.01 * max(rates):
            # Paired frame by frame, the pairs drift apart in time.
            self.warnings.append(f'the left video is {rates[0]:g} fps and the right one '
                                 f'{rates[1]:g} fps: frames are paired one by one, so the '
                                 'pairs drift apart in time; record both at one rate')
        counts = [int(capture.get(cv2.CAP_PROP_FRAME_COUNT) or 0) for capture in self._captures]
        if len(counts) == 2 and min(counts) > 0 and counts[0] != counts[1]:
            # Looping, the longer file's end was never played, without a word.
            self.warnings.append(f'the left video has {counts[0]} frames and the right one '
                                 f'{counts[1]}: pairs are taken frame by frame, so only the '
                                 f'first {min(counts)} of each are played'
                                 + (', over and over' if loop else ''))

    def read(self) -> StereoFrame | None:
        """Return the next pair (rewinding first when looping)."""
        frames = self._read_frames()
        if frames is None and self.loop:
            for capture in self._captures:
                capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
            frames = self._read_frames()
        if frames is None:
            return None
        if self.side_by_side:
            left, right = split_side_by_side(frames[0])
        else:
            left, right = frames
        check_pair(left, right)
        return StereoFrame(left, right, time.time_ns())

    def _read_frames(self) -> list[Image] | None:
        frames = [capture.read() for capture in self._captures]
        ended = [side for side, (ok, _) in zip(('left', 'right'), frames, strict=False) if not ok]
        if len(ended) == 1 and not self.loop and not self.side_by_side:
            other = 'right' if ended[0] == 'left' else 'left'
            self.end_note = (f'the {ended[0]} video ended after {self._frames_read} frames, '
                             f'before the {other} one')
        if ended:
            self._frames_read = 0
            return None
        self._frames_read += 1
        return [frame for _, frame in frames]

    def close(self) -> None:
        """Release the files."""
        for capture in self._captures:
            capture.release()


class ImageFolderSource(StereoSource):
    """Pairs of image files in a folder, paired by name (:mod:`mocap_ros.core.image_pairs`).

    Patterns are globs relative to the folder, e.g. ``left*.png`` / ``right*.png`` or
    ``left/*.png`` / ``right/*.png``; ``left07.png`` pairs with ``right07.png``. Frames play in
    the natural order of the names, numbers read as numbers (``left9`` before ``left10``). Two
    lists with no name in common but of equal length are paired in that order
    (``paired_by_name`` is then False). Images are read as they are stored (grey or BGR).
    Decoded pairs are kept in memory up to ``cache_bytes`` so that a looping folder is decoded
    once (decoding two PNGs takes milliseconds, more than the rest of the pipeline).
    """

    def __init__(self, folder: str | Path, left_pattern: str, right_pattern: str,
                 rate_hz: float, loop: bool = False, cache_bytes: int = 256 << 20) -> None:
        """List the pairs.

        Raises:
            SourceError: the folder is missing, holds no match, or images without a partner.

        """
        folder = Path(folder)
        if not folder.is_dir():
            raise SourceError(f'image folder not found: {str(folder)!r}')
        try:
            pairs = pair_image_files(folder, left_pattern, right_pattern)
        except ValueError as exc:
            raise SourceError(str(exc)) from exc
        self.left_files, self.right_files = pairs.left, pairs.right
        self.paired_by_name = pairs.by_name
        if rate_hz <= 0:
            raise SourceError(f'rate must be positive, not {rate_hz}')
        self.rate_hz = rate_hz
        self.loop = loop
        self.finite = not loop
        self._index = 0
        self._cache: dict[int, tuple[Image, Image]] = {}
        self._cache_room = cache_bytes

    @property
    def pair_names(self) -> list[str]:
        """File names of the left images, in reading order."""
        return [Path(path).name for path in self.left_files]

    def read(self) -> StereoFrame | None:
        """Return the next pair; FrameError for a file that cannot be decoded."""
        if self._index >= len(self.left_files):
            if not self.loop:
                return None
            self._index = 0
        index = self._index
        self._index += 1
        cached = self._cache.get(index)
        if cached is not None:
            return StereoFrame(cached[0], cached[1], time.time_ns())
        left_path, right_path = self.left_files[index], self.right_files[index]
        left, right = _read_image_file(left_path), _read_image_file(right_path)
        left, right = _to_mono_or_bgr(left), _to_mono_or_bgr(right)
        check_pair(left, right)
        if self.loop and left.nbytes + right.nbytes <= self._cache_room:
            # Consumers only read frames, so sharing the arrays between loops is safe.
            self._cache[index] = (left, right)
            self._cache_room -= left.nbytes + right.nbytes
        return StereoFrame(left, right, time.time_ns())


def _read_image_file(path: str) -> Image:
    """Decode an image file as stored (FrameError if it cannot be, or is a cut-short JPEG)."""
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise FrameError(f'cannot read {path}: {exc.strerror or exc}') from exc
    if truncated_jpeg(data):
        raise FrameError(f'{path} is a truncated JPEG (no end-of-image marker)')
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if image is None:
        raise FrameError(f'cannot decode {path}')
    return np.asarray(image)


def _to_mono_or_bgr(image: Image) -> Image:
    if image.dtype == np.uint16:  # as mono16 images are read (camera_encodings)
        image = to_8_bits(image)
    if image.dtype != np.uint8:
        raise FrameError(f'image depth {image.dtype} is neither 8 nor 16 bits')
    if image.ndim == 3 and image.shape[2] == 4:
        return np.asarray(cv2.cvtColor(image, cv2.COLOR_BGRA2BGR))
    if image.ndim == 3 and image.shape[2] == 1:
        return image[:, :, 0]
    return image


class SyntheticSource(StereoSource):
    """The built-in synthetic scene (mocap_ros.core.synth), rendered live at ``rate_hz``."""

    def __init__(self, width: int, height: int, gesture: str, seed: int,
                 rate_hz: float) -> None:
        """Create the renderer.

        Raises:
            SourceError: the synthetic scene module is not available or rejects the settings.

        """
        try:
            from mocap_ros.core.synth.live import SyntheticStereoSource
        except ImportError as exc:
            raise SourceError(f'synthetic source unavailable (mocap_ros.core.synth.live: '
                              f'{exc})') from exc
        try:
            self._scene = SyntheticStereoSource(width, height, gesture, seed, rate_hz=rate_hz)
        except (ValueError, KeyError) as exc:
            raise SourceError(f'synthetic source: {exc}') from exc
        calibration = getattr(self._scene, 'calibration', None)
        if calibration is None:
            from mocap_ros.core.synth.calibration import calibration_from_intrinsics

            calibration = calibration_from_intrinsics(self._scene.intrinsics)
        self.calibration = calibration
        self.rate_hz = rate_hz

    def read(self) -> StereoFrame | None:
        """Render the next pair, stamped like a camera: the wall clock at capture.

        The motion follows the scene's own clock (frame ``k`` at ``k / rate_hz``), so it is
        the same whatever the load; the stamp is when the pair was taken, so latency measured
        downstream is real and does not drift when the timer runs late.
        """
        capture_ns = time.time_ns()
        left, right, _ = self._scene.next_frame()
        check_pair(left, right)
        return StereoFrame(left, right, capture_ns)
