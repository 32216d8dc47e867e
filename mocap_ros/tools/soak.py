"""``mocap_soak``: run the whole graph for a long time and check memory, latency and frames.

Starts ``mocap_graph`` as a subprocess (by default the synthetic source at 30 fps; any
``mocap_graph`` option after ``--``, e.g. ``-- --source bag --bag BAG --loop``) and, for
``--duration`` seconds from the first joint state:

* samples the RSS of every node process (psutil) every ``--interval`` seconds (of the one
  container process with ``-- --container``);
* measures the latency of ``/upper_body/joint_states`` (capture stamp -> arrival; for a
  replayed bag, whose stamps are old, from the arrival of the pair's camera_info);
* counts frames in (stamps on ``/stereo/left/camera_info``), heads found (``/mocap/head``) and
  frames out (joint states), and the drops each node counts or its neighbours' counters
  imply (from ``/diagnostics``), over the span in which every node was counting frames, so
  that the counters and the frames cover the same stamps.

It prints a table and exits 1 when a bound is broken: a node's RSS grows by ``--max-rss-growth``
percent or more between the warm-up and the end (medians of three samples each), the median
latency of the last third exceeds that of the first third by more than
``--max-latency-creep`` (relative) plus ``--latency-slack-ms``, or frames are lost without
being counted: a head found by the attention node that did not become a joint state, beyond
the frames the pose generator counts as skipped (heads in the last second, still in flight,
are not judged). Drops upstream of the head (images superseded in the keep-newest queues of a
busy node, bad frames, frames without a face) are counted, not errors. Exit 2: the graph did
not start or ended early. A 10-minute run: ``mocap_soak --duration 600``.
"""

from __future__ import annotations

import argparse
import bisect
import contextlib
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from mocap_ros.tools.graph_spec import CONTAINER_MODULE, CONTAINER_NAME, NODE_NAMES
from mocap_ros.tools.json_text import json_text

IN_FLIGHT_S = 1.0  # heads this close to the end may still be on their way


@dataclass
class RssFigures:
    """RSS of one node over the run (MiB) and its growth after the warm-up (percent)."""

    pids: list[int]
    baseline_mib: float
    final_mib: float
    growth_pct: float
    peak_mib: float
    samples: int


@dataclass
class LatencyFigures:
    """Joint-state latency (ms) in the first and last third of the run after the warm-up."""

    source: str
    first_p50_ms: float
    first_p95_ms: float
    last_p50_ms: float
    last_p95_ms: float
    creep_ms: float
    bound_ms: float
    samples: int


@dataclass
class FrameFigures:
    """Frames in and out, and the drops on the way.

    Attributes:
        frames_in: stereo pairs the probe saw (from its first one on).
        heads: heads found among them.
        frames_out: joint states among them.
        counted_s: the span over which the nodes' drop counters were read.
        counted_in: frames in within that span.
        counted_out: their joint states.
        drops: what each stage counted (or its neighbours' counters imply) in that span.
        heads_without_output: heads found that never gave a joint state.
        unexplained: those of them the pose generator did not count as skipped.

    """

    frames_in: int
    heads: int
    frames_out: int
    counted_s: float
    counted_in: int
    counted_out: int
    drops: dict[str, int]
    heads_without_output: int
    unexplained: int


@dataclass
class SoakReport:
    """Everything a soak run measured; ``failures`` empty means every bound held."""

    duration_s: float
    warmup_s: float
    load_average: tuple[float, float, float]
    rss: dict[str, RssFigures] = field(default_factory=dict)
    latency: LatencyFigures | None = None
    frames: FrameFigures | None = None
    graph_exit: int | None = None
    failures: list[str] = field(default_factory=list)


