"""``mocap_bench``: speed figures of the package (a command, not a test).

Subcommands:
    solver: time per frame of :class:`~mocap_ros.core.pose_solver.UpperBodySolver` for both
        arms (median and p99) on random reachable valid targets, a smooth path, and the worst
        case where every alternative is checked.
    stages: each vision and pose stage in-process, ms per frame at 320x240 and 640x480
        (:mod:`mocap_ros.tools.bench_stages`).
    graph: the whole graph over DDS fed from a rendered bag: highest drop-free input rate,
        capture-to-JointState latency, CPU and peak RSS per node
        (:mod:`mocap_ros.tools.bench_graph`).
    peer: the pose generator against ikpy, the numerical IK of ROS4HRI's hri_body_detect, on
        the same targets (:mod:`mocap_ros.tools.bench_peer`).
    transport: CPU per received message of a bare rclpy subscriber, the floor under every
        node's cost per frame (:mod:`mocap_ros.tools.bench_transport`; not in the bare run).

A bare ``mocap_bench`` runs :data:`DEFAULT_RUN` in one go, prints each detailed table and then
one summary table of every figure with its target, and writes everything (with the machine's
description) to ``--json PATH``.

Registration contract: a subcommand registers itself in :data:`SUBCOMMANDS` with an
``add_<name>_parser(subparsers)`` function whose parser sets, as defaults, ``run=<function(args)
-> exit status>`` and, to take part in the bare run, ``collect=<function(args) -> dict>``
(JSON-able results), ``report=<function(dict) -> None>`` (prints the detailed table) and
``figures=<function(dict) -> list[dict]>`` (summary rows: ``group``, ``name``, ``value``,
``unit``, optional ``target``, ``ok``, ``detail``).
"""

from __future__ import annotations

import argparse
import itertools
import os
import platform
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mocap_ros.core.body_model import (
    BodyModel,
    FloatArray,
    arm_forward_kinematics,
    load_body_model,
)
from mocap_ros.tools.bench_args import count
from mocap_ros.tools.json_text import json_text

#: Shift of the speed reference's right image, px (any value inside its disparity range).
REFERENCE_SHIFT_PX = 10


def reference_pair() -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint8]]:
    """The speed reference's grey 320x240 pair: smoothed noise, the right image shifted left.

    Every pixel but the left border's matches at :data:`REFERENCE_SHIFT_PX`.
    """
    import cv2

    rng = np.random.default_rng(0)
    noise = (rng.random((240, 320)) * 255).astype(np.uint8)
    left = cv2.GaussianBlur(noise, (3, 3), 0)
    return left, np.roll(left, -REFERENCE_SHIFT_PX, axis=1)


def speed_reference_ms(repeats: int = 30) -> float:
    """Median ms of OpenCV's block matcher on a fixed 320x240 pair, on one thread.

    The matcher is the largest part of a frame's work, and this VM's speed has differed by half
    between hours of one day on the same code (3.3 and 5.1 ms for this figure), so a run's
    other figures are read against it. The settings are fixed here, not read from the disparity
    node's configuration, so the figure stays comparable when that changes: 48 disparities, 9 px
    blocks, the node's filters of 2026-12 (texture 10, uniqueness 10 %, speckle window 100 px,
    range 4).
    """
    import cv2

    left, right = reference_pair()
    matcher = cv2.StereoBM.create(48, 9)
    matcher.setTextureThreshold(10)
    matcher.setUniquenessRatio(10)
    matcher.setSpeckleWindowSize(100)
    matcher.setSpeckleRange(4)
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        for _ in range(3):
            matcher.compute(left, right)
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            matcher.compute(left, right)
            times.append(time.perf_counter() - start)
    finally:
        cv2.setNumThreads(threads)
    return round(float(np.median(times)) * 1e3, 3)


def machine_info() -> dict[str, Any]:
    """CPU model, core counts, versions, load and speed reference of this machine."""
    cpu = platform.processor() or 'unknown'
    try:
        for line in Path('/proc/cpuinfo').read_text(encoding='utf-8').splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count() or 1
    try:
        import cv2

        opencv = cv2.__version__
        reference: float | None = speed_reference_ms()
    except ImportError:  # pragma: no cover - a dependency of the package
        opencv = 'not installed'
        reference = None
    return {
        'cpu': cpu,
        'cores': os.cpu_count(),
        'usable_cores': usable,
        'python': platform.python_version(),
        'numpy': np.__version__,
        'opencv': opencv,
        'load_average': [round(v, 2) for v in os.getloadavg()],
        'stereo_bm_reference_ms': reference,
        'time_utc': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime()),
    }


