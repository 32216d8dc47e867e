"""The attention node with ``AttentionProcessor.process`` frozen after the first frame."""

from __future__ import annotations

from mocap_ros.core.attention import AttentionProcessor
from mocap_ros.nodes.attention import NODE_CLASS, main
from mocap_ros.tools.frozen_nodes import freeze_method

freeze_method(AttentionProcessor, 'process')

__all__ = ['NODE_CLASS', 'main']

if __name__ == '__main__':
    raise SystemExit(main())
