"""The attention node with its processor frozen once it has found a head.

``AttentionProcessor.find_head`` is frozen at the first frame with a face, and
``AttentionProcessor.locate`` at the first frame with a head point. Until then they compute
every frame. After it, every frame gets the points of the kept one (the head, and the hands
found with it), so the rest of the frozen graph is fed as in steady tracking.
"""

from __future__ import annotations

from mocap_ros.core.attention import AttentionProcessor
from mocap_ros.nodes.attention import NODE_CLASS, main
from mocap_ros.tools.frozen_nodes import freeze_method

freeze_method(AttentionProcessor, 'find_head', until=lambda head: head.face is not None)
freeze_method(AttentionProcessor, 'locate', until=lambda result: result.head is not None)

__all__ = ['NODE_CLASS', 'main']

if __name__ == '__main__':
    raise SystemExit(main())
