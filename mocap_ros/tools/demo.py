"""The main job (``mocap_graph --demo OUTDIR``) and the replay the regression bags rely on.

The demo replays a committed regression bag (``bags/slow_wave`` by default; a freshly
rendered ``mocap_synth`` bag when the package was installed without ``bags/``) through the
real graph, one process per node, printing live fps and latency, and writes into OUTDIR:

* ``frames/NNNN.png``: the paper's Fig. 6 per frame: left image with the head (yellow) and
  hands (green) marked | the disparity map | the model in the estimated pose (3/4 view);
* ``demo.gif``: the same frames animated;
* ``joint_angles.png``: estimated vs true angles of the 8 joints over time;
* ``metrics.json``: the ``mocap_eval`` figures (also printed as its table);
* ``run/``: the recorded bag (outputs, images, ground truth).

Replay: the bag is played at :data:`REPLAY_FPS` frames per second whatever its recorded
rate, with the image subscriptions made reliable (``bags/replay_qos.yaml``): a 2-core
machine keeps up without dropping frames, so the figures measure accuracy, not speed.

Evaluation of a replay: the input frames and the ground truth are read from the *source*
bag, the outputs from the recording. The recorder subscribes to each topic when it first
sees it, so the first frames' ground truth may be missing from the recording; the source
has all of it, and "frames in" is then every frame that was played.

Also ``python -m mocap_ros.tools.demo OUTDIR [--bag BAG] [--golden OUT.json]``
(``scripts/regenerate_bags.sh`` writes the golden references this way).
"""

from __future__ import annotations

import argparse
import math
import shutil
import subprocess
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mocap_ros.config_paths import share_dir
from mocap_ros.tools.json_text import json_text

#: Frames per second the replay plays at (the bag's own rate is scaled to it).
REPLAY_FPS = 10.0
#: The regression bags (``bags/<name>``), rendered by ``scripts/regenerate_bags.sh``.
BAG_NAMES: tuple[str, ...] = ('slow_wave', 'both_arms_up', 'fast_large', 'hands_near_body')
DEFAULT_BAG = 'slow_wave'
#: ROS parameter file of the replay (reliable image subscriptions).
REPLAY_PARAMS = 'replay_qos.yaml'
#: Golden per-frame values are rounded to this (metres, radians): small JSON, no false diffs.
GOLDEN_DECIMALS = 4
LEFT_INFO = '/stereo/left/camera_info'
LEFT_IMAGE = '/stereo/left/image_raw'


def bags_dir() -> Path:
    """The folder of the committed regression bags."""
    return share_dir() / 'bags'


# -- replay -------------------------------------------------------------------------------


def bag_frame_rate(bag: Path) -> float:
    """Recorded frame rate of a stereo bag (from its metadata), frames per second.

    Raises:
        ValueError: no readable metadata or no left camera_info / image topic.

    """
    try:
        info = yaml.safe_load((Path(bag) / 'metadata.yaml').read_text(encoding='utf-8'))
        info = info['rosbag2_bagfile_information']
        counts = {t['topic_metadata']['name']: int(t['message_count'])
                  for t in info['topics_with_message_count']}
        duration_s = int(info['duration']['nanoseconds']) / 1e9
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise ValueError(f'cannot read the metadata of bag {bag}: {exc}') from exc
    frames = counts.get(LEFT_INFO) or counts.get(LEFT_IMAGE)
    if not frames:
        raise ValueError(f'bag {bag} has no {LEFT_INFO} or {LEFT_IMAGE}')
    return (frames - 1) / duration_s if frames > 1 and duration_s > 0 else 30.0


def replay_command(bag: Path, out: Path, fps: float = REPLAY_FPS, record_images: bool = False,
                   quiet: bool = True, extra: Sequence[str] = ()) -> list[str]:
    """``mocap_graph`` command line replaying ``bag`` at ``fps`` and recording into ``out``."""
    rate = fps / bag_frame_rate(bag)
    argv = [sys.executable, '-m', 'mocap_ros.tools.graph', '--source', 'bag', '--bag', str(bag),
            '--record', str(out), '--rate', f'{rate:.6g}',
            '--params-file', str(bags_dir() / REPLAY_PARAMS)]
    if record_images:
        argv.append('--record-images')
    if quiet:
        argv.append('--quiet')
    return [*argv, *extra]


