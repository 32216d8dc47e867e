"""The attention node with ``AttentionProcessor.process`` frozen once it has found a head.

Until then it computes every frame, so the frozen graph publishes a frame's points (and the pose
generator its joints) whenever the real one would in steady tracking.
"""

from __future__ import annotations

from mocap_ros.core.attention import AttentionProcessor
from mocap_ros.nodes.attention import NODE_CLASS, main
from mocap_ros.tools.frozen_nodes import freeze_method

freeze_method(AttentionProcessor, 'process', until=lambda result: result.head is not None)

__all__ = ['NODE_CLASS', 'main']

if __name__ == '__main__':
    raise SystemExit(main())
