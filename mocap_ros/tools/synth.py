"""mocap_synth: render a synthetic stereo sequence with ground truth into a rosbag2 (MCAP).

Examples::

    mocap_synth --gesture slow_wave --duration 10 -o bags/slow_wave
    mocap_synth --bvh ../shared/data/mocap/cmu_141_16_wave_hello.bvh --bvh-fps 60 -o /tmp/wave
    mocap_synth --gesture fast_large --frames 300 --width 640 --height 480 -o /tmp/fast

Topics (stamps are the capture stamps; both images and camera_infos of a pair share one):
``/stereo/{left,right}/image_raw`` (sensor_msgs/Image, bgr8),
``/stereo/{left,right}/camera_info`` (sensor_msgs/CameraInfo, rectified, no distortion),
``/ground_truth/joint_states`` (sensor_msgs/JointState, the 8 joints of the body model),
``/ground_truth/{head,left_hand,right_hand,left_elbow,right_elbow}`` (geometry_msgs/
PointStamped in ``stereo_left_optical_frame``) and ``/ground_truth/model_scale``
(std_msgs/Float64, person height / 1.70 m, one per frame at the frame's stamp).
MCAP chunks are zstd-compressed unless ``--compression none``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

import numpy as np

from mocap_ros.core.body_model import JOINT_NAMES, load_body_model
from mocap_ros.core.synth.gestures import GESTURES, get_gesture
from mocap_ros.core.synth.live import Motion, SyntheticStereoSource
from mocap_ros.core.synth.renderer import RenderOptions, StereoIntrinsics
from mocap_ros.core.synth.scene import OPTICAL_FRAME, FrameTruth, ScenePlacement

if TYPE_CHECKING:
    from mocap_ros.core.synth.retarget import TrunkMotion

RIGHT_FRAME = 'stereo_right_optical_frame'
#: Default stamp of frame 0 (2026-01-01T00:00:00Z): bags are reproducible byte for byte.
DEFAULT_START_S = 1_767_225_600

IMAGE_TOPICS = ('/stereo/left/image_raw', '/stereo/right/image_raw')
INFO_TOPICS = ('/stereo/left/camera_info', '/stereo/right/camera_info')
POINT_TOPICS = {
    'head': '/ground_truth/head',
    'left_hand': '/ground_truth/left_hand',
    'right_hand': '/ground_truth/right_hand',
    'left_elbow': '/ground_truth/left_elbow',
    'right_elbow': '/ground_truth/right_elbow',
}
#: Required wherever data derived from the CMU database is shipped (../shared/data/README.md).
CMU_ATTRIBUTION = (
    'The data used in this project was obtained from mocap.cs.cmu.edu. '
    'The database was created with funding from NSF EIA-0196217.'
)
JOINT_TOPIC = '/ground_truth/joint_states'
SCALE_TOPIC = '/ground_truth/model_scale'


class BagWriter:
    """Writes stereo frames and their ground truth as ROS 2 Jazzy messages into a bag."""

    def __init__(self, path: Path, intrinsics: StereoIntrinsics, compress: bool = True) -> None:
        """Create the bag (``path`` must not exist) and its connections.

        Raises:
            ValueError: the path exists or cannot be created.

        """
        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
        from rosbags.rosbag2.errors import WriterError
        from rosbags.typesys import Stores, get_typestore

        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.types = self.typestore.types
        self.intrinsics = intrinsics
        try:
            self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        except WriterError as exc:
            raise ValueError(str(exc)) from exc
        if compress:
            self.writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        try:
            self.writer.open()
        except (WriterError, OSError) as exc:
            raise ValueError(f'cannot create bag {path}: {exc}') from exc
        self.connections: dict[str, Any] = {}
        image, info = 'sensor_msgs/msg/Image', 'sensor_msgs/msg/CameraInfo'
        point = 'geometry_msgs/msg/PointStamped'
        for topic, msgtype in (
            *((t, image) for t in IMAGE_TOPICS),
            *((t, info) for t in INFO_TOPICS),
            (JOINT_TOPIC, 'sensor_msgs/msg/JointState'),
            *((t, point) for t in POINT_TOPICS.values()),
            (SCALE_TOPIC, 'std_msgs/msg/Float64'),
        ):
            self.connections[topic] = self.writer.add_connection(
                topic, msgtype, typestore=self.typestore
            )
        self.infos = self._camera_infos()

    def describe_scene(
        self, placement: ScenePlacement, args: argparse.Namespace, argv: Sequence[str] | None
    ) -> None:
        """Record the scene set-up in the bag's ``metadata.yaml`` (``custom_data``).

        A graph replaying the bag needs the camera placement and posture (model scaling), and
        whoever regenerates the bag needs the command.
        """
        command = ' '.join(['mocap_synth', *(sys.argv[1:] if argv is None else argv)])
        values = {
            'mocap_synth.command': command,
            'mocap_synth.motion': str(args.bvh)
            if args.bvh is not None
            else (args.gesture or 'slow_wave'),
            'mocap_synth.seed': str(args.seed),
            'mocap_synth.person_height_m': repr(placement.person_height),
            'mocap_synth.posture': placement.posture,
            'mocap_synth.seat_height_m': repr(placement.seat_height),
            'mocap_synth.camera_height_m': repr(placement.camera_height),
            'mocap_synth.camera_pitch_rad': repr(placement.camera_pitch),
            'mocap_synth.distance_m': repr(placement.distance),
        }
        if args.bvh is not None and 'cmu' in args.bvh.name.lower():
            values['mocap_synth.attribution'] = CMU_ATTRIBUTION
        for key, value in values.items():
            self.writer.set_custom_data(key, value)

    def _header(self, stamp_ns: int, frame_id: str) -> Any:
        time_type = self.types['builtin_interfaces/msg/Time']
        stamp = time_type(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
        return self.types['std_msgs/msg/Header'](stamp=stamp, frame_id=frame_id)

    def _camera_infos(self) -> tuple[Any, Any]:
        intr = self.intrinsics
        K = np.array([intr.fx, 0.0, intr.cx, 0.0, intr.fy, intr.cy, 0.0, 0.0, 1.0])
        roi = self.types['sensor_msgs/msg/RegionOfInterest'](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        infos = []
        for P, frame in zip(intr.projection_matrices(), (OPTICAL_FRAME, RIGHT_FRAME), strict=True):
            infos.append(
                (
                    frame,
                    dict(
                        height=intr.height,
                        width=intr.width,
                        distortion_model='plumb_bob',
                        d=np.zeros(5),
                        k=K,
                        r=np.eye(3).ravel(),
                        p=P.ravel(),
                        binning_x=0,
                        binning_y=0,
                        roi=roi,
                    ),
                )
            )
        return infos[0], infos[1]

    def _write(self, topic: str, stamp_ns: int, message: Any) -> None:
        connection = self.connections[topic]
        data = self.typestore.serialize_cdr(message, connection.msgtype)
        self.writer.write(connection, stamp_ns, data)

    def write_frame(
        self, left: np.ndarray, right: np.ndarray, stamp_ns: int, truth: FrameTruth
    ) -> None:
        """Write one stereo pair, its camera infos and its ground truth at ``stamp_ns``."""
        image_type = self.types['sensor_msgs/msg/Image']
        info_type = self.types['sensor_msgs/msg/CameraInfo']
        for topic, info_topic, array, (frame, info) in zip(
            IMAGE_TOPICS, INFO_TOPICS, (left, right), self.infos, strict=True
        ):
            header = self._header(stamp_ns, frame)
            contiguous = np.ascontiguousarray(array, dtype=np.uint8)
            message = image_type(
                header=header,
                height=contiguous.shape[0],
                width=contiguous.shape[1],
                encoding='bgr8',
                is_bigendian=0,
                step=contiguous.shape[1] * 3,
                data=contiguous.reshape(-1),
            )
            self._write(topic, stamp_ns, message)
            self._write(info_topic, stamp_ns, info_type(header=header, **info))
        joint_state = self.types['sensor_msgs/msg/JointState'](
            header=self._header(stamp_ns, ''),
            name=list(JOINT_NAMES),
            position=np.asarray(truth.joint_positions, dtype=np.float64),
            velocity=np.zeros(0),
            effort=np.zeros(0),
        )
        self._write(JOINT_TOPIC, stamp_ns, joint_state)
        point_type = self.types['geometry_msgs/msg/Point']
        stamped_type = self.types['geometry_msgs/msg/PointStamped']
        for name, topic in POINT_TOPICS.items():
            x, y, z = (float(v) for v in getattr(truth, name))
            message = stamped_type(
                header=self._header(stamp_ns, OPTICAL_FRAME), point=point_type(x=x, y=y, z=z)
            )
            self._write(topic, stamp_ns, message)
        self._write(
            SCALE_TOPIC, stamp_ns, self.types['std_msgs/msg/Float64'](data=truth.model_scale)
        )

    def close(self) -> None:
        """Finish the bag (writes the MCAP summary and metadata.yaml)."""
        self.writer.close()

    def abort(self) -> None:
        """Close an unfinished bag: no index or metadata.yaml (rosbags will not read it)."""
        self.writer.abort()


class _OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (``--help`` shows the usage)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f'{self.prog}: error: {message} (see --help)\n')


def build_parser() -> argparse.ArgumentParser:
    """Command-line options."""
    parser = _OneLineParser(
        prog='mocap_synth',
        description='Render a synthetic stereo sequence with ground truth into a rosbag2 (MCAP).',
        epilog='gestures: ' + '; '.join(f'{g.name}: {g.description}' for g in GESTURES.values()),
    )
    motion = parser.add_mutually_exclusive_group()
    motion.add_argument('--gesture', default=None, help='built-in gesture (default slow_wave)')
    motion.add_argument('--bvh', type=Path, help='BVH mocap clip retargeted onto the model')
    parser.add_argument(
        '--bvh-fps',
        type=float,
        default=None,
        help="the clip's real frame rate (default: its Frame Time, which must be within "
        '1 s and 0.1 ms); replaces a wrong Frame Time',
    )
    parser.add_argument(
        '--keep-collisions',
        action='store_true',
        help='with --bvh: keep retargeted frames where the model intersects '
        'itself (default: raise the arm sideways until it is free)',
    )
    length = parser.add_mutually_exclusive_group()
    length.add_argument('--frames', type=int, help='number of frames')
    length.add_argument(
        '--duration', type=float, help='seconds (default: one gesture period, or the whole clip)'
    )
    parser.add_argument('--fps', type=float, default=30.0, help='frame rate (default 30)')
    parser.add_argument('--width', type=int, default=320, help='image width (default 320)')
    parser.add_argument('--height', type=int, default=240, help='image height (default 240)')
    parser.add_argument('--seed', type=int, default=0, help='textures, noise and lighting seed')
    parser.add_argument(
        '--person-height',
        type=float,
        default=1.70,
        help='person height in metres (default 1.70; model scale = h / 1.70)',
    )
    parser.add_argument(
        '--distance',
        type=float,
        default=2.0,
        help='camera-to-hips distance in metres (default 2.0)',
    )
    parser.add_argument('--posture', choices=('seated', 'standing'), default='seated')
    parser.add_argument(
        '--camera-height',
        type=float,
        default=1.0,
        help='camera above the floor in metres (default 1.0)',
    )
    parser.add_argument(
        '--camera-pitch',
        type=float,
        default=0.0,
        help='downward tilt of the camera in radians (default 0)',
    )
    parser.add_argument(
        '--start-time',
        type=float,
        default=float(DEFAULT_START_S),
        help='stamp of the first frame, seconds since the epoch',
    )
    parser.add_argument(
        '--compression',
        choices=('zstd', 'none'),
        default='zstd',
        help='MCAP chunk compression (default zstd)',
    )
    parser.add_argument(
        '--compact',
        action='store_true',
        help='no sensor noise or lighting drift: about 10x smaller bags '
        '(for committed regression bags)',
    )
    parser.add_argument(
        '--noise',
        type=float,
        default=None,
        help='sensor noise sigma in grey levels (default 2.0; 0 with --compact)',
    )
    parser.add_argument('--quiet', action='store_true', help='no progress output')
    parser.add_argument(
        '-o', '--output', type=Path, help='bag directory to create (must not exist)'
    )
    parser.add_argument(
        '--benchmark',
        action='store_true',
        help='render the frames without writing a bag and print the render '
        'time per stereo frame (median, p95) and the fps it allows',
    )
    return parser


def _motion(args: argparse.Namespace) -> tuple[Motion, float, str]:
    """Return the motion to render, its natural length in seconds and a description of it."""
    if args.bvh is not None:
        from mocap_ros.core.bvh import load_bvh
        from mocap_ros.core.synth.retarget import (
            retarget_clip,
            subject_arms_from_clip,
            trunk_motion,
        )

        if args.bvh_fps is not None and not (math.isfinite(args.bvh_fps) and args.bvh_fps > 0):
            raise ValueError(f'--bvh-fps must be positive, got {args.bvh_fps}')
        # The user's rate replaces the file's Frame Time before the loader checks it, so a
        # file with a wrong one (0, or its rate) still plays.
        clip = load_bvh(args.bvh, None if args.bvh_fps is None else 1.0 / args.bvh_fps)
        model = load_body_model().scaled(args.person_height / 1.70)
        query = None
        if not args.keep_collisions:
            from mocap_ros.core.collision import CollisionChecker

            query = CollisionChecker(model.dimensions).colliding_pairs
        motion = retarget_clip(clip, model.limits, colliding_pairs=query)
        _warn_of_trunk_motion(trunk_motion(subject_arms_from_clip(clip)))
        rate = 'from --bvh-fps' if args.bvh_fps is not None else 'from its Frame Time'
        count = f'{clip.frame_count} frame{"s" if clip.frame_count != 1 else ""}'
        description = (f'the clip {args.bvh.name} ({count} at {1.0 / clip.frame_time:.4g} fps '
                       f'{rate}: {motion.duration:.3f} s)')
        return motion, motion.duration, description
    gesture = get_gesture(args.gesture or 'slow_wave')
    return gesture, gesture.period, f'the gesture {gesture.name} ({gesture.period:.3g} s period)'


#: Trunk motion of a clip past which mocap_synth says that the rendered person does not follow
#: it: a step, a half-turn towards the side, a clear bow.
TRAVEL_WARNING_M = 0.5
TURN_WARNING_RAD = math.radians(45.0)
LEAN_WARNING_RAD = math.radians(30.0)


def _warn_of_trunk_motion(motion: TrunkMotion) -> None:
    """Say when the clip's trunk moves more than the rendered person, who stands still."""
    moves = []
    if motion.travel_m >= TRAVEL_WARNING_M:
        moves.append(f'walks up to {motion.travel_m:.2f} m')
    if motion.turn_rad >= TURN_WARNING_RAD:
        moves.append(f'turns by up to {math.degrees(motion.turn_rad):.0f} deg')
    if motion.lean_rad >= LEAN_WARNING_RAD:
        moves.append(f'leans up to {math.degrees(motion.lean_rad):.0f} deg from the vertical')
    if moves:
        print(f'mocap_synth: warning: the clip\'s subject {" and ".join(moves)}; the '
              'rendered person stays in place, upright and facing the camera, and moves only '
              'its arms, by their angles to the trunk', file=sys.stderr, flush=True)