def replay(bag: Path, out: Path, fps: float = REPLAY_FPS, record_images: bool = False,
           quiet: bool = True, capture: bool = False, timeout: float | None = None,
           extra: Sequence[str] = ()) -> subprocess.CompletedProcess[str]:
    """Run the real graph (separate processes, DDS) on ``bag`` and record into ``out``."""
    argv = replay_command(bag, out, fps, record_images, quiet, extra)
    return subprocess.run(argv, text=True, capture_output=capture, timeout=timeout, check=False)


# -- evaluation of a replay ---------------------------------------------------------------


def read_replay(source: Path, recorded: Path,
                played_frames: bool = True) -> tuple[dict[str, Any], dict[str, Any]]:
    """Outputs of a recorded replay and the truth of its source bag, as ``mocap_eval`` reads.

    The ground truth comes from ``source``; so do the input frames (``camera_info``) when
    ``played_frames``, else they are those the recorder saw (whose arrival times give the
    latencies).

    Raises:
        ValueError: a bag is unreadable, or the source has no ground truth.

    """
    from mocap_ros.tools.eval import read_run

    source_out, truth, _ = read_run(source)
    outputs, _, _ = read_run(recorded)
    if played_frames and 'camera_info' in source_out:
        outputs['camera_info'] = source_out['camera_info']
    return outputs, truth


def evaluate_replay(source: Path, recorded: Path, check_collisions: bool = True) -> dict[str, Any]:
    """The ``mocap_eval --json`` figures of a replay (see :func:`read_replay`), and the table.

    Raises:
        ValueError: see :func:`read_replay`.

    """
    from mocap_ros.core.body_model import load_body_model
    from mocap_ros.core.evaluation import evaluate
    from mocap_ros.tools.eval import _scale_note, format_report

    outputs, truth = read_replay(source, recorded)
    model = load_body_model()
    report = evaluate(outputs, truth, model, check_collisions=check_collisions)
    # The source's camera_info carries bag times, not arrivals: latency from the recording.
    recorded_outputs, _ = read_replay(source, recorded, played_frames=False)
    report.latency = evaluate(recorded_outputs, truth, model, check_collisions=False).latency
    note, scale = _scale_note(outputs, truth)
    data: dict[str, Any] = {'bag': str(recorded), 'source': str(source), **report.as_dict()}
    if scale:
        data['model_scale'] = scale
    data['table'] = format_report(recorded, report, note)
    return data


def _rounded(values: Any) -> list[float]:
    return [round(float(v), GOLDEN_DECIMALS) for v in values]


def golden_record(source: Path, recorded: Path, metrics: Mapping[str, Any]) -> dict[str, Any]:
    """What a later run is compared with: per-frame outputs by capture stamp, and the metrics.

    Per frame (stamp in ns, as a string): ``head``, ``left_hand``, ``right_hand`` (m, optical
    frame), ``joints`` (8, rad) and ``root`` (x y z qx qy qz qw), each present only when the
    graph produced it.
    """
    outputs, _ = read_replay(source, recorded)
    frames: dict[str, dict[str, list[float]]] = {}
    for key, topic in (('head', 'head'), ('left_hand', 'left_hand'),
                       ('right_hand', 'right_hand'), ('joints', 'joint_states'),
                       ('root', 'root_pose')):
        stream = outputs.get(topic)
        if stream is None:
            continue
        for stamp, values in zip(stream.stamps, stream.values, strict=True):
            frames.setdefault(str(int(stamp)), {})[key] = _rounded(values)
    summary = {k: metrics[k] for k in ('frames', 'regions', 'joint_angle_error_deg',
                                       'elbow_error_cm', 'limit_violations', 'collisions',
                                       'model_scale') if k in metrics}
    return {'source': Path(source).name, 'replay_fps': REPLAY_FPS, 'metrics': summary,
            'frames': dict(sorted(frames.items()))}


