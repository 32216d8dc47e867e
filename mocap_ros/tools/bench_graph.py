"""``mocap_bench graph``: the whole graph over DDS, fed from a bag, in each process layout.

A stereo bag of the synthetic scene is rendered once per image size (``mocap_synth``, 30 fps,
uncompressed, into a temporary folder). For each layout and input rate the five nodes are
started as in ``mocap_graph --source bag --bag BAG --rate R/30 --loop`` (the same
:func:`mocap_ros.tools.graph.plan_run` and :class:`~mocap_ros.ros.supervisor.Supervisor`; the
ground-truth player is left out, it is not part of the graph), the replay runs ``--warmup``
seconds (discovery, face acquisition), then a measurement window of ``--seconds``, then the
graph is stopped. This process subscribes to ``/stereo/left/camera_info`` (one per input pair),
``/mocap/head`` and ``/upper_body/joint_states``.

Layouts (``--layouts``): ``processes``, one process per node (``mocap_graph``'s default, the
layout issue 5 defines), and ``container``, the five nodes in one ``mocap_container`` process
(``mocap_graph --container``).

Definitions:

* input frames: the pairs whose camera_info was published inside the window (the actual input
  rate is their count over the window);
* dropped: input frames whose stamp never reached ``/upper_body/joint_states`` (a frame whose
  head was not found counts too; ``no head`` tells them apart from frames lost to queues);
  the drop-free rate is the highest input rate with no dropped frame;
* capture time: a replayed bag keeps its original header stamps (``stereo_driver``'s bag source
  replays them unchanged, as a recording must), so they cannot give a latency. The honest
  capture time of a replayed pair is when the driver published it: the DDS source timestamp of
  its ``/stereo/left/camera_info``, which the driver publishes right after the two images
  (so the figure leaves out only the driver's own image serialisation, well under 1 ms);
* latency: the joint state's DDS reception timestamp in this process minus that capture time,
  for the pair with the same header stamp (both clocks are this machine's system clock);
* CPU: each node process's user + system CPU time over the window (all its threads), in % of
  one core; peak RSS: the kernel's high-water mark of each node's resident memory (VmHWM,
  start-up included), summed for the graph (an upper bound of the simultaneous peak). In the
  container layout the one process is all of it;
* peak PSS: the highest sum over the nodes of their proportional set size (``Pss`` of
  ``/proc/<pid>/smaps_rollup``, sampled every second of the window): a page mapped by n
  processes counts 1/n in each, so the sum is the memory the graph takes from the machine
  (slightly less: the bench's own process shares Python, numpy and rclpy with the nodes).
  Summed RSS counts the shared libraries (OpenCV, Fast DDS, numpy, Python) once per process,
  and how much of a library a process has resident depends on how the kernel cached the file
  (a file read whole, as after an install, is cached in large folios, and a page fault maps
  more of it at once), so the same graph's RSS sum varies by a quarter with what the machine
  read before (README).

``--frozen`` runs :mod:`mocap_ros.tools.frozen_nodes` instead of the nodes: the same graph with
every processor returning one kept result (see there), so that each message is still taken,
converted and published. Its CPU is what the layout's messaging alone costs; it has no targets.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mocap_ros.ros.probe import BackgroundNode
from mocap_ros.tools.bench_args import count, gesture, number_in

#: Issue 5 targets.
TARGET_RATE_FPS = {320: 100.0, 640: 30.0}
TARGET_P95_MS = 25.0
TARGET_CPU_PERCENT = 50.0
TARGET_RSS_MB = 600.0
PSS_SAMPLE_PERIOD_S = 1.0
BAG_FPS = 30.0
DEFAULT_RATES = {320: (30.0, 60.0, 100.0, 150.0), 640: (30.0, 45.0, 60.0)}
#: The nodes with their processing frozen (``--frozen``).
FROZEN_NODE_PACKAGE = 'mocap_ros.tools.frozen_nodes'
#: Process layouts: the mocap_graph options that give them.
LAYOUTS: dict[str, tuple[str, ...]] = {'processes': (), 'container': ('--container',)}


@dataclass
class _Arrivals:
    """What this process received, by header stamp."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    captured: dict[int, int] = field(default_factory=dict)  # stamp -> source timestamp ns
    heads: set[int] = field(default_factory=set)
    joints: dict[int, int] = field(default_factory=dict)  # stamp -> received timestamp ns

    def clear(self) -> None:
        with self.lock:
            self.captured.clear()
            self.heads.clear()
            self.joints.clear()


