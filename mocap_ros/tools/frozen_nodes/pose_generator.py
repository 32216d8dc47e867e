"""The pose generator with ``PosePipeline.process`` frozen after the first frame.

Each later frame gets the first frame's solution under its own stamp and frame id.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from mocap_ros.core.pose_pipeline import PipelineResult, PosePipeline
from mocap_ros.nodes.pose_generator import NODE_CLASS, main
from mocap_ros.tools.frozen_nodes import freeze_method


def _for_frame(first: PipelineResult, args: tuple[Any, ...]) -> PipelineResult:
    frame = args[0]
    return dataclasses.replace(first, stamp_ns=frame.stamp_ns, frame_id=frame.frame_id)


freeze_method(PosePipeline, 'process', _for_frame)

__all__ = ['NODE_CLASS', 'main']

if __name__ == '__main__':
    raise SystemExit(main())