@dataclass(frozen=True)
class GoldenTolerance:
    """How far a run may drift from its golden reference before it counts as a regression.

    Per-frame comparisons are over the frames both runs produced; metric comparisons allow
    a run to be worse than the golden one by at most the given margin (better is fine).
    A replay is deterministic up to which frames the model scale reaches first and the
    frames the driver publishes before its subscribers are matched (measured: up to 3 of 90
    at start-up, which also shifts the frame-counted head re-detection windows by as much),
    hence the non-zero margins.
    """

    point_median_cm: float = 1.0
    point_p95_cm: float = 3.0
    joint_median_deg: float = 2.0
    joint_p95_deg: float = 20.0
    missing_frames: float = 0.08  # net fraction of the golden outputs
    region_median_cm: float = 0.5
    region_p95_cm: float = 1.5
    elbow_median_cm: float = 1.5
    joint_error_median_deg: float = 3.0
    out_ratio: float = 0.05


def compare_golden(golden: Mapping[str, Any], current: Mapping[str, Any],
                   tol: GoldenTolerance | None = None) -> list[str]:
    """Regressions of ``current`` (a :func:`golden_record`) against ``golden``; empty: none."""
    tol = tol or GoldenTolerance()
    problems: list[str] = []
    old, new = golden['frames'], current['frames']
    for key, unit in (('head', 'cm'), ('left_hand', 'cm'), ('right_hand', 'cm'),
                      ('joints', 'deg')):
        had = [s for s, f in old.items() if key in f]
        has = [s for s, f in new.items() if key in f]
        both = [s for s in had if key in new.get(s, {})]
        # Net loss: a frame lost at start-up shifts which frames a periodic miss hits, so the
        # sets may differ both ways without any output being lost.
        if had and len(had) - len(has) > tol.missing_frames * len(had):
            problems.append(f'{key}: {len(has)} frames with output now, {len(had)} in the '
                            'golden run')
        if not both:
            continue
        a = np.array([old[s][key] for s in both])
        b = np.array([new[s][key] for s in both])
        if unit == 'cm':
            diff = 100.0 * np.linalg.norm(a - b, axis=1)
            limits = (tol.point_median_cm, tol.point_p95_cm)
        else:
            diff = np.degrees(np.abs(np.angle(np.exp(1j * (a - b))))).ravel()
            limits = (tol.joint_median_deg, tol.joint_p95_deg)
        median, p95 = float(np.median(diff)), float(np.percentile(diff, 95))
        if median > limits[0] or p95 > limits[1]:
            problems.append(f'{key}: differs from golden by median {median:.2f} {unit}, p95 '
                            f'{p95:.2f} {unit} (allowed {limits[0]}, {limits[1]})')
    problems += _compare_metrics(golden['metrics'], current['metrics'], tol)
    return problems


def _worse(label: str, old: float | None, new: float | None, margin: float,
           higher_is_worse: bool = True) -> list[str]:
    if old is None or new is None:
        return [] if old is None else [f'{label}: golden {old:.3g}, now not measured']
    excess = (new - old) if higher_is_worse else (old - new)
    if excess > margin:
        return [f'{label}: golden {old:.3g}, now {new:.3g} (allowed margin {margin})']
    return []


def _compare_metrics(old: Mapping[str, Any], new: Mapping[str, Any],
                     tol: GoldenTolerance) -> list[str]:
    problems: list[str] = []
    for name in ('head', 'left_hand', 'right_hand'):
        o, n = old['regions'][name]['error_cm'], new['regions'][name]['error_cm']
        problems += _worse(f'{name} error median (cm)', o['median'], n['median'],
                           tol.region_median_cm)
        problems += _worse(f'{name} error p95 (cm)', o['p95'], n['p95'], tol.region_p95_cm)
    o_elbow = old['elbow_error_cm'].get('both', {}).get('median')
    n_elbow = new['elbow_error_cm'].get('both', {}).get('median')
    problems += _worse('elbow error median (cm)', o_elbow, n_elbow, tol.elbow_median_cm)
    problems += _worse('joint angle error median (deg)',
                       old['joint_angle_error_deg']['overall']['median'],
                       new['joint_angle_error_deg']['overall']['median'],
                       tol.joint_error_median_deg)
    problems += _worse('frames out / in', old['frames']['out_ratio'],
                       new['frames']['out_ratio'], tol.out_ratio, higher_is_worse=False)
    return problems


