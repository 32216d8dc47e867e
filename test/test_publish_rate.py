"""The driver's reported rate, measured between pairs rather than counted per report."""

from __future__ import annotations

import pytest

from mocap_ros.core.publish_rate import PublishRate


def readings(period_s: float, report_s: float, reports: int) -> list[float | None]:
    """Readings, one per report, of a source publishing every ``period_s`` from t = 0.25."""
    rate = PublishRate()
    out: list[float | None] = []
    t = 0.25
    for k in range(1, reports + 1):
        while t <= k * report_s:
            rate.published(t)
            t += period_s
        out.append(rate.reading())
    return out


@pytest.mark.parametrize('hz', [0.5, 2.5, 30.0])
def test_a_slow_or_uneven_rate_reads_as_itself_every_report(hz: float) -> None:
    """Counted per 1 s report, 0.5 Hz read 1.0 and 0.0 in turn, 2.5 Hz 2.0 and 3.0."""
    got = readings(1.0 / hz, 1.0, 8)
    assert got[2:] == pytest.approx([hz] * 6, rel=1e-6)


def test_no_reading_before_two_messages_then_the_last_one_while_none_comes() -> None:
    rate = PublishRate()
    assert rate.reading() is None
    rate.published(1.0)
    assert rate.reading() is None  # one message has no rate
    rate.published(1.5)
    assert rate.reading() == pytest.approx(2.0)
    assert rate.reading() == pytest.approx(2.0)  # nothing since: the next not due yet
    rate.published(2.5)
    assert rate.reading() == pytest.approx(1.0)  # over the interval since 1.5
