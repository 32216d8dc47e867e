"""``mocap_bench``: speed figures of the package (a command, not a test).

Subcommands:
    solver: time per frame of :class:`~mocap_ros.core.pose_solver.UpperBodySolver` for both
        arms (median and p99) on random reachable valid targets, a smooth path, and the worst
        case where every alternative is checked.

Further subcommands (``stages``, ``graph``, ``peer``) register themselves in
:data:`SUBCOMMANDS` with an ``add_<name>_parser(subparsers)`` function that sets
``run=<function(args) -> exit status>`` as the parser default; :data:`DEFAULT_RUN` lists what a
bare ``mocap_bench`` runs.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mocap_ros.core.body_model import (
    BodyModel,
    FloatArray,
    arm_forward_kinematics,
    load_body_model,
)


def machine_info() -> dict[str, Any]:
    """CPU model, core counts and Python/numpy versions of this machine."""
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
    return {
        'cpu': cpu,
        'cores': os.cpu_count(),
        'usable_cores': usable,
        'python': platform.python_version(),
        'numpy': np.__version__,
    }


def _print_machine(info: dict[str, Any]) -> None:
    print(
        f'machine: {info["cpu"]}, {info["cores"]} cores ({info["usable_cores"]} usable), '
        f'python {info["python"]}, numpy {info["numpy"]}'
    )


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


def run_solver(args: argparse.Namespace) -> int:
    """Benchmark the pose solver; print a table, optionally write JSON."""
    from mocap_ros.core.pose_solver import UpperBodySolver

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
    info = machine_info()
    _print_machine(info)
    print(
        f'alternatives N = {args.alternatives}; {args.repeat} passes; time per frame, both arms '
        "(wall clock; cpu = this thread's CPU time, robust to other load on the machine)"
    )
    header = (
        f'{"case":42s} {"frames":>6s} {"median ms":>9s} {"p99 ms":>7s} {"max ms":>7s} '
        f'{"cpu median":>10s} {"cpu p99":>7s}  statuses'
    )
    print(header)
    print('-' * len(header))
    rows = []
    for name, targets, patch in cases:
        solver = UpperBodySolver(model, alternatives=args.alternatives)
        if patch is not None:
            patch(solver)
        _time_frames(solver, targets[: min(50, len(targets))], 1)  # warm-up
        times, cpu, statuses = _time_frames(solver, targets, args.repeat)
        row = {
            'case': name,
            'frames': int(times.size),
            'median_ms': float(np.median(times)),
            'p99_ms': float(np.percentile(times, 99)),
            'max_ms': float(times.max()),
            'cpu_median_ms': float(np.median(cpu)),
            'cpu_p99_ms': float(np.percentile(cpu, 99)),
            'statuses': dict(statuses),
        }
        rows.append(row)
        status_text = ' '.join(f'{k}={v}' for k, v in sorted(statuses.items()))
        print(
            f'{name:42s} {row["frames"]:6d} {row["median_ms"]:9.3f} {row["p99_ms"]:7.3f} '
            f'{row["max_ms"]:7.3f} {row["cpu_median_ms"]:10.3f} {row["cpu_p99_ms"]:7.3f}  '
            f'{status_text}'
        )
    if args.json is not None:
        payload = {'machine': info, 'alternatives': args.alternatives, 'cases': rows}
        Path(args.json).write_text(json.dumps(payload, indent=2) + '\n', encoding='utf-8')
        print(f'wrote {args.json}')
    return 0


def add_solver_parser(subparsers: Any) -> None:
    """Register ``mocap_bench solver``."""
    parser = subparsers.add_parser('solver', help='pose solver time per frame (both arms)')
    parser.add_argument('--frames', type=int, default=2000, help='frames per case')
    parser.add_argument('--repeat', type=int, default=1, help='passes over each case')
    parser.add_argument('--alternatives', type=int, default=20, help='N of equation (1)')
    parser.add_argument('--seed', type=int, default=0, help='random seed')
    parser.add_argument('--json', type=Path, default=None, metavar='PATH', help='write JSON')
    parser.set_defaults(run=run_solver)


#: Subcommand registrars; add ``stages``, ``graph``, ``peer`` here.
SUBCOMMANDS: list[Callable[[Any], None]] = [add_solver_parser]
#: What a bare ``mocap_bench`` (``make bench``) runs, each with its default options.
DEFAULT_RUN: tuple[str, ...] = ('solver',)


def build_parser() -> argparse.ArgumentParser:
    """Build the ``mocap_bench`` argument parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog='mocap_bench',
        description=__doc__.splitlines()[0],
        epilog=f'without a command, runs: {", ".join(DEFAULT_RUN)}',
    )
    subparsers = parser.add_subparsers(dest='command', metavar='COMMAND')
    for register in SUBCOMMANDS:
        register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``mocap_bench``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, 'run', None) is not None:
        result: int = args.run(args)
        return result
    status = 0
    for name in DEFAULT_RUN:
        print(f'== mocap_bench {name}')
        default_args = parser.parse_args([name])
        status = max(status, int(default_args.run(default_args)))
    return status


if __name__ == '__main__':
    sys.exit(main())
