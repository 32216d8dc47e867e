"""``mocap_bench stages``: time per frame of each vision and pose stage, in-process (no DDS).

A few dozen stereo frames of the synthetic scene (:mod:`mocap_ros.core.synth`) are rendered
once per image size; then the stages run over them repeatedly, played forwards and backwards
(ping-pong) so that the motion stays continuous and the trackers stay in their steady state.
Every processor is built from the node's own ``config/<node>.yaml`` defaults, so the figures
are those of the nodes' work:

* ``disparity``: :meth:`DisparityProcessor.process` (rectification, matching, confidence);
* ``face``, ``silhouette``, ``skin``, ``tracking`` (the hand stage), ``3d``: the per-stage laps
  that :class:`AttentionProcessor` measures itself (``timings_ms``); ``attention`` is the whole
  :meth:`AttentionProcessor.process` call (input checks and grey conversion included);
* ``messages``: the Image/DisparityImage work of the three vision nodes per frame without the
  transport: the driver builds and serialises two raw images, disparity deserialises them and
  builds and serialises its three outputs, attention deserialises those three;
* ``pose``: :meth:`PosePipeline.process` on the attention stage's own 3D points;
* ``vision``: disparity + attention + messages, the three vision nodes' work per frame;
* ``pipeline``: vision + pose, a frame's whole work from the raw pair to the joint angles.

Wall-clock milliseconds (median, p95, p99) and the process CPU time (median; disparity runs two
threads, so its CPU can exceed its wall time) are reported per stage.

By default the frames run back to back. ``--pace FPS`` starts each frame on a clock of that
rate instead, idle in between as the nodes are at that input rate: a stage's time then
includes waking up after the gap, and the ``pipeline`` row is the floor of the graph's
capture-to-JointState latency at that rate, the same work on one thread with no transport.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from mocap_ros.core.camera_info import StereoCalibration
from mocap_ros.core.triangulation import StereoCamera
from mocap_ros.tools.bench_args import count, gesture

#: Row order of the stage table.
STAGE_NAMES: tuple[str, ...] = (
    'disparity', 'face', 'silhouette', 'skin', 'tracking', '3d', 'attention', 'messages',
    'vision', 'pose', 'pipeline',
)
#: AttentionProcessor lap names -> the stage names of the table.
_ATTENTION_LAPS = {'face': 'face', 'silhouette': 'silhouette', 'skin': 'skin',
                   'hands': 'tracking', 'depth_3d': '3d'}
#: Issue 3 targets: the three vision nodes together, ms per frame, by image width.
VISION_TARGET_MS = {320: 6.0, 640: 20.0}
DEFAULT_SIZES = ((320, 240), (640, 480))


@dataclass
class RenderedFrames:
    """Stereo frames of the synthetic scene and the rig that took them."""

    width: int
    height: int
    left: list[np.ndarray]
    right: list[np.ndarray]
    stamps_ns: list[int]
    calibration: StereoCalibration
    camera: StereoCamera


def parse_size(text: str) -> tuple[int, int]:
    """``'320x240'`` -> ``(320, 240)``."""
    try:
        width, height = (int(v) for v in text.lower().split('x'))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f'size {text!r} is not WIDTHxHEIGHT') from exc
    if width < 16 or height < 16:
        raise argparse.ArgumentTypeError(f'size {text!r} is too small (16x16 at least)')
    if width > 4096 or height > 4096:  # the stereo driver's limit, too
        raise argparse.ArgumentTypeError(f'size {text!r} is too large (4096x4096 at most)')
    return width, height


def render_frames(width: int, height: int, count: int, gesture: str = 'slow_wave',
                  seed: int = 0) -> RenderedFrames:
    """Render ``count`` consecutive 30 fps frames of ``gesture`` at ``width`` x ``height``."""
    from mocap_ros.core.synth.live import SyntheticStereoSource

    source = SyntheticStereoSource(width, height, gesture, seed, rate_hz=30.0, start_ns=0)
    lefts, rights, stamps = [], [], []
    for _ in range(count):
        left, right, stamp = source.next_frame()
        lefts.append(left)
        rights.append(right)
        stamps.append(stamp)
    intr = source.intrinsics
    camera = StereoCamera(intr.fx, intr.fy, intr.cx, intr.cy, intr.baseline)
    return RenderedFrames(width, height, lefts, rights, stamps, source.calibration, camera)


def _pace(text: str) -> float:
    try:
        value = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f'pace {text!r} is not a number') from exc
    if not 0.0 <= value <= 1000.0:
        raise argparse.ArgumentTypeError(f'pace {text!r} must be 0 (back to back) to 1000 fps')
    return value


def ping_pong(count: int) -> list[int]:
    """Frame order 0..n-1, n-2..1: repeating it keeps the motion continuous."""
    return list(range(count)) + list(range(count - 2, 0, -1))


class _Timer:
    """Wall and process-CPU milliseconds of named stages, appended per call."""

    def __init__(self) -> None:
        self.wall: dict[str, list[float]] = {}
        self.cpu: dict[str, list[float]] = {}

    def add(self, name: str, wall_ms: float, cpu_ms: float) -> None:
        self.wall.setdefault(name, []).append(wall_ms)
        self.cpu.setdefault(name, []).append(cpu_ms)

    def run(self, name: str, func: Callable[..., Any], *args: Any) -> Any:
        cpu0, wall0 = time.process_time_ns(), time.perf_counter_ns()
        out = func(*args)
        wall1, cpu1 = time.perf_counter_ns(), time.process_time_ns()
        self.add(name, (wall1 - wall0) * 1e-6, (cpu1 - cpu0) * 1e-6)
        return out


class _MessageHops:
    """The vision nodes' per-frame Image/DisparityImage work (conversions, (de)serialisation)."""

    def __init__(self) -> None:
        from rclpy.serialization import deserialize_message, serialize_message
        from sensor_msgs.msg import Image
        from stereo_msgs.msg import DisparityImage

        from mocap_ros.ros import image_conversion
        from mocap_ros.ros.stamps import ns_to_stamp

        self._ser, self._de = serialize_message, deserialize_message
        self._image_type, self._disparity_type = Image, DisparityImage
        self._conv = image_conversion
        self._stamp = ns_to_stamp(0)

    def driver_and_disparity_in(self, left: np.ndarray, right: np.ndarray) -> None:
        conv, stamp = self._conv, self._stamp
        for image in (left, right):
            data = self._ser(conv.array_to_image(image, 'bgr8', stamp, 'cam'))
            conv.image_to_array(self._de(data, self._image_type))

    def disparity_out_attention_in(self, result: Any) -> None:
        conv, stamp = self._conv, self._stamp
        disparity = self._disparity_type()
        disparity.image = conv.array_to_image(result.disparity, '32FC1', stamp, 'cam')
        confidence = np.asarray(cv2.convertScaleAbs(result.confidence, alpha=255.0))
        rect = conv.array_to_image(result.rect_left, 'bgr8', stamp, 'cam')
        conf = conv.array_to_image(confidence, 'mono8', stamp, 'cam')
        received = self._de(self._ser(disparity), self._disparity_type)
        conv.image_to_array(received.image)
        for msg in (rect, conf):
            conv.image_to_array(self._de(self._ser(msg), self._image_type))


