"""Pairing two independently stamped cameras (approximate sync) against the true frame pairs."""

from __future__ import annotations

import numpy as np
import pytest

from mocap_ros.core.stamp_sync import ApproximateStereoSynchronizer

PERIOD_NS = 33_333_333
MS = 1_000_000

Frame = tuple[str, int]  # (camera, index)


def camera_events(offset_ns: int, frames: int = 60, jitter_ns: int = 0, seed: int = 0,
                  missing_right: frozenset[int] = frozenset()) -> list[tuple[int, int, int, str]]:
    """(arrival, stream, stamp, label) of both cameras' images and camera_info, by arrival.

    The right camera's frame k is stamped ``offset_ns`` after the left one's; each message
    arrives 1-5 ms after its stamp, so a frame's four messages come in any order.
    """
    rng = np.random.default_rng(seed)
    events = []
    for k in range(frames):
        for camera, offset in ((0, 0), (1, offset_ns)):
            if camera == 1 and k in missing_right:
                continue
            stamp = 1_700_000_000_000_000_000 + k * PERIOD_NS + offset + int(
                rng.integers(-jitter_ns, jitter_ns + 1))
            for stream in (camera, camera + 2):  # image, camera_info
                arrival = stamp + int(rng.integers(1 * MS, 5 * MS))
                label = f'{"LR"[camera]}{"ic"[stream // 2]}{k}'
                events.append((arrival, stream, stamp, label))
    return sorted(events)


def run(sync: ApproximateStereoSynchronizer[str],
        events: list[tuple[int, int, int, str]]) -> list[tuple[int, tuple[str, ...]]]:
    """Feed the events; return (arrival of the completing message, pair) for each pair."""
    return [(arrival, pair) for arrival, stream, stamp, label in events
            for pair in sync.add(stream, stamp, label)]


def frame_indices(pair: tuple[str, ...]) -> tuple[int, ...]:
    return tuple(int(label[2:]) for label in pair)


@pytest.mark.parametrize('offset_ms', [0, 7, -7, 14, -14])
def test_each_left_frame_pairs_with_the_right_frame_of_its_capture(offset_ms: int) -> None:
    events = camera_events(offset_ms * MS, jitter_ns=MS)
    sync: ApproximateStereoSynchronizer[str] = ApproximateStereoSynchronizer()
    pairs = run(sync, events)
    assert [frame_indices(pair) for _, pair in pairs] == [(k, k, k, k) for k in range(60)]
    assert [pair[:2] for _, pair in pairs][:2] == [('Li0', 'Ri0'), ('Li1', 'Ri1')]
    assert sync.dropped == 0


@pytest.mark.parametrize('offset_ms', [7, -7, 14])
def test_a_pair_comes_out_when_its_later_frame_is_complete(offset_ms: int) -> None:
    """No wait for the next frame once the right camera's period is known."""
    events = camera_events(offset_ms * MS)
    complete = {}  # frame index -> arrival of the last of its four messages
    for arrival, _, _, label in events:
        complete[int(label[2:])] = max(complete.get(int(label[2:]), 0), arrival)
    pairs = run(ApproximateStereoSynchronizer[str](), events)
    late = [frame_indices(pair)[0] for arrival, pair in pairs
            if arrival > complete[frame_indices(pair)[0]]]
    assert late in ([], [0]), late  # the first frame may wait: no period known yet


def test_stamps_beyond_the_tolerance_are_not_paired() -> None:
    sync: ApproximateStereoSynchronizer[str] = ApproximateStereoSynchronizer(
        tolerance_ns=10 * MS)
    assert run(sync, camera_events(12 * MS, frames=30)) == []
    assert sync.dropped >= 28  # every left frame but the last one or two, still waiting


def test_a_lost_right_frame_leaves_its_left_frame_unpaired_within_the_tolerance() -> None:
    events = camera_events(5 * MS, frames=20, missing_right=frozenset({8}))
    strict: ApproximateStereoSynchronizer[str] = ApproximateStereoSynchronizer(
        tolerance_ns=10 * MS)
    pairs = [frame_indices(pair)[:2] for _, pair in run(strict, events)]
    assert pairs == [(k, k) for k in range(20) if k != 8]
    assert strict.dropped == 1
    # Without a tolerance, the nearest right frame is taken (as message_filters does).
    loose = [frame_indices(pair)[:2] for _, pair in run(ApproximateStereoSynchronizer[str](),
                                                        events)]
    assert (8, 9) in loose or (8, 7) in loose


def test_identically_stamped_cameras_pair_at_once() -> None:
    sync: ApproximateStereoSynchronizer[str] = ApproximateStereoSynchronizer()
    assert sync.add(0, 100, 'Li') == []
    assert sync.add(2, 100, 'Lc') == []
    assert sync.add(1, 100, 'Ri') == []
    assert sync.add(3, 100, 'Rc') == [('Li', 'Ri', 'Lc', 'Rc')]


