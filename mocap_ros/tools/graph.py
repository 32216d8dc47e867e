"""``mocap_graph``: run the motion-capture graph, one process per node (or all in one).

Starts the nodes with their parameters from ``config/``, prefixes and forwards their logs,
waits until each is visible in the ROS graph, prints the rate and latency of
``/upper_body/joint_states`` about once a second, and stops everything cleanly on Ctrl-C,
SIGTERM or ``--duration``. At the end of a bag, video or image folder it stops once the last
frame's joint state has come (or joint states have stopped for two seconds, or after 120 s), so
that a graph slower than its input still delivers what its queues hold. Also ``ros2 run
mocap_ros graph``.

Exit status: 0 after a requested stop (signal, ``--duration``, end of a bag), 1 when a node
died (``--on-failure stop``) or did not come up, 2 for a usage mistake.

Failure policy: ``--on-failure stop`` is the default, because an ad-hoc run or a test wants
to hear about a crash rather than have it hidden; a long unattended run next to a robot wants
``--on-failure restart`` (the dead node is restarted at once, then with back-off).

Network: by default the children and this process discover peers on localhost only
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) on the domain ``--domain-id`` (else the
caller's ``ROS_DOMAIN_ID``). ``--network`` opens discovery to the subnet
(``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``); to reach a robot without multicast, also export
``ROS_STATIC_PEERS=<robot ip>[;<ip>...]``. This process opens no socket of its own beyond the
DDS participant of its probe node.

``--container`` runs the selected nodes in one ``mocap_container`` process instead, on one
executor thread, as ROS 2's component containers do for C++ nodes: messages between them stay
in the process, handed over as objects while no other process reads the topic
(``--no-intra-process``: over DDS), which takes about a fifth off the graph's CPU and 70 % off
its memory; the price is that one crash stops every node (``--on-failure restart`` restarts
them all) and that a slow callback delays the others. The recorder and the bag player stay
processes of their own.

Topic names: ``--remap FROM:=TO`` renames a topic in every node (``-r FROM:=TO``, as a launch
file's remappings), e.g. to take a camera driver's topics with ``--nodes`` leaving out the
stereo driver; this process's probe, the recorder and the replay's subscriber counts follow,
and a bag is read under the new names (a bag recorded from that camera driver replays).

Split across hosts: ``--split camera`` (stereo_driver + disparity) on the camera host and
``--split body`` (attention, model_scaler, pose_generator) on the other, both with
``--network`` and the same ``--domain-id``.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import signal
import sys
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any

import yaml

from mocap_ros.config_paths import config_path
from mocap_ros.core.synth.gestures import gesture_names, get_gesture
from mocap_ros.ros.container import NO_INTRA_PROCESS
from mocap_ros.ros.params import node_section_key
from mocap_ros.ros.probe import BackgroundNode
from mocap_ros.ros.recorder import matches
from mocap_ros.ros.runner import one_line
from mocap_ros.ros.subscriber_gate import format_wanted
from mocap_ros.ros.supervisor import ProcessSpec, Supervisor, child_env
from mocap_ros.tools import graph_spec as gs

STATS_PERIOD_S = 1.0
SILENCE_REPORT_PERIODS = 10
#: A latency above this means the stamps are not live (a bag replayed with its stamps).
LIVE_LATENCY_LIMIT_S = 10.0
#: The recorder drains its queues (up to 10 s) before closing the bag: never kill it sooner.
RECORDER_STOP_TIMEOUT_S = 20.0


class UsageError(ValueError):
    """A mistake in the command line or its files: one line, exit status 2."""


# -- command line -------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser (kept separate so that later options slot in)."""
    parser = argparse.ArgumentParser(
        prog='mocap_graph',
        description='Run the mocap graph: one process per node (or one for all: --container), '
                    'logs prefixed, clean stop.',
        epilog='Exit status: 0 clean stop, 1 a node died or did not come up, 2 usage error.',
    )
    src = parser.add_argument_group('source (parameters of stereo_driver)')
    src.add_argument('--source', choices=gs.SOURCES,
                     help='where frames come from (default: bag, video or images when --bag, '
                     '--video or --images is given, else the built-in synthetic scene)')
    src.add_argument('--bag', type=Path, help='rosbag2 directory for --source bag')
    src.add_argument('--video', type=Path,
                     help='video for --source video (left, or side by side)')
    src.add_argument('--video-right', type=Path, help='right video, when they are two files')
    src.add_argument('--images', type=Path, help='folder of left/right pairs for --source images')
    src.add_argument('--gesture', help='built-in gesture of the synthetic scene: '
                     + ', '.join(gesture_names()))
    src.add_argument('--rate', type=float, help='replay speed factor of a bag (default 1)')
    src.add_argument('--fps', type=float,
                     help='frame rate of the synthetic scene, camera or image folder; the '
                     'playing rate of a video (default: its file\'s)')
    src.add_argument('--loop', action='store_true',
                     help='start a bag, video or image folder over at its end (else the graph '
                          'stops there)')
    src.add_argument('--clock', action='store_true',
                     help='the stereo driver publishes /clock with each pair\'s stamp (as ros2 '
                          'bag play --clock), for RViz and TF run with use_sim_time on a '
                          'replayed bag')

    sel = parser.add_argument_group('which nodes')
    sel.add_argument('--nodes', help=f'comma-separated subset of: {",".join(gs.NODE_NAMES)}')
    sel.add_argument('--split', choices=sorted(gs.SPLITS),
                     help='half of a graph across two hosts: camera = '
                          f'{"+".join(gs.SPLITS["camera"])}, body = {"+".join(gs.SPLITS["body"])}')
    sel.add_argument('--params-file', action='append', default=[], type=Path,
                     help='extra ROS parameter file given to every node after its own config '
                          '(repeatable; sections name nodes or use /**)')
    sel.add_argument('--remap', action='append', default=[], metavar='FROM:=TO',
                     help='rename a topic in every node (repeatable), e.g. '
                     '/stereo/left/image_raw:=/zed/left/image_raw to take a camera driver\'s '
                     'topics; absolute names')
    sel.add_argument('--namespace', metavar='NS',
                     help='run the nodes in namespace NS (e.g. /cam2): every topic but '
                          '/diagnostics and /clock, and the node names, go under it, so that '
                          'two cameras run two graphs side by side; --remap names stay '
                          'absolute')
    sel.add_argument('--config-dir', type=Path,
                     help='take <node>.yaml from this folder instead of the package config/')
    sel.add_argument('--node-package', default='mocap_ros.nodes',
                     help='package of the node modules (to run substitutes; default %(default)s)')
    sel.add_argument('--container', action='store_true',
                     help='run the nodes in one process (mocap_container), as a component '
                          'container does: less CPU and memory, but one crash stops them all')
    sel.add_argument('--no-intra-process', action='store_true',
                     help='with --container: send every message between the nodes over DDS '
                          'instead of handing it over in the process while no other process '
                          'reads the topic')

    run = parser.add_argument_group('running')
    run.add_argument('--duration', type=float, help='stop after this many seconds')
    run.add_argument('--on-failure', choices=('stop', 'restart'), default='stop',
                     help='when a node dies: stop all and exit 1 (default), or restart it')
    run.add_argument('--startup-timeout', type=float, default=30.0,
                     help='seconds each node may take to come up (default %(default)s)')
    run.add_argument('--stop-timeout', type=float, default=5.0,
                     help='seconds a node may take to exit after SIGINT before SIGTERM, '
                          'and after SIGTERM before SIGKILL')
    run.add_argument('--quiet', action='store_true', help='no live fps/latency lines')

    net = parser.add_argument_group('network')
    net.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID of the graph (0-232)')
    net.add_argument('--network', action='store_true',
                     help='discover peers on the subnet, not only localhost '
                          '(also see ROS_STATIC_PEERS)')

    rec = parser.add_argument_group('recording')
    rec.add_argument('--record', type=Path, metavar='OUT',
                     help='record the graph topics into the rosbag2 directory OUT (holding '
                          'OUT/<name>.mcap; OUT.mcap means the same bag)')
    rec.add_argument('--record-images', action='store_true',
                     help='also record the image topics (large)')

    parser.add_argument('--demo', type=Path, metavar='OUTDIR',
                        help='the main job: replay bags/slow_wave through the graph, write '
                             'Fig. 6 frames, demo.gif, joint_angles.png, metrics.json to OUTDIR')
    return parser


