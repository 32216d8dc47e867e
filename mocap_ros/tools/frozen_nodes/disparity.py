"""The disparity node with ``DisparityProcessor.match`` frozen after the first frame.

Its rectification still runs: the node publishes each frame's rectified image.
"""

from __future__ import annotations

from mocap_ros.core.disparity import DisparityProcessor
from mocap_ros.nodes.disparity import NODE_CLASS, main
from mocap_ros.tools.frozen_nodes import freeze_method

freeze_method(DisparityProcessor, 'match')

__all__ = ['NODE_CLASS', 'main']

if __name__ == '__main__':
    raise SystemExit(main())