def _frames_within(natural_s: float, fps: float) -> int:
    """Frames at ``k / fps`` that show the clip, its last frame included.

    A file's Frame Time is rounded (0.0333333 for 30 Hz), so its last frame time falls a hair
    short of a frame's: up to half a frame past the end still counts as the end.
    """
    return math.floor(natural_s * fps + 0.5) + 1


def _frame_count(args: argparse.Namespace, natural_s: float) -> int:
    if not (math.isfinite(args.fps) and args.fps > 0):
        raise ValueError(f'--fps must be positive, got {args.fps}')
    if args.frames is not None:
        if args.frames <= 0:
            raise ValueError(f'--frames must be positive, got {args.frames}')
        return int(args.frames)
    if args.duration is None:
        if not (math.isfinite(natural_s) and natural_s > 0):
            if args.bvh is not None:
                raise ValueError('the BVH clip has a single frame, so no duration to render: '
                                 'give --frames N or --duration SECONDS')
            raise ValueError(f'the motion has no duration ({natural_s}): give --frames N or '
                             '--duration SECONDS')
        if args.bvh is not None:
            return _frames_within(natural_s, args.fps)
        seconds = natural_s
    else:
        seconds = args.duration
        if not (math.isfinite(seconds) and seconds > 0):
            raise ValueError(f'--duration must be positive, got {seconds}')
    frames: int = round(seconds * args.fps)
    return max(1, frames)