# -- figures ------------------------------------------------------------------------------


def _stamp(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _read_images(bag: Path, topics: Mapping[str, str],
                 wanted: set[int] | None = None) -> dict[str, dict[int, Any]]:
    """Messages of ``topics`` (short name -> topic) by header stamp, optionally only some."""
    from mocap_ros.ros.bag_player import open_bag

    reader = open_bag(bag)
    by_topic = {t: k for k, t in topics.items()}
    out: dict[str, dict[int, Any]] = {k: {} for k in topics}
    try:
        connections = [c for c in reader.connections if c.topic in by_topic]
        if not connections:  # rosbags would read every topic for an empty list
            return out
        for connection, _, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            stamp = _stamp(msg)
            if wanted is None or stamp in wanted:
                out[by_topic[connection.topic]][stamp] = msg
    finally:
        reader.close()
    return out


def _image_array(msg: Any) -> np.ndarray:
    channels = 3 if msg.encoding in ('bgr8', 'rgb8') else 1
    dtype = np.float32 if msg.encoding == '32FC1' else np.uint8
    data = np.frombuffer(bytes(msg.data) if not isinstance(msg.data, np.ndarray) else
                         msg.data.tobytes(), dtype=dtype)
    row = msg.step // np.dtype(dtype).itemsize
    array = data.reshape(msg.height, row)[:, :msg.width * channels]
    array = array.reshape(msg.height, msg.width, channels) if channels == 3 else array
    return array[:, :, ::-1].copy() if msg.encoding == 'rgb8' else array.copy()


def _value_at(stream: Any, stamp: int) -> np.ndarray | None:
    if stream is None or len(stream) == 0:
        return None
    index = np.flatnonzero(stream.stamps == stamp)
    return stream.values[index[-1]] if index.size else None


def _scale_for(outputs: Mapping[str, Any], stamp: int, received: int | None) -> float:
    scale = outputs.get('model_scale')
    if scale is None or len(scale) == 0:
        return 1.0
    before = np.flatnonzero(scale.received <= (received if received is not None else 0))
    return float(scale.values[before[-1], 0] if before.size else scale.values[0, 0])


def write_figures(source: Path, recorded: Path, outdir: Path, every: int = 1,
                  gif_every: int = 2) -> dict[str, Any]:
    """Write ``frames/*.png``, ``demo.gif`` and ``joint_angles.png`` of a replay into outdir.

    Args:
        source: the replayed bag (left images, camera_info, ground truth).
        recorded: the recording (points, joint states, disparity with ``--record-images``).
        outdir: where to write.
        every: a PNG for every this many frames with an output.
        gif_every: a GIF frame for every this many PNG frames.

    Returns:
        Paths written: ``frames`` (list), ``gif``, ``plot``.

    """
    import cv2

    from mocap_ros.core import figures as fig
    from mocap_ros.core.body_model import JOINT_NAMES, joint_positions_to_angles, load_body_model

    outputs, truth = read_replay(source, recorded)
    joints = outputs.get('joint_states')
    if joints is None or len(joints) == 0:
        raise ValueError(f'{recorded} holds no /upper_body/joint_states: nothing to draw')
    stamps = [int(s) for s in np.unique(joints.stamps)][::max(1, every)]
    images = _read_images(source, {'left': LEFT_IMAGE, 'info': LEFT_INFO}, set(stamps))
    recorded_images = _read_images(recorded, {'disparity': '/stereo/disparity'}, set(stamps))
    dims = load_body_model().dimensions
    frames_dir = outdir / 'frames'
    if frames_dir.exists():
        shutil.rmtree(frames_dir)
    frames_dir.mkdir(parents=True)
    t0 = int(truth['joint_states'].stamps[0]) if 'joint_states' in truth else stamps[0]
    played = outputs.get('camera_info')
    frame_of = ({int(s): k for k, s in enumerate(np.unique(played.stamps))}
                if played is not None else {})
    written: list[Path] = []
    gif: list[np.ndarray] = []
    for index, stamp in enumerate(stamps):
        left_msg = images['left'].get(stamp)
        info = images['info'].get(stamp)
        if left_msg is None or info is None:
            continue
        camera = fig.Intrinsics(float(info.p[0]), float(info.p[5]), float(info.p[2]),
                                float(info.p[6]))
        estimates = {k: _value_at(outputs.get(k), stamp)
                     for k in ('head', 'left_hand', 'right_hand')}
        true_points = {k: _value_at(truth.get(k), stamp)
                       for k in ('head', 'left_hand', 'right_hand')}
        left = fig.mark_regions(_image_array(left_msg), camera, estimates, true_points)
        disparity_msg = recorded_images['disparity'].get(stamp)
        if disparity_msg is not None:
            disparity = fig.colour_disparity(_image_array(disparity_msg.image),
                                             float(disparity_msg.min_disparity),
                                             float(disparity_msg.max_disparity))
        else:
            disparity = np.zeros_like(left)
            cv2.putText(disparity, 'disparity not recorded', (10, left.shape[0] // 2),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        positions = _value_at(joints, stamp)
        k = int(np.flatnonzero(joints.stamps == stamp)[-1])
        scale = _scale_for(outputs, stamp, int(joints.received[k]))
        true_joints = _value_at(truth.get('joint_states'), stamp)
        est = joint_positions_to_angles(positions) if positions is not None else (None, None)
        model = fig.render_model(
            dims.scaled(scale), est[0], est[1], (left.shape[1], left.shape[0]),
            truth=joint_positions_to_angles(true_joints) if true_joints is not None else None)
        errors = '   '.join(
            f'{name} {100 * float(np.linalg.norm(np.subtract(e, t))):.1f} cm'
            for name, e, t in ((n, estimates[n], true_points[n])
                               for n in ('head', 'left_hand', 'right_hand'))
            if e is not None and t is not None)
        footer = f't {(stamp - t0) / 1e9:5.2f} s   frame {frame_of.get(stamp, "?")}   {errors}'
        panel = fig.compose_panel(
            [left, disparity, model],
            ['left: head yellow, hands green, truth +', 'disparity (near red)',
             'model, estimated pose (truth white)'], footer)
        path = frames_dir / f'{index:04d}.png'
        cv2.imwrite(str(path), panel)
        written.append(path)
        if index % max(1, gif_every) == 0:
            gif.append(panel)
    gif_path = outdir / 'demo.gif'
    _write_gif(gif_path, gif, duration_ms=int(1000 * every * gif_every / REPLAY_FPS))
    plot_path = outdir / 'joint_angles.png'
    true_js = truth.get('joint_states')
    t_true = (true_js.stamps - t0) / 1e9 if true_js is not None else np.zeros(0)
    plot = fig.joint_angle_plot(
        JOINT_NAMES, t_true, np.degrees(true_js.values) if true_js is not None else
        np.zeros((0, 8)), (joints.stamps - t0) / 1e9, np.degrees(joints.values[:, :8]),
        title=f'joint angles, estimated vs true: {Path(source).name}')
    cv2.imwrite(str(plot_path), plot)
    return {'frames': written, 'gif': gif_path, 'plot': plot_path}


def _write_gif(path: Path, frames: Sequence[np.ndarray], duration_ms: int) -> None:
    from PIL import Image

    if not frames:
        raise ValueError('no frame to animate')
    pictures = [Image.fromarray(np.ascontiguousarray(f[:, :, ::-1])).convert(
        'P', palette=Image.Palette.ADAPTIVE, colors=128) for f in frames]
    pictures[0].save(path, save_all=True, append_images=pictures[1:], loop=0,
                     duration=max(20, duration_ms), optimize=True)


# -- the demo -----------------------------------------------------------------------------


def _fresh_bag(outdir: Path) -> Path:
    """Render the default scene when no committed bag is installed."""
    bag = outdir / 'source'
    if bag.exists():
        shutil.rmtree(bag)
    subprocess.run([sys.executable, '-m', 'mocap_ros.tools.synth', '--gesture', DEFAULT_BAG,
                    '--frames', '150', '--fps', '15', '--compact', '-o', str(bag)], check=True)
    return bag


def strip_demo_option(argv: Sequence[str]) -> list[str]:
    """``mocap_graph`` arguments without ``--demo OUTDIR`` (the rest go to the replay)."""
    out: list[str] = []
    skip = False
    for arg in argv:
        if skip:
            skip = False
        elif arg == '--demo':
            skip = True
        elif not arg.startswith('--demo='):
            out.append(arg)
    return out


def run_demo(outdir: Path, bag: Path | None = None, fps: float = REPLAY_FPS,
             every: int = 1, golden: Path | None = None, figures: bool = True,
             graph_args: Sequence[str] = ()) -> int:
    """Replay ``bag`` (default: the committed ``bags/slow_wave``) and write the pictures.

    Args:
        outdir: output folder (created; a previous demo's files are replaced).
        bag: the stereo bag with ground truth to replay.
        fps: replay rate, frames per second.
        every: a PNG for every this many frames.
        golden: also write the golden reference of this run there (JSON).
        figures: write the PNGs, GIF and plot (False: only the run and metrics.json).
        graph_args: further ``mocap_graph`` options for the replay (e.g. ``--duration 5``,
            ``--domain-id 7``); the source, recording and rate are the demo's.

    Returns:
        Exit status: 0 done, 1 the graph failed or produced nothing, 2 a usage mistake.

    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    if bag is None:
        bag = bags_dir() / DEFAULT_BAG
        if not (bag / 'metadata.yaml').is_file():
            print(f'mocap demo: {bag} is not installed; rendering the scene instead', flush=True)
            bag = _fresh_bag(outdir)
    if not (Path(bag) / 'metadata.yaml').is_file():
        print(f'mocap demo: error: {bag} is not a rosbag2 directory', file=sys.stderr)
        return 2
    run = outdir / 'run'
    if run.exists():
        shutil.rmtree(run)  # a previous demo's recording: the demo always starts fresh
    print(f'mocap demo: replaying {bag} at {fps:g} fps through the graph', flush=True)
    result = replay(Path(bag), run, fps, record_images=figures, quiet='--quiet' in graph_args,
                    extra=[a for a in graph_args if a != '--quiet'])
    if result.returncode != 0 or not (run / 'metadata.yaml').is_file():
        print(f'mocap demo: error: the graph exited with {result.returncode}', file=sys.stderr)
        return 1
    try:
        metrics = evaluate_replay(Path(bag), run)
    except ValueError as exc:
        print(f'mocap demo: error: {exc}', file=sys.stderr)
        return 1
    print(metrics.pop('table'), flush=True)
    (outdir / 'metrics.json').write_text(json_text(metrics), encoding='utf-8')
    if golden is not None:
        golden.parent.mkdir(parents=True, exist_ok=True)
        golden.write_text(json_text(golden_record(Path(bag), run, metrics), indent=None),
                          encoding='utf-8')
    if figures:
        try:
            paths = write_figures(Path(bag), run, outdir, every=every)
        except ValueError as exc:
            print(f'mocap demo: error: {exc}', file=sys.stderr)
            return 1
        print(f'mocap demo: wrote {len(paths["frames"])} frames to {outdir / "frames"}, '
              f'{paths["gif"]}, {paths["plot"]}, {outdir / "metrics.json"}', flush=True)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m mocap_ros.tools.demo OUTDIR [--bag BAG] [--golden OUT.json]``."""
    parser = argparse.ArgumentParser(
        prog='mocap_demo', description='Replay a bag through the graph and draw Fig. 6.')
    parser.add_argument('outdir', type=Path)
    parser.add_argument('--bag', type=Path, help=f'stereo bag (default bags/{DEFAULT_BAG})')
    parser.add_argument('--fps', type=float, default=REPLAY_FPS,
                        help='replay rate, frames per second (default %(default)s)')
    parser.add_argument('--every', type=int, default=1, help='a PNG every N frames')
    parser.add_argument('--golden', type=Path, help='also write the golden reference (JSON)')
    parser.add_argument('--no-figures', action='store_true',
                        help='only the run and metrics.json')
    args = parser.parse_args(argv)
    if not (math.isfinite(args.fps) and args.fps > 0):
        parser.error('--fps must be positive')
    return run_demo(args.outdir, args.bag, args.fps, args.every, args.golden,
                    not args.no_figures)


if __name__ == '__main__':
    sys.exit(main())
