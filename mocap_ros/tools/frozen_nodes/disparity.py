"""The disparity node with ``DisparityProcessor.process`` frozen after the first frame."""

from __future__ import annotations

from mocap_ros.core.disparity import DisparityProcessor
from mocap_ros.nodes.disparity import NODE_CLASS, main
from mocap_ros.tools.frozen_nodes import freeze_method

freeze_method(DisparityProcessor, 'process')

__all__ = ['NODE_CLASS', 'main']

if __name__ == '__main__':
    raise SystemExit(main())