def _announce(
    args: argparse.Namespace, frames: int, natural_s: float, description: str
) -> None:
    """Say what is rendered before the (maybe long) render starts, and if a clip runs out."""
    if not args.quiet:
        count = f'{frames} frame{"s" if frames != 1 else ""}'
        print(f'mocap_synth: rendering {count} at {args.fps:g} fps '
              f'({frames / args.fps:.3f} s) of {description}', file=sys.stderr, flush=True)
    if args.bvh is None:
        return
    # Frame k shows the motion at k / fps; past the clip's end the retarget holds its last pose.
    held = max(0, frames - _frames_within(natural_s, args.fps))
    if held:
        pose = ('the clip has a single frame: its pose' if natural_s <= 0.0
                else f'the clip ends at t = {natural_s:.3f} s: its last pose')
        print(f'mocap_synth: warning: {pose} is held for the last {held} of the {frames} '
              f'frames ({held / args.fps:.3f} s)', file=sys.stderr, flush=True)


class _Progress:
    """Progress on stderr: a live line on a terminal, every 10 % otherwise."""

    def __init__(self, total: int, quiet: bool) -> None:
        self.total, self.quiet = total, quiet
        self.start = time.monotonic()
        self.tty = sys.stderr.isatty()
        self.next_report = 0.1

    def update(self, done: int) -> None:
        if self.quiet:
            return
        fraction = done / self.total
        if not self.tty and fraction + 1e-9 < self.next_report and done != self.total:
            return
        self.next_report = math.floor(fraction * 10 + 1e-9) / 10 + 0.1
        elapsed = time.monotonic() - self.start
        rate = done / elapsed if elapsed > 0 else 0.0
        line = f'mocap_synth: {done}/{self.total} frames ({100 * fraction:.0f} %), {rate:.0f} fps'
        end = '\r' if self.tty and done != self.total else '\n'
        print(line, end=end, file=sys.stderr, flush=True)


