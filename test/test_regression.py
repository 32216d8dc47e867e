"""Regression: the committed bags replayed through the real graph against truth and golden runs.

Each bag of ``bags/`` (rendered by ``scripts/regenerate_bags.sh``) is replayed once per
module by ``mocap_graph --source bag --record`` (every node a separate process, real DDS) at
:data:`REGRESSION_FPS` frames per second with reliable image subscriptions, so that a loaded
2-core machine drops nothing and the figures measure accuracy. The recording is evaluated with
the evaluation module against the source bag's ground truth (all played frames count as
input) and compared with ``bags/golden/<bag>.json``.

Requirements (issue 4), not loosened to fit the pipeline: head and hands 3D error median
<= 3 cm and p95 <= 6 cm, elbow error median <= 8 cm, no joint-limit violation, no
self-collision, a JointState for at least 95 % of the input frames, and no regression against
the golden run beyond :class:`~mocap_ros.tools.demo.GoldenTolerance`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from mocap_ros.tools.demo import (
    BAG_NAMES,
    GoldenTolerance,
    bags_dir,
    compare_golden,
    evaluate_replay,
    golden_record,
    replay,
)

HEAD_HAND_MEDIAN_CM = 3.0
HEAD_HAND_P95_CM = 6.0
ELBOW_MEDIAN_CM = 8.0
MIN_OUT_RATIO = 0.95
#: Twice the demo's rate, two thirds of a camera's: one process per node takes about 70 % of one
#: core at 30 fps on a slow 2-core machine (``mocap_bench graph``), and the image topics keep
#: 10 frames for a reliable subscriber that falls behind, so the speed drops nothing.
REGRESSION_FPS = 20.0
#: A replay of 150 frames at 20 fps takes ~15 s; this only stops a hung graph.
REPLAY_TIMEOUT_S = 240.0


@pytest.fixture(scope='module', params=BAG_NAMES)
def run(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
        ) -> dict[str, Any]:
    """Replay one committed bag; its metrics, its golden-format record and the golden one."""
    name = request.param
    bag = bags_dir() / name
    assert (bag / 'metadata.yaml').is_file(), f'{bag} is missing: scripts/regenerate_bags.sh'
    out = tmp_path_factory.mktemp(name) / 'run'
    result = replay(bag, out, fps=REGRESSION_FPS, capture=True, timeout=REPLAY_TIMEOUT_S)
    assert result.returncode == 0, (f'mocap_graph exited {result.returncode}:\n'
                                    f'{result.stdout[-3000:]}\n{result.stderr[-3000:]}')
    metrics = evaluate_replay(bag, out)
    golden = json.loads((bags_dir() / 'golden' / f'{name}.json').read_text(encoding='utf-8'))
    return {'name': name, 'metrics': metrics, 'record': golden_record(bag, out, metrics),
            'golden': golden}


def _summary(metrics: dict[str, Any]) -> str:
    regions = ', '.join(
        f'{k} {v["error_cm"]["median"]:.1f}/{v["error_cm"]["p95"]:.1f} cm'
        f' ({100 * (v["detection_rate"] or 0):.0f}%)' for k, v in metrics['regions'].items())
    elbow = metrics['elbow_error_cm'].get('both', {}).get('median')
    return (f'frames {metrics["frames"]["out"]}/{metrics["frames"]["in"]}; {regions}; '
            f'elbow median {elbow} cm')


@pytest.mark.dds
@pytest.mark.serial
@pytest.mark.slow
def test_head_and_hands_3d_error(run: dict[str, Any]) -> None:
    metrics = run['metrics']
    for region, values in metrics['regions'].items():
        error = values['error_cm']
        assert error['count'] > 0, f'{run["name"]}: {region} never found'
        assert error['median'] <= HEAD_HAND_MEDIAN_CM, f'{run["name"]}: {_summary(metrics)}'
        assert error['p95'] <= HEAD_HAND_P95_CM, f'{run["name"]}: {_summary(metrics)}'


@pytest.mark.dds
@pytest.mark.serial
@pytest.mark.slow
def test_elbow_error(run: dict[str, Any]) -> None:
    elbow = run['metrics']['elbow_error_cm']
    assert 'both' in elbow, f'{run["name"]}: elbow error not measured'
    figure = (f'{run["name"]}: elbow median {elbow["both"]["median"]:.1f} cm '
              f'(left {elbow["left_elbow"]["median"]:.1f}, '
              f'right {elbow["right_elbow"]["median"]:.1f})')
    assert elbow['both']['median'] <= ELBOW_MEDIAN_CM, figure


@pytest.mark.dds
@pytest.mark.serial
@pytest.mark.slow
def test_no_limit_violation_no_collision(run: dict[str, Any]) -> None:
    metrics = run['metrics']
    assert metrics['pose_frames'] > 0
    assert metrics['limit_violations'] == 0
    assert metrics['collisions'] == 0


@pytest.mark.dds
@pytest.mark.serial
@pytest.mark.slow
def test_joint_state_for_almost_every_frame(run: dict[str, Any]) -> None:
    frames = run['metrics']['frames']
    assert frames['in'] > 0
    assert frames['out'] >= MIN_OUT_RATIO * frames['in'], (
        f'{run["name"]}: {frames["out"]} joint states for {frames["in"]} input frames; '
        f'{_summary(run["metrics"])}')


@pytest.mark.dds
@pytest.mark.serial
@pytest.mark.slow
def test_no_regression_against_golden(run: dict[str, Any]) -> None:
    problems = compare_golden(run['golden'], run['record'], GoldenTolerance())
    assert not problems, f'{run["name"]} regressed:\n' + '\n'.join(problems)


# -- the golden comparison itself (no DDS) ------------------------------------------------


def _golden(name: str) -> dict[str, Any]:
    data: dict[str, Any] = json.loads(
        (bags_dir() / 'golden' / f'{name}.json').read_text(encoding='utf-8'))
    return data


@pytest.mark.parametrize('name', BAG_NAMES)
def test_golden_matches_itself(name: str) -> None:
    golden = _golden(name)
    assert golden['frames'], 'a golden run without outputs pins nothing'
    assert compare_golden(golden, golden) == []


def test_golden_comparison_finds_a_regression() -> None:
    golden = _golden(BAG_NAMES[0])
    worse = json.loads(json.dumps(golden))
    for frame in list(worse['frames'].values())[::2]:
        if 'right_hand' in frame:
            frame['right_hand'][0] += 0.05  # every other hand 5 cm off
    dropped = list(worse['frames'])[: len(worse['frames']) // 5]
    for stamp in dropped:
        del worse['frames'][stamp]
    worse['metrics']['elbow_error_cm']['both']['median'] += 3.0
    problems = '\n'.join(compare_golden(golden, worse))
    assert 'right_hand: differs' in problems
    assert 'frames with output now' in problems
    assert 'elbow error median' in problems
    better = json.loads(json.dumps(golden))
    better['metrics']['elbow_error_cm']['both']['median'] -= 3.0
    assert compare_golden(golden, better) == []


def test_golden_stamps_are_frames_of_their_bag() -> None:
    from mocap_ros.tools.eval import read_run

    for name in BAG_NAMES:
        outputs, _, _ = read_run(bags_dir() / name)
        stamps = {str(int(s)) for s in outputs['camera_info'].stamps}
        assert set(_golden(name)['frames']) <= stamps, name


def test_bag_directory_is_small_enough_to_commit() -> None:
    size = sum(p.stat().st_size for p in Path(bags_dir()).rglob('*') if p.is_file())
    assert size < 20 * 1024 * 1024, f'bags/ holds {size / 2**20:.1f} MB'


# -- the bags with standard tools ---------------------------------------------------------

EXPECTED_TOPICS = {
    '/stereo/left/image_raw': 'sensor_msgs/msg/Image',
    '/stereo/right/image_raw': 'sensor_msgs/msg/Image',
    '/stereo/left/camera_info': 'sensor_msgs/msg/CameraInfo',
    '/stereo/right/camera_info': 'sensor_msgs/msg/CameraInfo',
    '/ground_truth/joint_states': 'sensor_msgs/msg/JointState',
    '/ground_truth/head': 'geometry_msgs/msg/PointStamped',
    '/ground_truth/left_hand': 'geometry_msgs/msg/PointStamped',
    '/ground_truth/right_hand': 'geometry_msgs/msg/PointStamped',
    '/ground_truth/left_elbow': 'geometry_msgs/msg/PointStamped',
    '/ground_truth/right_elbow': 'geometry_msgs/msg/PointStamped',
}


@pytest.mark.parametrize('name', BAG_NAMES)
def test_bag_reads_with_mcap_ros2_support(name: str) -> None:
    from mcap_ros2.reader import read_ros2_messages

    files = sorted((bags_dir() / name).glob('*.mcap'))
    assert len(files) == 1
    counts: dict[str, int] = {}
    first_image = None
    for message in read_ros2_messages(str(files[0])):
        topic = message.channel.topic
        counts[topic] = counts.get(topic, 0) + 1
        if topic == '/stereo/left/image_raw' and first_image is None:
            first_image = message.ros_msg
        assert message.schema.name == EXPECTED_TOPICS.get(topic, message.schema.name)
    frames = counts['/stereo/left/image_raw']
    assert frames > 0
    for topic in EXPECTED_TOPICS:
        assert counts.get(topic) == frames, (topic, counts.get(topic), frames)
    assert first_image is not None
    assert (first_image.width, first_image.height, first_image.encoding) == (320, 240, 'bgr8')
    assert len(first_image.data) == 320 * 240 * 3


@pytest.mark.parametrize('name', BAG_NAMES)
def test_bag_reads_with_rosbags(name: str) -> None:
    from rosbags.highlevel import AnyReader

    with AnyReader([bags_dir() / name]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for topic, msgtype in EXPECTED_TOPICS.items():
            assert types.get(topic) == msgtype, topic
        heads = [c for c in reader.connections if c.topic == '/ground_truth/head']
        points = [reader.deserialize(raw, c.msgtype).point
                  for c, _, raw in reader.messages(connections=heads)]
    assert points
    # The person sits about 2 m in front of the camera (mocap_synth's default placement).
    assert all(1.5 < p.z < 2.5 for p in points)
