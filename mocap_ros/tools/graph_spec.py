"""The node table of the mocap graph: which node runs where, and what it needs and provides.

Pure data and selection logic (no rclpy), so that ``mocap_graph`` can decide what to start
before touching DDS, and tests can check the table without starting anything.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

HostRole = Literal['camera', 'body']


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph.

    Attributes:
        name: node name (also the console script, the config file stem and the log prefix).
        module: Python module run as ``python -m <module>``.
        role: the host it belongs to when the graph is split (camera host or body host).
        subscribes: topics it needs.
        publishes: topics it provides.
        switches: ``(topic, parameter)``: of its ``subscribes``, topics it takes only while
            that boolean parameter is true.

    """

    name: str
    module: str
    role: HostRole
    subscribes: tuple[str, ...]
    publishes: tuple[str, ...]
    switches: tuple[tuple[str, str], ...] = ()

    @property
    def config_file(self) -> str:
        """File name of its parameters under ``config/``."""
        return f'{self.name}.yaml'


_STEREO = (
    '/stereo/left/image_raw',
    '/stereo/right/image_raw',
    '/stereo/left/camera_info',
    '/stereo/right/camera_info',
)
_POINTS = ('/mocap/head', '/mocap/left_hand', '/mocap/right_hand')

#: The graph in data-flow order (start order; upstream nodes are stopped first).
NODES: tuple[NodeSpec, ...] = (
    NodeSpec('stereo_driver', 'mocap_ros.nodes.stereo_driver', 'camera', (), _STEREO),
    NodeSpec(
        'disparity',
        'mocap_ros.nodes.disparity',
        'camera',
        _STEREO,
        ('/stereo/left/image_rect', '/stereo/disparity', '/stereo/confidence'),
    ),
    NodeSpec(
        'attention',
        'mocap_ros.nodes.attention',
        'body',
        ('/stereo/left/image_rect', '/stereo/disparity', '/stereo/confidence',
         '/stereo/left/camera_info'),
        (*_POINTS, '/mocap/attention/image'),
        (('/stereo/confidence', 'use_confidence'),),
    ),
    NodeSpec('model_scaler', 'mocap_ros.nodes.model_scaler', 'body', ('/mocap/head',),
             ('/mocap/model_scale',)),
    NodeSpec(
        'pose_generator',
        'mocap_ros.nodes.pose_generator',
        'body',
        (*_POINTS, '/mocap/model_scale'),
        (
            '/upper_body/joint_states',
            '/upper_body/root_pose',
            '/upper_body/robot_description',
            '/upper_body/markers',
            '/upper_body/arm_status',
        ),
    ),
)

NODE_NAMES: tuple[str, ...] = tuple(spec.name for spec in NODES)
#: ``mocap_graph --container``: the one process holding the nodes, and what it runs.
CONTAINER_NAME = 'container'
CONTAINER_MODULE = 'mocap_ros.ros.container'

#: ``--split`` presets: the two halves of a graph across a camera host and a body host.
SPLITS: dict[str, tuple[str, ...]] = {
    role: tuple(spec.name for spec in NODES if spec.role == role) for role in ('camera', 'body')
}

#: Nodes that turn already-measured 3D points into joint states (a bag holding /mocap/*).
POINTS_CONSUMERS: tuple[str, ...] = ('model_scaler', 'pose_generator')

#: Sources of stereo_driver (its ``source`` parameter).
SOURCES: tuple[str, ...] = ('synthetic', 'bag', 'camera', 'video', 'images')

#: What ``--record`` records (``*`` matches within one level, as in ``fnmatch``).
RECORD_TOPICS: tuple[str, ...] = (
    '/stereo/left/camera_info',
    '/stereo/right/camera_info',
    '/mocap/head',
    '/mocap/left_hand',
    '/mocap/right_hand',
    '/mocap/model_scale',
    '/upper_body/joint_states',
    '/upper_body/root_pose',
    '/upper_body/robot_description',
    '/upper_body/arm_status',
    '/ground_truth/*',
    '/diagnostics',
)

