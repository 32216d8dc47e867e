"""Stereo pairs from a recorded bag: rosbag2 (sqlite3 or MCAP) or ROS 1, read with rosbags.

A :class:`~mocap_ros.core.stereo_sources.StereoSource` like the others: :class:`BagSource`
keeps the recorded header stamps (on later loops shifted by whole loop lengths, so that time
keeps moving forward) and gives each frame ``play_offset_s``, when to play it relative to the
first frame at the chosen rate.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from mocap_ros.core.bag_errors import bag_open_error
from mocap_ros.core.camera_encodings import (
    CAMERA_ENCODINGS,
    PIXEL_LAYOUTS,
    ImageDataError,
    decode_camera_image,
    pixel_array,
)
from mocap_ros.core.camera_info import (
    CameraCalibration,
    StereoCalibration,
    calibration_from_fields,
    roi_of,
)
from mocap_ros.core.compressed_images import decode_compressed
from mocap_ros.core.stamp_pairing import PAIRING_MODES, StampPairing, pair_stamps
from mocap_ros.core.stamp_sync import ExactTimeSynchronizer
from mocap_ros.core.stereo_sources import (
    FrameError,
    Image,
    SourceError,
    StereoFrame,
    StereoSource,
    check_pair,
)

_IMAGE_TYPE = 'sensor_msgs/msg/Image'
_COMPRESSED_TYPE = 'sensor_msgs/msg/CompressedImage'
_CAMERA_IMAGE_TYPES = (_IMAGE_TYPE, _COMPRESSED_TYPE)
_INFO_TYPE = 'sensor_msgs/msg/CameraInfo'


def bag_image_to_array(msg: Any) -> Image:
    """Decode a (rosbags) sensor_msgs/Image or CompressedImage as mono or BGR uint8.

    Every camera encoding of :mod:`mocap_ros.core.camera_encodings` is read: Bayer and YUV
    4:2:2 come out in colour, mono16 as mono8. Compressed images are read as
    :mod:`mocap_ros.core.compressed_images` says.

    Raises:
        FrameError: unsupported encoding or format, empty, truncated or undecodable data.

    """
    if hasattr(msg, 'format') and not hasattr(msg, 'encoding'):
        try:
            return decode_compressed(msg.data, str(msg.format))
        except ImageDataError as exc:
            raise FrameError(f'compressed image: {exc}') from exc
    layout = PIXEL_LAYOUTS.get(msg.encoding)
    if layout is None:
        raise FrameError(f'unsupported encoding {msg.encoding!r} '
                         f'({", ".join(CAMERA_ENCODINGS)})')
    try:
        pixels = pixel_array(np.asarray(msg.data, dtype=np.uint8), int(msg.width),
                             int(msg.height), int(msg.step), layout,
                             bool(getattr(msg, 'is_bigendian', False)))
        image = decode_camera_image(pixels, msg.encoding)
    except ImageDataError as exc:
        raise FrameError(f'{msg.encoding} image: {exc}') from exc
    if msg.encoding == 'rgb8':
        image = np.asarray(cv2.cvtColor(image, cv2.COLOR_RGB2BGR), dtype=np.uint8)
    return image


def _stamp_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _frame_stamp(msg: Any, log_ns: int) -> int:
    """The image's header stamp, or its recording time when it is stamped 0."""
    return _stamp_ns(msg) or int(log_ns)


def _info_field(msg: Any, name: str) -> Any:
    """A CameraInfo matrix field: ``d k r p`` in ROS 2, ``D K R P`` in ROS 1 bags."""
    value = getattr(msg, name, None)
    return getattr(msg, name.upper()) if value is None else value