def test_an_image_without_its_camera_info_and_a_repeated_stamp_are_counted() -> None:
    sync: ApproximateStereoSynchronizer[str] = ApproximateStereoSynchronizer(queue_size=2)
    for stamp in (100, 200, 300, 400):  # left images whose camera_info never comes
        sync.add(0, stamp, f'L{stamp}')
    assert sync.dropped == 2  # two kept waiting, two pushed out
    sync.add(0, 500, 'L500')
    sync.add(2, 500, 'c500')
    assert sync.dropped == 4  # and the two kept are older than a complete frame
    sync.add(0, 450, 'L450')  # older than a complete left frame: out of order
    sync.add(2, 450, 'c450')
    assert sync.dropped == 5
    with pytest.raises(ValueError, match='stream index 4'):
        sync.add(4, 600, 'x')


def test_a_jump_back_in_time_restarts_the_pairing() -> None:
    """A bag played again with its own stamps, or a restarted driver: pairs resume at once."""
    first = camera_events(7 * MS, frames=20)
    # The same capture replayed: stamps 20 frames (0.67 s) and 30 s back, arriving later.
    later = first[-1][0] + PERIOD_NS
    again = [(later + arrival - first[0][0], stream, stamp - 30_000_000_000, label + 'b')
             for arrival, stream, stamp, label in first]
    sync: ApproximateStereoSynchronizer[str] = ApproximateStereoSynchronizer()
    pairs = run(sync, first + again)
    assert sync.restarts == 1
    replayed = [pair for _, pair in pairs if pair[0].endswith('b')]
    # All but the last frame of each run (it waits for a right frame that never comes).
    assert len(replayed) >= 19 and len(pairs) >= 38
    assert all(frame_indices(tuple(p[:-1] for p in pair)) == (int(pair[0][2:-1]),) * 4
               for pair in replayed)


def test_out_of_order_frames_within_a_second_are_dropped_not_restarted() -> None:
    events = camera_events(0, frames=10)
    late = [(events[-1][0] + MS, stream, stamp, label + 'late')
            for _, stream, stamp, label in camera_events(0, frames=3)]
    sync: ApproximateStereoSynchronizer[str] = ApproximateStereoSynchronizer()
    run(sync, events + late)
    assert sync.restarts == 0 and sync.dropped >= 3


def test_missing_streams_of_the_exact_pairing() -> None:
    from mocap_ros.core.stamp_sync import ExactTimeSynchronizer

    sync: ExactTimeSynchronizer[str] = ExactTimeSynchronizer(4)
    assert sync.missing_streams() == [0, 1, 2, 3]
    for stamp in (100, 200):
        sync.add(0, stamp, 'left')
        sync.add(1, stamp + 5, 'right')  # never the left's stamp
        sync.add(2, stamp, 'left info')
    assert sync.missing_streams() == [3]


def test_recorded_stamps_pair_with_their_mutual_nearest() -> None:
    from mocap_ros.core.stamp_pairing import nearest_pairs, pair_stamps

    ms = 1_000_000
    left = [0, 33 * ms, 66 * ms, 100 * ms, 133 * ms]
    right = [5 * ms, 38 * ms, 105 * ms, 138 * ms]  # the right camera lost its third frame
    # Left 66 ms is nearest to right 38 ms and 105 ms alike, but neither has it as nearest.
    assert nearest_pairs(left, right, 20 * ms) == {
        5 * ms: 0, 38 * ms: 33 * ms, 105 * ms: 100 * ms, 138 * ms: 133 * ms}
    assert nearest_pairs(left, right, 4 * ms) == {}
    assert nearest_pairs([], right, ms) == {} and nearest_pairs([7], [9], 2) == {9: 7}
    pairing = pair_stamps(left, right)  # auto: no stamp in common, so by nearest
    assert pairing.approximate and pairing.median_offset_ns == 5 * ms
    assert pairing.tolerance_ns == 33 * ms // 2  # half the median left period
    assert len(pairing.right_to_left) == 4
    exact = pair_stamps(left, [0, 33 * ms, 66 * ms, 101 * ms])  # 3 of 4 equal: exact
    assert not exact.approximate and exact.right_to_left == {0: 0, 33 * ms: 33 * ms,
                                                             66 * ms: 66 * ms}
    assert pair_stamps(left, right, 'exact').right_to_left == {}
    assert pair_stamps(left, right, 'approximate', 2 * ms).right_to_left == {}
    with pytest.raises(ValueError, match="pairing mode 'nearest'"):
        pair_stamps(left, right, 'nearest')
    with pytest.raises(ValueError, match='must not be negative'):
        pair_stamps(left, right, 'approximate', -1)