@dataclass
class Plan:
    """What a run starts: the children, their environment, and what to tell the user."""

    processes: list[ProcessSpec]
    env: dict[str, str]
    notes: list[str] = field(default_factory=list)
    #: ``--remap`` rules: graph topic -> the name it goes by.
    remaps: dict[str, str] = field(default_factory=dict)


def _read_node_params(path: Path, name: str) -> dict[str, Any]:
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
        params = data[node_section_key(data, name)]['ros__parameters']
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise UsageError(f'cannot read the parameters of {name} from {path}: {exc}') from exc
    return dict(params) if isinstance(params, dict) else {}


def _params_in_file(path: Path, name: str, namespace: str = '') -> dict[str, Any]:
    """The parameters a ``--params-file`` gives node ``name`` in ``namespace``, as rcl does."""
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return {}  # refused with a reason by _check_params_file
    if not isinstance(data, dict):
        return {}
    merged: dict[str, Any] = {}
    for key, entry in data.items():
        params = entry.get('ros__parameters') if isinstance(entry, dict) else None
        if isinstance(params, dict) and gs.section_applies(str(key), f'{namespace}/{name}'):
            merged.update(params)
    return merged


def _unmatched_sections(path: Path, namespace: str) -> list[str]:
    """The sections of a ``--params-file`` that apply to no node of the graph."""
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return []
    nodes = [f'{namespace}/{name}' for name in gs.NODE_NAMES]
    return [str(key) for key in data
            if not any(gs.section_applies(str(key), node) for node in nodes)]


