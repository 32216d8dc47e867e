"""``mocap_eval BAG [--json OUT]``: accuracy and latency of a recorded run against ground truth.

Reads a rosbag2 recorded by ``mocap_graph --record`` (ground truth and the graph's outputs),
matches estimates to truth by header stamp, and prints a table (see
:mod:`mocap_ros.core.evaluation` for what each figure means); ``--json`` also writes it as
JSON. A user mistake (missing or corrupt bag, no ground truth) gives one line and status 2; a
run that posed none of the ground-truth frames (an input bag, a graph that found nobody) gives
its report and status 1, so that a regression script fails.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mocap_ros.core.body_model import JOINT_NAMES, load_body_model
from mocap_ros.core.evaluation import ELBOWS, REGIONS, Report, Stats, Stream, evaluate
from mocap_ros.tools.graph_spec import check_namespace, namespaced_topics, parse_remaps
from mocap_ros.tools.json_text import json_text

OUTPUT_TOPICS: dict[str, str] = {
    'camera_info': '/stereo/left/camera_info',
    'disparity': '/stereo/disparity',
    'head': '/mocap/head',
    'left_hand': '/mocap/left_hand',
    'right_hand': '/mocap/right_hand',
    'joint_states': '/upper_body/joint_states',
    'root_pose': '/upper_body/root_pose',
    'model_scale': '/mocap/model_scale',
}
TRUTH_TOPICS: dict[str, str] = {
    name: f'/ground_truth/{name}' for name in (*REGIONS, *ELBOWS, 'joint_states', 'model_scale')
}


class EvalError(ValueError):
    """A user mistake: one line, exit status 2."""


def _stamp(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _values(key: str, msg: Any) -> list[float] | None:
    """Return the payload of one message as numbers (None: skip it)."""
    if key in ('head', 'left_hand', 'right_hand', 'left_elbow', 'right_elbow'):
        return [msg.point.x, msg.point.y, msg.point.z]
    if key == 'joint_states':
        by_name = dict(zip(msg.name, msg.position, strict=False))
        if not all(name in by_name for name in JOINT_NAMES):
            return None
        return [float(by_name[name]) for name in JOINT_NAMES]
    if key == 'root_pose':
        p, q = msg.pose.position, msg.pose.orientation
        return [p.x, p.y, p.z, q.x, q.y, q.z, q.w]
    if key == 'model_scale':
        return [float(msg.data)]
    return [0.0]  # camera_info, disparity: only the stamps count


def read_run(path: Path, remaps: dict[str, str] | None = None
             ) -> tuple[dict[str, Stream], dict[str, Stream], list[str]]:
    """Read the graph's outputs and the ground truth from a bag.

    Args:
        path: the bag.
        remaps: graph topic -> the name it was recorded under (``mocap_graph --remap``).

    Returns:
        outputs, truth (by short name) and notes on skipped messages.

    Raises:
        EvalError: missing, unreadable or corrupt bag, or no ground-truth topic.

    """
    from mocap_ros.ros.bag_player import BagError, open_bag

    try:
        reader = open_bag(path)
    except BagError as exc:
        raise EvalError(str(exc)) from exc
    renamed = remaps or {}
    wanted = {**{renamed.get(t, t): ('out', k) for k, t in OUTPUT_TOPICS.items()},
              **{renamed.get(t, t): ('truth', k) for k, t in TRUTH_TOPICS.items()}}
    try:
        topics = {c.topic for c in reader.connections}
        if not any(renamed.get(t, t) in topics for t in TRUTH_TOPICS.values()):
            raise EvalError(f'bag {path} has no /ground_truth/* topic: nothing to compare with '
                            '(replay a mocap_synth bag: mocap_graph --source bag --bag BAG '
                            '--record OUT)')
        rows: dict[tuple[str, str], list[tuple[int, int, list[float]]]] = {}
        skipped: dict[str, int] = {}
        connections = [c for c in reader.connections if c.topic in wanted]
        for connection, received, raw in reader.messages(connections=connections):
            group, key = wanted[connection.topic]
            msg = reader.deserialize(raw, connection.msgtype)
            values = _values(key, msg)
            if values is None:
                skipped[connection.topic] = skipped.get(connection.topic, 0) + 1
                continue
            stamp = received if key == 'model_scale' else _stamp(msg)
            rows.setdefault((group, key), []).append((stamp, int(received), values))
    except EvalError:
        raise
    except Exception as exc:  # rosbags and the CDR decoder raise many types for a bad file
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise EvalError(f'cannot read bag {path}: {text}') from exc
    finally:
        reader.close()
    streams: dict[str, dict[str, Stream]] = {'out': {}, 'truth': {}}
    for (group, key), items in rows.items():
        streams[group][key] = Stream.of([s for s, _, _ in items], [r for _, r, _ in items],
                                        [v for _, _, v in items])
    notes = [f'{n} messages on {t} lack some of the 8 joints: skipped' for t, n in skipped.items()]
    return streams['out'], streams['truth'], notes


def _fmt(value: float | None, digits: int = 1) -> str:
    return '-' if value is None else f'{value:.{digits}f}'


def _stats_row(label: str, stats: Stats, digits: int = 1) -> str:
    return (f'  {label:<16} {stats.count:>6} {_fmt(stats.median, digits):>8} '
            f'{_fmt(stats.p95, digits):>8} {_fmt(stats.max, digits):>8}')


def format_report(path: Path, report: Report, scale_note: str | None) -> str:
    """Return the table printed by ``mocap_eval``."""
    data = report.as_dict()
    frames: Any = data['frames']
    ratio = frames['out_ratio']
    lines = [f'mocap_eval {path}',
             f'frames: in {report.frames_in}, out {report.frames_out}'
             + (f' ({100 * ratio:.1f}%)' if ratio is not None else '')
             + (f', {report.unmatched_outputs} outputs with a stamp no input had'
                if report.unmatched_outputs else '')]
    header = f'  {"":<16} {"n":>6} {"median":>8} {"p95":>8} {"max":>8}'
    lines += ['3D error (cm)', header + '  detected']
    for name, (rate, stats) in report.regions.items():
        detected = '-' if rate is None else f'{100 * rate:.1f}%'
        lines.append(_stats_row(name, stats) + f'   {detected:>7}')
    lines += ['elbow error (cm)', header]
    lines += [_stats_row(name, stats) for name, stats in report.elbow_errors.items()] or \
        ['  (not measured)']
    lines += ['joint angle error (deg)', header, _stats_row('all joints', report.joint_overall)]
    lines += [_stats_row(name, stats) for name, stats in report.joint_errors.items()]
    if report.shoulder_errors:
        # Near theta2 = +-90 deg the raw angles say little; the rotation's error does not care.
        lines += ['shoulder rotation error (deg, angle between the rotations)', header]
        lines += [_stats_row(name, stats) for name, stats in report.shoulder_errors.items()]
        # The same less the twist about the arm, which a straight elbow hides from the camera.
        lines += ['upper arm direction error (deg, shoulder to elbow)', header]
        lines += [_stats_row(name, stats) for name, stats in report.upper_arm_errors.items()]
    collisions = '-' if report.collisions is None else str(report.collisions)
    lines.append(f'limit violations {report.limit_violations} / {report.pose_frames} frames, '
                 f'collisions {collisions} / {report.pose_frames} frames')
    lines += ['latency per stage (ms)', header]
    lines += [_stats_row(name, stats) for name, stats in report.latency.items()] or \
        ['  (no stamps)']
    if scale_note:
        lines.append(scale_note)
    lines += [f'note: {note}' for note in report.notes]
    return '\n'.join(lines)


def _scale_note(
    outputs: dict[str, Stream], truth: dict[str, Stream]
) -> tuple[str | None, dict[str, float]]:
    est, true = outputs.get('model_scale'), truth.get('model_scale')
    if est is None or true is None or not len(est) or not len(true):
        return None, {}
    final, target = float(est.values[-1, 0]), float(np.median(true.values[:, 0]))
    return (f'model scale: final estimate {final:.3f}, true {target:.3f} '
            f'({100 * (final - target) / target:+.1f}%)',
            {'estimate_final': final, 'truth': target})


def main(argv: Sequence[str] | None = None) -> int:
    """Evaluate a bag; return the exit status."""
    parser = argparse.ArgumentParser(
        prog='mocap_eval', description='Accuracy and latency of a recorded run vs ground truth.')
    parser.add_argument('bag', type=Path, help='rosbag2 directory recorded by mocap_graph')
    parser.add_argument('--json', type=Path, metavar='OUT', help='also write the figures here')
    parser.add_argument('--no-collisions', action='store_true',
                        help='skip the collision check (the slowest part)')
    parser.add_argument('--remap', action='append', default=[], metavar='FROM:=TO',
                        help='a topic the run was recorded under another name (the '
                        'mocap_graph --remap rules of the run), repeatable')
    parser.add_argument('--namespace', metavar='NS',
                        help='the mocap_graph --namespace of the run')
    args = parser.parse_args(argv)
    try:
        remaps = parse_remaps(args.remap)
        if args.namespace is not None:
            topics = [*OUTPUT_TOPICS.values(), *TRUTH_TOPICS.values()]
            remaps = {**namespaced_topics(check_namespace(args.namespace), topics), **remaps}
        outputs, truth, notes = read_run(args.bag, remaps)
        report = evaluate(outputs, truth, load_body_model(),
                          check_collisions=not args.no_collisions)
    except (EvalError, ValueError) as exc:
        print(f'mocap_eval: error: {exc}', file=sys.stderr)
        return 2
    report.notes = notes + report.notes
    scale_text, scale_data = _scale_note(outputs, truth)
    print(format_report(args.bag, report, scale_text))
    if args.json is not None:
        data = {'bag': str(args.bag), **report.as_dict()}
        if scale_data:
            data['model_scale'] = scale_data
        try:
            args.json.write_text(json_text(data), encoding='utf-8')
        except OSError as exc:
            print(f'mocap_eval: error: cannot write {args.json}: {exc}', file=sys.stderr)
            return 2
    if report.frames_out == 0:
        print(f'mocap_eval: none of the {report.frames_in} ground-truth frames has a joint state '
              'of the run', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