def _benchmark(source: SyntheticStereoSource, frames: int, args: argparse.Namespace) -> None:
    """Render ``frames`` frames (after 5 warm-up frames) and print the timing figures."""
    for _ in range(5):
        source.next_frame()
    times = []
    for _ in range(frames):
        start = time.perf_counter()
        source.next_frame()
        times.append(time.perf_counter() - start)
    ms = 1000.0 * np.array(times)
    median = float(np.median(ms))
    print(
        f'mocap_synth benchmark: {args.width}x{args.height}, {frames} frames: render (both '
        f'cameras) median {median:.2f} ms, p95 {float(np.percentile(ms, 95)):.2f} ms, '
        f'max {float(ms.max()):.2f} ms -> {1000.0 / median:.0f} fps'
    )


#: How far behind the hips the back wall stands at least, metres (arms reaching back).
WALL_BEHIND_HIPS_M = 1.0
#: The disparity node's default nearest depth (``min_depth_m`` in config/disparity.yaml).
NEAREST_MATCHED_M = 1.0


def _wall_behind_the_person(options: RenderOptions, distance: float) -> RenderOptions:
    """Move the back wall behind a person standing farther than it (who was hidden by it)."""
    if distance < NEAREST_MATCHED_M:
        print(f'mocap_synth: warning: the person is {distance:g} m away, nearer than the '
              f'disparity node matches by default (min_depth_m {NEAREST_MATCHED_M:g}): lower '
              'its min_depth_m to replay this bag', file=sys.stderr, flush=True)
    wall = distance + WALL_BEHIND_HIPS_M
    if wall <= options.background_depth:
        return options
    print(f'mocap_synth: the back wall is moved from {options.background_depth:g} m to {wall:g} '
          f'm, {WALL_BEHIND_HIPS_M:g} m behind the person', file=sys.stderr, flush=True)
    return replace(options, background_depth=wall)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the tool; user mistakes print one line and return 1."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.output is None and not args.benchmark:
        parser.error('the following arguments are required: -o/--output')
    writer: BagWriter | None = None
    try:
        if args.width < 16 or args.height < 16:
            raise ValueError(f'image size must be at least 16x16, got {args.width}x{args.height}')
        motion, natural_s, description = _motion(args)
        frames = _frame_count(args, natural_s)
        placement = ScenePlacement(
            person_height=args.person_height,
            distance=args.distance,
            posture=args.posture,
            camera_height=args.camera_height,
            camera_pitch=args.camera_pitch,
        )
        if not math.isfinite(args.start_time) or args.start_time <= 0:
            # Stamp 0 is ROS's "not stamped": the driver and pose generator treat it so.
            raise ValueError(f'--start-time must be a positive number, got {args.start_time}')
        options = _wall_behind_the_person(
            RenderOptions.compact() if args.compact else RenderOptions(), args.distance)
        if args.noise is not None:
            if not (math.isfinite(args.noise) and 0.0 <= args.noise <= 50.0):
                raise ValueError(f'--noise must be within 0..50 grey levels, got {args.noise}')
            options = replace(options, noise_sigma=args.noise)
        source = SyntheticStereoSource(
            args.width,
            args.height,
            seed=args.seed,
            options=options,
            rate_hz=args.fps,
            placement=placement,
            motion=motion,
            start_ns=round(args.start_time * 1e9),
        )
        if args.benchmark:
            _announce(args, frames, natural_s, description)
            _benchmark(source, frames, args)
            return 0
        writer = BagWriter(args.output, source.intrinsics, args.compression == 'zstd')
        writer.describe_scene(placement, args, argv)
        _announce(args, frames, natural_s, description)
        progress = _Progress(frames, args.quiet)
        for k in range(frames):
            left, right, stamp = source.next_frame()
            assert source.ground_truth is not None
            writer.write_frame(left, right, stamp, source.ground_truth)
            progress.update(k + 1)
        writer.close()
        writer = None
    except (ValueError, OSError) as exc:
        print(f'mocap_synth: error: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('mocap_synth: interrupted, bag left incomplete', file=sys.stderr)
        return 130
    finally:
        if writer is not None:
            writer.abort()
    if not args.quiet:
        print(f'mocap_synth: wrote {frames} frames to {args.output}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