def _config_file(args: argparse.Namespace, name: str) -> Path:
    """Node ``name``'s parameter file: under ``--config-dir`` if given, else the package's."""
    file_name = gs.node_spec(name).config_file
    return args.config_dir / file_name if args.config_dir else config_path(file_name)


def node_params(args: argparse.Namespace, name: str) -> dict[str, Any]:
    """Node ``name``'s parameters from its config file and the ``--params-file`` s, in order.

    What the node will run with but for what it is given on its own command line; used where
    the plan depends on a parameter (a topic it does not subscribe to).
    """
    config = _config_file(args, name)
    namespace = args.namespace or ''
    params = _params_in_file(config, name, namespace) if config.is_file() else {}
    for path in args.params_file:
        params.update(_params_in_file(path, name, namespace))
    return params


def _param_kind(value: object) -> str:
    if isinstance(value, bool):
        return 'a boolean'
    if isinstance(value, int):
        return 'an integer'
    if isinstance(value, float):
        return 'a floating-point number'
    if isinstance(value, str):
        return 'a string'
    return 'a list' if isinstance(value, list) else type(value).__name__


def _check_param_types(path: Path, name: str, given: dict[str, Any], declared: dict[str, Any],
                       config: Path) -> None:
    """Raise UsageError for a value of another type than the node's default.

    Given a second parameter file, rcl keeps the first file's value of a parameter whose type
    differs and says nothing (``markers_rate_hz: "fast"``): the node would run with its
    default. An integer for a float is let through: the nodes take it as that float.
    """
    for key, value in given.items():
        if key not in declared or value is None:
            continue
        wanted, got = _param_kind(declared[key]), _param_kind(value)
        if wanted != got and (wanted, got) != ('a floating-point number', 'an integer'):
            raise UsageError(f'{path}: {name}.{key} is {value!r}, {got}, but the parameter is '
                             f'{wanted} (as {declared[key]!r} in {config})')


