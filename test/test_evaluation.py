"""Evaluation metrics on arrays with known errors, and mocap_eval on small generated bags."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mocap_ros.core.body_model import (
    JOINT_NAMES,
    R_CAMERA_BODY_FACING,
    angles_to_joint_positions,
    arm_forward_kinematics,
    load_body_model,
    rest_angles,
)
from mocap_ros.core.evaluation import (
    Stats,
    Stream,
    evaluate,
    joint_angle_errors,
    match_stamps,
    quaternion_matrix,
    scale_at,
    shoulder_rotation_errors,
    upper_arm_direction_errors,
)
from mocap_ros.tools.eval import main as eval_main

MODEL = load_body_model()
T0 = 1_700_000_000_000_000_000
DT = 33_333_333
N = 100
STAMPS = T0 + DT * np.arange(N, dtype=np.int64)
ROOT_T = np.array([0.05, 0.35, 2.0])
CROSSING = np.array([0.0, -1.2, 0.0, 0.0])  # left arm straight across the torso: collides


def quaternion_of(rotation: np.ndarray) -> np.ndarray:
    """x y z w of a rotation matrix (trace method; fine for these well-conditioned cases)."""
    w = np.sqrt(max(0.0, 1.0 + np.trace(rotation))) / 2.0
    if w > 1e-6:
        x = (rotation[2, 1] - rotation[1, 2]) / (4 * w)
        y = (rotation[0, 2] - rotation[2, 0]) / (4 * w)
        z = (rotation[1, 0] - rotation[0, 1]) / (4 * w)
        return np.array([x, y, z, w])
    # 180-degree rotation: take the axis from the diagonal.
    x, y, z = np.sqrt(np.maximum(0.0, (np.diag(rotation) + 1.0) / 2.0))
    y = np.copysign(y, rotation[0, 1])
    z = np.copysign(z, rotation[0, 2])
    return np.array([x, y, z, 0.0])


ROOT_Q = quaternion_of(R_CAMERA_BODY_FACING)


def stream(values: np.ndarray, stamps: np.ndarray = STAMPS, delay_ms: float = 0.0) -> Stream:
    return Stream.of(stamps, stamps + int(delay_ms * 1e6), values)


def true_run(scale: float = 1.0) -> tuple[dict[str, Stream], np.ndarray]:
    """Ground truth of a person whose left elbow bends over time; elbows by FK in the camera."""
    dims = MODEL.dimensions.scaled(scale)
    left = np.tile(rest_angles(), (N, 1))
    left[:, 3] = np.linspace(0.3, 2.0, N)
    right = np.tile(rest_angles(), (N, 1))
    joints = np.array([angles_to_joint_positions(a, b) for a, b in zip(left, right, strict=True)])
    elbows = {side: np.array([R_CAMERA_BODY_FACING @ arm_forward_kinematics(dims, side, a).elbow
                              + ROOT_T for a in arms])
              for side, arms in (('left', left), ('right', right))}
    rng = np.random.default_rng(1)
    truth = {
        'head': stream(rng.normal([0.0, -0.4, 2.0], 0.05, (N, 3))),
        'left_hand': stream(rng.normal([0.3, 0.0, 1.8], 0.05, (N, 3))),
        'right_hand': stream(rng.normal([-0.3, 0.0, 1.8], 0.05, (N, 3))),
        'left_elbow': stream(elbows['left']),
        'right_elbow': stream(elbows['right']),
        'joint_states': stream(joints),
    }
    return truth, joints


def outputs_with_known_errors(truth: dict[str, Stream], joints: np.ndarray) -> dict[str, Stream]:
    """Head 2 cm off in x everywhere; hands exact but the left one missed on 10 frames;
    l_elbow 5 degrees off; root 3 cm off in z; 3 frames beyond the elbow limit, 2 colliding."""
    head = truth['head'].values + np.array([0.02, 0.0, 0.0])
    keep = np.ones(N, dtype=bool)
    keep[::10] = False
    estimate = joints.copy()
    estimate[:, JOINT_NAMES.index('l_elbow')] += np.deg2rad(5.0)
    estimate[[5, 6, 7], JOINT_NAMES.index('r_elbow')] = -0.5  # limit is [0, 2.6]
    crossing = angles_to_joint_positions(CROSSING, rest_angles())
    estimate[[50, 51]] = crossing
    root = np.tile(np.concatenate([ROOT_T + np.array([0.0, 0.0, 0.03]), ROOT_Q]), (N, 1))
    return {
        'camera_info': stream(np.zeros((N, 1)), delay_ms=2.0),
        'head': stream(head, delay_ms=7.0),
        'left_hand': stream(truth['left_hand'].values[keep], STAMPS[keep], delay_ms=7.0),
        'right_hand': stream(truth['right_hand'].values, delay_ms=7.0),
        'joint_states': stream(estimate, delay_ms=9.0),
        'root_pose': stream(root, delay_ms=9.0),
    }


def test_match_stamps_pairs_equal_stamps_only() -> None:
    ia, ib = match_stamps(np.array([5, 1, 3, 3]), np.array([3, 4, 5]))
    assert sorted(zip(ia.tolist(), ib.tolist(), strict=True)) == [(0, 2), (2, 0)]


def test_stats_of_known_values() -> None:
    stats = Stats.of(np.arange(101.0), scale=2.0)
    assert (stats.count, stats.median, stats.p95, stats.max) == (101, 100.0, 190.0, 200.0)
    assert Stats.of([]).median is None
    assert Stats.of([np.nan, 1.0]).count == 1


def test_joint_angle_error_wraps_around_pi() -> None:
    truth = stream(np.full((N, 8), np.deg2rad(179.0)))
    est = stream(np.full((N, 8), np.deg2rad(-179.0)))
    np.testing.assert_allclose(np.rad2deg(joint_angle_errors(truth, est)), 2.0, atol=1e-9)


def test_shoulder_rotation_error_ignores_the_parameterisation() -> None:
    """(theta1 + pi, pi - theta2, theta3 + pi) is the same rotation: raw errors of 180 deg,
    no rotation error; a humeral turn of 10 deg is a rotation error of 10 deg."""
    rng = np.random.default_rng(2)
    left = np.column_stack([rng.uniform(-1.0, 1.0, (N, 3)), np.full(N, 0.5)])
    right = np.column_stack([rng.uniform(-1.0, 1.0, (N, 3)), np.full(N, 0.5)])
    truth = stream(np.array([angles_to_joint_positions(a, b)
                             for a, b in zip(left, right, strict=True)]))
    other = left + np.array([np.pi, 0.0, np.pi, 0.0])
    other[:, 1] = np.pi - left[:, 1]
    turned = right + np.array([0.0, 0.0, np.deg2rad(10.0), 0.0])
    estimate = stream(np.array([angles_to_joint_positions(a, b)
                                for a, b in zip(other, turned, strict=True)]))
    raw = np.rad2deg(joint_angle_errors(truth, estimate))
    assert raw[:, JOINT_NAMES.index('l_p_shoulder')].min() > 179.0
    rotation = np.rad2deg(shoulder_rotation_errors(truth, estimate))
    assert rotation.shape == (N, 2)
    np.testing.assert_allclose(rotation[:, 0], 0.0, atol=1e-5)
    np.testing.assert_allclose(rotation[:, 1], 10.0, atol=1e-9)
    # The humeral turn leaves the upper arm where it points: no direction error either.
    direction = np.rad2deg(upper_arm_direction_errors(truth, estimate))
    assert direction.shape == (N, 2)
    np.testing.assert_allclose(direction, 0.0, atol=1e-5)


def test_upper_arm_direction_error_is_the_angle_between_the_arms() -> None:
    # Arms hanging (theta1 = 0) raised forward by theta2 = 0.3 rad more, twisted as well.
    hanging = angles_to_joint_positions(np.array([0.0, 0.1, 0.0, 0.5]),
                                        np.array([0.0, 0.1, 0.0, 0.5]))
    raised = angles_to_joint_positions(np.array([0.0, 0.4, 0.7, 0.5]),
                                       np.array([0.0, 0.1, -0.2, 0.5]))
    truth, estimate = stream(np.tile(hanging, (N, 1))), stream(np.tile(raised, (N, 1)))
    direction = upper_arm_direction_errors(truth, estimate)
    np.testing.assert_allclose(direction[:, 0], 0.3, atol=1e-9)
    np.testing.assert_allclose(direction[:, 1], 0.0, atol=1e-9)
    rotation = shoulder_rotation_errors(truth, estimate)
    assert np.all(rotation[:, 0] > 0.7) and np.allclose(rotation[:, 1], 0.2)


def test_a_run_without_joint_states_or_with_non_finite_ones_is_noted() -> None:
    truth, joints = true_run()
    outputs = outputs_with_known_errors(truth, joints)
    no_joints = {name: s for name, s in outputs.items() if name != 'joint_states'}
    report = evaluate(no_joints, truth, MODEL)
    assert report.frames_out == 0
    assert any(note.startswith('no joint states to evaluate') for note in report.notes)
    broken = joints.copy()
    broken[:4, 0] = np.nan
    report = evaluate({**outputs, 'joint_states': stream(broken, delay_ms=9.0)}, truth, MODEL)
    assert '4 joint states hold non-finite angles' in ' '.join(report.notes)
    assert report.joint_errors['l_y_shoulder'].count == N - 4


def test_quaternion_of_the_facing_rotation_round_trips() -> None:
    np.testing.assert_allclose(quaternion_matrix(ROOT_Q), R_CAMERA_BODY_FACING, atol=1e-12)


def test_scale_in_force_at_receive_time() -> None:
    scale = Stream.of([0, 0], [100, 200], [[1.1], [1.2]])
    np.testing.assert_allclose(scale_at(np.array([50, 100, 150, 250]), scale, 1.0),
                               [1.0, 1.1, 1.1, 1.2])


def test_evaluate_reports_the_errors_that_were_put_in() -> None:
    truth, joints = true_run()
    outputs = outputs_with_known_errors(truth, joints)
    report = evaluate(outputs, truth, MODEL)
    assert (report.frames_in, report.frames_out, report.unmatched_outputs) == (N, N, 0)
    head_rate, head = report.regions['head']
    assert head_rate == 1.0
    assert head.median == pytest.approx(2.0) and head.p95 == pytest.approx(2.0)
    left_rate, left = report.regions['left_hand']
    assert left_rate == pytest.approx(0.9)
    assert left.count == 90 and left.max == pytest.approx(0.0, abs=1e-9)
    elbow = report.joint_errors['l_elbow']
    assert elbow.count == N
    assert elbow.median == pytest.approx(5.0)
    assert report.joint_errors['l_y_shoulder'].median == pytest.approx(0.0, abs=1e-9)
    # Only frames 50 and 51 move a shoulder: the left one, 1.2 rad across the torso.
    left_shoulder = report.shoulder_errors['left_shoulder']
    assert left_shoulder.count == N and left_shoulder.median == pytest.approx(0.0, abs=1e-6)
    assert left_shoulder.max == pytest.approx(np.rad2deg(1.2))
    assert report.shoulder_errors['right_shoulder'].max == pytest.approx(0.0, abs=1e-6)
    assert report.shoulder_errors['both'].count == 2 * N
    assert report.upper_arm_errors['left_upper_arm'].max > 0.0
    assert report.upper_arm_errors['left_upper_arm'].median == pytest.approx(0.0, abs=1e-6)
    assert report.upper_arm_errors['right_upper_arm'].max == pytest.approx(0.0, abs=1e-6)
    # The root is 3 cm off: every elbow where the pose is right is 3 cm off.
    assert report.elbow_errors['right_elbow'].median == pytest.approx(3.0)
    assert report.elbow_errors['left_elbow'].median == pytest.approx(3.0, abs=0.2)
    assert report.limit_violations == 3
    assert report.collisions == 2
    assert report.latency['stereo_driver'].median == pytest.approx(2.0)
    assert report.latency['attention'].median == pytest.approx(5.0)
    assert report.latency['pose_generator'].median == pytest.approx(2.0)
    assert report.latency['end_to_end'].median == pytest.approx(9.0)
    assert 'disparity' not in report.latency


def test_evaluate_uses_the_recorded_model_scale_for_the_elbows() -> None:
    truth, joints = true_run(scale=1.2)
    outputs = outputs_with_known_errors(truth, joints)
    right_only = evaluate(outputs, truth, MODEL, check_collisions=False)
    # Assumed scale 1.0 for a 1.2 person: the right elbow is off by more than the root offset.
    assert right_only.elbow_errors['right_elbow'].median > 4.0
    assert any('no /mocap/model_scale' in note for note in right_only.notes)
    outputs['model_scale'] = Stream.of([0], [T0 - 1], [[1.2]])
    scaled = evaluate(outputs, truth, MODEL, check_collisions=False)
    assert scaled.elbow_errors['right_elbow'].median == pytest.approx(3.0)
    assert scaled.collisions is None


def test_frames_out_counts_only_outputs_of_recorded_inputs() -> None:
    truth, joints = true_run()
    outputs = outputs_with_known_errors(truth, joints)
    keep = np.arange(N) >= 5  # the recorder joined late: the first 5 camera_infos are missing
    dropped = np.ones(N, dtype=bool)
    dropped[[20, 21]] = False  # two frames gave no joint state
    outputs['camera_info'] = stream(np.zeros((keep.sum(), 1)), STAMPS[keep])
    outputs['joint_states'] = stream(joints[dropped], STAMPS[dropped])
    report = evaluate(outputs, {'head': truth['head']}, MODEL, check_collisions=False)
    assert (report.frames_in, report.frames_out, report.outputs_outside_window) == (95, 93, 5)
    assert report.joint_overall.count == 0  # no true joint states given
    assert any(n.startswith('5 ground-truth frames never reached the graph')
               for n in report.notes), report.notes


def test_repeated_stamps_are_counted_once_and_noted() -> None:
    # The same input played twice with its stamps: 2N joint states of N stamps.
    truth, joints = true_run()
    outputs = outputs_with_known_errors(truth, joints)
    outputs['joint_states'] = stream(np.vstack((joints, joints)), np.concatenate((STAMPS, STAMPS)))
    report = evaluate(outputs, truth, MODEL, check_collisions=False)
    assert (report.frames_in, report.frames_out, report.pose_frames) == (N, N, 2 * N)
    assert any(n.startswith(f'{N} joint states repeat the stamp of an earlier one')
               for n in report.notes), report.notes
    assert not any('never reached the graph' in n for n in report.notes), report.notes


def test_evaluate_without_ground_truth_is_an_error() -> None:
    with pytest.raises(ValueError, match='no ground truth'):
        evaluate({}, {'head': Stream.of([], [], np.zeros((0, 3)))}, MODEL)


# -- mocap_eval on bags -------------------------------------------------------------------------


OUTPUT_TOPICS = {'camera_info': '/stereo/left/camera_info',
                 'joint_states': '/upper_body/joint_states', 'root_pose': '/upper_body/root_pose'}


def write_bag(path: Path, truth: dict[str, Stream], outputs: dict[str, Stream],
              renamed: dict[str, str] | None = None) -> None:
    """A bag as mocap_graph --record writes it (bag time = receive time), its topics renamed
    by ``renamed`` as ``mocap_graph --remap`` records them."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    T = store.types

    def header(ns: int) -> object:
        stamp = T['builtin_interfaces/msg/Time'](sec=int(ns // 10**9), nanosec=int(ns % 10**9))
        return T['std_msgs/msg/Header'](stamp=stamp, frame_id='left')

    def message(key: str, ns: int, v: np.ndarray) -> tuple[str, object]:
        point = T['geometry_msgs/msg/Point']
        if key == 'joint_states':
            return 'sensor_msgs/msg/JointState', T['sensor_msgs/msg/JointState'](
                header=header(ns), name=list(JOINT_NAMES), position=v.astype(np.float64),
                velocity=np.zeros(0), effort=np.zeros(0))
        if key == 'root_pose':
            pose = T['geometry_msgs/msg/Pose'](
                position=point(x=v[0], y=v[1], z=v[2]),
                orientation=T['geometry_msgs/msg/Quaternion'](x=v[3], y=v[4], z=v[5], w=v[6]))
            return 'geometry_msgs/msg/PoseStamped', T['geometry_msgs/msg/PoseStamped'](
                header=header(ns), pose=pose)
        if key == 'camera_info':
            roi = T['sensor_msgs/msg/RegionOfInterest'](x_offset=0, y_offset=0, height=0,
                                                         width=0, do_rectify=False)
            return 'sensor_msgs/msg/CameraInfo', T['sensor_msgs/msg/CameraInfo'](
                header=header(ns), height=240, width=320, distortion_model='plumb_bob',
                d=np.zeros(5), k=np.zeros(9), r=np.zeros(9), p=np.zeros(12), binning_x=0,
                binning_y=0, roi=roi)
        return 'geometry_msgs/msg/PointStamped', T['geometry_msgs/msg/PointStamped'](
            header=header(ns), point=point(x=v[0], y=v[1], z=v[2]))

    topics = [(f'/ground_truth/{k}', k, s) for k, s in truth.items()]
    topics += [(OUTPUT_TOPICS.get(k, f'/mocap/{k}'), k, s) for k, s in outputs.items()]
    topics = [((renamed or {}).get(topic, topic), k, s) for topic, k, s in topics]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, key, s in topics:
            conn = writer.add_connection(topic, message(key, T0, s.values[0])[0], typestore=store)
            for ns, received, v in zip(s.stamps, s.received, s.values, strict=True):
                msgtype, msg = message(key, int(ns), v)
                writer.write(conn, int(received), store.serialize_cdr(msg, msgtype))


def test_mocap_eval_prints_a_table_and_writes_json(tmp_path: Path, capsys) -> None:
    truth, joints = true_run()
    outputs = outputs_with_known_errors(truth, joints)
    bag = tmp_path / 'run'
    write_bag(bag, truth, outputs)
    out = tmp_path / 'eval.json'
    assert eval_main([str(bag), '--json', str(out)]) == 0
    table = capsys.readouterr().out
    assert 'frames: in 100, out 100 (100.0%)' in table
    assert 'limit violations 3 / 100 frames, collisions 2 / 100 frames' in table
    # `mocap_graph --record run.mcap` names the bag directory run (its file run/run.mcap).
    assert eval_main([str(tmp_path / 'run.mcap')]) == 0
    assert 'frames: in 100, out 100 (100.0%)' in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data['regions']['head']['error_cm']['median'] == pytest.approx(2.0)
    assert data['regions']['left_hand']['detection_rate'] == pytest.approx(0.9)
    assert data['joint_angle_error_deg']['per_joint']['l_elbow']['median'] == pytest.approx(5.0)
    assert data['elbow_error_cm']['right_elbow']['median'] == pytest.approx(3.0)
    assert data['shoulder_rotation_error_deg']['left_shoulder']['max'] == pytest.approx(
        np.rad2deg(1.2))
    assert 'shoulder rotation error (deg' in table
    assert 'upper arm direction error (deg' in table
    assert data['upper_arm_direction_error_deg']['right_upper_arm']['max'] == pytest.approx(
        0.0, abs=1e-6)
    assert data['latency_ms']['end_to_end']['median'] == pytest.approx(9.0)
    # The same bag also reads with the MCAP reference reader.
    from mcap_ros2.reader import read_ros2_messages

    topics = {m.channel.topic for m in read_ros2_messages(str(bag / 'run.mcap'))}
    assert '/ground_truth/left_elbow' in topics and '/upper_body/joint_states' in topics


def test_mocap_eval_reads_a_run_recorded_under_remapped_names(tmp_path: Path, capsys) -> None:
    truth, joints = true_run()
    outputs = outputs_with_known_errors(truth, joints)
    renamed = {'/upper_body/joint_states': '/robot/targets', '/mocap/head': '/person/head'}
    write_bag(tmp_path / 'run', truth, outputs, renamed)
    out = tmp_path / 'eval.json'
    rules = [token for source, target in renamed.items()
             for token in ('--remap', f'{source}:={target}')]
    assert eval_main([str(tmp_path / 'run'), '--json', str(out), *rules]) == 0
    data = json.loads(out.read_text())
    assert data['regions']['head']['error_cm']['median'] == pytest.approx(2.0)
    assert data['joint_angle_error_deg']['per_joint']['l_elbow']['median'] == pytest.approx(5.0)
    # Without the rules the renamed streams are not found: no head, no joint state (status 1).
    assert eval_main([str(tmp_path / 'run'), '--json', str(out)]) == 1
    data = json.loads(out.read_text())
    assert data['regions']['head']['error_cm']['count'] == 0
    assert data['joint_angle_error_deg']['overall']['count'] == 0


def test_mocap_eval_reads_a_run_of_a_namespaced_graph(tmp_path: Path) -> None:
    from mocap_ros.tools.eval import OUTPUT_TOPICS, TRUTH_TOPICS

    truth, joints = true_run()
    outputs = outputs_with_known_errors(truth, joints)
    renamed = {topic: f'/cam2{topic}'
               for topic in (*OUTPUT_TOPICS.values(), *TRUTH_TOPICS.values())}
    write_bag(tmp_path / 'run', truth, outputs, renamed)
    out = tmp_path / 'eval.json'
    assert eval_main([str(tmp_path / 'run'), '--json', str(out), '--namespace', '/cam2']) == 0
    data = json.loads(out.read_text())
    assert data['regions']['head']['error_cm']['median'] == pytest.approx(2.0)
    assert eval_main([str(tmp_path / 'run'), '--namespace', 'cam2']) == 2


def _run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'mocap_ros.tools.eval', *args],
                          capture_output=True, text=True, timeout=120)


