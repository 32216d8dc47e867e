"""``mocap_bench transport``: what receiving one message costs a bare rclpy node here.

The graph's CPU is mostly not its own work (see the README's profile): per frame its nodes
receive about a dozen messages, and each costs its process a wake-up of the DDS and executor
threads. This measures that cost apart from the package: a publisher process sends small
``geometry_msgs/PointStamped`` messages at each ``--rates`` value; this process receives them
with the nodes' executor (``--executor``: ``lean``, the default, or rclpy's ``standard``
``SingleThreadedExecutor``) and reports its CPU time per message, beyond its idle CPU (measured
first, with nothing published), over ``--seconds``. Same DDS profile as the nodes.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
import time
from typing import Any

from mocap_ros.ros.lean_executor import EXECUTORS

#: Publisher process: ``python -c PUBLISHER RATE SECONDS``.
PUBLISHER = """
import sys, time
import rclpy
from geometry_msgs.msg import PointStamped
from mocap_ros.ros import qos
from mocap_ros.ros.dds_profile import apply_default_profile
apply_default_profile()
rclpy.init()
node = rclpy.create_node('mocap_bench_transport_pub')
pub = node.create_publisher(PointStamped, '/mocap_bench/transport', qos.RESULT_QOS)
rate, seconds = float(sys.argv[1]), float(sys.argv[2])
end = time.monotonic() + seconds
msg = PointStamped()
while time.monotonic() < end:
    pub.publish(msg)
    time.sleep(1.0 / rate)
node.destroy_node()
rclpy.try_shutdown()
"""
#: Before measuring: the publisher's start-up and discovery.
SETTLE_S = 3.0


def _receive(seconds: float, publisher_rate: float | None, executor_name: str) -> dict[str, float]:
    """CPU seconds and messages of this process over ``seconds`` while one publisher runs."""
    import rclpy
    from geometry_msgs.msg import PointStamped

    from mocap_ros.ros import qos
    from mocap_ros.ros.lean_executor import make_executor

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('mocap_bench_transport_sub', context=context)
    count = [0]
    node.create_subscription(PointStamped, '/mocap_bench/transport',
                             lambda _: count.__setitem__(0, count[0] + 1), qos.RESULT_QOS)
    executor = make_executor(executor_name, context)
    executor.add_node(node)
    publisher = None
    if publisher_rate is not None:
        publisher = subprocess.Popen(
            [sys.executable, '-c', PUBLISHER, str(publisher_rate), str(seconds + 2 * SETTLE_S)],
            env=os.environ.copy())
    result: dict[str, float] = {}

    def meter() -> None:
        time.sleep(SETTLE_S)
        cpu0, messages0 = time.process_time(), count[0]
        time.sleep(seconds)
        result['cpu_s'] = time.process_time() - cpu0
        result['messages'] = count[0] - messages0
        executor.shutdown(timeout_sec=0)

    thread = threading.Thread(target=meter, daemon=True)
    thread.start()
    executor.spin()  # returns once meter() has shut the executor down
    thread.join()
    if publisher is not None:
        publisher.wait(timeout=seconds + 4 * SETTLE_S)
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    return result


def collect_transport(args: argparse.Namespace) -> dict[str, Any]:
    """Idle CPU, then CPU per received message at each rate."""
    from mocap_ros.ros.dds_profile import apply_default_profile

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    apply_default_profile()
    idle = _receive(args.seconds, None, args.executor)
    idle_share = idle['cpu_s'] / args.seconds
    rows = []
    for rate in args.rates:
        busy = _receive(args.seconds, rate, args.executor)
        extra_s = max(busy['cpu_s'] - idle_share * args.seconds, 0.0)
        rows.append({'rate_hz': rate, 'messages': int(busy['messages']),
                     'cpu_percent': 100.0 * busy['cpu_s'] / args.seconds,
                     'ms_per_message': (1e3 * extra_s / busy['messages']
                                        if busy['messages'] else None)})
    return {'seconds': args.seconds, 'executor': args.executor,
            'idle_cpu_percent': 100.0 * idle_share, 'rows': rows}


def print_transport(result: dict[str, Any]) -> None:
    """Print the table."""
    print(f'one rclpy subscriber ({result["executor"]} executor), small messages from another '
          f'process; {result["seconds"]:g} s per rate; idle CPU '
          f'{result["idle_cpu_percent"]:.1f} % of a core')
    header = f'{"rate Hz":>8s} {"messages":>9s} {"cpu %":>7s} {"ms cpu / message":>17s}'
    print(header)
    print('-' * len(header))
    for row in result['rows']:
        per = row['ms_per_message']
        print(f'{row["rate_hz"]:8g} {row["messages"]:9d} {row["cpu_percent"]:7.1f} '
              f'{per if per is not None else float("nan"):17.3f}')


def transport_figures(result: dict[str, Any]) -> list[dict[str, Any]]:
    """Summary rows: CPU per received message at each rate."""
    return [{'group': 'dds', 'name': f'cpu per received message at {row["rate_hz"]:g} Hz',
             'value': row['ms_per_message'] if row['ms_per_message'] is not None else -1.0,
             'unit': 'ms', 'detail': f'{row["messages"]} messages, idle '
                                     f'{result["idle_cpu_percent"]:.1f} % of a core'}
            for row in result['rows']]


def run_transport(args: argparse.Namespace) -> int:
    """``mocap_bench transport``."""
    from mocap_ros.tools.bench import finish_run

    result = collect_transport(args)
    print_transport(result)
    return finish_run(args, {'transport': result})


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f'must be positive, got {text}')
    return value


def add_transport_parser(subparsers: Any) -> None:
    """Register ``mocap_bench transport``."""
    parser = subparsers.add_parser('transport',
                                   help='CPU per received message of a bare rclpy node')
    parser.add_argument('--rates', type=_positive, nargs='+', default=[30.0, 300.0],
                        metavar='HZ', help='publishing rates')
    parser.add_argument('--seconds', type=_positive, default=8.0, help='measurement per rate')
    parser.add_argument('--executor', choices=EXECUTORS, default='lean',
                        help="the subscriber's executor (lean: the nodes')")
    parser.add_argument('--json', default=None, metavar='PATH', help='write JSON')
    parser.set_defaults(run=run_transport, collect=collect_transport, report=print_transport,
                        figures=transport_figures)