def _print_machine(info: dict[str, Any]) -> None:
    load = ', '.join(f'{v:.2f}' for v in info['load_average'])
    print(
        f'machine: {info["cpu"]}, {info["cores"]} cores ({info["usable_cores"]} usable), '
        f'python {info["python"]}, numpy {info["numpy"]}, OpenCV {info["opencv"]}, '
        f'load average {load} (1/5/15 min)'
    )
    if info.get('stereo_bm_reference_ms') is not None:
        print(f'speed reference: StereoBM 320x240, 48 disparities, one thread: '
              f'{info["stereo_bm_reference_ms"]:.2f} ms median (speed_reference_ms)')


def finish_run(args: argparse.Namespace, results: dict[str, Any]) -> int:
    """Print the machine's description after the run; write it with ``results`` to ``args.json``.

    Returns:
        0.
    """
    info = machine_info()
    _print_machine(info)
    path = getattr(args, 'json', None)
    if path is not None:
        payload = {'machine': info, **results}
        Path(path).write_text(json_text(payload), encoding='utf-8')
        print(f'wrote {path}')
    return 0


# -- solver ------------------------------------------------------------------------------


def _valid_angle_sets(model: BodyModel, count: int, rng: np.random.Generator) -> FloatArray:
    """Random canonical angles (both arms) within limits and collision-free."""
    from mocap_ros.core.collision import CollisionChecker

    checker = CollisionChecker(model.dimensions)
    lower, upper = model.limits.lower, model.limits.upper
    found: list[FloatArray] = []
    while len(found) < count:
        left = rng.uniform(lower, upper)
        right = rng.uniform(lower, upper)
        if not checker.collides(left, right):
            found.append(np.stack((left, right)))
    return np.array(found)


def _hands(model: BodyModel, angle_sets: FloatArray) -> FloatArray:
    """Hand positions ``(F, 2, 3)`` of angle sets ``(F, 2, 4)``."""
    dims = model.dimensions
    return np.array(
        [
            [
                arm_forward_kinematics(dims, 'left', pair[0]).hand,
                arm_forward_kinematics(dims, 'right', pair[1]).hand,
            ]
            for pair in angle_sets
        ]
    )


def _smooth_path(hands: FloatArray, steps: int) -> FloatArray:
    """Linear interpolation between consecutive hand targets, ``steps`` frames each."""
    out = []
    for a, b in itertools.pairwise(hands):
        for s in np.linspace(0.0, 1.0, steps, endpoint=False):
            out.append((1.0 - s) * a + s * b)
    return np.array(out)


def _inside_torso(model: BodyModel, count: int, rng: np.random.Generator) -> FloatArray:
    """Hand targets inside the torso box (no alternative can be valid)."""
    box = model.dimensions.torso_box
    low, high = box.bounds[0::2], box.bounds[1::2]
    margin = 0.25 * (high - low)
    return rng.uniform(low + margin, high - margin, size=(count, 2, 3))


def _time_frames(
    solver: Any, targets: FloatArray, repeat: int
) -> tuple[FloatArray, FloatArray, Counter[str]]:
    """Wall-clock and thread-CPU milliseconds per frame, and the statuses seen."""
    statuses: Counter[str] = Counter()
    wall, cpu = [], []
    wall_clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
    for _ in range(repeat):
        solver.reset()
        for left, right in targets:
            start, start_cpu = wall_clock(), cpu_clock()
            result = solver.solve(left, right)
            cpu.append(cpu_clock() - start_cpu)
            wall.append(wall_clock() - start)
            statuses[result.left.status] += 1
            statuses[result.right.status] += 1
    return np.array(wall) * 1e-6, np.array(cpu) * 1e-6, statuses


def _disable_pretest(solver: Any) -> None:
    """Leave every pair to FCL, as if no pre-test could decide it (an upper bound)."""
    checker = solver.checker

    def body(starts: FloatArray, directions: FloatArray) -> Any:
        count = starts.shape[2]
        return np.zeros(count, dtype=bool), np.ones((2, count, 3), dtype=bool)

    def arms(starts: FloatArray, *_: FloatArray) -> Any:
        return np.ones((2, 2, starts.shape[2]), dtype=bool)

    def apart(*_: Any) -> bool:
        return False

    checker.screen_body = body
    checker.screen_arms = arms
    checker.arms_apart = apart


