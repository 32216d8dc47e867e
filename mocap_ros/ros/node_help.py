"""``--help`` of a node command: what it does and every parameter, without starting it.

``ros2 run mocap_ros pose_generator --help`` (or the console script) would otherwise start the
node on whatever domain is set and run until stopped. The text comes from the node module's
docstring, its ``PARAMS`` (descriptions and ranges) and ``config/<node>.yaml`` (defaults), the
same sources ``ros2 param describe`` reads from the running node.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import ModuleType
from typing import Any

from mocap_ros.ros.params import ParamSpec, load_defaults

HELP_FLAGS = frozenset({'-h', '--help'})


def asks_for_help(argv: Sequence[str]) -> bool:
    """Whether ``-h``/``--help`` comes before ``--ros-args`` (after it, ROS owns the words)."""
    for word in argv:
        if word == '--ros-args':
            return False
        if word in HELP_FLAGS:
            return True
    return False


def _range(spec: ParamSpec, default: Any) -> str:
    if spec.choices:
        return 'one of: ' + ', '.join(spec.choices)
    if spec.min_value is not None and spec.max_value is not None and not isinstance(
            default, bool):
        return f'{spec.min_value:g} to {spec.max_value:g}'
    return ''


def node_help(module: ModuleType) -> str | None:
    """The help text of a node module with ``NODE_NAME`` and ``PARAMS``, else None."""
    name = getattr(module, 'NODE_NAME', None)
    specs: Sequence[ParamSpec] | None = getattr(module, 'PARAMS', None)
    if not isinstance(name, str) or specs is None:
        return None
    try:
        defaults = load_defaults(name)
    except ValueError:
        defaults = {}
    summary = (module.__doc__ or '').strip()
    lines = [
        f'usage: {name} [-h] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] '
        '[-r FROM:=TO ...]]',
        '',
        summary,
        '',
        f'parameters (default from config/{name}.yaml; range; * = read-only, set at start):',
    ]
    for spec in specs:
        default = defaults.get(spec.name, '')
        limits = _range(spec, default)
        flag = '*' if spec.read_only else ' '
        lines.append(f' {flag}{spec.name} = {default!r}' + (f'  [{limits}]' if limits else ''))
        lines.append(f'      {spec.description}')
    return '\n'.join(lines)