def time_stages(frames: RenderedFrames, repeat: int, pace_hz: float = 0.0) -> _Timer:
    """Run every stage over the frames ``repeat`` times (ping-pong order); return the times.

    Args:
        frames: the rendered frames.
        repeat: ping-pong passes.
        pace_hz: start each frame on a clock of this rate (0: back to back).
    """
    from mocap_ros.core.attention import AttentionProcessor
    from mocap_ros.core.body_model import load_body_model
    from mocap_ros.core.disparity import DisparityParams, DisparityProcessor
    from mocap_ros.core.pose_pipeline import PointFrame, PosePipeline
    from mocap_ros.nodes.attention import attention_params
    from mocap_ros.ros.params import load_defaults

    attention_config = load_defaults('attention')
    pose_config = load_defaults('pose_generator')
    disparity = DisparityProcessor(frames.calibration,
                                   DisparityParams.from_mapping(load_defaults('disparity')))
    attention = AttentionProcessor(attention_params(attention_config))
    pose = PosePipeline.from_params(load_body_model(), pose_config)
    hops = _MessageHops()
    # Each node is its own process with its own OpenCV thread setting.
    attention_threads = int(attention_config.get('opencv_threads', 0))
    default_threads = cv2.getNumThreads()
    timer = _Timer()
    order = ping_pong(len(frames.left))
    stamp = 0
    period_ns = 33_333_333
    pace_ns = round(1e9 / pace_hz) if pace_hz > 0 else 0
    next_start = time.perf_counter_ns()
    try:
        for _ in range(repeat):
            for index in order:
                if pace_ns:
                    next_start += pace_ns
                    idle_ns = next_start - time.perf_counter_ns()
                    if idle_ns > 0:
                        time.sleep(idle_ns * 1e-9)
                left, right = frames.left[index], frames.right[index]
                stamp += period_ns
                wall0, cpu0 = time.perf_counter_ns(), time.process_time_ns()
                timer.run('messages_in', hops.driver_and_disparity_in, left, right)
                result = timer.run('disparity', disparity.process, left, right)
                timer.run('messages_out', hops.disparity_out_attention_in, result)
                if attention_threads > 0:
                    cv2.setNumThreads(attention_threads)
                found = timer.run('attention', attention.process, result.rect_left,
                                  result.disparity, result.confidence, frames.camera,
                                  result.min_disparity)
                if attention_threads > 0:
                    cv2.setNumThreads(default_threads)
                wall1, cpu1 = time.perf_counter_ns(), time.process_time_ns()
                for lap, name in _ATTENTION_LAPS.items():
                    # The processor times its own stages by the wall clock alone.
                    timer.add(name, found.timings_ms.get(lap, 0.0), math.nan)
                if found.head is not None:
                    frame = PointFrame(stamp_ns=stamp, frame_id='cam', head=found.head.as_array())
                    for side, point in (('left', found.left_hand), ('right', found.right_hand)):
                        if point is not None:
                            frame.hands[side] = point.as_array()  # type: ignore[index]
                            frame.hand_frame_ids[side] = 'cam'  # type: ignore[index]
                    timer.run('pose', pose.process, frame)
                wall2, cpu2 = time.perf_counter_ns(), time.process_time_ns()
                timer.add('vision', (wall1 - wall0) * 1e-6, (cpu1 - cpu0) * 1e-6)
                timer.add('pipeline', (wall2 - wall0) * 1e-6, (cpu2 - cpu0) * 1e-6)
        for wall, cpu in zip(timer.wall.pop('messages_in'), timer.cpu.pop('messages_in'),
                             strict=True):
            timer.add('messages', wall, cpu)
        extra_wall, extra_cpu = timer.wall.pop('messages_out'), timer.cpu.pop('messages_out')
        timer.wall['messages'] = [a + b for a, b in zip(timer.wall['messages'], extra_wall,
                                                        strict=True)]
        timer.cpu['messages'] = [a + b for a, b in zip(timer.cpu['messages'], extra_cpu,
                                                       strict=True)]
    finally:
        disparity.close()
        cv2.setNumThreads(default_threads)
    return timer


