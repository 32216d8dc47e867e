"""``mocap_container``: several nodes in one process, on one executor.

The rclpy counterpart of a component container (rclcpp_components), for nodes given on the
command line instead of loaded through a service::

    mocap_container --node disparity --ros-args --params-file F -- --node attention

Each ``--node`` names a node class: ``package.module:Class``, or a module whose ``NODE_CLASS``
is the class, or a node of this package by its name (``disparity`` for
``mocap_ros.nodes.disparity``). The ``--ros-args`` after it, up to ``--``, the next
``--ros-args`` or the next ``--node``, apply to that node only (remaps, ``-p``,
``--params-file``); ``--ros-args`` before the first ``--node`` apply to all of them. Nodes are
created in the order given and share one :class:`~mocap_ros.ros.lean_executor.LeanExecutor`
thread.

Why: a message to another process is cut into 64 KB fragments, sent through a transport and
woken up for in the receiving process's DDS threads; between the nodes of one process Fast DDS
hands the serialised message straight to the reader. On two cores that is a large part of what
the graph spends beyond its algorithms (``mocap_bench graph --layouts processes container``).
Further, as rclcpp's intra-process communication does, the nodes of this package hand each
other the message objects themselves, without DDS, while no other process subscribes to the
topic (:mod:`mocap_ros.ros.intra_process`); ``--no-intra-process``, before the first
``--node``, sends every message over DDS.
What it costs: the nodes share one Python thread (a slow callback delays the others) and one
crash ends them all; process-wide settings such as attention's ``opencv_threads`` apply to
every node in the process.

Exit status: as :func:`~mocap_ros.ros.runner.run_nodes` (0 after a stop, 1 when a node cannot
start); 2 for a mistake in the command line.
"""

from __future__ import annotations

import functools
import importlib
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from rclpy.node import Node

from mocap_ros.ros.runner import run_nodes

#: Package of the nodes that may be named without their module path.
NODE_PACKAGE = 'mocap_ros.nodes'
#: Module attribute holding a node module's class, when ``--node`` names only the module.
NODE_CLASS_ATTRIBUTE = 'NODE_CLASS'

_USAGE = ('usage: mocap_container [--no-intra-process] [--ros-args ARGS... --] --node NODE '
          '[--ros-args ARGS... --] [--node NODE ...]')
#: The option, before the first ``--node``, that sends every message over DDS.
NO_INTRA_PROCESS = '--no-intra-process'


class ContainerUsageError(ValueError):
    """A mistake in the container's command line: one line, exit status 2."""


@dataclass
class NodeEntry:
    """One ``--node`` of the command line.

    Attributes:
        target: what ``--node`` named (``module:Class``, a module, or a node name).
        ros_args: its own arguments, ``--ros-args`` first (empty: none).

    """

    target: str
    ros_args: list[str] = field(default_factory=list)

    @property
    def label(self) -> str:
        """The node's name as remapped by ``-r __node:=NAME``, else ``target``."""
        for index, token in enumerate(self.ros_args[:-1]):
            if token in ('-r', '--remap'):
                key, _, value = self.ros_args[index + 1].partition(':=')
                if key in ('__node', '__name') and value:
                    return value
        return self.target


def parse_container_argv(argv: Sequence[str]) -> tuple[list[str], list[NodeEntry]]:
    """Split the command line into the process's ROS arguments and the nodes with their own.

    Raises:
        ContainerUsageError: no node, a ``--node`` without a name, or a stray argument.

    """
    global_args: list[str] = []
    entries: list[NodeEntry] = []
    tokens = list(argv)
    index = 0
    while index < len(tokens):
        token = tokens[index]
        if token == '--node':
            if index + 1 >= len(tokens) or tokens[index + 1].startswith('-'):
                raise ContainerUsageError('--node needs a node class, module or name')
            entries.append(NodeEntry(tokens[index + 1]))
            index += 2
        elif token == '--ros-args':
            end = index + 1
            while end < len(tokens) and tokens[end] not in ('--', '--node', '--ros-args'):
                end += 1
            section = tokens[index:end]
            if entries:
                entries[-1].ros_args += section if not entries[-1].ros_args else section[1:]
            else:
                global_args += section
            index = end + 1 if end < len(tokens) and tokens[end] == '--' else end
        else:
            raise ContainerUsageError(f'unexpected argument {token!r}')
    if not entries:
        raise ContainerUsageError('no --node given')
    return global_args, entries


def resolve_node_class(target: str) -> type[Node]:
    """Import the node class ``target`` names (see the module docstring).

    Raises:
        ContainerUsageError: the module cannot be imported or holds no such node class.

    """
    module_name, _, attribute = target.partition(':')
    if '.' not in module_name and not attribute:
        module_name = f'{NODE_PACKAGE}.{module_name}'
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ContainerUsageError(f'cannot import node module {module_name}: {exc}') from exc
    name = attribute or NODE_CLASS_ATTRIBUTE
    cls = getattr(module, name, None)
    if not (isinstance(cls, type) and issubclass(cls, Node)):
        raise ContainerUsageError(f'{module_name} has no node class {name}')
    return cls


def node_factories(entries: Sequence[NodeEntry]) -> list[Callable[[], Node]]:
    """One factory per entry, creating its node with its own arguments.

    Raises:
        ContainerUsageError: see :func:`resolve_node_class`.

    """
    return [functools.partial(resolve_node_class(entry.target), cli_args=entry.ros_args or None)
            for entry in entries]


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``mocap_container``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args in (['-h'], ['--help']):
        print(_USAGE)
        print(__doc__.split('\n\n', 1)[1].split('\n\nExit status')[0])
        return 0
    intra_process = True
    while args and args[0] == NO_INTRA_PROCESS:
        intra_process = False
        args.pop(0)
    try:
        global_args, entries = parse_container_argv(args)
        factories = node_factories(entries)
    except ContainerUsageError as exc:
        print(f'{_USAGE}\nerror: {exc}', file=sys.stderr)
        return 2
    return run_nodes(factories, ['mocap_container', *global_args],
                     names=[entry.label for entry in entries], intra_process=intra_process)


if __name__ == '__main__':
    raise SystemExit(main())