class GraphListener(BackgroundNode):
    """This process's node: what the graph publishes, with DDS timestamps."""

    def __init__(self) -> None:
        from geometry_msgs.msg import PointStamped
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import CameraInfo, JointState

        from mocap_ros.ros.stamps import stamp_to_ns

        super().__init__(f'mocap_bench_{os.getpid()}')
        self.arrivals = _Arrivals()
        deep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                          reliability=ReliabilityPolicy.RELIABLE)
        arrivals = self.arrivals

        def on_info(msg: CameraInfo, info: dict[str, Any]) -> None:
            source = int(info.get('source_timestamp') or time.time_ns())
            with arrivals.lock:
                arrivals.captured.setdefault(stamp_to_ns(msg.header.stamp), source)

        def on_head(msg: PointStamped) -> None:
            with arrivals.lock:
                arrivals.heads.add(stamp_to_ns(msg.header.stamp))

        def on_joints(msg: JointState, info: dict[str, Any]) -> None:
            received = int(info.get('received_timestamp') or time.time_ns())
            with arrivals.lock:
                arrivals.joints.setdefault(stamp_to_ns(msg.header.stamp), received)

        self.node.create_subscription(CameraInfo, '/stereo/left/camera_info', on_info, deep)
        self.node.create_subscription(PointStamped, '/mocap/head', on_head, deep)
        self.node.create_subscription(JointState, '/upper_body/joint_states', on_joints, deep)
        self.start()



def render_bag(folder: Path, width: int, height: int, frames: int, gesture: str) -> Path:
    """Render a 30 fps synthetic stereo bag (uncompressed) into ``folder``; return its path."""
    from mocap_ros.tools import synth

    path = folder / f'{gesture}_{width}x{height}'
    if not (path / 'metadata.yaml').is_file():
        status = synth.main(['--gesture', gesture, '--frames', str(frames), '--width',
                             str(width), '--height', str(height), '--fps', str(BAG_FPS),
                             '--compression', 'none', '--quiet', '-o', str(path)])
        if status != 0:
            raise RuntimeError(f'mocap_synth failed with status {status}')
    return path


