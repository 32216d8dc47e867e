"""mocap_graph: start-up, log forwarding, clean stops, failure policies, node subsets, bag replay.

Most tests run the graph over the stand-in nodes of test/fake_nodes (same topics and types as
the real graph, no computation), so that the orchestration is tested on its own; the last test
runs the real nodes once they are installed.
"""

from __future__ import annotations

import importlib.util
import io
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from mocap_ros.ros.supervisor import DUMP_STACKS_SIGNAL, ProcessSpec, Supervisor, child_env
from mocap_ros.tools import graph_spec as gs
from mocap_ros.tools.graph import main as graph_main

REPO = Path(__file__).resolve().parent.parent
FAKE_CONFIG = REPO / 'test' / 'fake_nodes' / 'config'
FAKE = ['--node-package', 'fake_nodes', '--config-dir', str(FAKE_CONFIG)]
REAL_NODES_MISSING = [n for n in gs.NODE_NAMES
                      if importlib.util.find_spec(f'mocap_ros.nodes.{n}') is None]
#: Parametrisation over the stand-ins and, once installed, the real nodes.
FAKE_AND_REAL = [
    pytest.param(True, id='stand-ins'),
    pytest.param(False, id='real-nodes', marks=[
        pytest.mark.slow,
        pytest.mark.skipif(bool(REAL_NODES_MISSING),
                           reason=f'real nodes not landed yet: {", ".join(REAL_NODES_MISSING)}'),
    ]),
]


class Graph:
    """``mocap_graph`` in a subprocess, its merged output collected line by line."""

    def __init__(self, *args: str, fake: bool = True, netns: str | None = None,
                 peer: str | None = None) -> None:
        path = os.pathsep.join([str(REPO / 'test'), os.environ.get('PYTHONPATH', '')])
        env = {**os.environ, 'PYTHONUNBUFFERED': '1', 'PYTHONPATH': path}
        if peer is not None:
            env['ROS_STATIC_PEERS'] = peer
        cmd = [sys.executable, '-m', 'mocap_ros.tools.graph', *(FAKE if fake else []), *args]
        if netns is not None:
            cmd = ['ip', 'netns', 'exec', netns, *cmd]
        self.proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip('\n'))

    @property
    def text(self) -> str:
        return '\n'.join(self.lines)

    def wait_for(self, pattern: str, timeout: float = 60.0, count: int = 1) -> re.Match[str]:
        """Wait for the ``count``-th line matching ``pattern``."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            found = [m for m in map(regex.search, list(self.lines)) if m]
            if len(found) >= count:
                return found[count - 1]
            if self.proc.poll() is not None and not self._reader.is_alive():
                break
            time.sleep(0.05)
        raise AssertionError(f'no line matching {pattern!r}; output:\n{self.text}')

    def pid_of(self, name: str) -> int:
        matches = re.findall(rf'\[graph\] started {name} \(pid (\d+)\)', self.text)
        assert matches, self.text
        return int(matches[-1])

    def wait(self, timeout: float = 60.0) -> int:
        try:
            code = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(f'graph did not exit; output:\n{self.text}') from None
        self._reader.join(timeout=5.0)
        return code

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            self.wait()


@pytest.fixture
def graph_factory():
    graphs: list[Graph] = []

    def make(*args: str, fake: bool = True, netns: str | None = None,
             peer: str | None = None) -> Graph:
        graph = Graph(*args, fake=fake, netns=netns, peer=peer)
        graphs.append(graph)
        return graph

    yield make
    for graph in graphs:
        graph.close()


# -- no DDS -------------------------------------------------------------------------------


def test_node_table_is_consistent() -> None:
    assert set(gs.SPLITS['camera']) | set(gs.SPLITS['body']) == set(gs.NODE_NAMES)
    assert not set(gs.SPLITS['camera']) & set(gs.SPLITS['body'])
    assert gs.missing_inputs(gs.NODE_NAMES) == []
    assert gs.missing_inputs(gs.SPLITS['body']) == [
        '/stereo/confidence', '/stereo/disparity', '/stereo/left/camera_info',
        '/stereo/left/image_rect']
    assert gs.parse_node_list('pose_generator, stereo_driver,pose_generator') == (
        'stereo_driver', 'pose_generator')
    with pytest.raises(ValueError, match='unknown node'):
        gs.parse_node_list('stereo_driver,bogus')
    for topic in gs.RECORD_TOPICS + gs.RECORD_IMAGE_TOPICS:
        assert '*' in topic or topic in gs.TOPIC_TYPES, topic


def test_child_env_is_localhost_unless_network() -> None:
    base = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_DOMAIN_ID': '3'}
    env = child_env(base, domain_id=42)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['ROS_DOMAIN_ID'] == '42'
    assert child_env({}, network=True)['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert child_env(base, network=True)['ROS_DOMAIN_ID'] == '3'
    # The legacy flag overrode --network in Jazzy; a range of OFF kept the nodes apart.
    legacy = child_env({'ROS_LOCALHOST_ONLY': '1'}, network=True)
    assert 'ROS_LOCALHOST_ONLY' not in legacy
    assert legacy['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    off = child_env({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}, network=True)
    assert off['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert 'ROS_LOCALHOST_ONLY' not in child_env({'ROS_LOCALHOST_ONLY': '1'})


@pytest.mark.parametrize(
    ('args', 'message'),
    [
        (['--nodes', 'stereo_driver,bogus'], 'unknown node'),
        (['--source', 'bag'], 'needs --bag'),
        (['--source', 'video', '--bag', 'x'], '--bag applies to --source bag, not --source video'),
        (['--bag', 'x', '--images', 'y'], '--bag and --images name two sources'),
        (['--duration', '-1'], '--duration must be a positive number, got -1'),
        (['--rate', '0'], '--rate must be a positive number, got 0'),
        (['--source', 'bag', '--bag', '/nonexistent/bag'], 'does not exist'),
        (['--nodes', 'disparity', '--split', 'body'], 'either --nodes or --split'),
        (['--domain-id', '999'], 'within 0..232'),
        (['--params-file', '/nonexistent.yaml'], 'not found'),
        (['--node-package', 'no_such_package'], 'is not installed'),
        (['--remap', 'image_raw:=/cam/image_raw'], 'is not /FROM:=/TO'),
        (['--remap', '/stereo/disparity'], 'is not /FROM:=/TO'),
        (['--remap', '/a:=/b', '--remap', '/a:=/c'], 'renames /a twice (/b, /c)'),
        # Ignored before, or found only when the driver opened them seconds later (exit 1).
        (['--rate', '2'], '--rate is the replay speed of a bag; --source synthetic takes --fps'),
        (['--bag', '/nonexistent/bag', '--fps', '5'], '--fps does not apply to a bag'),
        (['--video', '/nonexistent.mp4'], '--video /nonexistent.mp4: no such file'),
        (['--images', '/nonexistent_dir'], '--images /nonexistent_dir: no such folder'),
        (['--gesture', 'moonwalk'],
         "--gesture: unknown gesture 'moonwalk'; known gestures: rest, slow_wave"),
        (['--record', '/etc/hostname/run1'], 'cannot write in /etc/hostname'),
        (['--record', '/nonexistent_dir/run1'], 'cannot write in /nonexistent_dir'),
    ],
)
def test_usage_errors_are_one_line(args: list[str], message: str, capsys) -> None:
    assert graph_main([*FAKE, *args]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert 'Traceback' not in err


@pytest.mark.parametrize(('value', 'said'), [
    ('"fast"', "is 'fast', a string, but the parameter is a floating-point number"),
    ('true', 'is True, a boolean'),
    ('[5.0]', 'is [5.0], a list'),
])
def test_a_params_file_value_of_the_wrong_type_is_refused(tmp_path: Path, value: str,
                                                          said: str) -> None:
    # With the node's own file given first, rcl would keep its value and say nothing.
    from mocap_ros.tools.graph import UsageError, build_parser, plan_run

    params = tmp_path / 'params.yaml'
    params.write_text(f'pose_generator:\n  ros__parameters:\n    markers_rate_hz: {value}\n')
    with pytest.raises(UsageError, match=re.escape(said)):
        plan_run(build_parser().parse_args(['--params-file', str(params)]))
    for accepted in ('5.0', '5'):  # an integer for a double: the nodes take it as one
        params.write_text('pose_generator:\n  ros__parameters:\n'
                          f'    markers_rate_hz: {accepted}\n')
        plan_run(build_parser().parse_args(['--params-file', str(params)]))


def test_a_bag_given_without_source_is_the_source() -> None:
    from mocap_ros.tools.demo import bags_dir
    from mocap_ros.tools.graph import build_parser, plan_run

    plan = plan_run(build_parser().parse_args(['--bag', str(bags_dir() / 'slow_wave')]))
    driver = next(p for p in plan.processes if p.name == 'stereo_driver')
    assert 'source:=bag' in driver.argv  # not the synthetic scene


def test_record_target_must_not_exist(tmp_path: Path, capsys) -> None:
    sys.path.insert(0, str(REPO / 'test'))
    try:
        assert graph_main([*FAKE, '--record', str(tmp_path)]) == 2
    finally:
        sys.path.remove(str(REPO / 'test'))
    assert 'exists already' in capsys.readouterr().err


def test_live_latency_from_capture_stamp_or_camera_info_arrival() -> None:
    from mocap_ros.tools.graph import JointStateProbe, describe_latency

    probe = JointStateProbe()
    now = time.time_ns()
    for k in range(100):
        probe.add(now + k, now + k + (k + 1) * 10**5)  # live: 0.1 .. 10 ms
    count, samples = probe.window()
    assert count == 100
    assert describe_latency(samples) == 'latency p50 5.1 ms p95 9.6 ms'
    old = 1_700_000_000_000_000_000  # a replayed bag's stamps
    probe.add_input(old, now)
    probe.add(old, now + 3 * 10**6)
    probe.add(old + 1, now)  # its camera_info was not seen: no latency
    count, samples = probe.window()
    assert count == 2
    assert describe_latency(samples) == ('latency from camera_info arrival p50 3.0 ms '
                                         'p95 3.0 ms')
    assert describe_latency([]).startswith('latency n/a')
    assert probe.count == 102


def test_plan_of_a_default_run_with_recording(tmp_path: Path) -> None:
    from mocap_ros.tools.graph import build_parser, plan_run

    sys.path.insert(0, str(REPO / 'test'))
    try:
        plan = plan_run(build_parser().parse_args(
            [*FAKE, '--record', str(tmp_path / 'run.mcap'), '--domain-id', '7']))
    finally:
        sys.path.remove(str(REPO / 'test'))
    names = [p.name for p in plan.processes]
    assert names == ['recorder', *gs.NODE_NAMES]
    recorder, driver = plan.processes[0], plan.processes[1]
    assert recorder.argv[3] == str(tmp_path / 'run')  # the bag directory
    assert (recorder.stage, recorder.restartable) == (0, False)
    assert (driver.stage, driver.finite) == (2, False)
    assert '-r' in driver.argv and '__node:=stereo_driver' in driver.argv
    assert 'source:=synthetic' in driver.argv
    assert plan.env['ROS_DOMAIN_ID'] == '7'
    assert plan.env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


def test_remaps_reach_every_node_the_recorder_and_the_subscriber_counts(tmp_path: Path) -> None:
    """A camera driver's topic names for the graph's: each node, the container, the
    recorder and the replay's subscriber counts see the new names."""
    from mocap_ros.ros.subscriber_gate import parse_wanted
    from mocap_ros.tools.graph import build_parser, plan_run

    remaps = ['/stereo/disparity:=/cam/disparity', '/upper_body/joint_states:=/robot/targets']
    options = [*FAKE, '--source', 'images', '--images', str(tmp_path),
               *(token for rule in remaps for token in ('--remap', rule))]
    sys.path.insert(0, str(REPO / 'test'))
    try:
        plan = plan_run(build_parser().parse_args(
            [*options, '--record', str(tmp_path / 'run')]))
        container = plan_run(build_parser().parse_args([*options, '--container']))
    finally:
        sys.path.remove(str(REPO / 'test'))
    recorder, *nodes = plan.processes
    for node in nodes:
        for rule in remaps:
            assert ('-r', rule) in zip(node.argv, node.argv[1:], strict=False), node.argv
    disparity = next(n for n in nodes if n.name == 'disparity')
    (wait,) = (a.partition(':=')[2] for a in disparity.argv
               if a.startswith('wait_for_subscribers:='))
    assert parse_wanted(wait)['/cam/disparity'] == 1  # attention's subscription
    assert '/stereo/disparity' not in parse_wanted(wait)
    assert '/robot/targets' in recorder.argv and '/upper_body/joint_states' not in recorder.argv
    (process,) = container.processes
    assert process.argv.count('-r') == len(gs.NODE_NAMES) * (1 + len(remaps))  # + __node


