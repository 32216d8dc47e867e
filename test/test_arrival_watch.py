"""ArrivalWatch: a stopped stream told from a slow one, and from one not started yet."""

from __future__ import annotations

from mocap_ros.core.arrival_watch import ArrivalWatch


def test_a_stream_is_overdue_against_its_own_pace() -> None:
    now = [0.0]
    watch = ArrivalWatch(stopped_after_s=2.0, missing_after_s=10.0, clock=lambda: now[0])
    assert watch.overdue_s() is None  # not subscribed yet
    watch.start()
    now[0] = 9.0
    assert watch.overdue_s() is None and not watch.came
    now[0] = 10.5
    assert watch.overdue_s() == 10.5  # never came
    for _ in range(5):  # a 1 fps source
        watch.arrived()
        now[0] += 1.0
    assert watch.came
    now[0] += 0.9  # 1.9 s since the last: slow, not stopped
    assert watch.overdue_s() is None
    now[0] += 0.2
    assert watch.overdue_s() is not None  # 2.1 s: two intervals and the least silence
    assert watch.overdue_s(at_least_s=3.0) is None  # a longer report period asks more
    fast = ArrivalWatch(stopped_after_s=2.0, missing_after_s=10.0, clock=lambda: now[0])
    fast.start()
    for _ in range(30):  # 30 fps: the least silence rules
        fast.arrived()
        now[0] += 1 / 30
    now[0] += 1.0
    assert fast.overdue_s() is None
    now[0] += 1.1
    assert fast.overdue_s() is not None
