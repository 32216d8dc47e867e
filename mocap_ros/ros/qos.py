"""QoS profiles: images drop old frames instead of queueing latency without bound."""

from __future__ import annotations

import copy
from typing import Any

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.qos_overriding_options import QoSOverridingOptions

#: Image and camera_info subscriptions: ROS's sensor-data profile (``qos_profile_sensor_data``,
#: as image_transport and stereo_image_proc subscribe), best effort, the newest five frames. A
#: node descheduled for up to four frame periods loses nothing (at 100 fps, two frames were too
#: few for this VM's stalls); a node slower than its camera lags at most five frames behind.
IMAGE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)

#: Publishers of images: reliable, which matches both reliable and best-effort subscribers.
IMAGE_PUB_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=2,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: Small per-frame results (points, joint states): reliable with a short queue.
RESULT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: Latched state (robot_description, model scale): late subscribers get the last value.
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def overridable(profile: QoSProfile) -> dict[str, Any]:
    """Endpoint keyword arguments for ``profile``, overridable by ``qos_overrides`` parameters.

    For ``create_publisher``/``create_subscription``: ``qos_overrides./topic.publisher.depth``
    and the like then take effect. rclpy writes the overrides into the profile object it is
    given, so each endpoint gets its own copy: an override of one topic must not change the
    shared constant, and with it every endpoint created after it.
    """
    return {'qos_profile': copy.copy(profile),
            'qos_overriding_options': QoSOverridingOptions.with_default_policies()}