CAMERA_REMAPS = [f'/stereo/{side}/{kind}:=/cam/{side}/{kind}'
                 for side in ('left', 'right') for kind in ('image_raw', 'camera_info')]


def test_a_bag_of_a_cameras_own_topics_is_read_under_the_remapped_names(tmp_path: Path,
                                                                        capsys) -> None:
    from test_stereo_sources import write_bag

    from mocap_ros.tools.graph import build_parser, plan_run

    write_bag(tmp_path / 'cam', 3, namespace='/cam')
    options = ['--source', 'bag', '--bag', str(tmp_path / 'cam'), '--nodes',
               'stereo_driver,disparity']
    assert graph_main(options) == 2  # unremapped: the bag holds no stereo topic of the graph
    assert 'holds neither' in capsys.readouterr().err
    plan = plan_run(build_parser().parse_args(
        [*options, *(token for rule in CAMERA_REMAPS for token in ('--remap', rule))]))
    driver = next(p for p in plan.processes if p.name == 'stereo_driver')
    for key, topic in (('left_topic', '/cam/left/image_raw'),
                       ('right_info_topic', '/cam/right/camera_info')):
        assert f'{key}:={topic}' in driver.argv, driver.argv
    assert not any('publish_clock' in token for token in driver.argv)
    clocked = plan_run(build_parser().parse_args(
        [*options, '--clock', *(token for rule in CAMERA_REMAPS for token in ('--remap', rule))]))
    driver = next(p for p in clocked.processes if p.name == 'stereo_driver')
    assert 'publish_clock:=true' in driver.argv
    # Recorded as image_transport's compressed topics: the remapped names still find them.
    write_bag(tmp_path / 'jpeg', 3, namespace='/cam', compressed='bgr8; jpeg compressed bgr8')
    jpeg_options = ['--source', 'bag', '--bag', str(tmp_path / 'jpeg'), '--nodes',
                    'stereo_driver,disparity']
    assert graph_main(jpeg_options) == 2
    assert 'holds neither' in capsys.readouterr().err
    plan = plan_run(build_parser().parse_args(
        [*jpeg_options, *(token for rule in CAMERA_REMAPS for token in ('--remap', rule))]))
    assert any(p.name == 'stereo_driver' for p in plan.processes)
    # A bag file alone (an MCAP without its metadata.yaml) is a bag too.
    alone = tmp_path / 'alone.mcap'
    alone.write_bytes(next((tmp_path / 'jpeg').glob('*.mcap')).read_bytes())
    plan = plan_run(build_parser().parse_args(
        ['--source', 'bag', '--bag', str(alone), '--nodes', 'stereo_driver,disparity',
         *(token for rule in CAMERA_REMAPS for token in ('--remap', rule))]))
    assert any(p.name == 'stereo_driver' for p in plan.processes)