class SoakProbe:
    """Subscribes the graph's inputs, heads, outputs and diagnostics from a spinning thread."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PointStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import CameraInfo, JointState

        from mocap_ros.ros.stamps import stamp_to_ns

        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self._rclpy = rclpy
        self.node = rclpy.create_node(f'mocap_soak_{os.getpid()}')
        self.lock = threading.Lock()
        self.inputs: dict[int, int] = {}  # stamp -> arrival (ns)
        self.heads: dict[int, int] = {}
        self.outputs: dict[int, int] = {}
        self.latencies: list[tuple[float, float, str]] = []  # (monotonic, ms, source)
        self.tracks: dict[str, CounterTrack] = {
            name: CounterTrack() for name in ('disparity', 'attention', 'pose_generator')}
        deep = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)

        def on_input(msg: CameraInfo, info: dict[str, Any]) -> None:
            with self.lock:
                self.inputs.setdefault(stamp_to_ns(msg.header.stamp), _arrival(info))

        def on_head(msg: PointStamped, info: dict[str, Any]) -> None:
            with self.lock:
                self.heads.setdefault(stamp_to_ns(msg.header.stamp), _arrival(info))

        def on_output(msg: JointState, info: dict[str, Any]) -> None:
            stamp, arrival = stamp_to_ns(msg.header.stamp), _arrival(info)
            with self.lock:
                self.outputs.setdefault(stamp, arrival)
                sent = self.inputs.get(stamp)
                live = abs(arrival - stamp) < 60 * 10**9
                if live:
                    latency, source = (arrival - stamp) * 1e-6, 'capture stamp'
                elif sent is not None:
                    latency, source = (arrival - sent) * 1e-6, 'camera_info arrival'
                else:
                    return
                self.latencies.append((time.monotonic(), latency, source))

        def on_diagnostics(msg: DiagnosticArray, info: dict[str, Any]) -> None:
            with self.lock:
                for status in msg.status:
                    self._count(status.name, {kv.key: kv.value for kv in status.values},
                                _arrival(info))

        self.node.create_subscription(CameraInfo, '/stereo/left/camera_info', on_input, deep)
        self.node.create_subscription(PointStamped, '/mocap/head', on_head, deep)
        self.node.create_subscription(JointState, '/upper_body/joint_states', on_output, deep)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, deep)
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name='soak_probe', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        with contextlib.suppress(Exception):  # the context was shut down under us
            self._executor.spin()

    def _count(self, name: str, values: dict[str, str], arrival_ns: int) -> None:
        def number(key: str) -> int:
            text = values.get(key, '0').split('/')[0]
            return int(text) if text.isdigit() else 0

        if name.startswith('disparity'):
            self.tracks['disparity'].add(arrival_ns, {
                'processed': number('pairs_processed'), 'skipped': number('pairs_skipped'),
                'incomplete': number('incomplete_dropped')})
        elif name.startswith('attention'):
            self.tracks['attention'].add(arrival_ns, {
                'frames': number('frames'), 'skipped': number('skipped'),
                'heads_found': number('head_found'),
                'incomplete': number('incomplete_dropped')}, per_period=True)
        elif name.startswith('pose_generator'):
            self.tracks['pose_generator'].add(arrival_ns, {
                'frames': number('frames'), 'skipped': number('skipped_frames')})

    def close(self) -> None:
        """Stop spinning and shut rclpy down."""
        self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self._rclpy.try_shutdown()
        self._thread.join(timeout=1.0)


def _arrival(info: dict[str, Any]) -> int:
    return int(info.get('received_timestamp') or time.time_ns())


def node_processes(graph_pid: int) -> dict[str, Any]:
    """The graph's node processes by node name (psutil.Process), or its container."""
    import psutil

    found: dict[str, Any] = {}
    try:
        children = psutil.Process(graph_pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return found
    for child in children:
        try:
            cmdline = child.cmdline()
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        if CONTAINER_MODULE in cmdline or any(
                Path(arg).name == f'mocap_{CONTAINER_NAME}' for arg in cmdline[:2]):
            found[CONTAINER_NAME] = child
            continue
        for name in NODE_NAMES:
            if f'mocap_ros.nodes.{name}' in cmdline or any(
                    Path(arg).name == name for arg in cmdline[:2]):
                found[name] = child
    return found


def percentile(values: Sequence[float], q: float) -> float:
    """The ``q`` quantile (0..1) by nearest rank."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def rss_figures(samples: Sequence[tuple[float, int, int]], warmup_end: float) -> RssFigures:
    """Figures of one node from (time, pid, rss bytes) samples."""
    mib = [(t, pid, rss / 2**20) for t, pid, rss in samples]
    after = [m for t, _, m in mib if t >= warmup_end] or [m for _, _, m in mib]
    baseline = statistics.median(after[:3])
    final = statistics.median(after[-3:])
    return RssFigures(pids=sorted({pid for _, pid, _ in mib}), baseline_mib=round(baseline, 2),
                      final_mib=round(final, 2),
                      growth_pct=round(100.0 * (final - baseline) / baseline, 2),
                      peak_mib=round(max(m for _, _, m in mib), 2), samples=len(mib))


def latency_figures(latencies: Sequence[tuple[float, float, str]], start: float, end: float,
                    creep: float, slack_ms: float) -> LatencyFigures | None:
    """p50/p95 of the first and last third of [start, end]; the allowed creep."""
    if not latencies:
        return None
    third = (end - start) / 3.0
    first = [ms for t, ms, _ in latencies if start <= t < start + third]
    last = [ms for t, ms, _ in latencies if end - third <= t <= end]
    if not first or not last:
        return None
    first_p50, last_p50 = percentile(first, 0.5), percentile(last, 0.5)
    return LatencyFigures(
        source=latencies[-1][2], first_p50_ms=round(first_p50, 1),
        first_p95_ms=round(percentile(first, 0.95), 1), last_p50_ms=round(last_p50, 1),
        last_p95_ms=round(percentile(last, 0.95), 1), creep_ms=round(last_p50 - first_p50, 1),
        bound_ms=round(creep * first_p50 + slack_ms, 1), samples=len(first) + len(last))


class CounterTrack:
    """One node's frame counters over time, from its diagnostics messages.

    Disparity and the pose generator publish running totals since their start, attention the
    counts of each period; both become running totals here, up to a constant (what a node
    counted before the probe's first message), so only differences between two times are
    meaningful. Between messages the totals are interpolated linearly.
    """

    def __init__(self) -> None:
        self.times: list[int] = []
        self.totals: list[dict[str, int]] = []

    def add(self, time_ns: int, counts: dict[str, int], per_period: bool = False) -> None:
        """Record ``counts`` received at ``time_ns`` (per-period counts are accumulated)."""
        if per_period and self.totals:
            counts = {key: self.totals[-1].get(key, 0) + value for key, value in counts.items()}
        self.times.append(time_ns)
        self.totals.append(counts)

    def copy(self) -> CounterTrack:
        """A snapshot of the track."""
        track = CounterTrack()
        track.times, track.totals = list(self.times), list(self.totals)
        return track

    def counting_since(self) -> int:
        """When a counter first grew (the node was receiving frames), else the first message."""
        for time_ns, totals in zip(self.times, self.totals, strict=True):
            if any(value > self.totals[0].get(key, 0) for key, value in totals.items()):
                return time_ns
        return self.times[0]

    def between(self, start_ns: int, end_ns: int) -> dict[str, float]:
        """What the node counted from ``start_ns`` to ``end_ns`` (within the messages' span)."""
        start, end = self._at(start_ns), self._at(end_ns)
        return {key: end[key] - start.get(key, 0.0) for key in end}

    def _at(self, time_ns: int) -> dict[str, float]:
        index = bisect.bisect_right(self.times, time_ns)
        if index == 0:
            return {key: float(value) for key, value in self.totals[0].items()}
        if index == len(self.times):
            return {key: float(value) for key, value in self.totals[-1].items()}
        t0, t1 = self.times[index - 1], self.times[index]
        weight = (time_ns - t0) / (t1 - t0) if t1 > t0 else 1.0
        before, after = self.totals[index - 1], self.totals[index]
        return {key: before.get(key, 0) + weight * (value - before.get(key, 0))
                for key, value in after.items()}


def frame_figures(probe: SoakProbe, cutoff_ns: int) -> FrameFigures:
    """Frames in and out and the drops between, from the probe's stamps and node counters.

    The drops are counted over the span in which every reporting node was counting frames and
    the probe saw inputs, so that the nodes' counters and the probe's stamps cover the same
    frames: a node's counters before the probe's first message of it are unknown, and a node
    that has not matched the driver yet (discovery, one process per node) misses frames the
    probe sees.
    """
    with probe.lock:
        inputs, heads, outputs = dict(probe.inputs), dict(probe.heads), dict(probe.outputs)
        # Copies: the probe goes on spinning, and its tracks on growing.
        snapshots = {name: track.copy() for name, track in probe.tracks.items()}
    tracks = {name: track for name, track in snapshots.items() if len(track.times) >= 2}
    # A live source publishes from its start, and the probe's reader of the inputs may match
    # the driver later than its readers of heads and outputs match theirs: frames from before
    # the first input it saw are not counted at all.
    if inputs:
        first = min(inputs)
        heads = {s: t for s, t in heads.items() if s >= first}
        outputs = {s: t for s, t in outputs.items() if s >= first}
    arrivals = inputs.values()
    start = max([*(track.counting_since() for track in tracks.values()),
                 min(arrivals, default=0)])
    end = min([*(track.times[-1] for track in tracks.values()), max(arrivals, default=0)])
    window = {s for s, arrival in inputs.items() if start <= arrival <= end}
    counted = {name: track.between(start, end) for name, track in tracks.items()}
    disparity = counted.get('disparity', {})
    attention = counted.get('attention', {})
    pose = counted.get('pose_generator', {})
    drops: dict[str, int] = {}

    def count(name: str, value: float) -> None:
        drops[name] = max(0, round(value))

    # A frame lost whole never reached the node (a queue overwritten, or all its messages lost);
    # an incomplete one lost some of its messages on the way.
    if disparity:
        count('before_disparity, lost whole',
              len(window) - disparity['processed'] - disparity['skipped']
              - disparity['incomplete'])
        count('before_disparity, incomplete pair', disparity['incomplete'])
        count('disparity_bad_pair', disparity['skipped'])
    if disparity and attention:
        count('before_attention, lost whole', disparity['processed'] - attention['frames']
              - attention['skipped'] - attention['incomplete'])
        count('before_attention, incomplete frame', attention['incomplete'])
    if attention:
        count('attention_bad_frame', attention['skipped'])
        count('attention_no_head', attention['frames'] - attention['heads_found'])
    if pose:
        count('pose_generator_skipped', pose['skipped'])
    judged = [s for s, arrival in heads.items() if arrival < cutoff_ns]
    without = sum(1 for s in judged if s not in outputs)
    pose_totals = snapshots['pose_generator'].totals
    skipped_since_start = pose_totals[-1]['skipped'] if pose_totals else 0  # a running total
    return FrameFigures(frames_in=len(inputs), heads=len(heads), frames_out=len(outputs),
                        counted_s=max(0.0, (end - start) * 1e-9), counted_in=len(window),
                        counted_out=sum(1 for s in window if s in outputs), drops=drops,
                        heads_without_output=without,
                        unexplained=max(0, without - skipped_since_start))


#: The driver keeps this many camera_info messages for its reliable readers (2 by default):
#: the soak counts frames in on that topic, and a reader that fell behind a 2-deep writer by
#: a few frames under load would count fewer frames in than out. The graph's own readers of
#: camera_info are best effort (nothing is resent to them), so they are not affected.
COUNTED_INPUT_DEPTH = 100


def _counting_params() -> Path:
    """A parameter file deepening the driver's history of the topic frames are counted on."""
    handle, name = tempfile.mkstemp(prefix='mocap_soak_', suffix='.yaml')
    os.close(handle)
    path = Path(name)
    path.write_text(
        'stereo_driver:\n  ros__parameters:\n    qos_overrides:\n'
        f'      /stereo/left/camera_info:\n        publisher:\n'
        f'          depth: {COUNTED_INPUT_DEPTH}\n', encoding='utf-8')
    return path


def _graph_command(extra: Sequence[str], fps: float, params: Path) -> list[str]:
    command = [sys.executable, '-m', 'mocap_ros.tools.graph', '--quiet',
               '--params-file', str(params)]
    if not {'--source', '--bag', '--video', '--images'} & set(extra):
        command += ['--fps', str(fps)]  # the synthetic scene's (a bag has its own timing)
    return command + list(extra)


def _stop(graph: subprocess.Popen[bytes], timeout: float) -> int:
    if graph.poll() is None:
        graph.send_signal(signal.SIGINT)
    try:
        return graph.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        graph.kill()
        return graph.wait()


def run_soak(args: argparse.Namespace, extra: Sequence[str]) -> SoakReport:
    """Run the graph for ``args.duration`` seconds and measure it."""
    import psutil

    warmup = args.warmup if args.warmup is not None else min(60.0, args.duration / 4.0)
    report = SoakReport(duration_s=args.duration, warmup_s=warmup,
                        load_average=tuple(round(v, 2) for v in os.getloadavg()))  # type: ignore[arg-type]
    log = open(args.log, 'wb')  # noqa: SIM115 - kept open for the graph's whole life
    probe = SoakProbe()
    params = _counting_params()
    graph = subprocess.Popen(_graph_command(extra, args.fps, params), stdout=log,
                             stderr=subprocess.STDOUT, env=os.environ.copy())
    samples: dict[str, list[tuple[float, int, int]]] = {}
    try:
        deadline = time.monotonic() + args.startup_timeout
        while not probe.outputs and time.monotonic() < deadline and graph.poll() is None:
            time.sleep(0.2)
        if not probe.outputs:
            report.failures.append('no joint state: the graph did not start (see '
                                   f'{args.log})')
            report.graph_exit = _stop(graph, args.stop_timeout)
            return report
        start = time.monotonic()
        end = start + args.duration
        next_sample = start
        while time.monotonic() < end:
            if graph.poll() is not None:
                report.failures.append(f'the graph ended early (exit {graph.returncode}; see '
                                       f'{args.log})')
                break
            now = time.monotonic()
            if now >= next_sample:
                for name, process in node_processes(graph.pid).items():
                    try:
                        rss = process.memory_info().rss
                    except psutil.NoSuchProcess:
                        continue
                    samples.setdefault(name, []).append((now - start, process.pid, rss))
                next_sample += args.interval
            time.sleep(min(0.2, max(0.0, end - time.monotonic())))
        stopped_at = time.monotonic()
        cutoff_ns = time.time_ns() - int(IN_FLIGHT_S * 1e9)
        time.sleep(IN_FLIGHT_S + 0.5)  # let in-flight frames and the last diagnostics arrive
        report.frames = frame_figures(probe, cutoff_ns)
        with probe.lock:
            latencies = list(probe.latencies)
        report.latency = latency_figures(latencies, start + warmup, stopped_at,
                                         args.max_latency_creep, args.latency_slack_ms)
    except KeyboardInterrupt:
        report.failures.append('interrupted')
    finally:
        if report.graph_exit is None:
            report.graph_exit = _stop(graph, args.stop_timeout)
        probe.close()
        log.close()
        params.unlink(missing_ok=True)
    report.load_average = tuple(round(v, 2) for v in os.getloadavg())  # type: ignore[assignment]
    for name, node_samples in sorted(samples.items()):
        report.rss[name] = rss_figures(node_samples, warmup)
    _judge(report, args)
    return report


def _judge(report: SoakReport, args: argparse.Namespace) -> None:
    for name, rss in report.rss.items():
        if len(rss.pids) > 1:
            report.failures.append(f'{name} was restarted (pids {rss.pids})')
        if rss.growth_pct >= args.max_rss_growth:
            report.failures.append(f'{name} RSS grew {rss.growth_pct:.1f} % (bound '
                                   f'{args.max_rss_growth} %)')
    expected = (CONTAINER_NAME,) if CONTAINER_NAME in report.rss else NODE_NAMES
    missing = [n for n in expected if n not in report.rss]
    if report.rss and missing:
        report.failures.append(f'no RSS samples of {", ".join(missing)}')
    latency = report.latency
    if latency is None:
        if not report.failures:
            report.failures.append('no latency samples after the warm-up')
    elif latency.creep_ms > latency.bound_ms:
        report.failures.append(f'latency creep: p50 {latency.first_p50_ms} -> '
                               f'{latency.last_p50_ms} ms (bound +{latency.bound_ms} ms)')
    if report.frames is not None and report.frames.unexplained:
        report.failures.append(f'{report.frames.unexplained} heads found by attention gave '
                               'no joint state and were not counted as skipped')


def format_report(report: SoakReport) -> str:
    """The report as a table."""
    lines = [f'mocap_soak: {report.duration_s:.0f} s after the first joint state, warm-up '
             f'{report.warmup_s:.0f} s; load average {report.load_average[0]:.2f} '
             f'{report.load_average[1]:.2f} {report.load_average[2]:.2f}', '',
             f'{"node":16s} {"RSS after warm-up":>18s} {"at end":>8s} {"growth":>8s} '
             f'{"peak":>8s} samples']
    for name, rss in report.rss.items():
        lines.append(f'{name:16s} {rss.baseline_mib:15.1f} MiB {rss.final_mib:8.1f} '
                     f'{rss.growth_pct:7.2f}% {rss.peak_mib:8.1f} {rss.samples:7d}')
    if report.latency is not None:
        lat = report.latency
        lines += ['', f'latency ({lat.source} -> joint state)   p50      p95',
                  f'  first third                       {lat.first_p50_ms:7.1f}  '
                  f'{lat.first_p95_ms:7.1f} ms',
                  f'  last third                        {lat.last_p50_ms:7.1f}  '
                  f'{lat.last_p95_ms:7.1f} ms',
                  f'  creep of p50                      {lat.creep_ms:+7.1f} ms (bound '
                  f'+{lat.bound_ms} ms)']
    if report.frames is not None:
        fr = report.frames
        lines += ['', f'frames in (stereo pairs)  {fr.frames_in}', f'heads found              '
                  f'{fr.heads}', f'frames out (joint states) {fr.frames_out}',
                  f'counted drops, over the {fr.counted_s:.0f} s every node counted frames '
                  f'({fr.counted_in} frames in, {fr.counted_out} out):']
        lines += [f'  {key:44s} {value}' for key, value in fr.drops.items()]
        balance = fr.counted_in - fr.counted_out - sum(fr.drops.values())
        lines.append(f'  in - out - counted (the counters are read between diagnostics '
                     f'messages) {balance:+d}')
        lines.append(f'heads without a joint state {fr.heads_without_output}, unexplained '
                     f'{fr.unexplained}')
    lines += ['', f'graph exit status {report.graph_exit}',
              'result: ' + ('OK' if not report.failures else 'FAILED: '
                            + '; '.join(report.failures))]
    return '\n'.join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The ``mocap_soak`` argument parser."""
    parser = argparse.ArgumentParser(
        prog='mocap_soak', description=__doc__.splitlines()[0],
        epilog='options after -- go to mocap_graph, e.g. -- --source bag --bag BAG --loop')
    parser.add_argument('--duration', type=float, default=600.0,
                        help='seconds to run after the first joint state (default 600)')
    parser.add_argument('--warmup', type=float, default=None,
                        help='seconds before RSS and latency baselines (default: a quarter '
                             'of the duration, at most 60)')
    parser.add_argument('--interval', type=float, default=5.0, help='RSS sampling period, s')
    parser.add_argument('--fps', type=float, default=30.0, help='synthetic source rate')
    parser.add_argument('--max-rss-growth', type=float, default=5.0,
                        help='percent of RSS growth after the warm-up that fails (default 5)')
    parser.add_argument('--max-latency-creep', type=float, default=0.25,
                        help='allowed rise of the p50 latency, relative to the first third')
    parser.add_argument('--latency-slack-ms', type=float, default=15.0,
                        help='... plus this many milliseconds (default 15)')
    parser.add_argument('--startup-timeout', type=float, default=90.0,
                        help='seconds to wait for the first joint state')
    parser.add_argument('--stop-timeout', type=float, default=20.0)
    parser.add_argument('--log', type=Path, default=None, help="the graph's output (default: "
                        'a temporary file, printed at the end)')
    parser.add_argument('--json', type=Path, default=None, help='also write the report here')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``mocap_soak``: 0 every bound held, 1 one did not, 2 no run."""
    argv = list(sys.argv[1:] if argv is None else argv)
    extra: list[str] = []
    if '--' in argv:
        split = argv.index('--')
        argv, extra = argv[:split], argv[split + 1:]
    parser = build_parser()
    args = parser.parse_args(argv)
    for name in ('duration', 'interval', 'fps'):
        if not getattr(args, name) > 0:
            parser.error(f'--{name} must be positive')
    if args.warmup is not None and not 0 <= args.warmup < args.duration:
        parser.error('--warmup must be within [0, duration)')
    if args.log is None:
        args.log = Path(tempfile.mkstemp(prefix='mocap_soak_', suffix='.log')[1])
    match = re.search(r'--domain-id[= ](\d+)', ' '.join(extra))
    if match:
        os.environ['ROS_DOMAIN_ID'] = match.group(1)
    if '--network' not in extra:
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    from mocap_ros.ros.dds_profile import apply_default_profile

    apply_default_profile()
    report = run_soak(args, extra)
    print(format_report(report))
    print(f'graph log: {args.log}')
    if args.json is not None:
        args.json.write_text(json_text(asdict(report)), encoding='utf-8')
    if report.frames is None and report.failures:
        return 2
    return 1 if report.failures else 0


if __name__ == '__main__':
    sys.exit(main())