class BagSource(StereoSource):
    """Left/right image topics of a rosbag2 (sqlite3 or MCAP) or ROS 1 bag, paired by stamp.

    An image topic holds sensor_msgs/Image or CompressedImage; a topic the bag lacks is
    looked for with ``/compressed`` appended (image_transport's name for it). Left and right
    pair by equal header stamp, or by nearest stamp for cameras stamped one by one (see
    :mod:`mocap_ros.core.stamp_pairing`; ``pairing``), and a pair carries the left stamp. An
    image stamped 0 (a driver that does not stamp) takes its recording time as its stamp.
    Frames play at the times they were recorded (as ``ros2 bag play``; the left image's), the
    intervals divided by ``rate_factor``. The first camera_info message of each info topic,
    when the bag has both, becomes :attr:`calibration`.

    Attributes:
        topics: the (left, right) image topics read.
        pairing: how the stamps paired (:class:`~mocap_ros.core.stamp_pairing.StampPairing`).

    """

    def __init__(self, path: str | Path, left_topic: str, right_topic: str,
                 left_info_topic: str, right_info_topic: str, rate_factor: float = 1.0,
                 loop: bool = False, pairing: str = 'auto', pairing_tolerance_s: float = 0.0,
                 use_camera_info: bool = True) -> None:
        """Open the bag, check its topics and pair the stamps.

        Args:
            path: bag folder or file.
            left_topic: left image topic.
            right_topic: right image topic.
            left_info_topic: left camera_info topic (used when both are present).
            right_info_topic: right camera_info topic.
            rate_factor: playback speed relative to the recording.
            loop: start again at the end.
            pairing: ``auto``, ``exact`` or ``approximate``
                (:func:`~mocap_ros.core.stamp_pairing.pair_stamps`).
            pairing_tolerance_s: approximate: largest stamp difference paired, s (0: half the
                left camera's frame period).
            use_camera_info: read the calibration from the info topics (False: the caller
                has one of its own, e.g. the user's calibration files).

        Raises:
            SourceError: the bag is missing or unreadable, lacks an image topic, or no left
                and right frames pair.

        """
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        path = Path(path)
        if not path.exists():
            raise SourceError(f'bag not found: {str(path)!r}')
        if rate_factor <= 0:
            raise SourceError(f'rate_factor must be positive, not {rate_factor}')
        if pairing not in PAIRING_MODES:
            raise SourceError(f'bag pairing {pairing!r} is not one of {", ".join(PAIRING_MODES)}')
        if not (pairing_tolerance_s >= 0 and math.isfinite(pairing_tolerance_s)):
            raise SourceError('bag pairing tolerance must be a finite number of seconds >= 0, '
                              f'not {pairing_tolerance_s}')
        self.rate_factor = rate_factor
        self.loop = loop
        self.finite = not loop
        self.notes: list[str] = []
        self.warnings: list[str] = []
        #: Info topics the bag lacks, when it has camera_info on neither or only one of them.
        self.missing_info_topics: list[str] = []
        self._use_camera_info = use_camera_info
        try:
            self._reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
            self._reader.open()
        except Exception as exc:  # rosbags raises many kinds for damaged files
            raise SourceError(bag_open_error(path, exc)) from exc
        try:
            self._setup(left_topic, right_topic, left_info_topic, right_info_topic, pairing,
                        round(pairing_tolerance_s * 1e9))
        except SourceError:
            self._reader.close()
            raise
        except Exception as exc:
            self._reader.close()
            raise SourceError(f'cannot read bag {str(path)!r}: {exc}') from exc

    def _image_topic(self, topics: dict[str, list[Any]], topic: str) -> str:
        """Return ``topic``, or its ``/compressed`` topic when only that is in the bag."""
        for name in (topic, topic.rstrip('/') + '/compressed'):
            if any(c.msgtype in _CAMERA_IMAGE_TYPES for c in topics.get(name, ())):
                return name
        images = sorted(t for t, conns in topics.items()
                        if any(c.msgtype in _CAMERA_IMAGE_TYPES for c in conns))
        raise SourceError(f'bag has no image topic {topic!r} ({_IMAGE_TYPE} or '
                          f'{_COMPRESSED_TYPE}; image topics: {", ".join(images) or "none"})')

    def _setup(self, left_topic: str, right_topic: str, left_info_topic: str,
               right_info_topic: str, pairing: str, tolerance_ns: int) -> None:
        topics: dict[str, list[Any]] = {}
        for connection in self._reader.connections:
            topics.setdefault(connection.topic, []).append(connection)
        self.topics = (self._image_topic(topics, left_topic),
                       self._image_topic(topics, right_topic))
        if self.topics != (left_topic, right_topic):
            fallbacks = [t for t, given in zip(self.topics, (left_topic, right_topic),
                                               strict=True) if t != given]
            self.notes.append(f'reading image_transport\'s compressed topics '
                              f'{" and ".join(fallbacks)} (the bag has no raw ones of those '
                              'names)')
        self._left_topic = self.topics[0]
        self._image_connections = [c for topic in self.topics for c in topics[topic]
                                   if c.msgtype in _CAMERA_IMAGE_TYPES]
        if self._use_camera_info:
            self.calibration = self._read_calibration(topics, left_info_topic,
                                                      right_info_topic)
        stamps: tuple[list[int], list[int]] = ([], [])
        left_log_ns: dict[int, int] = {}
        unstamped = 0
        for connection, log_ns, raw in self._reader.messages(
                connections=self._image_connections):
            msg = self._reader.deserialize(raw, connection.msgtype)
            stamp = _frame_stamp(msg, log_ns)
            unstamped += stamp != _stamp_ns(msg)
            is_right = connection.topic != self._left_topic
            stamps[is_right].append(stamp)
            if not is_right:
                left_log_ns.setdefault(stamp, log_ns)
        for topic, side_stamps in zip(self.topics, stamps, strict=True):
            if not side_stamps:
                raise SourceError(f'bag topic {topic!r} holds no messages')
        if unstamped:
            self.warnings.append(f'{unstamped} images are stamped 0 (their driver did not stamp '
                              'them): their recording time is their stamp')
        self._check_stamp_order(stamps[0])
        self.pairing: StampPairing = pair_stamps(stamps[0], stamps[1], pairing, tolerance_ns)
        self._check_pairing(stamps[0], stamps[1])
        lefts = sorted(set(self.pairing.right_to_left.values()))
        count = len(lefts)
        stamp_period = (lefts[-1] - lefts[0]) / (count - 1) if count > 1 else 1e9 / 30
        self._loop_ns = int(lefts[-1] - lefts[0] + stamp_period)
        logged = sorted(left_log_ns[stamp] for stamp in lefts)
        self._first_log_ns = logged[0]
        log_period = (logged[-1] - logged[0]) / (count - 1) if count > 1 else 1e9 / 30
        self._loop_log_ns = logged[-1] - logged[0] + log_period
        self.rate_hz = 1e9 / log_period * self.rate_factor if log_period > 0 else 30.0
        self._loop_index = 0
        self._messages = self._pairs()

    def _check_stamp_order(self, left: list[int]) -> None:
        """Warn of left stamps (in recorded order) that go back or repeat.

        They are played as recorded; their frames are dropped downstream (older than the last
        frame posed, or posed already).
        """
        backwards = sum(later < earlier for earlier, later in itertools.pairwise(left))
        repeated = len(left) - len(set(left))
        if backwards:
            self.warnings.append(
                f'{backwards} left images are stamped earlier than the one recorded before them: '
                'they are played in recorded order, and the pose generator drops a frame older '
                'than the last it posed (a step back of more than 1 s restarts its pairing)')
        if repeated:
            self.warnings.append(
                f'{repeated} left images repeat the stamp of an earlier one: each is played; '
                'the pose generator drops a stamp it posed already, unless the stamps stepped '
                'back more than 1 s in between (its pairing then starts afresh)')

    def _check_pairing(self, left: list[int], right: list[int]) -> None:
        pairing = self.pairing
        paired = len(pairing.right_to_left)
        offset_ms = pairing.median_offset_ns / 1e6
        if not paired:
            if not pairing.approximate:  # how far apart the nearest stamps are
                offset_ms = pair_stamps(left, right, 'approximate').median_offset_ns / 1e6
            hint = (f'their nearest stamps differ by {offset_ms:+.1f} ms (median): pair them '
                    'with bag_pairing approximate' if not pairing.approximate else
                    f'none is within {pairing.tolerance_ns / 1e6:.1f} ms of the other camera\'s '
                    'nearest frame (bag_pairing_tolerance_s)')
            raise SourceError(f'no left and right frames of the bag pair ({len(left)} left, '
                              f'{len(right)} right on {self.topics[0]!r} and {self.topics[1]!r}):'
                              f' {hint}')
        unpaired = len(set(left)) - len(set(pairing.right_to_left.values()))
        if unpaired and not pairing.approximate:
            self.warnings.append(f'{unpaired} of {len(set(left))} left frames have no right frame '
                              'with their stamp: they are skipped')
        if pairing.approximate:
            self.notes.append(
                f'left and right stamps differ (cameras stamped one by one): paired by nearest '
                f'stamp within {pairing.tolerance_ns / 1e6:.1f} ms, right {offset_ms:+.1f} ms '
                f'from left (median); {paired} pairs of {len(set(left))} left frames, each '
                'pair with the left stamp')

    def _read_calibration(self, topics: dict[str, list[Any]], left_topic: str,
                          right_topic: str) -> StereoCalibration | None:
        cameras: list[CameraCalibration] = []
        for topic in (left_topic, right_topic):
            connections = [c for c in topics.get(topic, ()) if c.msgtype == _INFO_TYPE]
            if not connections:  # rosbags reads every topic for an empty connection list
                self.missing_info_topics.append(topic)
                continue
            first: CameraCalibration | None = None
            for conn, _, raw in self._reader.messages(connections=connections):
                msg: Any = self._reader.deserialize(raw, conn.msgtype)
                camera: CameraCalibration | None = None
                try:
                    camera = calibration_from_fields(
                        msg.width, msg.height, topic, msg.distortion_model,
                        _info_field(msg, 'd'), _info_field(msg, 'k'), _info_field(msg, 'r'),
                        _info_field(msg, 'p'), msg.binning_x, msg.binning_y, roi_of(msg))
                except ValueError as exc:
                    if first is None:
                        raise SourceError(f'bag camera_info {topic!r}: {exc}') from exc
                if first is None and camera is not None:
                    first = camera
                    cameras.append(first)
                elif camera != first:
                    # A calibration that changes part way is not followed: say so.
                    self.warnings.append(
                        f'camera_info on {topic} changes at stamp {_stamp_ns(msg)} ns: the '
                        'first one is used for the whole bag (give camera_info URLs to choose '
                        'another)')
                    break
            if first is None:
                self.missing_info_topics.append(topic)
        if self.missing_info_topics:
            return None
        stereo = StereoCalibration(cameras[0], cameras[1])
        try:
            stereo.validate()
        except ValueError as exc:
            raise SourceError(f'bag camera_info: {exc} (give left_camera_info_url and '
                              'right_camera_info_url to use calibration files instead)') from exc
        return stereo

    def _pairs(self) -> Iterator[tuple[tuple[Any, int, int], tuple[Any, int, int]]]:
        """Yield ((left msg, stamp, log time), (right ...)) pairs in recorded order."""
        sync: ExactTimeSynchronizer[tuple[Any, int, int]] = ExactTimeSynchronizer(
            2, queue_size=10)
        partner = self.pairing.right_to_left
        for connection, log_ns, raw in self._reader.messages(
                connections=self._image_connections):
            msg = self._reader.deserialize(raw, connection.msgtype)
            stamp: int | None = _frame_stamp(msg, log_ns)
            stream = 0 if connection.topic == self._left_topic else 1
            if stream == 1 and stamp is not None:
                stamp = partner.get(stamp)  # keyed by its left partner's stamp
            if stamp is None:
                continue
            pair = sync.add(stream, stamp, (msg, stamp, log_ns))
            if pair is not None:
                yield pair[0], pair[1]

    def read(self) -> StereoFrame | None:
        """Return the next pair in recorded order (FrameError for a damaged message)."""
        try:
            pair = next(self._messages, None)
        except Exception as exc:  # a damaged chunk: skip the rest of this pass
            self._messages = iter(())
            raise FrameError(f'cannot read bag message: {exc}') from exc
        if pair is None:
            if not self.loop:
                return None
            self._loop_index += 1
            self._messages = self._pairs()
            pair = next(self._messages, None)
            if pair is None:
                return None
        (left_msg, stamp, log_ns), (right_msg, _, _) = pair
        left, right = bag_image_to_array(left_msg), bag_image_to_array(right_msg)
        check_pair(left, right)
        shifted = stamp + self._loop_index * self._loop_ns
        played_ns = log_ns - self._first_log_ns + self._loop_index * self._loop_log_ns
        return StereoFrame(left, right, shifted, played_ns / 1e9 / self.rate_factor)

    def close(self) -> None:
        """Close the bag."""
        self._reader.close()