def _assert_one_line_error(result: subprocess.CompletedProcess[str], text: str) -> None:
    assert result.returncode == 2, result
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert text in lines[0] and 'Traceback' not in result.stderr


def test_mocap_eval_of_a_run_that_posed_nothing_exits_1(tmp_path: Path, capsys) -> None:
    """An input bag given instead of a recording (ground truth, no joint states) exited 0."""
    truth, _ = true_run()
    write_bag(tmp_path / 'input', truth, {})
    assert eval_main([str(tmp_path / 'input'), '--no-collisions']) == 1
    captured = capsys.readouterr()
    assert 'frames: in 100, out 0' in captured.out
    assert 'none of the 100 ground-truth frames has a joint state of the run' in captured.err


def test_mocap_eval_missing_bag(tmp_path: Path) -> None:
    _assert_one_line_error(_run_cli(str(tmp_path / 'nothing')), 'does not exist')


def test_mocap_eval_bag_without_ground_truth(tmp_path: Path) -> None:
    truth, joints = true_run()
    outputs = outputs_with_known_errors(truth, joints)
    bag = tmp_path / 'no_truth'
    write_bag(bag, {}, {'head': outputs['head']})
    _assert_one_line_error(_run_cli(str(bag)), 'no /ground_truth/* topic')


