"""The per-frame choice of match threads (``match_threads: 0``)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from test_disparity import default_params, textured_pair

from mocap_ros.core.camera_info import ideal_stereo
from mocap_ros.core.disparity import DisparityProcessor
from mocap_ros.core.match_threads import DutyCycleSwitch, MatchThreadChooser


def play(chooser: MatchThreadChooser, start: float, interval: float, duration: float,
         frames: int) -> tuple[list[int], float]:
    """Frames every ``interval`` s taking ``duration`` s; the threads chosen, the next start."""
    chosen = []
    for _ in range(frames):
        chosen.append(chooser.start(start))
        chooser.finish(duration)
        start += interval
    return chosen, start


def test_one_thread_at_a_camera_rate_two_near_saturation_and_back() -> None:
    chooser = MatchThreadChooser(window=15)
    chosen, now = play(chooser, 0.0, 1 / 30, 0.005, 60)  # 15 % busy
    assert set(chosen) == {1}
    chosen, now = play(chooser, now, 0.010, 0.006, 30)  # 60 % busy on one thread
    assert chosen[-1] == 2 and chosen[0] == 1
    # On two threads the frames are shorter (35 %): still above the way back.
    chosen, now = play(chooser, now, 0.010, 0.0035, 30)
    assert set(chosen) == {2}
    chosen, now = play(chooser, now, 1 / 30, 0.004, 40)  # the camera slows down again
    assert chosen[-1] == 1


def test_a_stalled_frame_does_not_switch() -> None:
    chooser = MatchThreadChooser(window=15)
    _, now = play(chooser, 0.0, 1 / 30, 0.005, 30)
    chosen, now = play(chooser, now, 1 / 30, 0.080, 1)  # one 80 ms stall
    chosen += play(chooser, now, 1 / 30, 0.005, 30)[0]
    assert set(chosen) == {1}


@pytest.mark.parametrize('window, one_below, two_above', [(0, 0.2, 0.4), (5, 0.4, 0.2),
                                                          (5, 0.0, 0.4)])
def test_bad_settings_raise(window: int, one_below: float, two_above: float) -> None:
    with pytest.raises(ValueError):
        MatchThreadChooser(window, two_above=two_above, one_below=one_below)


def test_processor_on_auto_uses_two_threads_back_to_back() -> None:
    left, right, _ = textured_pair(160, 120)
    params = replace(default_params(), match_threads=0)
    processor = DisparityProcessor(ideal_stereo(160, 120, 200.0, 0.1), params)
    try:
        assert processor.match_threads == 1
        for _ in range(20):  # no gap between frames: a duty cycle near 1
            processor.process(left, right)
        assert processor.match_threads == 2
    finally:
        processor.close()


def test_the_switch_is_busy_while_the_work_fills_most_of_the_frame_time() -> None:
    switch = DutyCycleSwitch(window=5, busy_above=0.4, idle_below=0.2)
    busy = []
    now = 0.0
    for duration in [0.003] * 8 + [0.008] * 8 + [0.003] * 8:  # 30 %, 80 %, 30 % of 10 ms
        busy.append(switch.start(now))
        switch.finish(duration)
        now += 0.010
    assert not any(busy[:8]) and busy[15]
    assert all(busy[16:])  # 30 % is above the way back


def test_match_takes_one_or_two_threads_per_call() -> None:
    left, right, _ = textured_pair(160, 120)
    rig = ideal_stereo(160, 120, 200.0, 0.1)
    processor = DisparityProcessor(rig, replace(default_params(), match_threads=2))
    single = DisparityProcessor(rig, replace(default_params(), match_threads=1))
    try:
        pair = processor.rectify(left, right)
        one = processor.match(pair, threads=1).disparity
        assert np.array_equal(one, single.process(left, right).disparity)
        with pytest.raises(ValueError, match='threads 3'):
            processor.match(pair, threads=3)
    finally:
        processor.close()
        single.close()
