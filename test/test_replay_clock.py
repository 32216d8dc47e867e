"""ReplayClock: recorded spacing kept, lateness absorbed up to a bound, never a burst."""

from __future__ import annotations

import itertools

import pytest

from mocap_ros.core.replay_clock import ReplayClock


def test_the_first_message_is_due_at_once_and_the_rest_keep_their_spacing() -> None:
    clock = ReplayClock()
    assert clock.due_s(2.0, now_s=100.0) == 100.0  # offsets count from the first message seen
    assert clock.due_s(2.5, now_s=100.1) == pytest.approx(100.5)
    assert clock.sending(2.5, now_s=100.5) == 0.0
    assert clock.due_s(3.0, now_s=100.6) == pytest.approx(101.0)


def test_rate_divides_the_spacing() -> None:
    clock = ReplayClock(rate=4.0)
    clock.due_s(0.0, now_s=10.0)
    assert clock.due_s(1.0, now_s=10.0) == pytest.approx(10.25)


def test_small_lateness_is_absorbed() -> None:
    clock = ReplayClock(max_lateness_s=0.01)
    clock.due_s(0.0, now_s=0.0)
    assert clock.sending(0.1, now_s=0.108) == 0.0
    assert clock.due_s(0.2, now_s=0.11) == pytest.approx(0.2)  # schedule unchanged
    assert clock.delays == 0


def test_a_late_message_moves_the_rest_of_the_schedule_instead_of_a_burst() -> None:
    period = 1 / 30
    clock = ReplayClock(max_lateness_s=0.01)
    now = 0.0
    sent = []
    for k in range(20):
        due = clock.due_s(k * period, now)
        now = max(now, due)
        if k == 5:
            now += 0.5  # the player is descheduled for half a second before frame 5 goes out
        clock.sending(k * period, now)
        sent.append(now)
    gaps = [b - a for a, b in itertools.pairwise(sent)]
    assert min(gaps) == pytest.approx(period)  # no frame went out early to catch up
    assert clock.delays == 1
    assert clock.delay_s == pytest.approx(0.5)
    assert sent[-1] == pytest.approx(19 * period + 0.5)
    assert clock.delay_note(0.5) == ('fell 500 ms behind the recorded timing (1 time, 0.50 s '
                                     'in all): the rest of the replay moves by as much')
    clock.sending(20 * period, now + 1.0)
    assert '(2 times, 1.' in clock.delay_note(0.9)


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match='rate'):
        ReplayClock(rate=0.0)
    with pytest.raises(ValueError, match='max_lateness_s'):
        ReplayClock(max_lateness_s=-1.0)