#: Added by ``--record-images``.
RECORD_IMAGE_TOPICS: tuple[str, ...] = (
    '/stereo/left/image_raw',
    '/stereo/right/image_raw',
    '/stereo/left/image_rect',
    '/stereo/disparity',
    '/stereo/confidence',
    '/mocap/attention/image',
)

#: Topics a bag player replays when the bag already holds the 3D points.
REPLAY_TOPICS: tuple[str, ...] = ('/mocap/head', '/mocap/left_hand', '/mocap/right_hand',
                                  '/ground_truth/*')


def node_spec(name: str) -> NodeSpec:
    """Return the spec of the node called ``name``.

    Raises:
        ValueError: no node has that name (the message lists the known ones).

    """
    for spec in NODES:
        if spec.name == name:
            return spec
    raise ValueError(f'unknown node {name!r} (known: {", ".join(NODE_NAMES)})')


def parse_node_list(text: str) -> tuple[str, ...]:
    """Parse ``--nodes a,b,c`` into names in data-flow order, each once.

    Raises:
        ValueError: the list is empty or names an unknown node.

    """
    names = [part.strip() for part in text.split(',') if part.strip()]
    if not names:
        raise ValueError('--nodes needs at least one node name')
    for name in names:
        node_spec(name)
    return order_nodes(names)


def order_nodes(names: Iterable[str]) -> tuple[str, ...]:
    """Return ``names`` in data-flow order without duplicates."""
    wanted = set(names)
    return tuple(name for name in NODE_NAMES if name in wanted)


def bag_holds_points(topics: Iterable[str]) -> bool:
    """Whether a bag's topics include the 3D head point (so the vision front end is not needed)."""
    return '/mocap/head' in set(topics)


def bag_holds_images(topics: Iterable[str]) -> bool:
    """Whether a bag's topics include both stereo image streams, raw or ``/compressed``."""
    have = set(topics)
    return all(topic in have or f'{topic}/compressed' in have
               for topic in ('/stereo/left/image_raw', '/stereo/right/image_raw'))


def subscribed_topics(name: str, params: Mapping[str, Any] | None = None) -> tuple[str, ...]:
    """The topics node ``name`` subscribes to with parameters ``params`` (None: defaults)."""
    spec = node_spec(name)
    off = {topic for topic, key in spec.switches
           if params is not None and params.get(key, True) is False}
    return tuple(topic for topic in spec.subscribes if topic not in off)


def expected_subscribers(
    name: str, names: Sequence[str], recorded: Callable[[str], bool] = lambda topic: False,
    params: Callable[[str], Mapping[str, Any]] | None = None,
) -> dict[str, int]:
    """How many subscribers each output of node ``name`` has in a graph of ``names``.

    Args:
        name: the publishing node.
        names: the nodes of the graph.
        recorded: whether a recorder of the graph subscribes to a topic (one more subscriber).
        params: each node's parameters as it will run (None: their defaults), for the topics
            a parameter switches off (:attr:`NodeSpec.switches`).

    Returns:
        topic -> subscriber count, for the outputs that have at least one subscriber.

    """
    inputs = {other: subscribed_topics(other, params(other) if params else None)
              for other in names}
    counts: dict[str, int] = {}
    for topic in node_spec(name).publishes:
        count = sum(topic in inputs[other] for other in names)
        count += int(recorded(topic))
        if count:
            counts[topic] = count
    return counts


def missing_inputs(names: Sequence[str]) -> list[str]:
    """Topics the selected nodes subscribe to that no selected node publishes.

    A split graph expects those from the other host; the CLI prints them so the user knows.
    """
    selected = [node_spec(name) for name in names]
    provided = {topic for spec in selected for topic in spec.publishes}
    needed = [topic for spec in selected for topic in spec.subscribes]
    return sorted({topic for topic in needed if topic not in provided})

