"""Running node processes: init, spin, clean shutdown; one node or several in one process."""

from __future__ import annotations

import contextlib
import faulthandler
import gc
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from types import FrameType

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

from mocap_ros.ros.dds_profile import apply_default_profile
from mocap_ros.ros.heap import keep_freed_memory
from mocap_ros.ros.lean_executor import EXECUTOR_VARIABLE, executor_choice, make_executor
from mocap_ros.ros.node_help import asks_for_help, node_help
from mocap_ros.ros.params import ignored_overrides, renamed_overrides
from mocap_ros.ros.steady_timer import create_steady_timer
from mocap_ros.ros.supervisor import DUMP_STACKS_SIGNAL

RCLError = _rclpy.RCLError
UnknownROSArgsError = _rclpy.UnknownROSArgsError

#: After a node asks the process to end, the process keeps spinning this long, so that the
#: frames already published reach their readers: through the other nodes it hosts (a few tens
#: of ms each), and out of its shared-memory segments, which go with the process; a reader that
#: was descheduled had not taken them yet.
DRAIN_S = 1.0


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Create the node with ``factory`` and spin it until Ctrl-C or an external shutdown.

    A node that cannot start (bad configuration, or a parameter given on the command line that
    is out of range or of the wrong type) prints one line and returns 1. ``-h``/``--help``
    before ``--ros-args`` prints what the node does and its parameters, and returns 0. The
    executor is :class:`~mocap_ros.ros.lean_executor.LeanExecutor` unless
    ``MOCAP_EXECUTOR=standard``.
    """
    help_text = node_help(sys.modules[factory.__module__])
    if help_text is not None and asks_for_help(sys.argv[1:] if args is None else args):
        print(help_text)
        return 0
    return run_nodes([factory], args)


def _warn_of_unused_overrides(node: Node) -> None:
    """Name the parameters given to ``node`` that it ignores: renamed, or no node's at all."""
    renamed = renamed_overrides(node)
    if renamed:
        node.get_logger().warning(
            'ignoring renamed parameters: ' + ', '.join(f'{old} (now {new})'
                                                        for old, new in renamed))
    ignored = ignored_overrides(node)
    if ignored:
        node.get_logger().warning(
            f'ignoring parameters no mocap_ros node has: {", ".join(ignored)} (a misspelt '
            'name? `--help` lists the parameters)')


def run_nodes(factories: Sequence[Callable[[], Node]], args: Sequence[str] | None = None,
              names: Sequence[str] | None = None, intra_process: bool = False) -> int:
    """Create the nodes in order, spin them on one executor, and shut down cleanly.

    Args:
        factories: each makes one node; they run in this process and this thread.
        args: the process's command line for ``rclpy.init`` (None: ``sys.argv``).
        names: what to call each node in an error line (default: none for a single node).
        intra_process: hand messages between the nodes over as objects while no other process
            reads them (:mod:`mocap_ros.ros.intra_process`); needs the lean executor, and says
            so on stderr when ``MOCAP_EXECUTOR=standard`` leaves it off.

    Returns:
        0 after Ctrl-C, SIGTERM or an external shutdown; 1 when a node cannot start (one line
        on stderr names it and why) or ``MOCAP_EXECUTOR`` is wrong, or when a node that ended
        itself set ``failed`` (a replay without one usable frame).
    """
    apply_default_profile()
    keep_freed_memory()
    _dump_stacks_on_signal()
    try:
        choice = executor_choice()
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    try:
        rclpy.init(args=list(args) if args is not None else None)
    except RCLError as exc:  # malformed --ros-args, e.g. an unreadable --params-file
        print(f'error: {one_line(exc)}', file=sys.stderr)
        return 1
    except UnknownROSArgsError as exc:  # e.g. --help after --ros-args
        print(f'error: unknown ROS arguments {exc} (-h/--help goes before --ros-args)',
              file=sys.stderr)
        return 1
    nodes: list[Node] = []
    executor = None
    try:
        for index, factory in enumerate(factories):
            try:
                nodes.append(factory())
            except (ValueError, ParameterException) as exc:
                prefix = f'{names[index]}: ' if names is not None else ''
                print(f'error: {prefix}{one_line(exc)}', file=sys.stderr)
                return 1
            _warn_of_unused_overrides(nodes[-1])
        # What exists now (modules, the nodes) lives as long as the process. Kept out of the
        # cyclic collector, a full collection no longer stalls a frame (attention: 7-10 ms).
        gc.freeze()
        if intra_process and choice != 'lean':
            print(f'note: {EXECUTOR_VARIABLE}={choice}: messages between the nodes go over DDS '
                  '(handing them over in the process needs the lean executor)', file=sys.stderr)
        executor = make_executor(choice, intra_process=intra_process)
        for node in nodes:
            executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # Ctrl-C shuts the context down from rclpy's signal handler, maybe while a callback
        # publishes: "publisher's context is invalid" is then the stop, not a failure.
        if rclpy.ok():
            raise
    except (ValueError, ParameterException) as exc:  # raised by a callback while spinning
        print(f'error: {one_line(exc)}', file=sys.stderr)
        return 1
    finally:
        _ignore_further_interrupts()
        bus = getattr(executor, 'bus', None)
        if bus is not None and nodes:
            nodes[0].get_logger().info(
                f'{bus.handed_over} messages handed over within the process, '
                f'{bus.sent_over_dds} published over DDS')
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
        # rclpy's shutdown put back the handler it found at init: ignore Ctrl-C to the end.
        _ignore_further_interrupts()
    return 1 if any(getattr(node, 'failed', False) for node in nodes) else 0


def _ignore_further_interrupts() -> None:
    """Let a second Ctrl-C (or a SIGINT that ``timeout`` forwards) not break the shutdown.

    A KeyboardInterrupt raised inside ``destroy_node`` left a traceback and the process killed
    by SIGINT instead of its exit status 0. A process that hangs while shutting down still
    ends with SIGTERM or SIGKILL, as the graph's supervisor sends them.
    """
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _dump_stacks_on_signal() -> None:
    """Write every thread's stack to stderr on the supervisor's signal, so a hang says where."""
    if DUMP_STACKS_SIGNAL is None:
        return
    # Not when stderr has no file descriptor (captured) or is None.
    with contextlib.suppress(OSError, ValueError, RuntimeError):
        faulthandler.register(DUMP_STACKS_SIGNAL, all_threads=True)


def request_exit(node: Node) -> None:
    """End this process cleanly because ``node`` is done (a finite source ended).

    The process first keeps spinning for :data:`DRAIN_S`, so that the frames the node published
    last still reach the end of the graph. Alone in its process, a node that shut down at once
    took its last frame with it whenever its reader was descheduled at that moment (the
    shared-memory segment holding the frame is the process's).
    """
    timer = None

    def shut_down() -> None:
        if timer is not None:
            timer.cancel()
        rclpy.try_shutdown()

    timer = create_steady_timer(node, DRAIN_S, shut_down)


def one_line(exc: BaseException) -> str:
    """An exception's message on one line (its type when it has none)."""
    return ' '.join(str(exc).split()) or type(exc).__name__


def stop_on_signals() -> threading.Event:
    """Return an event that SIGINT and SIGTERM set, in place of rclpy's handlers.

    For processes that must finish their work (drain queues, close a bag) before the rclpy
    context goes down: init rclpy with ``SignalHandlerOptions.NO`` and loop until the event.
    """
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    return stop