@pytest.mark.parametrize('damage', ['truncate', 'garbage', 'no_metadata'])
def test_mocap_eval_corrupt_bag(tmp_path: Path, damage: str) -> None:
    truth, joints = true_run()
    bag = tmp_path / 'broken'
    write_bag(bag, truth, outputs_with_known_errors(truth, joints))
    mcap = bag / 'broken.mcap'
    if damage == 'truncate':
        mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    elif damage == 'garbage':
        mcap.write_bytes(b'\x89MCAP0\r\n' + bytes(range(256)) * 40)
    else:
        (bag / 'metadata.yaml').unlink()
    _assert_one_line_error(_run_cli(str(bag)), 'cannot open bag')


def test_replayed_stamps_give_latency_from_the_first_recorded_stage() -> None:
    truth, joints = true_run()
    outputs = outputs_with_known_errors(truth, joints)
    late = 3600 * 10**9  # replayed an hour after the recording
    outputs = {k: Stream(s.stamps, s.received + late, s.values) for k, s in outputs.items()}
    report = evaluate(outputs, truth, MODEL, check_collisions=False)
    assert 'stereo_driver' not in report.latency
    assert report.latency['attention'].median == pytest.approx(5.0)
    assert report.latency['end_to_end'].median == pytest.approx(7.0)
    assert any('not live' in note for note in report.notes)