#: Types of the graph's fixed topics (INTERFACES.md), so a recorder can subscribe ahead.
TOPIC_TYPES: dict[str, str] = {
    '/stereo/left/image_raw': 'sensor_msgs/msg/Image',
    '/stereo/right/image_raw': 'sensor_msgs/msg/Image',
    '/stereo/left/camera_info': 'sensor_msgs/msg/CameraInfo',
    '/stereo/right/camera_info': 'sensor_msgs/msg/CameraInfo',
    '/stereo/left/image_rect': 'sensor_msgs/msg/Image',
    '/stereo/disparity': 'stereo_msgs/msg/DisparityImage',
    '/stereo/confidence': 'sensor_msgs/msg/Image',
    '/mocap/head': 'geometry_msgs/msg/PointStamped',
    '/mocap/left_hand': 'geometry_msgs/msg/PointStamped',
    '/mocap/right_hand': 'geometry_msgs/msg/PointStamped',
    '/mocap/attention/image': 'sensor_msgs/msg/Image',
    '/mocap/model_scale': 'std_msgs/msg/Float64',
    '/upper_body/joint_states': 'sensor_msgs/msg/JointState',
    '/upper_body/root_pose': 'geometry_msgs/msg/PoseStamped',
    '/upper_body/robot_description': 'std_msgs/msg/String',
    '/upper_body/arm_status': 'diagnostic_msgs/msg/DiagnosticArray',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}

#: Topics published transient-local (late subscribers get the last value).
LATCHED_TOPICS: frozenset[str] = frozenset({'/mocap/model_scale', '/upper_body/robot_description'})


#: Topics that stay where they are in a namespaced graph (``--namespace``), by convention.
GLOBAL_TOPICS: frozenset[str] = frozenset({'/diagnostics', '/clock'})


def check_namespace(namespace: str) -> str:
    """Return ``namespace`` if it is an absolute ROS namespace (``/cam2``, ``/lab/cam2``).

    Raises:
        ValueError: relative, with a trailing or doubled ``/``, or with characters ROS names
            do not allow.

    """
    parts = namespace.split('/')
    if not namespace.startswith('/') or namespace == '/' or any(
            not part or not (part[0].isalpha() or part[0] == '_')
            or not all(c.isalnum() or c == '_' for c in part) for part in parts[1:]):
        raise ValueError(f'--namespace {namespace!r} is not an absolute ROS namespace '
                         '(e.g. /cam2: letters, digits and _, each level not starting with a '
                         'digit)')
    return namespace


def namespaced_topics(namespace: str, topics: Iterable[str]) -> dict[str, str]:
    """Graph topic -> its name in ``namespace``, for every one of ``topics`` but the global ones.

    The nodes name their topics relative to their namespace, so ``-r __ns:=NS`` moves them
    all; this is the same move for what the graph tool itself subscribes to, records and plays.
    """
    return {topic: f'{namespace}{topic}' for topic in topics if topic not in GLOBAL_TOPICS}


def parse_remaps(rules: Sequence[str]) -> dict[str, str]:
    """Turn ``FROM:=TO`` topic rules (``--remap``) into a mapping of absolute topic names.

    Raises:
        ValueError: a rule without ``:=``, a relative name, or one topic renamed twice.

    """
    remaps: dict[str, str] = {}
    for rule in rules:
        source, sep, target = rule.partition(':=')
        if not sep or not source.startswith('/') or not target.startswith('/') \
                or ':=' in target:
            raise ValueError(f'--remap {rule!r} is not /FROM:=/TO (absolute topic names)')
        if remaps.get(source, target) != target:
            raise ValueError(f'--remap renames {source} twice ({remaps[source]}, {target})')
        remaps[source] = target
    return remaps


def section_applies(key: str, node_fqn: str) -> bool:
    """Whether a parameter file's section ``key`` applies to the node named ``node_fqn``.

    rcl's rule: a key without a leading ``/`` is absolute all the same (``model_scaler`` is
    ``/model_scaler``, not ``/cam2/model_scaler``); ``/*`` stands for one name level and ``/**``
    for any number of them.
    """
    pattern = re.escape(key if key.startswith('/') else f'/{key}')
    pattern = pattern.replace(r'/\*\*', r'(/\w+)*').replace(r'/\*', r'(/\w+)')
    return re.fullmatch(pattern, node_fqn) is not None