def collect_solver(args: argparse.Namespace) -> dict[str, Any]:
    """Time the pose solver on every case; return the rows."""
    from mocap_ros.core.pose_solver import UpperBodySolver
    from mocap_ros.ros.params import load_defaults

    model = load_body_model()
    rng = np.random.default_rng(args.seed)
    angle_sets = _valid_angle_sets(model, args.frames, rng)
    hands = _hands(model, angle_sets)
    smooth = _smooth_path(hands[: max(2, args.frames // 20)], 20)
    inside = _inside_torso(model, args.frames, rng)
    cases: list[tuple[str, FloatArray, Callable[[Any], None] | None]] = [
        ('random valid targets', hands, None),
        ('smooth path (20 frames/segment)', smooth, None),
        ('worst: targets in torso (all N checked)', inside, None),
        ('worst, pre-test off (all N through FCL)', inside, _disable_pretest),
    ]
    rows = []
    for name, targets, patch in cases:
        solver = UpperBodySolver.from_params(model, {**load_defaults('pose_generator'),
                                                     'alternatives': args.alternatives})
        if patch is not None:
            patch(solver)
        _time_frames(solver, targets[: min(50, len(targets))], 1)  # warm-up
        times, cpu, statuses = _time_frames(solver, targets, args.repeat)
        rows.append({
            'case': name,
            'frames': int(times.size),
            'median_ms': float(np.median(times)),
            'p99_ms': float(np.percentile(times, 99)),
            'max_ms': float(times.max()),
            'cpu_median_ms': float(np.median(cpu)),
            'cpu_p99_ms': float(np.percentile(cpu, 99)),
            'statuses': dict(statuses),
        })
    return {'alternatives': args.alternatives, 'repeat': args.repeat, 'cases': rows}


def print_solver(result: dict[str, Any]) -> None:
    """Print the solver table."""
    print(
        f'alternatives N = {result["alternatives"]}; {result["repeat"]} passes; time per frame, '
        "both arms (wall clock; cpu = this thread's CPU time, robust to other load on the "
        'machine)'
    )
    header = (
        f'{"case":42s} {"frames":>6s} {"median ms":>9s} {"p99 ms":>7s} {"max ms":>7s} '
        f'{"cpu median":>10s} {"cpu p99":>7s}  statuses'
    )
    print(header)
    print('-' * len(header))
    for row in result['cases']:
        status_text = ' '.join(f'{k}={v}' for k, v in sorted(row['statuses'].items()))
        print(
            f'{row["case"]:42s} {row["frames"]:6d} {row["median_ms"]:9.3f} {row["p99_ms"]:7.3f} '
            f'{row["max_ms"]:7.3f} {row["cpu_median_ms"]:10.3f} {row["cpu_p99_ms"]:7.3f}  '
            f'{status_text}'
        )


def solver_figures(result: dict[str, Any]) -> list[dict[str, Any]]:
    """Summary rows: median ms per frame (both arms) of each case."""
    return [
        {'group': 'solver', 'name': row['case'], 'value': row['median_ms'],
         'unit': 'ms median', 'detail': f'p99 {row["p99_ms"]:.3f} ms'}
        for row in result['cases']
    ]


def run_solver(args: argparse.Namespace) -> int:
    """Benchmark the pose solver; print a table, optionally write JSON."""
    result = collect_solver(args)
    print_solver(result)
    return finish_run(args, {'solver': result})


def add_solver_parser(subparsers: Any) -> None:
    """Register ``mocap_bench solver``."""
    parser = subparsers.add_parser('solver', help='pose solver time per frame (both arms)')
    parser.add_argument('--frames', type=count(1_000_000), default=2000, help='frames per case')
    parser.add_argument('--repeat', type=count(1000), default=1, help='passes over each case')
    parser.add_argument('--alternatives', type=count(200), default=20, help='N of equation (1)')
    parser.add_argument('--seed', type=int, default=0, help='random seed')
    parser.add_argument('--json', type=Path, default=None, metavar='PATH', help='write JSON')
    parser.set_defaults(run=run_solver, collect=collect_solver, report=print_solver,
                        figures=solver_figures)


def _register_stages(subparsers: Any) -> None:
    from mocap_ros.tools.bench_stages import add_stages_parser

    add_stages_parser(subparsers)


def _register_graph(subparsers: Any) -> None:
    from mocap_ros.tools.bench_graph import add_graph_parser

    add_graph_parser(subparsers)


def _register_peer(subparsers: Any) -> None:
    from mocap_ros.tools.bench_peer import add_peer_parser

    add_peer_parser(subparsers)


def _register_transport(subparsers: Any) -> None:
    from mocap_ros.tools.bench_transport import add_transport_parser

    add_transport_parser(subparsers)


#: Subcommand registrars (see the module docstring for the contract).
SUBCOMMANDS: list[Callable[[Any], None]] = [
    add_solver_parser, _register_stages, _register_graph, _register_peer, _register_transport,
]
#: What a bare ``mocap_bench`` (``make bench``) runs, each with its default options.
DEFAULT_RUN: tuple[str, ...] = ('solver', 'stages', 'peer', 'graph')


def _format_value(value: Any) -> str:
    if isinstance(value, float):
        return f'{value:.3g}' if abs(value) < 100 else f'{value:.0f}'
    return str(value)


def print_summary(figures: Sequence[dict[str, Any]]) -> None:
    """Print the one table of every figure of a run, with its target where there is one."""
    header = (f'{"group":7s} {"figure":46s} {"value":>9s} {"unit":18s} {"target":>9s} '
              f'{"ok":3s} detail')
    print(header)
    print('-' * len(header))
    for f in figures:
        ok = '' if 'ok' not in f else ('yes' if f['ok'] else 'NO')
        print(f'{f["group"]:7s} {f["name"]:46s} {_format_value(f["value"]):>9s} '
              f'{f["unit"]:18s} {f.get("target", ""):>9s} {ok:3s} {f.get("detail", "")}')


def run_all(parser: argparse.ArgumentParser, names: Sequence[str], extra: Sequence[str],
            json_path: str | None) -> int:
    """Run the named subcommands with their defaults (plus ``extra`` options they accept)."""
    info = machine_info()
    _print_machine(info)
    results: dict[str, Any] = {}
    figures: list[dict[str, Any]] = []
    status = 0
    for name in names:
        print(f'\n== mocap_bench {name}')
        args = parser.parse_args([name, *_options_for(parser, name, extra)])
        try:
            result = args.collect(args)
        except Exception as exc:  # one failing benchmark must not hide the others' figures
            print(f'mocap_bench {name}: failed: {type(exc).__name__}: {exc}')
            results[name] = {'error': f'{type(exc).__name__}: {exc}'}
            status = 1
            continue
        args.report(result)
        results[name] = result
        figures += args.figures(result)
    print('\n== summary')
    _print_machine(info)
    print_summary(figures)
    info_after = machine_info()
    print(f'load average at the end: {", ".join(f"{v:.2f}" for v in info_after["load_average"])}'
          f'; speed reference {info_after["stereo_bm_reference_ms"]} ms')
    if json_path is not None:
        payload = {'machine': info, 'machine_at_end': info_after, 'figures': figures, **results}
        Path(json_path).write_text(json_text(payload), encoding='utf-8')
        print(f'wrote {json_path}')
    return status


def _options_for(parser: argparse.ArgumentParser, name: str, extra: Sequence[str]) -> list[str]:
    """The options of ``extra`` (``--quick``, ``--sizes ...``) that subcommand ``name`` has."""
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    known = {opt for action in sub.choices[name]._actions for opt in action.option_strings}
    out: list[str] = []
    keep = False
    for token in extra:
        if token.startswith('--'):
            keep = token.split('=', 1)[0] in known
        if keep:
            out.append(token)
    return out


def build_parser() -> argparse.ArgumentParser:
    """Build the ``mocap_bench`` argument parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog='mocap_bench',
        description=__doc__.splitlines()[0],
        epilog=f'without a command, runs: {", ".join(DEFAULT_RUN)} and prints one summary '
               'table; --json PATH writes all results; --only NAME[,NAME] runs a subset; '
               'other options (e.g. --sizes 320x240) go to every subcommand that has them',
    )
    subparsers = parser.add_subparsers(dest='command', metavar='COMMAND')
    for register in SUBCOMMANDS:
        register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``mocap_bench``."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in _subcommand_names(parser):
        args = parser.parse_args(argv)
        result: int = args.run(args)
        return result
    if any(a in ('-h', '--help') for a in argv):
        parser.parse_args(['--help'])
    if argv and not argv[0].startswith('-'):  # a mistyped benchmark would start all of them
        parser.error(f'unknown benchmark {argv[0]!r} (one of '
                     f'{", ".join(_subcommand_names(parser))})')
    json_path, only, extra = None, list(DEFAULT_RUN), []
    tokens = iter(argv)
    for token in tokens:
        key, _, value = token.partition('=')
        if key in ('--json', '--only'):
            value = value or next(tokens, '')
            if not value:
                parser.error(f'{key} needs a value')
            if key == '--json':
                json_path = value
            else:
                only = [n for n in value.split(',') if n]
                unknown = [n for n in only if n not in _subcommand_names(parser)]
                if unknown:
                    parser.error(f'unknown benchmark {", ".join(unknown)}')
        else:
            extra.append(token)
    _reject_unknown_options(parser, only, extra)
    return run_all(parser, only, extra, json_path)


def _reject_unknown_options(
    parser: argparse.ArgumentParser, names: Sequence[str], extra: Sequence[str]
) -> None:
    """Exit with a usage error for an option none of the benchmarks to run accepts."""
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    known = {opt for name in names for action in sub.choices[name]._actions
             for opt in action.option_strings}
    unknown = [t for t in extra if t.startswith('-') and t.split('=', 1)[0] not in known]
    if unknown:
        parser.error(f'unrecognized arguments: {" ".join(unknown)}')


def _subcommand_names(parser: argparse.ArgumentParser) -> list[str]:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return list(sub.choices)


if __name__ == '__main__':
    sys.exit(main())