def stage_rows(frames: RenderedFrames, timer: _Timer) -> list[dict[str, Any]]:
    """One row per stage: median/p95/p99 wall ms, median CPU ms, sample count, target."""
    rows = []
    for name in STAGE_NAMES:
        wall = np.array(timer.wall.get(name, []))
        cpu = np.array(timer.cpu.get(name, []))
        if wall.size == 0:
            continue
        row: dict[str, Any] = {
            'size': f'{frames.width}x{frames.height}',
            'stage': name,
            'samples': int(wall.size),
            'median_ms': float(np.median(wall)),
            'p95_ms': float(np.percentile(wall, 95)),
            'p99_ms': float(np.percentile(wall, 99)),
            # None for the stages timed by the wall clock alone (in JSON: null).
            'cpu_median_ms': None if np.isnan(cpu).any() else float(np.median(cpu)),
        }
        if name == 'vision' and frames.width in VISION_TARGET_MS:
            row['target_ms'] = VISION_TARGET_MS[frames.width]
        rows.append(row)
    return rows


def collect_stages(args: argparse.Namespace) -> dict[str, Any]:
    """Render, time and summarise every stage at every size of ``args.sizes``."""
    rows: list[dict[str, Any]] = []
    for width, height in args.sizes:
        frames = render_frames(width, height, args.frames, args.gesture, args.seed)
        time_stages(frames, 1)  # warm-up: caches, allocations, OpenCV's first calls
        rows += stage_rows(frames, time_stages(frames, args.repeat, args.pace))
    return {'frames': args.frames, 'repeat': args.repeat, 'gesture': args.gesture,
            'pace_hz': args.pace, 'rows': rows}


