"""Views costly to build (the attention image, the meshes): only while subscribed, rate-capped."""

from __future__ import annotations

import pytest

from mocap_ros.ros.throttled_publisher import ThrottledPublisher


class FakePublisher:
    def __init__(self) -> None:
        self.subscribers = 0
        self.sent: list[object] = []

    def get_subscription_count(self) -> int:
        return self.subscribers

    def publish(self, msg: object) -> None:
        self.sent.append(msg)


def test_a_message_is_due_only_while_subscribed_and_at_most_at_the_rate() -> None:
    now = [100.0]
    publisher = FakePublisher()
    throttled = ThrottledPublisher(publisher, 10.0, clock=lambda: now[0])  # type: ignore[arg-type]
    assert not throttled.due()  # nobody subscribes: nothing is built
    publisher.subscribers = 1
    sent = []
    for _ in range(30):  # 30 frames at about 30 fps
        if throttled.due():
            throttled.publish(now[0])
            sent.append(now[0])
        now[0] += 0.034
    assert len(sent) == 10 and publisher.sent == sent
    throttled.max_rate_hz = 0.0
    assert not throttled.due() and throttled.max_rate_hz == 0.0
    throttled.max_rate_hz = 2.0  # a new rate lets the next one through at once
    assert throttled.due() and not throttled.due()
    assert throttled.max_rate_hz == pytest.approx(2.0)
    with pytest.raises(ValueError, match='max_rate_hz must be >= 0'):
        throttled.max_rate_hz = -1.0