@pytest.mark.dds
@pytest.mark.skipif(bool(REAL_NODES_MISSING), reason='needs the real nodes')
@pytest.mark.parametrize('recording', ['raw', 'compressed, stamped one by one',
                                       'raw, graph in a namespace'])
def test_a_remapped_bag_replays_through_the_real_driver_and_disparity(graph_factory, tmp_path,
                                                                      recording: str) -> None:
    from rosbags.highlevel import AnyReader
    from test_stereo_sources import write_bag

    if recording.startswith('raw'):
        write_bag(tmp_path / 'cam', 12, namespace='/cam')
    else:  # what two webcam drivers recorded through image_transport give
        write_bag(tmp_path / 'cam', 12, namespace='/cam', compressed='bgr8; jpeg compressed '
                  'bgr8', right_offset_ns=4_000_000)
    out = tmp_path / 'run'
    namespace = ['--namespace', '/cam2'] if 'namespace' in recording else []
    graph = graph_factory('--source', 'bag', '--bag', str(tmp_path / 'cam'), '--nodes',
                          'stereo_driver,disparity', '--record', str(out), '--record-images',
                          *(token for rule in CAMERA_REMAPS for token in ('--remap', rule)),
                          *namespace, fake=False)
    assert graph.wait(timeout=120.0) == 0, graph.text
    with AnyReader([out]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts.get('/cam/left/image_raw') == 12, counts  # --remap names stay absolute
    disparity = '/cam2/stereo/disparity' if namespace else '/stereo/disparity'
    assert counts.get(disparity) == 12, (counts, graph.text)
    if namespace:
        assert '/stereo/disparity' not in counts and counts.get('/diagnostics'), counts
    assert 'deprecated' not in graph.text  # rcl reading the graph's own --remap A:=B


def test_a_namespaced_graph_moves_every_topic_but_the_global_ones(tmp_path: Path) -> None:
    from mocap_ros.tools.graph import UsageError, build_parser, plan_run

    plan = plan_run(build_parser().parse_args(
        ['--namespace', '/lab/cam2', '--record', str(tmp_path / 'out'),
         '--remap', '/stereo/left/image_raw:=/zed/left']))
    nodes = {p.name: p for p in plan.processes if p.name in gs.NODE_NAMES}
    assert set(nodes) == set(gs.NODE_NAMES)
    for name, process in nodes.items():
        assert '__ns:=/lab/cam2' in process.argv and process.node_name == f'/lab/cam2/{name}'
        # The user's rule matches the name the node resolves, under its namespace.
        assert '/lab/cam2/stereo/left/image_raw:=/zed/left' in process.argv, process.argv
    recorder = next(p for p in plan.processes if p.name == 'recorder')
    assert '/lab/cam2/upper_body/joint_states' in recorder.argv
    assert '/diagnostics' in recorder.argv and '/zed/left' not in recorder.argv
    assert plan.remaps['/upper_body/joint_states'] == '/lab/cam2/upper_body/joint_states'
    assert plan.remaps['/stereo/left/image_raw'] == '/zed/left'
    for bad in ('cam2', '/cam2/', '/2cam', '/cam-2', '/'):
        with pytest.raises(UsageError, match='not an absolute ROS namespace'):
            plan_run(build_parser().parse_args(['--namespace', bad]))


def test_supervisor_gives_up_on_a_child_that_keeps_dying() -> None:
    code = 'import sys, time; time.sleep(0.3); sys.exit(3)'
    spec = ProcessSpec('crasher', (sys.executable, '-c', code))
    sink = io.StringIO()
    supervisor = Supervisor([spec], env=dict(os.environ), is_up=lambda name: True,
                            on_failure='restart', out=sink, err=sink)
    # Started, it counts as up; then it dies again and again until the supervisor gives up.
    outcome = supervisor.run(duration=60.0)
    assert outcome.reason == 'node_died'
    assert outcome.exit_code == 1
    assert outcome.restarts['crasher'] == 4
    assert 'gave up' in outcome.message


def test_supervisor_stops_when_every_finite_source_has_ended() -> None:
    def sleeper(seconds: float) -> tuple[str, ...]:
        return (sys.executable, '-c', f'import time; time.sleep({seconds})')

    specs = [ProcessSpec('node', sleeper(60)),
             ProcessSpec('short', sleeper(0.5), finite=True),
             ProcessSpec('long', sleeper(2.0), finite=True)]
    supervisor = Supervisor(specs, env=dict(os.environ), is_up=lambda name: True)
    start = time.monotonic()
    outcome = supervisor.run(duration=60.0)
    assert (outcome.reason, outcome.exit_code) == ('input_finished', 0)
    assert outcome.message == 'end of input (short, long finished)'
    assert time.monotonic() - start >= 2.0  # not at the end of the first one


def test_supervisor_waits_for_the_frames_still_in_flight_when_the_input_ends() -> None:
    def sleeper(seconds: float) -> tuple[str, ...]:
        return (sys.executable, '-c', f'import time; time.sleep({seconds})')

    specs = [ProcessSpec('node', sleeper(60)), ProcessSpec('source', sleeper(0.2), finite=True)]
    for in_flight_s, timeout, said in ((1.5, 30.0, 'waiting for them'),
                                       (60.0, 1.0, 'stopping all the same')):
        sink = io.StringIO()
        first_asked: list[float] = []  # the supervisor asks once the source has ended

        def in_flight(first_asked: list[float] = first_asked, span: float = in_flight_s
                      ) -> bool:
            first_asked[:] = first_asked or [time.monotonic()]
            return time.monotonic() < first_asked[0] + span

        supervisor = Supervisor(specs, env=dict(os.environ), is_up=lambda name: True,
                                frames_in_flight=in_flight, settle_timeout=timeout,
                                out=sink, err=sink)
        outcome = supervisor.run(duration=60.0)
        waited = time.monotonic() - first_asked[0]  # stopping the node included
        assert (outcome.reason, outcome.exit_code) == ('input_finished', 0)
        assert min(in_flight_s, timeout) - 0.1 <= waited <= min(in_flight_s, timeout) + 5.0
        assert said in sink.getvalue(), sink.getvalue()
    # Nothing in flight: it stops at once, as before, and says nothing of it.
    sink = io.StringIO()
    supervisor = Supervisor(specs, env=dict(os.environ), is_up=lambda name: True,
                            frames_in_flight=lambda: False, out=sink, err=sink)
    assert supervisor.run(duration=60.0).reason == 'input_finished'
    assert 'in flight' not in sink.getvalue() and 'on their way' not in sink.getvalue()


def test_frames_are_in_flight_until_the_last_one_in_is_answered_or_answers_stop() -> None:
    from mocap_ros.tools.graph import JointStateProbe

    probe = JointStateProbe()
    assert not probe.frames_in_flight()  # nothing seen
    now = time.time_ns()
    old = 1_700_000_000_000_000_000
    for k in range(3):
        probe.add_input(old + k, now)
    assert probe.inputs == 3
    assert not probe.frames_in_flight()  # no joint state yet: no graph answering to wait for
    probe.add(old, now)
    assert probe.frames_in_flight()
    assert not probe.frames_in_flight(quiet_s=0.0)  # answers stopped: frames with nobody
    probe.add(old + 2, now)
    assert not probe.frames_in_flight()
    probe.add_input(old + 2, now)  # seen twice: one pair
    assert probe.inputs == 3


def test_supervisor_stop_policy_reports_the_dead_child() -> None:
    specs = [
        ProcessSpec('sleeper', (sys.executable, '-c', 'import time; time.sleep(60)')),
        ProcessSpec('crasher', (sys.executable, '-c', 'import time; time.sleep(0.5); exit(4)')),
    ]
    supervisor = Supervisor(specs, env=dict(os.environ), is_up=lambda name: True,
                            stop_timeout=2.0)
    outcome = supervisor.run(duration=60.0)
    assert (outcome.reason, outcome.failed, outcome.exit_code) == ('node_died', 'crasher', 1)
    assert 'exited with status 4' in outcome.message
    assert supervisor.pid('sleeper') is None  # stopped with the rest


def test_supervisor_escalates_sigint_to_sigterm_then_sigkill() -> None:
    ignores_sigint = ('import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); '
                      'print("ready", flush=True); time.sleep(60)')
    ignores_both = ('import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); '
                    'signal.signal(signal.SIGTERM, signal.SIG_IGN); print("ready", flush=True); '
                    'time.sleep(60)')
    specs = [ProcessSpec('polite', (sys.executable, '-c', ignores_sigint)),
             ProcessSpec('stubborn', (sys.executable, '-c', ignores_both))]
    supervisor = Supervisor(specs, env=dict(os.environ), is_up=lambda name: True,
                            stop_timeout=0.5)
    outcome = supervisor.run(duration=1.5)
    assert outcome.killed == ('stubborn',)  # SIGTERM stopped the other one
    assert supervisor.pid('polite') is None and supervisor.pid('stubborn') is None


@pytest.mark.parametrize('second', ['SIGINT', 'SIGTERM'])
def test_a_second_stop_request_spares_the_recorder(second: str) -> None:
    # A node that takes 1 s to stop after SIGINT, and a recorder that takes 0.6 s to close.
    slow_stop = ('import signal, sys, time\n'
                 'def stop(*_): time.sleep({}); sys.exit(0)\n'
                 'signal.signal(signal.SIGINT, stop); print("ready", flush=True); '
                 'time.sleep(60)')
    specs = [ProcessSpec('node', (sys.executable, '-c', slow_stop.format(1.0))),
             ProcessSpec('recorder', (sys.executable, '-c', slow_stop.format(0.6)), stage=0,
                         finishes_when_forced=True)]
    log = io.StringIO()
    supervisor = Supervisor(specs, env=dict(os.environ), is_up=lambda name: True,
                            stop_timeout=5.0, out=log, err=log)
    stopped_at: list[float] = []

    def stop_twice() -> None:
        # Once both have their handler: under load a child not yet "ready" at a fixed 1 s
        # died of the first SIGINT at once, and there was nothing left to kill.
        deadline = time.monotonic() + 20.0
        while log.getvalue().count('ready') < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        stopped_at.append(time.monotonic())
        supervisor.request_stop('SIGINT')
        time.sleep(0.3)
        supervisor.request_stop(second)

    stopper = threading.Thread(target=stop_twice)
    stopper.start()
    outcome = supervisor.run(duration=30.0)
    elapsed = time.monotonic() - stopped_at[0]
    stopper.join()
    if second == 'SIGINT':  # ignored: every child stops in its own time (1 s, then 0.6 s)
        assert outcome.killed == () and not supervisor.stop_forced
        assert 'SIGINT again while stopping: ignored' in log.getvalue()
        assert elapsed >= 1.5
    else:  # the node is killed at once, the recorder still closes its bag
        assert outcome.killed == ('node',) and supervisor.stop_forced
        assert elapsed < 1.5


@pytest.mark.skipif(DUMP_STACKS_SIGNAL is None, reason='no SIGUSR1 on this platform')
def test_a_child_that_does_not_stop_is_asked_for_its_stacks_before_the_kill() -> None:
    hangs = ('import faulthandler, signal, sys, time; '
             f'faulthandler.register({int(DUMP_STACKS_SIGNAL or 0)}, all_threads=True); '
             'signal.signal(signal.SIGINT, signal.SIG_IGN); '
             'signal.signal(signal.SIGTERM, signal.SIG_IGN)\n'
             'def stuck_in_shutdown():\n'
             '    time.sleep(60)\n'
             'print("ready", flush=True); stuck_in_shutdown()')
    log = io.StringIO()
    supervisor = Supervisor([ProcessSpec('stubborn', (sys.executable, '-c', hangs))],
                            env=dict(os.environ), is_up=lambda name: True, stop_timeout=0.5,
                            out=log, err=log)
    outcome = supervisor.run(duration=1.0)
    assert outcome.killed == ('stubborn',)
    text = log.getvalue()
    assert re.search(r'\[stubborn\].*line \d+ in stuck_in_shutdown', text), text


@pytest.mark.dds
@pytest.mark.skipif(DUMP_STACKS_SIGNAL is None, reason='no SIGUSR1 on this platform')
def test_a_node_process_writes_its_stacks_on_the_dump_signal_and_runs_on(tmp_path) -> None:
    script = tmp_path / 'node.py'
    script.write_text(
        'import rclpy.node\n'
        'from mocap_ros.ros.runner import run_node\n'
        'class Idle(rclpy.node.Node):\n'
        '    def __init__(self):\n'
        '        super().__init__("idle_for_stacks")\n'
        '        self.create_timer(0.2, lambda: print("tick", flush=True))\n'
        'raise SystemExit(run_node(Idle))\n', encoding='utf-8')
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == 'tick'
        assert DUMP_STACKS_SIGNAL is not None
        proc.send_signal(DUMP_STACKS_SIGNAL)
        assert proc.stdout.readline().strip() == 'tick'  # still running
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert 'Current thread' in err and 'in spin' in err, err


# -- over DDS, stand-in nodes ----------------------------------------------------------------


@pytest.mark.dds
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_graph_comes_up_forwards_logs_and_stops_cleanly(graph_factory, sig) -> None:
    graph = graph_factory()
    graph.wait_for(r'\[graph\] all nodes up: stereo_driver, disparity, attention, '
                   r'model_scaler, pose_generator')
    graph.wait_for(r'\[graph\] joint_states \d+\.\d fps, latency p50')
    pids = [graph.pid_of(name) for name in gs.NODE_NAMES]
    graph.proc.send_signal(sig)
    assert graph.wait() == 0, graph.text
    text = graph.text
    for name in gs.NODE_NAMES:
        assert f'[{name}] fake {name} stdout line' in text  # stdout forwarded
        assert re.search(rf'\[{name}\] \[INFO\] .*fake {name} up', text)  # stderr forwarded
    assert f'stopped by {sig.name}' in text
    assert 'killed after the stop timeout' not in text
    assert re.search(r'summary: .*joint_states: \d+ messages', text)
    for pid in pids:
        assert not Path(f'/proc/{pid}').exists() or _is_zombie(pid)


def _is_zombie(pid: int) -> bool:
    try:
        return Path(f'/proc/{pid}/stat').read_text().split()[2] == 'Z'
    except OSError:
        return True


def _tcp_listening_inodes() -> set[str]:
    inodes = set()
    for table in ('/proc/net/tcp', '/proc/net/tcp6'):
        try:
            rows = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            fields = row.split()
            if fields[3] == '0A':  # LISTEN
                inodes.add(fields[9])
    return inodes


def _socket_inodes(pid: int) -> set[str]:
    inodes = set()
    for fd in Path(f'/proc/{pid}/fd').iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith('socket:['):
            inodes.add(target[8:-1])
    return inodes


@pytest.mark.dds
def test_graph_uses_the_domain_id_localhost_only_and_listens_on_no_tcp_port(
        graph_factory) -> None:
    domain = (int(os.environ.get('ROS_DOMAIN_ID', '0')) + 1) % 100 + 100
    graph = graph_factory('--nodes', 'pose_generator', '--domain-id', str(domain))
    graph.wait_for(r'\[graph\] all nodes up')
    graph.wait_for(rf'fake pose_generator up \(domain {domain}, discovery LOCALHOST\)')
    listening = _tcp_listening_inodes()
    for pid in (graph.proc.pid, graph.pid_of('pose_generator')):
        assert not _socket_inodes(pid) & listening, f'process {pid} listens on a TCP port'
    graph.proc.send_signal(signal.SIGINT)
    assert graph.wait() == 0


@pytest.mark.dds
def test_graph_stops_nonzero_when_a_node_dies(graph_factory) -> None:
    graph = graph_factory()
    graph.wait_for(r'\[graph\] all nodes up')
    os.kill(graph.pid_of('attention'), signal.SIGKILL)
    assert graph.wait() == 1
    assert '[graph] error: attention was killed by SIGKILL' in graph.text


@pytest.mark.dds
@pytest.mark.parametrize('fake', FAKE_AND_REAL)
def test_graph_restarts_a_dead_node_and_joint_states_resume(graph_factory, fake) -> None:
    import rclpy
    from ros_harness import spin_until
    from sensor_msgs.msg import JointState

    from mocap_ros.ros.qos import RESULT_QOS

    graph = graph_factory('--on-failure', 'restart', fake=fake)
    graph.wait_for(r'\[graph\] all nodes up', timeout=90.0)
    rclpy.init()
    try:
        node = rclpy.create_node('restart_probe')
        # (capture stamp, arrival), both wall-clock ns: frames captured after the kill can only
        # have been processed by the restarted pose_generator.
        arrivals: list[tuple[int, int]] = []
        node.create_subscription(
            JointState, '/upper_body/joint_states',
            lambda msg: arrivals.append((msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
                                         time.time_ns())), RESULT_QOS)
        assert spin_until(node, lambda: len(arrivals) >= 10, timeout=60.0)
        killed_at = time.time_ns()
        os.kill(graph.pid_of('pose_generator'), signal.SIGKILL)

        def after_kill() -> list[tuple[int, int]]:
            return [a for a in arrivals if a[0] > killed_at]

        assert spin_until(node, lambda: len(after_kill()) >= 10, timeout=60.0), graph.text
        print(f'joint states resumed {(after_kill()[0][1] - killed_at) / 1e9:.2f} s after the '
              'kill')
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    assert graph.proc.poll() is None  # still running under `restart`
    graph.wait_for(r'restarting pose_generator \(restart 1\)')
    graph.proc.send_signal(signal.SIGINT)
    assert graph.wait() == 0
    assert 'restarts: pose_generator 1' in graph.text


@pytest.mark.dds
def test_graph_fails_when_a_node_cannot_start(graph_factory, tmp_path: Path) -> None:
    params = tmp_path / 'broken.yaml'
    params.write_text('disparity:\n  ros__parameters:\n    fail_at_start: true\n')
    graph = graph_factory('--params-file', str(params), '--on-failure', 'restart')
    assert graph.wait() == 1
    assert '[graph] error: disparity exited with status 1' in graph.text
    assert '[disparity] error: disparity: fail_at_start is set' in graph.text


@pytest.mark.dds
@pytest.mark.parametrize(
    ('selection', 'expected', 'from_elsewhere'),
    [
        (['--nodes', 'model_scaler,pose_generator'], ['model_scaler', 'pose_generator'],
         '/mocap/head, /mocap/left_hand, /mocap/right_hand'),
        (['--split', 'camera'], ['stereo_driver', 'disparity'], None),
        (['--split', 'body'], ['attention', 'model_scaler', 'pose_generator'],
         '/stereo/confidence, /stereo/disparity, /stereo/left/camera_info, '
         '/stereo/left/image_rect'),
    ],
)
def test_graph_runs_a_subset_of_nodes(graph_factory, selection, expected, from_elsewhere) -> None:
    graph = graph_factory(*selection, '--duration', '1')
    assert graph.wait() == 0, graph.text
    started = re.findall(r'\[graph\] started (\w+) ', graph.text)
    assert sorted(started) == sorted(expected)
    if from_elsewhere:
        assert f'expecting from elsewhere (another host or source): {from_elsewhere}' in graph.text
    else:
        assert 'expecting from elsewhere' not in graph.text


@pytest.mark.dds
def test_remapped_topics_carry_a_camera_drivers_frames_to_the_joint_states(graph_factory) -> None:
    """A camera driver of its own publishes under other names; the graph's nodes take its
    topic through --remap and publish the joint states under a new name, which the graph's
    report follows."""
    camera_info = '/cam/left/camera_info'
    env = {**os.environ, 'PYTHONPATH': os.pathsep.join([str(REPO / 'test'),
                                                        os.environ.get('PYTHONPATH', '')])}
    camera = subprocess.Popen(
        [sys.executable, '-m', 'fake_nodes.stereo_driver', '--ros-args', '-r',
         '__node:=stereo_driver', '-r', f'/stereo/left/camera_info:={camera_info}'],
        cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        graph = graph_factory('--nodes', 'disparity,attention,model_scaler,pose_generator',
                              '--remap', f'/stereo/left/camera_info:={camera_info}',
                              '--remap', '/upper_body/joint_states:=/robot/targets',
                              '--duration', '10')
        graph.wait_for(r'\[graph\] joint_states [1-9]\d*\.\d fps', timeout=60.0)
        assert graph.wait() == 0, graph.text
        assert f'expecting from elsewhere (another host or source): {camera_info}' in graph.text
    finally:
        camera.send_signal(signal.SIGINT)
        camera.wait(timeout=10.0)


@pytest.mark.dds
def test_graph_stops_cleanly_at_the_end_of_a_finite_source(graph_factory, tmp_path) -> None:
    params = tmp_path / 'short.yaml'
    params.write_text('stereo_driver:\n  ros__parameters:\n    max_frames: 30\n')
    # A video source ends: the driver exits 0, the graph stops with status 0.
    video = tmp_path / 'clip.avi'
    video.write_bytes(b'')
    graph = graph_factory('--source', 'video', '--video', str(video), '--params-file', str(params))
    assert graph.wait() == 0, graph.text
    assert 'end of input (stereo_driver finished)' in graph.text


def _points_bag(path: Path, frames: int, ros1: bool = False) -> None:
    """A rosbag2 (or, with ``ros1``, a ROS 1 bag file) of points and their truth."""
    from rosbags.rosbag1 import Writer as Ros1Writer
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_JAZZY)
    point_t = store.types['geometry_msgs/msg/PointStamped']
    header_t = store.types['std_msgs/msg/Header']
    time_t = store.types['builtin_interfaces/msg/Time']
    vec_t = store.types['geometry_msgs/msg/Point']
    start = 1_700_000_000_000_000_000
    writer = Ros1Writer(path) if ros1 else Writer(path, version=9,
                                                  storage_plugin=StoragePlugin.MCAP)
    with writer:
        topics = ['/mocap/head', '/mocap/left_hand', '/mocap/right_hand', '/ground_truth/head']
        conns = {t: writer.add_connection(t, 'geometry_msgs/msg/PointStamped', typestore=store)
                 for t in topics}
        for k in range(frames):
            ns = start + k * 33_333_333
            stamp = time_t(sec=ns // 10**9, nanosec=ns % 10**9)
            fields = {'seq': k} if ros1 else {}
            msg = point_t(header=header_t(stamp=stamp, frame_id='left', **fields),
                          point=vec_t(x=0.0, y=-0.2, z=1.5))
            data = (store.serialize_ros1 if ros1 else store.serialize_cdr)(
                msg, 'geometry_msgs/msg/PointStamped')
            for topic in topics:
                writer.write(conns[topic], ns, data)


def test_a_bag_of_points_and_images_says_which_it_replays(tmp_path: Path) -> None:
    """A recording with --record-images holds both; its points go to the pose nodes alone,
    and the run says how to put its images through the vision nodes instead."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from mocap_ros.tools.graph import build_parser, plan_run

    store = get_typestore(Stores.ROS2_JAZZY)
    bag = tmp_path / 'both'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, kind in (('/mocap/head', 'geometry_msgs/msg/PointStamped'),
                            ('/stereo/left/image_raw', 'sensor_msgs/msg/Image'),
                            ('/stereo/right/image_raw', 'sensor_msgs/msg/Image')):
            writer.add_connection(topic, kind, typestore=store)
    plan = plan_run(build_parser().parse_args(['--bag', str(bag)]))
    assert [p.name for p in plan.processes if p.name != 'bag_player'] == \
        ['model_scaler', 'pose_generator']
    assert any('the bag holds /mocap/* points and stereo images' in n and '--nodes stereo_driver,'
               in n for n in plan.notes), plan.notes
    every = plan_run(build_parser().parse_args(
        ['--bag', str(bag), '--nodes', 'stereo_driver,disparity,attention,model_scaler,'
         'pose_generator']))
    assert 'stereo_driver' in [p.name for p in every.processes]
    assert not any('points and stereo images' in n for n in every.notes)
    _points_bag(tmp_path / 'points', frames=2)  # points alone: nothing to say
    alone = plan_run(build_parser().parse_args(['--bag', str(tmp_path / 'points')]))
    assert not any('points and stereo images' in n for n in alone.notes)


@pytest.mark.dds
def test_graph_replays_a_bag_of_points_through_the_body_nodes(graph_factory, tmp_path) -> None:
    from rosbags.highlevel import AnyReader

    bag, out = tmp_path / 'points', tmp_path / 'out'
    _points_bag(bag, frames=60)
    graph = graph_factory('--source', 'bag', '--bag', str(bag), '--record', str(out))
    assert graph.wait() == 0, graph.text
    started = re.findall(r'\[graph\] started (\w+) ', graph.text)
    assert started == ['recorder', 'model_scaler', 'pose_generator', 'bag_player']
    assert 'end of input (bag_player finished)' in graph.text
    with AnyReader([out]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        stamps = sorted(
            reader.deserialize(raw, c.msgtype).header.stamp.sec * 10**9
            + reader.deserialize(raw, c.msgtype).header.stamp.nanosec
            for c, _, raw in reader.messages()
            if c.topic == '/upper_body/joint_states'
        )
    assert counts['/mocap/head'] == 60
    assert counts['/ground_truth/head'] == 60
    assert counts['/upper_body/joint_states'] == 60
    assert stamps[0] == 1_700_000_000_000_000_000  # original stamps carried through


@pytest.mark.dds
@pytest.mark.skipif(bool(REAL_NODES_MISSING), reason='needs the real nodes')
@pytest.mark.parametrize('kind', ['rosbag2', 'ros1'])
def test_a_namespaced_graph_replays_and_scores_a_bag_with_ground_truth(graph_factory, tmp_path,
                                                                      kind: str) -> None:
    """Also a ROS 1 bag: its messages were published as ROS 1 bytes, unreadable in ROS 2."""
    from rosbags.highlevel import AnyReader

    from mocap_ros.tools.eval import main as eval_main

    bag = tmp_path / ('points.bag' if kind == 'ros1' else 'points')
    out = tmp_path / 'out'
    _points_bag(bag, frames=40, ros1=kind == 'ros1')
    graph = graph_factory('--source', 'bag', '--bag', str(bag), '--record', str(out),
                          '--namespace', '/cam2', fake=False)
    assert graph.wait() == 0, graph.text
    with AnyReader([out]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    # Read from the bag under its own names, played and recorded under the namespace.
    assert counts.get('/cam2/ground_truth/head') == 40, counts
    assert counts.get('/cam2/upper_body/joint_states') == 40, counts
    assert not any(t.startswith(('/mocap', '/upper_body', '/ground_truth')) for t in counts)
    assert eval_main([str(out), '--namespace', '/cam2', '--no-collisions']) == 0
    # /diagnostics is shared by every graph of the domain: its statuses name the namespace.
    with AnyReader([out]) as reader:
        names = {status.name for c, _, raw in reader.messages()
                 if c.topic == '/diagnostics'
                 for status in reader.deserialize(raw, c.msgtype).status}
    assert 'cam2/pose_generator: pose' in names and not any(
        name.startswith('pose_generator') for name in names), names


@pytest.mark.dds
def test_a_stalled_bag_player_loses_no_frame(graph_factory, tmp_path) -> None:
    """A player stopped for 0.6 s (18 frames) goes on at the recorded spacing: catching up in a
    burst overflowed the pose generator's input queue (depth 10) and lost the oldest frames."""
    from rosbags.highlevel import AnyReader

    bag, out = tmp_path / 'points', tmp_path / 'out'
    _points_bag(bag, frames=90)
    graph = graph_factory('--source', 'bag', '--bag', str(bag), '--record', str(out))
    graph.wait_for(r'\[bag_player\] playing ')
    time.sleep(0.5)
    player = graph.pid_of('bag_player')
    os.kill(player, signal.SIGSTOP)
    try:
        time.sleep(0.6)
    finally:
        os.kill(player, signal.SIGCONT)
    assert graph.wait() == 0, graph.text
    assert re.search(r'fell \d+ ms behind the recorded timing', graph.text), graph.text
    with AnyReader([out]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts['/mocap/head'] == 90
    assert counts['/upper_body/joint_states'] == 90, graph.text


@pytest.mark.dds
@pytest.mark.skipif(bool(REAL_NODES_MISSING), reason='needs the real nodes')
def test_a_replay_faster_than_the_graph_loses_no_frame_with_the_replay_profile(
        graph_factory) -> None:
    """A short bag played ten times too fast (300 fps of stereo images): with
    ``bags/replay_qos.yaml`` the graph falls behind (its queues hold 100 frames) instead of
    losing frames, and stops only once the frames in flight have come out. Attention's
    camera_info runs ahead of the disparity node's outputs by that node's lag: its former queue
    of 10 stamps dropped them."""
    from rosbags.highlevel import AnyReader

    from mocap_ros.tools.demo import bags_dir

    bag = bags_dir() / 'hands_near_body'
    with AnyReader([bag]) as reader:
        frames = next(c.msgcount for c in reader.connections
                      if c.topic == '/stereo/left/image_raw')
    graph = graph_factory('--source', 'bag', '--bag', str(bag), '--rate', '10',
                          '--params-file', str(REPO / 'bags' / 'replay_qos.yaml'), fake=False)
    assert graph.wait(timeout=180) == 0, graph.text
    summary = re.search(r'summary: .*joint_states: (\d+) messages', graph.text)
    assert summary is not None, graph.text
    assert int(summary.group(1)) == frames, graph.text


def _stamps_by_topic(bag: Path) -> tuple[dict[str, list[int]], int]:
    """Header stamps per topic, and the number of messages (headerless ones too)."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list[int]] = {}
    total = 0
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            total += 1
            msg = reader.deserialize(raw, connection.msgtype)
            if hasattr(msg, 'header'):
                stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                out.setdefault(connection.topic, []).append(stamp)
    return out, total


@pytest.mark.dds
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_graph_record_keeps_the_last_frames_when_stopped(graph_factory, tmp_path, sig) -> None:
    from mcap_ros2.reader import read_ros2_messages

    out = tmp_path / 'run'
    graph = graph_factory('--record', str(out))
    # DDS takes a moment (sometimes seconds) to match the recorder with a new publisher.
    match = graph.wait_for(r'\[recorder\] .*recording /stereo/left/camera_info')
    start = graph.lines.index(match.string)
    deadline = time.monotonic() + 30.0
    while sum('[graph] joint_states' in line for line in graph.lines[start:]) < 2:
        assert time.monotonic() < deadline, graph.text
        time.sleep(0.1)
    graph.proc.send_signal(sig)
    assert graph.wait() == 0, graph.text
    stamps, total = _stamps_by_topic(out)
    inputs = sorted(stamps['/stereo/left/camera_info'])
    outputs = set(stamps['/upper_body/joint_states'])
    assert len(inputs) > 10
    # The source stops first and the recorder last: the frames in flight still reach the bag.
    assert set(inputs[-5:]) <= outputs
    assert sum(1 for _ in read_ros2_messages(str(out / 'run.mcap'))) == total
    assert re.search(r'\[recorder\] wrote \d+ messages', graph.text)


@pytest.mark.dds
# -- over DDS, the real nodes ----------------------------------------------------------------

@pytest.mark.dds
@pytest.mark.slow
@pytest.mark.skipif(bool(REAL_NODES_MISSING),
                    reason=f'real nodes not landed yet: {", ".join(REAL_NODES_MISSING)}')
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_real_graph_publishes_joint_states_and_stops_cleanly(graph_factory, sig) -> None:
    """The real nodes on the synthetic scene: up, joint states, clean stop."""
    graph = graph_factory(fake=False)
    graph.wait_for(r'\[graph\] all nodes up', timeout=90.0)
    graph.wait_for(r'\[graph\] joint_states \d+\.\d fps', timeout=60.0)
    graph.proc.send_signal(sig)
    assert graph.wait() == 0, graph.text
    assert 'killed after the stop timeout' not in graph.text, graph.text


# -- a graph split across two hosts: two network namespaces joined by a veth pair -------------


def _can_make_netns() -> bool:
    if os.geteuid() != 0 or shutil.which('ip') is None:
        return False
    name = f'mocapprobe{os.getpid()}'
    made = subprocess.run(['ip', 'netns', 'add', name], capture_output=True).returncode == 0
    if made:
        subprocess.run(['ip', 'netns', 'del', name], capture_output=True)
    return made


@pytest.fixture
def two_hosts():
    """Namespaces ``camera`` and ``body`` with addresses on one veth link; removed afterwards."""
    if not _can_make_netns():
        pytest.skip('needs root and `ip netns` to make network namespaces')
    tag = os.getpid() % 100000
    net = f'10.213.{tag % 250}'
    hosts = {'camera': (f'mocap{tag}c', f'{net}.1', f'mv{tag}c'),
             'body': (f'mocap{tag}b', f'{net}.2', f'mv{tag}b')}

    def ip(*args: str) -> None:
        subprocess.run(['ip', *args], check=True, capture_output=True)

    try:
        for ns, _, _ in hosts.values():
            ip('netns', 'add', ns)
        ip('link', 'add', hosts['camera'][2], 'type', 'veth', 'peer', 'name', hosts['body'][2])
        for ns, address, dev in hosts.values():
            ip('link', 'set', dev, 'netns', ns)
            ip('-n', ns, 'addr', 'add', f'{address}/24', 'dev', dev)
            ip('-n', ns, 'link', 'set', dev, 'up')
            ip('-n', ns, 'link', 'set', 'lo', 'up')
        yield {role: (ns, address) for role, (ns, address, _) in hosts.items()}
    finally:
        for ns, _, _ in hosts.values():
            subprocess.run(['ip', 'netns', 'del', ns], capture_output=True)


@pytest.mark.dds
@pytest.mark.slow
@pytest.mark.parametrize('fake', FAKE_AND_REAL)
def test_graph_split_across_two_hosts_delivers_joint_states(graph_factory, two_hosts,
                                                             fake) -> None:
    (camera_ns, camera_ip), (body_ns, body_ip) = two_hosts['camera'], two_hosts['body']
    # Each half is `mocap_graph --split ... --network` with the other host as its static peer.
    camera = graph_factory('--split', 'camera', '--network', fake=fake,
                           netns=camera_ns, peer=body_ip)
    body = graph_factory('--split', 'body', '--network', fake=fake, netns=body_ns,
                         peer=camera_ip)
    body.wait_for(r'\[graph\] all nodes up', timeout=90.0)
    camera.wait_for(r'\[graph\] all nodes up', timeout=90.0)
    body.wait_for(r'\[graph\] joint_states \d+\.\d fps', timeout=60.0)
    for half in (body, camera):
        half.proc.send_signal(signal.SIGINT)
    assert body.wait() == 0, body.text
    assert camera.wait() == 0, camera.text
    assert 'discovery SUBNET' in body.text
    assert re.search(r'summary: .*joint_states: \d+ messages', body.text)


@pytest.mark.parametrize('key, fqn, applies', [
    ('model_scaler', '/model_scaler', True),
    ('model_scaler', '/cam2/model_scaler', False),  # rcl reads a bare key as absolute
    ('/**/model_scaler', '/cam2/model_scaler', True),
    ('/**/model_scaler', '/model_scaler', True),
    ('/*/model_scaler', '/lab/cam2/model_scaler', False),
    ('/**', '/lab/cam2/attention', True),
    ('**', '/attention', True),
    ('/cam2/model_scaler', '/cam3/model_scaler', False),
])
def test_a_params_file_section_applies_as_rcl_applies_it(key: str, fqn: str,
                                                        applies: bool) -> None:
    assert gs.section_applies(key, fqn) is applies


def test_a_params_file_section_no_node_of_a_namespaced_graph_is_named_is_pointed_out(
        tmp_path: Path) -> None:
    """The README's rig file under --namespace /cam2: its `model_scaler:` section was ignored
    by rcl without a word, and the node ran with a camera 1.0 m high instead of 1.5."""
    from mocap_ros.tools.graph import build_parser, node_params, plan_run

    rig = tmp_path / 'rig.yaml'
    rig.write_text('/**:\n  ros__parameters:\n    camera_pitch_rad: 0.2\n'
                   'model_scaler:\n  ros__parameters:\n    camera_height_m: 1.5\n')
    options = ['--params-file', str(rig)]
    assert not [n for n in plan_run(build_parser().parse_args(options)).notes if 'rig' in n]
    args = build_parser().parse_args([*options, '--namespace', '/cam2'])
    notes = [note for note in plan_run(args).notes if str(rig) in note]
    assert len(notes) == 1 and "'model_scaler'" in notes[0] and '/cam2/model_scaler' in notes[0]
    assert node_params(args, 'model_scaler')['camera_height_m'] == 1.0  # the package's
    assert node_params(args, 'model_scaler')['camera_pitch_rad'] == 0.2
    rig.write_text('/**/model_scaler:\n  ros__parameters:\n    camera_height_m: 1.5\n')
    assert not [note for note in plan_run(args).notes if str(rig) in note]
    assert node_params(args, 'model_scaler')['camera_height_m'] == 1.5


def test_fps_sets_the_playing_rate_of_a_video(tmp_path: Path) -> None:
    """A video played at its file's rate whatever --fps said."""
    from mocap_ros.tools.graph import build_parser, plan_run

    video = tmp_path / 'left.mp4'
    video.write_bytes(b'')
    plan = plan_run(build_parser().parse_args(['--video', str(video), '--fps', '5']))
    driver = next(p for p in plan.processes if p.name == 'stereo_driver')
    assert 'rate:=5.0' in driver.argv and not any(a.startswith('fps:=') for a in driver.argv)


def test_the_report_says_once_that_joint_states_stopped_then_every_ten_seconds() -> None:
    """A replay winding down after its source ended said "none in the last second" three or
    four times before its summary."""
    from types import SimpleNamespace

    from mocap_ros.tools.graph import _report_loop

    counts = iter([0, 30, 30, 0, 0, 0, *[0] * 8, 30])  # one count per second
    said: list[str] = []

    class Periods:
        """The done event: not set for 15 report periods, then set."""

        remaining = 15

        def wait(self, _: float) -> bool:
            self.remaining -= 1
            return self.remaining < 0

    probe = SimpleNamespace(stats=SimpleNamespace(window=lambda: (next(counts), [])))
    supervisor = SimpleNamespace(say=said.append)
    _report_loop(supervisor, probe, Periods())  # type: ignore[arg-type]
    assert [line for line in said if 'none' in line] == [
        'joint_states: none for 1 s', 'joint_states: none for 10 s']
    assert said[-1].startswith('joint_states 30.0 fps')


def test_a_live_source_being_recorded_waits_for_the_recorder(tmp_path: Path) -> None:
    """The synthetic scene (or a camera) with --record: its first 2 s had been posed while the
    recorder was not yet subscribed to their images and camera_info."""
    from mocap_ros.ros.subscriber_gate import parse_wanted
    from mocap_ros.tools.graph import build_parser, plan_run

    def wanted(options: list[str]) -> dict[str, int]:
        plan = plan_run(build_parser().parse_args(options))
        driver = next(p for p in plan.processes if p.name == 'stereo_driver')
        values = [a.partition(':=')[2] for a in driver.argv
                  if a.startswith('wait_for_subscribers:=')]
        return parse_wanted(values[0]) if values else {}

    assert wanted([]) == {}  # live, not recorded: at once
    recorded = wanted(['--record', str(tmp_path / 'run')])
    # The disparity node and the recorder on the left camera_info, at least.
    assert recorded['/stereo/left/camera_info'] >= 2, recorded


@pytest.mark.parametrize('domain', ['abc', '300'])
def test_a_bad_domain_in_the_environment_is_a_usage_error(domain: str, capsys,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """It had ended in a 20-line traceback from rclpy (abc), or in Fast DDS's own two lines
    and exit 1 (300)."""
    monkeypatch.setenv('ROS_DOMAIN_ID', domain)
    assert graph_main([*FAKE, '--duration', '1']) == 2
    err = capsys.readouterr().err
    assert f"ROS_DOMAIN_ID '{domain}' is not a domain id within 0..232" in err
    assert len(err.strip().splitlines()) == 1


def test_ros_that_cannot_start_is_one_line(tmp_path: Path) -> None:
    """An unwritable log directory (or no HOME): a traceback from the graph's own probe."""
    env = {**os.environ, 'ROS_LOG_DIR': '/proc/no_such_dir', 'ROS_DOMAIN_ID': '74'}
    result = subprocess.run([sys.executable, '-m', 'mocap_ros.tools.graph', '--duration', '1'],
                            env=env, capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 1, result.stderr
    assert 'Traceback' not in result.stderr
    assert 'mocap_graph: error: ROS cannot start here: failed to initialize logging' in \
        result.stderr


def test_a_missing_fast_dds_profile_is_pointed_out(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """Fast DDS had run on its defaults (images dropped), saying so only in its own lines."""
    from mocap_ros.tools.graph import build_parser, plan_run

    monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', str(tmp_path / 'gone.xml'))
    notes = plan_run(build_parser().parse_args([])).notes
    assert any('gone.xml is not a file: Fast DDS runs on its defaults' in n for n in notes), notes
    monkeypatch.delenv('FASTRTPS_DEFAULT_PROFILES_FILE')
    assert not any('FASTRTPS' in n for n in plan_run(build_parser().parse_args([])).notes)