def print_stages(result: dict[str, Any]) -> None:
    """Print the stage table."""
    pace = result.get('pace_hz', 0.0)
    timing = f'frames started at {pace:g} fps' if pace > 0 else 'frames back to back'
    print(f'{result["frames"]} rendered frames ({result["gesture"]}), {result["repeat"]} '
          f'ping-pong passes, {timing}; ms per frame (wall clock; cpu = process CPU time)')
    header = (f'{"size":>8s} {"stage":12s} {"frames":>6s} {"median ms":>9s} {"p95 ms":>8s} '
              f'{"p99 ms":>8s} {"cpu median":>10s} {"target":>7s}')
    print(header)
    print('-' * len(header))
    for row in result['rows']:
        target = f'<= {row["target_ms"]:g}' if 'target_ms' in row else ''
        print(f'{row["size"]:>8s} {row["stage"]:12s} {row["samples"]:6d} '
              f'{row["median_ms"]:9.3f} {row["p95_ms"]:8.3f} {row["p99_ms"]:8.3f} '
              + (f'{row["cpu_median_ms"]:10.3f} ' if row['cpu_median_ms'] is not None
                 else f'{"-":>10s} ')
              + f'{target:>7s}')


def stage_figures(result: dict[str, Any]) -> list[dict[str, Any]]:
    """The summary-table figures of the stages: median per stage, and the vision target."""
    figures = []
    pace = result.get('pace_hz', 0.0)
    paced = f' at {pace:g} fps' if pace > 0 else ''
    for row in result['rows']:
        figure: dict[str, Any] = {
            'group': 'stages', 'name': f'{row["stage"]} {row["size"]}{paced}',
            'value': row['median_ms'], 'unit': 'ms median',
            'detail': f'p95 {row["p95_ms"]:.2f} ms, p99 {row["p99_ms"]:.2f} ms'
                      + (f', cpu {row["cpu_median_ms"]:.2f} ms'
                         if row['cpu_median_ms'] is not None else ''),
        }
        if 'target_ms' in row:
            figure['target'] = f'<= {row["target_ms"]:g}'
            figure['ok'] = row['median_ms'] <= row['target_ms']
        figures.append(figure)
    return figures


def run_stages(args: argparse.Namespace) -> int:
    """``mocap_bench stages``."""
    from mocap_ros.tools.bench import finish_run

    result = collect_stages(args)
    print_stages(result)
    return finish_run(args, {'stages': result})


def add_stages_parser(subparsers: Any) -> None:
    """Register ``mocap_bench stages``."""
    parser = subparsers.add_parser('stages', help='time per frame of each stage, in-process')
    parser.add_argument('--sizes', type=parse_size, nargs='+', default=list(DEFAULT_SIZES),
                        metavar='WxH', help='image sizes (default 320x240 640x480)')
    parser.add_argument('--frames', type=count(10_000), default=40,
                        help='frames rendered per size')
    parser.add_argument('--repeat', type=count(1000), default=5, help='ping-pong passes timed')
    parser.add_argument('--gesture', type=gesture, default='slow_wave', help='synthetic gesture')
    parser.add_argument('--seed', type=int, default=0, help='scene seed')
    parser.add_argument('--pace', type=_pace, default=0.0, metavar='FPS',
                        help='start each frame on a clock of this rate, idle in between as at '
                             'that input rate (default 0: back to back)')
    parser.add_argument('--json', default=None, metavar='PATH', help='write JSON')
    parser.set_defaults(run=run_stages, collect=collect_stages, report=print_stages,
                        figures=stage_figures)