def _proc_memory_mb(pid: int, file: str, field: str) -> float:
    """A ``field: N kB`` line of ``/proc/<pid>/<file>``, in MB; NaN once the process is gone."""
    try:
        for line in Path(f'/proc/{pid}/{file}').read_text(encoding='utf-8').splitlines():
            if line.startswith(f'{field}:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float('nan')


def _peak_rss_mb(pid: int) -> float:
    """The kernel's high-water mark of the process's resident set (VmHWM), MB."""
    return _proc_memory_mb(pid, 'status', 'VmHWM')


def _pss_mb(pid: int) -> float:
    """The process's proportional set size (``Pss`` of smaps_rollup), MB."""
    return _proc_memory_mb(pid, 'smaps_rollup', 'Pss')


def _watch_pss(pids: dict[str, int], seconds: float) -> tuple[dict[str, float], float]:
    """Sample every node's PSS each second for ``seconds``: per-node peaks, peak of the sum."""
    peaks = dict.fromkeys(pids, 0.0)
    peak_total = 0.0
    deadline = time.monotonic() + seconds
    while True:
        sample = {name: _pss_mb(pid) for name, pid in pids.items()}
        alive = {name: value for name, value in sample.items() if not math.isnan(value)}
        for name, value in alive.items():
            peaks[name] = max(peaks[name], value)
        peak_total = max(peak_total, sum(alive.values()))
        left = deadline - time.monotonic()
        if left <= 0:
            return peaks, peak_total
        time.sleep(min(PSS_SAMPLE_PERIOD_S, left))


def _cpu_seconds(processes: dict[str, Any]) -> dict[str, float]:
    out = {}
    for name, proc in processes.items():
        try:
            times = proc.cpu_times()
            out[name] = times.user + times.system
        except Exception:  # psutil.Error: the process died
            out[name] = float('nan')
    return out


def _percentiles(values: Sequence[float]) -> dict[str, float]:
    if not values:
        return {'p50_ms': float('nan'), 'p95_ms': float('nan'), 'p99_ms': float('nan'),
                'max_ms': float('nan')}
    array = np.asarray(values)
    return {'p50_ms': float(np.percentile(array, 50)), 'p95_ms': float(np.percentile(array, 95)),
            'p99_ms': float(np.percentile(array, 99)), 'max_ms': float(array.max())}


def run_rate(listener: GraphListener, bag: Path, rate_fps: float, warmup_s: float,
             seconds: float, log_path: Path, startup_timeout: float = 60.0,
             graph_options: Sequence[str] = ()) -> dict[str, Any]:
    """Run the graph on ``bag`` replayed at ``rate_fps``; measure one window."""
    import psutil

    from mocap_ros.ros.supervisor import Supervisor
    from mocap_ros.tools import graph
    from mocap_ros.tools import graph_spec as gs

    args = graph.build_parser().parse_args(
        ['--source', 'bag', '--bag', str(bag), '--rate', f'{rate_fps / BAG_FPS:.6g}', '--loop',
         '--quiet', '--startup-timeout', str(startup_timeout), *graph_options])
    plan = graph.plan_run(args)
    specs = [p for p in plan.processes if p.name in (*gs.NODE_NAMES, gs.CONTAINER_NAME)]
    listener.arrivals.clear()
    with open(log_path, 'a', encoding='utf-8') as log:
        log.write(f'\n==== {bag.name} at {rate_fps:g} fps\n')
        log.flush()
        supervisor = Supervisor(specs, env=plan.env, is_up=listener.is_up,
                                startup_timeout=startup_timeout, out=log, err=log)
        outcome: list[Any] = []
        runner = threading.Thread(target=lambda: outcome.append(supervisor.run()),
                                  name='bench-graph', daemon=True)
        runner.start()
        try:
            deadline = time.monotonic() + startup_timeout
            while not _all_up(supervisor, specs, listener):
                if outcome or time.monotonic() > deadline:
                    raise RuntimeError(f'the graph did not come up (see {log_path})')
                time.sleep(0.1)
            processes = {s.name: psutil.Process(supervisor.pid(s.name)) for s in specs}
            time.sleep(warmup_s)
            cpu0, wall0 = _cpu_seconds(processes), time.time_ns()
            pss, pss_total = _watch_pss({n: p.pid for n, p in processes.items()}, seconds)
            cpu1, wall1 = _cpu_seconds(processes), time.time_ns()
            rss = {name: _peak_rss_mb(proc.pid) for name, proc in processes.items()}
            time.sleep(0.5)  # frames still in flight at the end of the window
            if outcome:
                raise RuntimeError(f'the graph stopped during the run: {outcome[0].message}')
        finally:
            supervisor.request_stop('end of the measurement')
            runner.join(timeout=60.0)
    span_s = (wall1 - wall0) / 1e9
    with listener.arrivals.lock:
        window = {s: t for s, t in listener.arrivals.captured.items() if wall0 <= t <= wall1}
        joints = dict(listener.arrivals.joints)
        heads = set(listener.arrivals.heads)
    delivered = [s for s in window if s in joints]
    latencies = [(joints[s] - window[s]) / 1e6 for s in delivered]
    cpu = {name: 100.0 * (cpu1[name] - cpu0[name]) / span_s for name in processes}
    return {
        'rate_fps': rate_fps,
        'input_fps': len(window) / span_s,
        'window_s': span_s,
        'frames': len(window),
        'joint_states': len(delivered),
        'dropped': len(window) - len(delivered),
        'no_head': sum(1 for s in window if s not in heads),
        'latency': _percentiles(latencies),
        'cpu_percent': cpu,
        'cpu_percent_total': float(sum(cpu.values())),
        'peak_rss_mb': rss,
        'peak_rss_mb_total': float(sum(rss.values())),
        'peak_pss_mb': pss,
        'peak_pss_mb_total': pss_total,
    }


def _all_up(supervisor: Any, specs: Sequence[Any], listener: GraphListener) -> bool:
    """Every node runs and is visible, and the source publishes."""
    if any(supervisor.pid(s.name) is None or not listener.is_up(s.node_name) for s in specs):
        return False
    with listener.arrivals.lock:
        return bool(listener.arrivals.captured)


def collect_graph(args: argparse.Namespace) -> dict[str, Any]:
    """Render the bags, ramp the input rate per size, and summarise."""
    import psutil  # noqa: F401  (fail early: the bench extra is needed)

    from mocap_ros.tools.bench_stages import parse_size  # noqa: F401  (same size syntax)

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    sizes = []
    keep = args.keep_dir is not None
    folder_context = (contextlib.nullcontext(str(args.keep_dir)) if keep
                      else tempfile.TemporaryDirectory(prefix='mocap_bench_'))
    listener = GraphListener()
    try:
        with folder_context as folder_name:
            folder = Path(folder_name)
            folder.mkdir(parents=True, exist_ok=True)
            log_path = folder / 'graph.log'
            for width, height in args.sizes:
                rates = args.rates or DEFAULT_RATES.get(width, (30.0,))
                bag = render_bag(folder, width, height, args.bag_frames, args.gesture)
                for layout in args.layouts:
                    options = [*LAYOUTS[layout], *args.graph_option]
                    if args.frozen:
                        options += ['--node-package', FROZEN_NODE_PACKAGE]
                    runs = []
                    for rate in rates:
                        # Each run takes its warm-up and window, and the graph's start: say so.
                        print(f'graph: {width}x{height}, {layout}, {rate:g} fps '
                              f'({args.warmup + args.seconds:g} s and the start-up)...',
                              file=sys.stderr, flush=True)
                        runs.append(run_rate(listener, bag, rate, args.warmup, args.seconds,
                                             log_path, graph_options=options))
                        if args.stop_at_drop and runs[-1]['dropped'] > 0 and rate > BAG_FPS:
                            break
                    sizes.append({'size': f'{width}x{height}', 'width': width, 'layout': layout,
                                  'frozen': bool(args.frozen), 'runs': runs,
                                  **_size_summary(width, runs)})
            log_text = log_path.read_text(encoding='utf-8') if log_path.is_file() else ''
    finally:
        listener.close()
    return {'warmup_s': args.warmup, 'seconds': args.seconds, 'bag_frames': args.bag_frames,
            'gesture': args.gesture, 'sizes': sizes,
            'log_tail': log_text.splitlines()[-20:]}


def _size_summary(width: int, runs: list[dict[str, Any]]) -> dict[str, Any]:
    clean = [r['input_fps'] for r in runs if r['dropped'] == 0 and r['frames'] > 0]
    base = min(runs, key=lambda r: abs(r['rate_fps'] - BAG_FPS))
    return {'drop_free_fps': max(clean) if clean else 0.0, 'at_30fps': base}


def print_graph(result: dict[str, Any]) -> None:
    """Print one row per size and rate, then the per-node CPU and RSS at 30 fps."""
    print(f'graph over DDS, bag replay (30 fps bag, {result["gesture"]}); '
          f'{result["warmup"] if "warmup" in result else result["warmup_s"]:g} s warm-up, '
          f'{result["seconds"]:g} s window per rate; latency = JointState received - '
          'driver publish time of the pair')
    if any(size.get('frozen') for size in result['sizes']):
        print('frozen: every processor returns one kept result (mocap_ros.tools.frozen_nodes); '
              'the figures are the messaging alone')
    width = max([9, *(len(_layout(size)) for size in result['sizes'])])
    header = (f'{"size":>8s} {"layout":>{width}s} {"rate":>5s} {"input fps":>9s} {"frames":>6s} '
              f'{"joints":>6s} '
              f'{"dropped":>7s} {"no head":>7s} {"p50 ms":>7s} {"p95 ms":>7s} {"p99 ms":>7s} '
              f'{"cpu %":>6s} {"rss MB":>7s} {"pss MB":>7s}')
    print(header)
    print('-' * len(header))
    for size in result['sizes']:
        for run in size['runs']:
            lat = run['latency']
            print(f'{size["size"]:>8s} {_layout(size):>{width}s} {run["rate_fps"]:5.0f} '
                  f'{run["input_fps"]:9.1f} '
                  f'{run["frames"]:6d} {run["joint_states"]:6d} {run["dropped"]:7d} '
                  f'{run["no_head"]:7d} {lat["p50_ms"]:7.1f} {lat["p95_ms"]:7.1f} '
                  f'{lat["p99_ms"]:7.1f} {run["cpu_percent_total"]:6.1f} '
                  f'{run["peak_rss_mb_total"]:7.0f} {run.get("peak_pss_mb_total", math.nan):7.0f}')
    for size in result['sizes']:
        base = size['at_30fps']
        print(f'per process at {base["rate_fps"]:g} fps input, {size["size"]}, '
              f'{_layout(size)}: ' + ', '.join(
            f'{name} {base["cpu_percent"][name]:.1f} % cpu / {base["peak_rss_mb"][name]:.0f} MB '
            f'rss / {base.get("peak_pss_mb", {}).get(name, math.nan):.0f} MB pss'
            for name in base['cpu_percent']))


def _layout(size: dict[str, Any]) -> str:
    layout = str(size.get('layout', 'processes'))  # JSON written before the layouts: processes
    return f'{layout}, frozen' if size.get('frozen') else layout


def graph_figures(result: dict[str, Any]) -> list[dict[str, Any]]:
    """Summary rows: drop-free rate, latency, CPU and RSS with their targets.

    A frozen graph (``--frozen``) gives its latency and CPU only, without targets: they are the
    floor its messaging sets, not results.
    """
    figures = []
    for size in result['sizes']:
        name, width, base = f'{size["size"]} {_layout(size)}', size['width'], size['at_30fps']
        frozen = bool(size.get('frozen'))
        tested = max(r['rate_fps'] for r in size['runs'])
        if width in TARGET_RATE_FPS and not frozen:
            target = TARGET_RATE_FPS[width]
            figures.append({'group': 'graph', 'name': f'drop-free input rate {name}',
                            'value': size['drop_free_fps'], 'unit': 'fps',
                            'target': f'>= {target:g}',
                            'ok': size['drop_free_fps'] >= 0.97 * target,
                            'detail': f'rates tried up to {tested:g} fps'})
        lat = base['latency']
        row: dict[str, Any] = {
            'group': 'graph', 'name': f'latency p95 at {base["rate_fps"]:g} fps {name}',
            'value': lat['p95_ms'], 'unit': 'ms',
            'detail': f'p50 {lat["p50_ms"]:.1f}, p99 {lat["p99_ms"]:.1f} ms',
        }
        cpu: dict[str, Any] = {
            'group': 'graph', 'name': f'cpu of the graph at {base["rate_fps"]:g} fps {name}',
            'value': base['cpu_percent_total'], 'unit': '% of one core',
            'detail': ', '.join(f'{k} {v:.0f}' for k, v in base['cpu_percent'].items()),
        }
        if frozen:
            figures += [row, cpu]
            continue
        if width == 320:
            row.update(target=f'<= {TARGET_P95_MS:g}', ok=lat['p95_ms'] <= TARGET_P95_MS)
            cpu.update(target=f'<= {TARGET_CPU_PERCENT:g}',
                       ok=base['cpu_percent_total'] <= TARGET_CPU_PERCENT)
        rss = max(r['peak_rss_mb_total'] for r in size['runs'])
        figures += [row, cpu, {
            'group': 'graph', 'name': f'peak RSS of the graph {name}', 'value': rss,
            'unit': 'MB (sum of nodes)', 'target': f'<= {TARGET_RSS_MB:g}',
            'ok': rss <= TARGET_RSS_MB,
            'detail': ', '.join(f'{k} {v:.0f}' for k, v in base['peak_rss_mb'].items()),
        }]
        if 'peak_pss_mb_total' in base:
            pss = max(r['peak_pss_mb_total'] for r in size['runs'])
            figures.append({
                'group': 'graph', 'name': f'peak PSS of the graph {name}', 'value': pss,
                'unit': 'MB (shared pages split between the nodes)',
                'detail': ', '.join(f'{k} {v:.0f}' for k, v in base['peak_pss_mb'].items()),
            })
    return figures


def run_graph(args: argparse.Namespace) -> int:
    """``mocap_bench graph``."""
    from mocap_ros.tools.bench import finish_run

    result = collect_graph(args)
    print_graph(result)
    return finish_run(args, {'graph': result})


def add_graph_parser(subparsers: Any) -> None:
    """Register ``mocap_bench graph``."""
    from mocap_ros.tools.bench_stages import parse_size

    parser = subparsers.add_parser('graph', help='whole graph over DDS from a bag: rate, '
                                   'latency, CPU, memory')
    parser.add_argument('--sizes', type=parse_size, nargs='+',
                        default=[(320, 240), (640, 480)], metavar='WxH',
                        help='image sizes (default 320x240 640x480)')
    parser.add_argument('--rates', type=number_in(0.0, 1000.0, low_open=True), nargs='+',
                        default=None, metavar='FPS',
                        help='input rates to try (default 30 60 100 150 at 320 wide, '
                             '30 45 60 at 640)')
    parser.add_argument('--seconds', type=number_in(0.0, 3600.0, low_open=True), default=6.0,
                        help='measurement window per rate')
    parser.add_argument('--warmup', type=number_in(0.0, 600.0), default=3.0,
                        help='seconds of replay before the window (discovery, face found)')
    parser.add_argument('--bag-frames', type=count(100_000), default=150,
                        help='frames of the rendered bag (it loops)')
    parser.add_argument('--gesture', type=gesture, default='slow_wave',
                        help='synthetic gesture of the bag')
    parser.add_argument('--stop-at-drop', action='store_true',
                        help='stop the ramp at the first rate above 30 fps that drops')
    parser.add_argument('--keep-dir', type=Path, default=None,
                        help='render the bags and write graph.log here (kept; bags reused)')
    parser.add_argument('--layouts', nargs='+', choices=tuple(LAYOUTS), default=list(LAYOUTS),
                        help='process layouts to measure: one process per node, and all nodes '
                             'in one container process (default: both)')
    parser.add_argument('--graph-option', action='append', default=[], metavar='OPT',
                        help='extra mocap_graph option, e.g. --graph-option=--params-file=F '
                             '(repeatable)')
    parser.add_argument('--frozen', action='store_true',
                        help='freeze every processor after its first frame, to measure what the '
                             'messaging alone costs (no targets)')
    parser.add_argument('--json', default=None, metavar='PATH', help='write JSON')
    parser.set_defaults(run=run_graph, collect=collect_graph, report=print_graph,
                        figures=graph_figures)
