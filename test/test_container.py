"""mocap_container: several nodes in one process, and ``mocap_graph --container``.

The command line is split into each node's own ``--ros-args``; a mistake is one line and
status 2, a node that cannot start one line naming it and status 1. Over DDS, a committed bag
replayed through the container gives every frame (the last ones too: a finite source's end
lets the other nodes drain first) with the accuracy of the separate-process graph.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from test_regression import REGRESSION_FPS

from mocap_ros.nodes.disparity import DisparityNode
from mocap_ros.nodes.model_scaler import ModelScalerNode
from mocap_ros.ros.container import (
    NO_INTRA_PROCESS,
    ContainerUsageError,
    NodeEntry,
    parse_container_argv,
    resolve_node_class,
)
from mocap_ros.tools import graph
from mocap_ros.tools.demo import bags_dir, compare_golden, evaluate_replay, golden_record, replay

REPO = Path(__file__).resolve().parent.parent


def _container(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', graph.gs.CONTAINER_MODULE, *args], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, 'PYTHONUNBUFFERED': '1'})


# -- command line -------------------------------------------------------------------------


def test_each_node_gets_its_own_ros_args_and_the_rest_are_global() -> None:
    global_args, entries = parse_container_argv([
        '--ros-args', '--log-level', 'warn', '--',
        '--node', 'stereo_driver', '--ros-args', '-r', '__node:=cam', '-p', 'fps:=15.0', '--',
        '--node', 'mocap_ros.nodes.disparity:DisparityNode', '--ros-args', '-p', 'a:=1',
        '--ros-args', '-p', 'b:=2',
        '--node', 'attention',
    ])
    assert global_args == ['--ros-args', '--log-level', 'warn']
    assert [e.target for e in entries] == ['stereo_driver',
                                           'mocap_ros.nodes.disparity:DisparityNode', 'attention']
    assert entries[0].ros_args == ['--ros-args', '-r', '__node:=cam', '-p', 'fps:=15.0']
    # A second section of the same node continues the first; --node also ends a section.
    assert entries[1].ros_args == ['--ros-args', '-p', 'a:=1', '-p', 'b:=2']
    assert entries[2].ros_args == []
    assert [e.label for e in entries] == ['cam', 'mocap_ros.nodes.disparity:DisparityNode',
                                          'attention']


@pytest.mark.parametrize(('argv', 'message'), [
    ([], 'no --node'),
    (['--ros-args', '-p', 'a:=1'], 'no --node'),
    (['--node'], '--node needs'),
    (['--node', '--ros-args'], '--node needs'),
    (['--node', 'disparity', 'extra'], "unexpected argument 'extra'"),
])
def test_command_line_mistakes_are_refused(argv: list[str], message: str) -> None:
    with pytest.raises(ContainerUsageError, match=message):
        parse_container_argv(argv)


def test_nodes_are_found_by_name_module_or_class() -> None:
    assert resolve_node_class('disparity') is DisparityNode
    assert resolve_node_class('mocap_ros.nodes.model_scaler') is ModelScalerNode
    assert resolve_node_class('mocap_ros.nodes.disparity:DisparityNode') is DisparityNode
    with pytest.raises(ContainerUsageError, match='cannot import node module'):
        resolve_node_class('no_such_node')
    with pytest.raises(ContainerUsageError, match='has no node class NODE_CLASS'):
        resolve_node_class('mocap_ros.core.face')
    with pytest.raises(ContainerUsageError, match='has no node class FaceDetector'):
        resolve_node_class('mocap_ros.core.face:FaceDetector')  # a class, but not a node


def test_label_is_the_remapped_node_name() -> None:
    assert NodeEntry('disparity', ['--ros-args', '--remap', '__node:=left_disp']).label == \
        'left_disp'
    assert NodeEntry('disparity', ['--ros-args', '-r', 'image:=other']).label == 'disparity'


def test_usage_mistake_is_one_line_and_status_2() -> None:
    result = _container('--node', 'no_such_node')
    assert result.returncode == 2, result.stderr
    lines = result.stderr.splitlines()
    assert lines[0].startswith('usage: mocap_container')
    assert lines[-1].startswith('error: cannot import node module mocap_ros.nodes.no_such_node')
    assert 'Traceback' not in result.stderr


def test_help_describes_the_node_arguments() -> None:
    result = _container('--help')
    assert result.returncode == 0
    assert 'NODE_CLASS' in result.stdout and '--ros-args' in result.stdout


# -- mocap_graph --container ----------------------------------------------------------------


def test_graph_plan_puts_the_nodes_in_one_process_and_keeps_the_recorder_apart(
        tmp_path: Path) -> None:
    bag = bags_dir() / 'slow_wave'
    args = graph.build_parser().parse_args(
        ['--container', '--source', 'bag', '--bag', str(bag), '--record', str(tmp_path / 'rec')])
    plan = graph.plan_run(args)
    names = [p.name for p in plan.processes]
    # The ground truth is played by the bag player, a process of its own like the recorder.
    assert names == ['recorder', graph.gs.CONTAINER_NAME, 'bag_player']
    container = plan.processes[1]
    argv = list(container.argv)
    modules = [argv[i + 1] for i, token in enumerate(argv) if token == '--node']
    assert modules == [f'mocap_ros.nodes.{name}' for name in graph.gs.NODE_NAMES]
    # Each node keeps its own name, configuration and the replay's parameters.
    for name in graph.gs.NODE_NAMES:
        assert f'__node:={name}' in argv
        assert any(token.endswith(f'config/{name}.yaml') for token in argv)
    assert any(token.startswith('source:=') for token in argv)
    # It holds the source: up with its last node, stopped first, finite with the bag.
    assert container.node_name == 'pose_generator'
    assert container.stage == 2 and container.finite
    assert NO_INTRA_PROCESS not in argv


def test_graph_passes_no_intra_process_to_the_container_only() -> None:
    args = graph.build_parser().parse_args(['--container', '--no-intra-process'])
    (container,) = graph.plan_run(args).processes
    assert list(container.argv[:4]) == [sys.executable, '-m', graph.gs.CONTAINER_MODULE,
                                        NO_INTRA_PROCESS]
    with pytest.raises(graph.UsageError, match='--container only'):
        graph.plan_run(graph.build_parser().parse_args(['--no-intra-process']))


def test_graph_container_of_the_body_half(tmp_path: Path) -> None:
    plan = graph.plan_run(graph.build_parser().parse_args(['--container', '--split', 'body']))
    (container,) = plan.processes
    modules = [container.argv[i + 1] for i, t in enumerate(container.argv) if t == '--node']
    assert modules == [f'mocap_ros.nodes.{n}' for n in ('attention', 'model_scaler',
                                                       'pose_generator')]
    assert container.stage == 1 and not container.finite


# -- over DDS -------------------------------------------------------------------------------


@pytest.mark.dds
def test_a_node_that_cannot_start_stops_the_container_naming_it(tmp_path: Path) -> None:
    missing = tmp_path / 'missing.avi'
    result = _container('--node', 'model_scaler',
                        '--node', 'stereo_driver', '--ros-args', '-r', '__node:=cam',
                        '-p', 'source:=video', '-p', f'left_video:={missing}')
    assert result.returncode == 1, result.stderr
    errors = [line for line in result.stderr.splitlines() if 'error' in line.lower()]
    assert len(errors) == 1 and errors[0].startswith('error: cam: '), result.stderr
    assert 'Traceback' not in result.stderr


@pytest.mark.dds
@pytest.mark.slow
@pytest.mark.serial
def test_bag_replay_through_the_container_matches_the_separate_processes(
        tmp_path: Path) -> None:
    name = 'slow_wave'
    bag = bags_dir() / name
    out = tmp_path / 'run'
    result = replay(bag, out, fps=REGRESSION_FPS, capture=True, timeout=240.0,
                    extra=['--container'])
    assert result.returncode == 0, f'{result.stdout[-3000:]}\n{result.stderr[-3000:]}'
    metrics = evaluate_replay(bag, out)
    # Every frame, the last ones included: the driver's end waits for the others to drain.
    assert metrics['frames']['out'] == metrics['frames']['in'] > 0, metrics['frames']
    golden = json.loads((bags_dir() / 'golden' / f'{name}.json').read_text(encoding='utf-8'))
    assert compare_golden(golden, golden_record(bag, out, metrics)) == []
    assert metrics['limit_violations'] == 0 and metrics['collisions'] == 0
    # The images stayed in the process: no other process subscribes to them.
    output = result.stdout + result.stderr  # the nodes log to stderr
    handed = re.search(r'(\d+) messages handed over within the process', output)
    assert handed is not None, output[-3000:]
    assert int(handed.group(1)) >= 5 * metrics['frames']['in']


@pytest.mark.dds
@pytest.mark.slow
def test_graph_restarts_a_dead_container_and_joint_states_resume() -> None:
    """``--on-failure restart`` applies to the container as to any node process."""
    import signal
    import time

    import rclpy
    from ros_harness import spin_until
    from sensor_msgs.msg import JointState
    from test_graph import Graph

    from mocap_ros.ros.qos import RESULT_QOS

    run = Graph('--container', '--on-failure', 'restart', fake=False)
    try:
        run.wait_for(r'\[graph\] all nodes up', timeout=90.0)
        rclpy.init()
        try:
            node = rclpy.create_node('container_restart_probe')
            stamps: list[int] = []
            node.create_subscription(
                JointState, '/upper_body/joint_states',
                lambda msg: stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec),
                RESULT_QOS)
            assert spin_until(node, lambda: len(stamps) >= 10, timeout=60.0), run.text
            killed_at = time.time_ns()
            os.kill(run.pid_of(graph.gs.CONTAINER_NAME), signal.SIGKILL)
            # Frames captured after the kill come from the restarted container only.
            assert spin_until(node, lambda: sum(s > killed_at for s in stamps) >= 10,
                              timeout=90.0), run.text
            node.destroy_node()
        finally:
            rclpy.try_shutdown()
        assert run.proc.poll() is None  # still running under `restart`
        run.wait_for(r'restarting container \(restart 1\)')
    finally:
        run.close()
    assert run.proc.returncode == 0, run.text
    assert 'restarts: container 1' in run.text
