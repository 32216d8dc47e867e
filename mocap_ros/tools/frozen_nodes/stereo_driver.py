"""The real stereo driver (the input is read and published either way)."""

from __future__ import annotations

from mocap_ros.nodes.stereo_driver import NODE_CLASS, main

__all__ = ['NODE_CLASS', 'main']

if __name__ == '__main__':
    raise SystemExit(main())
