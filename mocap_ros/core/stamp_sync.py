"""Pairing messages of several streams by identical capture stamp (message_filters' exact time)."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from typing import Generic, TypeVar

T = TypeVar('T')

#: A stamp this much older than the newest one is a restart of the source's clock (a bag
#: played again without shifting its stamps, a camera or driver restarted, a clock reset),
#: not a late message: the pairing starts afresh from it instead of dropping everything until
#: the clock passes the old stamps again, as tf2 buffers clear on a jump back in time.
JUMP_BACK_NS = 1_000_000_000


class ExactTimeSynchronizer(Generic[T]):
    """Collect messages from ``n`` streams and emit a tuple once all share one stamp.

    Stamps are integer nanoseconds. At most ``queue_size`` incomplete stamps are kept; the
    oldest is dropped (and counted) when a newer one arrives past that. A set completed for a
    stamp also drops every older incomplete set, since streams arrive in order.
    """

    def __init__(self, streams: int, queue_size: int = 10) -> None:
        if streams < 1 or queue_size < 1:
            raise ValueError('streams and queue_size must be positive')
        self._streams = streams
        self._queue_size = queue_size
        self._pending: OrderedDict[int, list[T | None]] = OrderedDict()
        self.dropped = 0

    def add(self, stream: int, stamp_ns: int, item: T) -> tuple[T, ...] | None:
        """Add ``item`` of ``stream``; return the complete tuple for its stamp, if any."""
        if not 0 <= stream < self._streams:
            raise ValueError(f'stream index {stream} out of range')
        slots = self._pending.get(stamp_ns)
        if slots is None:
            slots = [None] * self._streams
            self._pending[stamp_ns] = slots
            while len(self._pending) > self._queue_size:
                self._pending.popitem(last=False)
                self.dropped += 1
        slots[stream] = item
        if any(slot is None for slot in slots):
            return None
        for old in [s for s in self._pending if s < stamp_ns]:
            del self._pending[old]
            self.dropped += 1
        del self._pending[stamp_ns]
        return tuple(slot for slot in slots if slot is not None)

    def pending_stamps(self) -> Sequence[int]:
        """Stamps still waiting for a stream, oldest first."""
        return list(self._pending)

    def missing_streams(self) -> list[int]:
        """Streams that none of the waiting stamps has (every stream when none waits)."""
        return [stream for stream in range(self._streams)
                if all(slots[stream] is None for slots in self._pending.values())]


class ApproximateStereoSynchronizer(Generic[T]):
    """Pair two cameras that stamp their frames independently (as ``approximate_sync``).

    stereo_image_proc's ``approximate_sync`` does this with message_filters. Streams are 0 left
    image, 1 right image, 2 left camera_info, 3 right camera_info, as for
    :class:`ExactTimeSynchronizer`. Each camera's image and camera_info carry one stamp (a
    driver stamps both from one capture), so they pair exactly; the two cameras then pair by
    nearest stamp. A left frame's nearest right frame is final once a right frame at or after
    it has come (later ones are farther), or, while the right camera runs ahead, once the
    left frame is nearer to the newest right frame than half the right camera's frame period
    (the next right frame would be farther). Frames are paired oldest first; a right frame
    passed over is dropped, and so is a left frame whose nearest right frame is farther than
    ``tolerance_ns`` (when positive). :attr:`dropped` counts the left frames (whose stamps the
    outputs carry) that were not paired. A frame more than :data:`JUMP_BACK_NS` older than its
    camera's newest restarts the pairing (:attr:`restarts` counts it).

    Args:
        queue_size: frames of either camera kept while unpaired, and image/camera_info stamps
            kept while waiting for their partner.
        tolerance_ns: largest stamp difference paired (0: no limit but the nearest frame).
    """

    #: Stamp intervals of the right camera used to estimate its frame period.
    PERIOD_SAMPLES = 9

    def __init__(self, queue_size: int = 10, tolerance_ns: int = 0) -> None:
        if queue_size < 1 or tolerance_ns < 0:
            raise ValueError('queue_size must be positive and tolerance_ns not negative')
        self._tolerance_ns = tolerance_ns
        self._queue_size = queue_size
        # Per camera: its image with its camera_info (streams 0/2 and 1/3).
        self._cameras = (ExactTimeSynchronizer[T](2, queue_size),
                         ExactTimeSynchronizer[T](2, queue_size))
        self._frames: tuple[OrderedDict[int, tuple[T, ...]], ...] = (OrderedDict(),
                                                                     OrderedDict())
        self._right_intervals: list[int] = []
        self._last_stamp: list[int | None] = [None, None]
        self._unpaired_left = 0
        #: Times the stamps jumped back by more than :data:`JUMP_BACK_NS` and pairing restarted.
        self.restarts = 0

    @property
    def dropped(self) -> int:
        """Left frames not paired: without their camera_info, or without a right frame."""
        return self._cameras[0].dropped + self._unpaired_left

    def add(self, stream: int, stamp_ns: int, item: T) -> list[tuple[T, ...]]:
        """Add ``item`` of ``stream``; return the pairs this completes, oldest first.

        A pair is (left image, right image, left info, right info). One message can complete
        two pairs when a left frame waited for the right camera's next frame.
        """
        if not 0 <= stream < 4:
            raise ValueError(f'stream index {stream} out of range')
        camera = stream % 2
        frame = self._cameras[camera].add(stream // 2, stamp_ns, item)
        if frame is None:
            return []
        self._add_frame(camera, stamp_ns, frame)
        return self._pair()

    def _add_frame(self, camera: int, stamp_ns: int, frame: tuple[T, ...]) -> None:
        last = self._last_stamp[camera]
        if last is not None and last - stamp_ns > JUMP_BACK_NS:
            self._restart()
            last = None
        if last is not None and stamp_ns <= last:
            # Out of order or repeated: the pairing needs stamp order.
            self._unpaired_left += camera == 0
            return
        if last is not None and camera == 1:
            self._right_intervals.append(stamp_ns - last)
            del self._right_intervals[: -self.PERIOD_SAMPLES]
        self._last_stamp[camera] = stamp_ns
        frames = self._frames[camera]
        frames[stamp_ns] = frame
        while len(frames) > self._queue_size:
            frames.popitem(last=False)
            self._unpaired_left += camera == 0

    def _restart(self) -> None:
        """Forget both cameras' frames and stamps (their clock jumped back)."""
        self.restarts += 1
        self._unpaired_left += len(self._frames[0])
        for frames in self._frames:
            frames.clear()
        self._right_intervals.clear()
        self._last_stamp = [None, None]

    def _right_half_period(self) -> int | None:
        intervals = sorted(self._right_intervals)
        return intervals[len(intervals) // 2] // 2 if intervals else None

    def _pair(self) -> list[tuple[T, ...]]:
        lefts, rights = self._frames
        pairs: list[tuple[T, ...]] = []
        while lefts and rights:
            left_stamp = next(iter(lefts))
            right_stamp = min(rights, key=lambda stamp: abs(stamp - left_stamp))
            newest_right = next(reversed(rights))
            half_period = self._right_half_period()
            final = newest_right >= left_stamp or (
                half_period is not None and left_stamp - newest_right < half_period)
            if not final:
                break
            left = lefts.pop(left_stamp)
            if self._tolerance_ns and abs(right_stamp - left_stamp) > self._tolerance_ns:
                self._unpaired_left += 1  # its nearest right frame is too far: no partner
                continue
            for stamp in [s for s in rights if s < right_stamp]:
                del rights[stamp]
            right = rights.pop(right_stamp)
            pairs.append((left[0], right[0], left[1], right[1]))
        return pairs