def _ros_value(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    return str(value)


def _finite_source(args: argparse.Namespace) -> bool:
    return args.source in ('bag', 'video', 'images') and not args.loop


#: stereo_driver's parameters naming the bag topics it reads, and the graph topic of each.
_BAG_TOPIC_PARAMS = {
    'left_topic': '/stereo/left/image_raw', 'right_topic': '/stereo/right/image_raw',
    'left_info_topic': '/stereo/left/camera_info', 'right_info_topic': '/stereo/right/camera_info',
}


def _source_params(args: argparse.Namespace, bag_images: bool,
                   remaps: dict[str, str]) -> dict[str, object]:
    """Parameters of stereo_driver (names as in config/stereo_driver.yaml)."""
    params: dict[str, object] = {'source': args.source}
    if bag_images:  # a renamed topic is read from the bag under its new name too
        params.update({key: remaps[topic] for key, topic in _BAG_TOPIC_PARAMS.items()
                       if topic in remaps})
    optional = {
        'bag_path': args.bag if bag_images else None,
        'rate_factor': args.rate if bag_images else None,
        'left_video': args.video,
        'right_video': args.video_right,
        'image_folder': args.images,
        'synthetic_gesture': args.gesture,
        # A video plays at its file's rate unless the driver's rate overrides it.
        'fps': args.fps if args.source != 'video' else None,
        'rate': args.fps if args.source == 'video' else None,
        'loop': True if args.loop else None,
        'publish_clock': True if args.clock else None,
        # The graph ends with its input, so that a replay can be recorded and evaluated.
        'exit_at_end': True if _finite_source(args) else None,
    }
    params.update({k: (str(v) if isinstance(v, Path) else v)
                   for k, v in optional.items() if v is not None})
    return params


def _select_nodes(args: argparse.Namespace, bag: dict[str, str] | None) -> tuple[str, ...]:
    if args.nodes and args.split:
        raise UsageError('give either --nodes or --split, not both')
    if args.nodes:
        try:
            return gs.parse_node_list(args.nodes)
        except ValueError as exc:
            raise UsageError(str(exc)) from exc
    if args.split:
        return gs.SPLITS[args.split]
    if bag is not None and gs.bag_holds_points(bag):
        return gs.POINTS_CONSUMERS
    return gs.NODE_NAMES


def _check_source(args: argparse.Namespace, remaps: dict[str, str]) -> dict[str, str] | None:
    """Check the source options; for a bag, return its topics under their graph names.

    A bag topic that a ``--remap`` rule renames a graph topic to stands for that graph topic.
    """
    needs = {'bag': args.bag, 'video': args.video, 'images': args.images}
    given = [name for name, path in needs.items() if path is not None]
    if args.source is None:  # --bag X alone means a bag, not the synthetic scene
        if len(given) > 1:
            raise UsageError(f'--{" and --".join(given)} name two sources: choose one with '
                             '--source')
        args.source = given[0] if given else 'synthetic'
    for name in given:
        if name != args.source:
            raise UsageError(f'--{name} applies to --source {name}, not --source {args.source}')
    if args.source in needs and needs[args.source] is None:
        raise UsageError(f'--source {args.source} needs --{args.source} PATH')
    if args.rate is not None and args.source != 'bag':
        raise UsageError(f'--rate is the replay speed of a bag; --source {args.source} takes '
                         '--fps')
    if args.gesture is not None:
        try:  # found by the driver otherwise, once the other nodes had started (exit 1)
            get_gesture(args.gesture)
        except ValueError as exc:
            raise UsageError(f'--gesture: {exc}') from None
    if args.fps is not None and args.source == 'bag':
        raise UsageError('--fps does not apply to a bag, which plays with its recorded timing: '
                         '--rate scales it')
    for option, path in (('--video', args.video), ('--video-right', args.video_right)):
        if path is not None and not path.is_file():
            raise UsageError(f'{option} {path}: no such file')
    if args.images is not None and not args.images.is_dir():
        raise UsageError(f'--images {args.images}: no such folder')
    if args.source != 'bag':
        return None
    from mocap_ros.ros.bag_player import BagError, bag_topics

    try:
        recorded = bag_topics(args.bag)
    except BagError as exc:
        raise UsageError(str(exc)) from exc
    graph_names = {wire: graph for graph, wire in remaps.items()}
    # image_transport's compressed topic follows its image topic's name.
    graph_names.update({f'{wire}/compressed': f'{graph}/compressed'
                        for wire, graph in list(graph_names.items())})
    topics = {graph_names.get(topic, topic): kind for topic, kind in recorded.items()}
    if not (gs.bag_holds_points(topics) or gs.bag_holds_images(topics)):
        raise UsageError(f'bag {args.bag} holds neither /mocap/* points nor stereo images')
    return topics


def parse_remaps(rules: Sequence[str]) -> dict[str, str]:
    """:func:`graph_spec.parse_remaps`, a mistake being a :class:`UsageError`."""
    try:
        return gs.parse_remaps(rules)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc


def _node_process(args: argparse.Namespace, name: str, extra: dict[str, object],
                  remaps: dict[str, str], namespace: str = '') -> ProcessSpec:
    """The process of node ``name``: ``remaps`` are the user's rules, ``namespace`` its own."""
    module = f'{args.node_package}.{name}'
    if importlib.util.find_spec(args.node_package) is None or \
            importlib.util.find_spec(module) is None:
        raise UsageError(f'node module {module} is not installed')
    config = _config_file(args, name)
    if not config.is_file():
        raise UsageError(f'{config} not found (parameters of {name})')
    declared = _read_node_params(config, name)
    for path in args.params_file:
        _check_param_types(path, name, _params_in_file(path, name, namespace), declared, config)
    unknown = [key for key in extra if key not in declared]
    if unknown:
        raise UsageError(f'{name} has no parameter {", ".join(unknown)} in {config}')
    argv = [sys.executable, '-m', module, '--ros-args', '-r', f'__node:={name}',
            '--params-file', str(config)]
    if namespace:
        argv += ['-r', f'__ns:={namespace}']
    for path in args.params_file:
        argv += ['--params-file', str(path)]
    for source, target in remaps.items():
        # A rule matches the name a node resolves: its relative topics lie in its namespace.
        argv += ['-r', f'{namespace}{source}:={target}']
    for key, value in extra.items():
        argv += ['-p', f'{key}:={_ros_value(value)}']
    is_source = name == 'stereo_driver'
    finite = is_source and _finite_source(args)
    return ProcessSpec(name, tuple(argv), node_name=f'{namespace}/{name}' if namespace else name,
                       stage=2 if is_source else 1, finite=finite)


def container_process(nodes: Sequence[ProcessSpec], intra_process: bool = True) -> ProcessSpec:
    """The one ``mocap_container`` process running ``nodes`` (as :func:`_node_process` made them).

    It is up when the last node appears (they are created in order); it is a source, stopped
    first, if it holds the source, and finite if that source is. Without ``intra_process``
    every message between its nodes goes over DDS.
    """
    argv = [sys.executable, '-m', gs.CONTAINER_MODULE]
    if not intra_process:
        argv.append(NO_INTRA_PROCESS)
    for node in nodes:
        # [python, -m, module, --ros-args, ...] -> --node module --ros-args ... --
        module, ros_args = node.argv[2], list(node.argv[3:])
        argv += ['--node', module, *ros_args, '--']
    return ProcessSpec(gs.CONTAINER_NAME, tuple(argv), node_name=nodes[-1].node_name,
                       stage=max(node.stage for node in nodes),
                       finite=any(node.finite for node in nodes))


def _check_params_file(path: Path) -> None:
    """Raise UsageError unless ``path`` is a YAML mapping (rcl would fail in every node)."""
    import yaml

    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        reason = ' '.join(str(exc).split())
        raise UsageError(f'parameter file {path} is not valid YAML: {reason}') from exc
    if not isinstance(data, dict):
        raise UsageError(f'parameter file {path} is not a mapping of node names to '
                         '"ros__parameters:"')


def plan_run(args: argparse.Namespace) -> Plan:
    """Turn the options into the processes to run.

    Raises:
        UsageError: a mistake in the options or the files they name.

    """
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise UsageError(f'--domain-id must be within 0..232, got {args.domain_id}')
    given = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if args.domain_id is None and given and not (given.isdigit() and int(given) <= 232):
        raise UsageError(f'ROS_DOMAIN_ID {given!r} is not a domain id within 0..232 (or give '
                         '--domain-id)')
    if args.no_intra_process and not args.container:
        raise UsageError('--no-intra-process applies to --container only')
    for option in ('rate', 'fps', 'duration', 'startup_timeout', 'stop_timeout'):
        value = getattr(args, option, None)
        if value is not None and not (math.isfinite(value) and value > 0):
            raise UsageError(f'--{option.replace("_", "-")} must be a positive number, '
                             f'got {value:g}')
    for path in args.params_file:
        if not path.is_file():
            raise UsageError(f'parameter file {path} not found')
        _check_params_file(path)
    explicit = parse_remaps(args.remap)
    namespace = ''
    if args.namespace is not None:
        try:
            namespace = gs.check_namespace(args.namespace)
        except ValueError as exc:
            raise UsageError(str(exc)) from exc
    # A bag is read under its own topic names (or the --remap ones): the namespace moves what
    # the graph publishes, not what was recorded.
    bag = _check_source(args, explicit)
    names = _select_nodes(args, bag)
    # Graph topic -> the name it goes by on the wire: --remap, else under the namespace.
    graph_topics = [*gs.TOPIC_TYPES, *gs.RECORD_TOPICS, *gs.RECORD_IMAGE_TOPICS, *(bag or ())]
    remaps = {**gs.namespaced_topics(namespace, graph_topics), **explicit} if namespace \
        else explicit
    params = {name: node_params(args, name) for name in names}
    notes: list[str] = []
    for path in args.params_file:
        unmatched = _unmatched_sections(path, namespace)
        if unmatched:
            where = f' (--namespace {namespace})' if namespace else ''
            notes.append(
                f'{path}: no node of the graph is named {", ".join(map(repr, unmatched))}, so '
                'rcl ignores that section; the nodes are '
                f'{", ".join(f"{namespace}/{n}" for n in gs.NODE_NAMES)}{where}, and a key '
                '"/**/model_scaler:" names that node in any namespace')
    if bag is not None and not args.nodes and not args.split and names == gs.POINTS_CONSUMERS \
            and gs.bag_holds_images(bag):
        notes.append('the bag holds /mocap/* points and stereo images: its points are replayed '
                     'to the pose nodes alone; to run the vision nodes on its images instead, '
                     'give --nodes ' + ','.join(gs.NODE_NAMES))
    processes: list[ProcessSpec] = []
    bag_images = bag is not None and 'stereo_driver' in names
    for name in names:
        extra = _source_params(args, bag_images, explicit) if name == 'stereo_driver' else {}
        if _finite_source(args) or bag is not None or args.record is not None:
            # A replay must not start before the whole graph has matched (discovery takes a
            # few hundred ms per pair), or its first frames are lost at the last hop to match:
            # each node takes input only once its outputs' subscribers are there. A live
            # source being recorded waits too: its first 2 s had been posed without their
            # images and camera_info in the bag.
            wanted = gs.expected_subscribers(
                name, names,
                lambda topic: args.record is not None and matches(topic, _record_topics(args)),
                params=params.__getitem__)
            if wanted:
                # The nodes count the subscribers of their topics under the remapped names.
                extra['wait_for_subscribers'] = format_wanted(
                    {remaps.get(topic, topic): count for topic, count in wanted.items()})
        processes.append(_node_process(args, name, extra, explicit, namespace))
    if args.container:
        processes = [container_process(processes, intra_process=not args.no_intra_process)]
    if bag is not None:
        replay = gs.REPLAY_TOPICS if not bag_images else ('/ground_truth/*',)
        present = [t for t in bag if matches(t, replay)]
        if present:
            processes.append(_player_process(args, present, params, remaps, explicit))
    if args.record is not None:
        parent = args.record.absolute().parent
        if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
            # The recorder found out only after every node had started, seconds later.
            raise UsageError(f'--record {args.record}: cannot write in {parent}')
        if args.record.suffix == '.mcap':
            # A rosbag2 is a directory; `OUT.mcap` means the bag whose MCAP file that is.
            args.record = args.record.with_suffix('')
            notes.append(f'recording into the bag directory {args.record} '
                         f'(MCAP file {args.record / (args.record.name + ".mcap")})')
        processes.insert(0, _recorder_process(args, remaps))
    missing = gs.missing_inputs(names)
    if bag is not None:
        missing = [t for t in missing if t not in bag]
    missing = [remaps.get(topic, topic) for topic in missing]
    if missing:
        notes.append('expecting from elsewhere (another host or source): ' + ', '.join(missing))
    env = child_env(domain_id=args.domain_id, network=args.network)
    profile = env.get('FASTRTPS_DEFAULT_PROFILES_FILE', '')
    if profile and not Path(profile).is_file():
        # Fast DDS then runs on its defaults, saying so only in its own colour-coded lines.
        notes.append(f'FASTRTPS_DEFAULT_PROFILES_FILE {profile} is not a file: Fast DDS runs on '
                     'its defaults, whose 512 KiB shared-memory segment drops stereo images '
                     '(unset it to use the package\'s config/fastdds_localhost.xml)')
    return Plan(processes, env, notes, remaps)


def _player_process(args: argparse.Namespace, topics: list[str],
                    params: dict[str, dict[str, Any]], remaps: dict[str, str],
                    recorded: dict[str, str] | None = None) -> ProcessSpec:
    """The bag player of ``topics`` (graph names).

    ``params``: each node of the graph with its parameters (:func:`node_params`). A topic is
    read from the bag under its ``recorded`` name (the --remap one, else its own) and
    published under its ``remaps`` name (under the graph's namespace, if any).
    """
    recorded = remaps if recorded is None else recorded
    in_bag = {topic: recorded.get(topic, topic) for topic in topics}
    argv = [sys.executable, '-m', 'mocap_ros.ros.bag_player', str(args.bag), *in_bag.values()]
    for topic, name in in_bag.items():
        if remaps.get(topic, topic) != name:
            argv += ['--rename', f'{name}={remaps.get(topic, topic)}']
    if args.rate is not None:
        argv += ['--rate', str(args.rate)]
    if args.loop:
        argv.append('--loop')
    # Every subscriber must have matched before the first message, or the first frames are lost
    # to it (discovery takes a few hundred ms per pair).
    for topic in topics:
        count = sum(topic in gs.subscribed_topics(n, p) for n, p in params.items())
        if args.record is not None and matches(topic, _record_topics(args)):
            count += 1
        if count:
            argv += ['--wait-for', f'{remaps.get(topic, topic)}={count}']
    return ProcessSpec('bag_player', tuple(argv), node_name='mocap_bag_player', stage=2,
                       finite=not args.loop)


def _record_topics(args: argparse.Namespace) -> list[str]:
    return [*gs.RECORD_TOPICS, *(gs.RECORD_IMAGE_TOPICS if args.record_images else ())]


def _recorder_process(args: argparse.Namespace, remaps: dict[str, str]) -> ProcessSpec:
    out: Path = args.record
    if out.exists():
        raise UsageError(f'{out} exists already; choose a new name for --record')
    topics = _record_topics(args)
    # Recorded as they are on the wire: under their remapped names.
    argv = [sys.executable, '-m', 'mocap_ros.ros.recorder', str(out),
            *(remaps.get(topic, topic) for topic in topics)]
    for topic in topics:
        if topic in gs.TOPIC_TYPES:
            argv += ['--type', f'{remaps.get(topic, topic)}={gs.TOPIC_TYPES[topic]}']
        if topic in gs.LATCHED_TOPICS:
            argv += ['--latched', remaps.get(topic, topic)]
    return ProcessSpec('recorder', tuple(argv), node_name='mocap_recorder', stage=0,
                       restartable=False, stop_timeout=RECORDER_STOP_TIMEOUT_S,
                       finishes_when_forced=True)


# -- live statistics ----------------------------------------------------------------------


#: A latency sample: how it was measured (``capture`` stamp or ``input`` arrival), seconds.
Sample = tuple[str, float]
#: After a finite input ended, joint states silent this long mean that no frame is left in
#: flight: the last frames may have had nobody in view (none at all), and a graph descheduled
#: on a loaded machine still answers a frame every few hundred ms.
IN_FLIGHT_QUIET_S = 2.0
#: The longest the graph runs on after its input ended while frames still come out: a replay
#: can be that far ahead of a slow graph, and it takes memory for every frame it is ahead.
SETTLE_TIMEOUT_S = 120.0


class JointStateProbe:
    """Counts ``/upper_body/joint_states`` arrivals and measures their latency.

    With live stamps the latency runs from the capture stamp. A replayed bag keeps its old
    stamps; then it runs from the arrival of the frame's ``/stereo/left/camera_info`` (the
    driver's output) when that was seen, i.e. the latency of the processing nodes.
    """

    INPUT_MEMORY = 1000

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._window: list[Sample] = []  # since the last window() call
        self._window_messages = 0
        self._inputs: OrderedDict[int, int] = OrderedDict()  # stamp -> arrival, ns
        self._last_input_stamp: int | None = None
        self._last_output_stamp: int | None = None
        self.samples: deque[Sample] = deque(maxlen=100_000)
        self.count = 0
        self.inputs = 0
        self.first: float | None = None
        self.last: float | None = None

    def add_input(self, stamp_ns: int, received_ns: int) -> None:
        """Record the arrival of a frame's camera_info."""
        with self._lock:
            if stamp_ns not in self._inputs:
                self.inputs += 1
            self._inputs[stamp_ns] = received_ns
            self._last_input_stamp = stamp_ns
            while len(self._inputs) > self.INPUT_MEMORY:
                self._inputs.popitem(last=False)

    def frames_in_flight(self, quiet_s: float = IN_FLIGHT_QUIET_S) -> bool:
        """Whether the last frame in has no joint state yet while joint states still come.

        A frame with nobody in view has none at all, so joint states silent for ``quiet_s``
        end the wait as well.
        """
        with self._lock:
            if (self.last is None or self._last_input_stamp is None
                    or self._last_output_stamp is None
                    or self._last_output_stamp >= self._last_input_stamp):
                return False
            return time.monotonic() - self.last < quiet_s

    def add(self, stamp_ns: int, received_ns: int) -> None:
        """Record one joint state."""
        now = time.monotonic()
        with self._lock:
            if abs(received_ns - stamp_ns) < LIVE_LATENCY_LIMIT_S * 1e9:
                sample: Sample | None = ('capture', (received_ns - stamp_ns) / 1e9)
            elif stamp_ns in self._inputs:
                sample = ('input', (received_ns - self._inputs[stamp_ns]) / 1e9)
            else:
                sample = None
            if sample is not None:
                self._window.append(sample)
                self.samples.append(sample)
            self.count += 1
            self._last_output_stamp = stamp_ns
            self._window_messages += 1
            self.first = self.first if self.first is not None else now
            self.last = now

    def window(self) -> tuple[int, list[Sample]]:
        """Messages and latency samples since the last call."""
        with self._lock:
            out, self._window = self._window, []
            count, self._window_messages = self._window_messages, 0
        return count, out


def describe_latency(samples: Sequence[Sample], p99: bool = False) -> str:
    """``latency p50 4.1 ms p95 7.9 ms``, saying what it is measured from."""
    for kind, label in (('capture', 'latency'),
                        ('input', 'latency from camera_info arrival')):
        ordered = sorted(lat for k, lat in samples if k == kind)
        if ordered:
            def pct(q: float, values: list[float] = ordered) -> float:
                return values[min(len(values) - 1, int(q * len(values)))] * 1e3

            text = f'{label} p50 {pct(0.5):.1f} ms p95 {pct(0.95):.1f} ms'
            return text + (f' p99 {pct(0.99):.1f} ms' if p99 else '')
    return 'latency n/a (stamps are not live and no camera_info seen)'


class GraphProbe(BackgroundNode):
    """The graph process's own node: node visibility and the joint-state statistics."""

    def __init__(self, name: str, remaps: dict[str, str] | None = None) -> None:
        from sensor_msgs.msg import CameraInfo, JointState

        from mocap_ros.ros.qos import IMAGE_QOS, RESULT_QOS
        from mocap_ros.ros.stamps import stamp_to_ns

        super().__init__(name)
        self.stats = JointStateProbe()

        def on_joint_state(msg: JointState, info: dict[str, Any]) -> None:
            received = int(info.get('received_timestamp') or time.time_ns())
            self.stats.add(stamp_to_ns(msg.header.stamp), received)

        def on_camera_info(msg: CameraInfo, info: dict[str, Any]) -> None:
            received = int(info.get('received_timestamp') or time.time_ns())
            self.stats.add_input(stamp_to_ns(msg.header.stamp), received)

        remaps = remaps or {}
        joint_states, camera_info = (remaps.get(topic, topic) for topic in (
            '/upper_body/joint_states', '/stereo/left/camera_info'))
        self.node.create_subscription(JointState, joint_states, on_joint_state, RESULT_QOS)
        # Best effort, as a camera driver's own publisher may be (sensor-data QoS); the end of
        # a replay then waits for the joint state of the last camera_info this probe saw.
        self.node.create_subscription(CameraInfo, camera_info, on_camera_info, IMAGE_QOS)
        self.start()


def _report_loop(supervisor: Supervisor, probe: GraphProbe, done: threading.Event) -> None:
    silent = None  # report periods without a joint state since the last one, once seen
    while not done.wait(STATS_PERIOD_S):
        count, samples = probe.stats.window()
        if count:
            silent = 0
            supervisor.say(f'joint_states {count / STATS_PERIOD_S:.1f} fps, '
                           f'{describe_latency(samples)}')
            continue
        if silent is None:
            continue
        silent += 1
        # Said when they stop, then every SILENCE_REPORT_PERIODS: the seconds a replay takes
        # to wind down after its source ended said it three or four times over.
        if silent == 1 or silent % SILENCE_REPORT_PERIODS == 0:
            supervisor.say(f'joint_states: none for {silent * STATS_PERIOD_S:.0f} s')


def _summary(supervisor: Supervisor, probe: GraphProbe, started: float, outcome: Any) -> None:
    stats = probe.stats
    elapsed = time.monotonic() - started
    parts = [f'ran {elapsed:.1f} s, {outcome.message}']
    if stats.count:
        span = (stats.last or 0.0) - (stats.first or 0.0)
        rate = (stats.count - 1) / span if span > 0 else 0.0
        pairs = f' for {stats.inputs} pairs seen' if stats.inputs else ''
        parts.append(f'joint_states: {stats.count} messages{pairs}, {rate:.1f} fps, '
                     f'{describe_latency(list(stats.samples), p99=True)}')
    else:
        parts.append('joint_states: none received')
    restarted = {k: v for k, v in outcome.restarts.items() if v}
    if restarted:
        parts.append('restarts: ' + ', '.join(f'{k} {v}' for k, v in restarted.items()))
    if outcome.killed:
        how = ('killed on a second stop request' if supervisor.stop_forced
               else 'killed after the stop timeout')
        parts.append(f'{how}: ' + ', '.join(outcome.killed))
    supervisor.say('summary: ' + '; '.join(parts))


# -- main ---------------------------------------------------------------------------------


def main(argv: Sequence[str] | None = None) -> int:
    """Run the graph; return the exit status (see the module docstring)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.demo is not None:  # the main job: replay, pictures, metrics (tools/demo.py)
        from mocap_ros.tools.demo import run_demo, strip_demo_option

        return run_demo(args.demo, graph_args=strip_demo_option(
            sys.argv[1:] if argv is None else argv))
    try:
        plan = plan_run(args)
    except (UsageError, OSError) as exc:
        print(f'mocap_graph: error: {exc}', file=sys.stderr)
        return 2
    # This process's probe must see the same domain as the children.
    os.environ.update(plan.env)
    os.environ.pop('ROS_LOCALHOST_ONLY', None)  # as child_env drops it
    try:
        probe = GraphProbe(f'mocap_graph_{os.getpid()}', plan.remaps)
    except Exception as exc:  # rcl's reason: an unwritable log directory, no HOME, ...
        print(f'mocap_graph: error: ROS cannot start here: {one_line(exc)}', file=sys.stderr)
        return 1
    supervisor = Supervisor(
        plan.processes, env=plan.env, is_up=probe.is_up, on_failure=args.on_failure,
        startup_timeout=args.startup_timeout, stop_timeout=args.stop_timeout,
        frames_in_flight=probe.stats.frames_in_flight, settle_timeout=SETTLE_TIMEOUT_S,
    )

    def on_signal(signum: int, frame: FrameType | None) -> None:
        supervisor.request_stop(signal.Signals(signum).name)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    for note in plan.notes:
        supervisor.say(note)
    supervisor.say(f'domain {plan.env.get("ROS_DOMAIN_ID", "").strip() or "0"}, discovery '
                   f'{plan.env["ROS_AUTOMATIC_DISCOVERY_RANGE"]}, on failure: {args.on_failure}')
    done = threading.Event()
    reporter = None
    if not args.quiet:
        reporter = threading.Thread(target=_report_loop, args=(supervisor, probe, done),
                                    daemon=True)
        reporter.start()
    started = time.monotonic()
    try:
        outcome = supervisor.run(duration=args.duration)
    finally:
        done.set()
        if reporter is not None:
            reporter.join(timeout=2.0)
    _summary(supervisor, probe, started, outcome)
    probe.close()
    for sig, handler in previous.items():
        signal.signal(sig, handler)
    return outcome.exit_code


if __name__ == '__main__':
    sys.exit(main())
