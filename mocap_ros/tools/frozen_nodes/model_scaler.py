"""The real model scaler: its work per head point is small (a median of 60 samples)."""

from __future__ import annotations

from mocap_ros.nodes.model_scaler import NODE_CLASS, main

__all__ = ['NODE_CLASS', 'main']

if __name__ == '__main__':
    raise SystemExit(main())
