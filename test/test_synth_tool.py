"""mocap_synth: the bag it writes (rosbags and mcap-ros2-support read it) and its errors."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mocap_ros.core.body_model import JOINT_NAMES
from mocap_ros.core.synth.live import SyntheticStereoSource
from mocap_ros.core.synth.renderer import RenderOptions
from mocap_ros.tools import synth

FRAMES = 6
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
    '/ground_truth/model_scale': 'std_msgs/msg/Float64',
}


@pytest.fixture(scope='module')
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp('synth') / 'reach'
    code = synth.main(['--gesture', 'reach', '--frames', str(FRAMES), '--seed', '7', '--compact',
                       '--person-height', '1.87', '--quiet', '-o', str(out)])
    assert code == 0
    return out


def _read_all(path: Path) -> dict[str, list[tuple[int, object]]]:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out: dict[str, list[tuple[int, object]]] = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == EXPECTED_TOPICS
        for connection, timestamp, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            out.setdefault(connection.topic, []).append((timestamp, message))
    return out


def _stamp(message: object) -> int:
    stamp = message.header.stamp  # type: ignore[attr-defined]
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def test_rosbags_reads_topics_counts_and_paired_stamps(bag: Path) -> None:
    messages = _read_all(bag)
    assert {topic: len(items) for topic, items in messages.items()} == dict.fromkeys(
        EXPECTED_TOPICS, FRAMES
    )
    left = [_stamp(m) for _, m in messages['/stereo/left/image_raw']]
    right = [_stamp(m) for _, m in messages['/stereo/right/image_raw']]
    assert left == right == sorted(left) and len(set(left)) == FRAMES
    assert np.allclose(np.diff(left), 1e9 / 30.0, atol=1)
    for topic in EXPECTED_TOPICS:
        if topic != '/ground_truth/model_scale':
            assert [_stamp(m) for _, m in messages[topic]] == left
        # Bag receive times equal the capture stamps, so replays keep the timing.
        assert [t for t, _ in messages[topic]] == left


def test_message_contents(bag: Path) -> None:
    messages = _read_all(bag)
    image = messages['/stereo/left/image_raw'][0][1]
    assert (image.encoding, image.width, image.height, image.step) == ('bgr8', 320, 240, 960)
    assert image.header.frame_id == 'stereo_left_optical_frame'
    right_info = messages['/stereo/right/camera_info'][0][1]
    assert right_info.header.frame_id == 'stereo_right_optical_frame'
    assert right_info.p[0] == 300.0 and right_info.p[3] == pytest.approx(-300.0 * 0.12)
    assert right_info.k[2] == 159.5 and list(right_info.d) == [0.0] * 5
    joints = messages['/ground_truth/joint_states'][0][1]
    assert tuple(joints.name) == JOINT_NAMES and len(joints.position) == 8
    head = messages['/ground_truth/head'][0][1]
    assert head.header.frame_id == 'stereo_left_optical_frame' and 1.5 < head.point.z < 2.5
    assert messages['/ground_truth/model_scale'][0][1].data == pytest.approx(1.1)


def test_bag_images_and_truth_are_the_live_source_frames(bag: Path) -> None:
    from mocap_ros.core.synth.scene import ScenePlacement

    messages = _read_all(bag)
    source = SyntheticStereoSource(
        gesture='reach', seed=7, options=RenderOptions.compact(),
        placement=ScenePlacement(person_height=1.87), start_ns=synth.DEFAULT_START_S * 10**9,
    )
    for k in range(2):
        left, right, stamp = source.next_frame()
        got = messages['/stereo/right/image_raw'][k][1]
        assert np.array_equal(np.asarray(got.data).reshape(240, 320, 3), right)
        got_left = messages['/stereo/left/image_raw'][k][1]
        assert np.array_equal(np.asarray(got_left.data).reshape(240, 320, 3), left)
        truth = source.ground_truth
        assert truth is not None and stamp == _stamp(got)
        hand = messages['/ground_truth/left_hand'][k][1].point
        assert np.allclose([hand.x, hand.y, hand.z], truth.left_hand)
        joints = messages['/ground_truth/joint_states'][k][1]
        assert np.allclose(joints.position, truth.joint_positions)


@pytest.mark.filterwarnings('ignore::DeprecationWarning')
def test_mcap_ros2_support_reads_the_bag(bag: Path) -> None:
    from mcap_ros2.reader import read_ros2_messages

    (mcap_file,) = bag.glob('*.mcap')
    counts: dict[str, int] = {}
    for item in read_ros2_messages(str(mcap_file)):
        counts[item.channel.topic] = counts.get(item.channel.topic, 0) + 1
        if item.channel.topic == '/stereo/left/image_raw':
            assert item.ros_msg.encoding == 'bgr8'
    assert counts == dict.fromkeys(EXPECTED_TOPICS, FRAMES)


def test_duration_and_size_options(tmp_path: Path) -> None:
    out = tmp_path / 'small'
    assert synth.main(['--gesture', 'fast_large', '--duration', '0.2', '--fps', '15', '--width',
                       '160', '--height', '120', '--quiet', '-o', str(out)]) == 0
    messages = _read_all(out)
    assert len(messages['/stereo/left/image_raw']) == 3
    assert messages['/stereo/left/camera_info'][0][1].k[0] == pytest.approx(150.0)


def test_bvh_clip_is_rendered(shared_mocap_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / 'wave'
    clip = shared_mocap_dir / 'cmu_141_16_wave_hello.bvh'
    assert synth.main(['--bvh', str(clip), '--bvh-fps', '60', '--frames', '3', '--quiet', '-o',
                       str(out)]) == 0
    assert len(_read_all(out)['/ground_truth/right_hand']) == 3
    metadata = (out / 'metadata.yaml').read_text()
    assert 'mocap.cs.cmu.edu' in metadata and 'cmu_141_16_wave_hello.bvh' in metadata


@pytest.mark.parametrize(
    ('args', 'message'),
    [
        (['--gesture', 'moonwalk'], 'unknown gesture'),
        (['--frames', '0'], '--frames must be positive'),
        (['--duration', '-1'], '--duration must be positive'),
        (['--fps', '0'], '--fps must be positive'),
        (['--person-height', '7'], 'person_height'),
        (['--bvh', '/nonexistent/clip.bvh'], 'clip.bvh'),
        (['--noise', '-2'], '--noise'),
        (['--width', '4'], 'image size'),
        (['--start-time', '0'], '--start-time must be a positive number'),
    ],
)
def test_user_mistakes_give_one_line_and_exit_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    assert synth.main([*args, '--quiet', '-o', str(tmp_path / 'out')]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and message in err and err.startswith('mocap_synth: error:')


def test_existing_output_is_not_overwritten(
    bag: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = sorted(p.stat().st_mtime_ns for p in bag.iterdir())
    assert synth.main(['--frames', '1', '--quiet', '-o', str(bag)]) == 1
    assert 'exists' in capsys.readouterr().err
    assert sorted(p.stat().st_mtime_ns for p in bag.iterdir()) == before


def test_progress_is_reported(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert synth.main(['--frames', '20', '-o', str(tmp_path / 'p')]) == 0
    err = capsys.readouterr().err
    assert '20/20 frames (100 %)' in err and 'wrote 20 frames' in err


@pytest.mark.parametrize('args', [['--frames', '2'], ['--bogus', '-o', 'x'],
                                  ['--gesture', 'reach', '--bvh', 'a.bvh', '-o', 'x']])
def test_command_line_mistakes_give_one_line_and_exit_2(
    capsys: pytest.CaptureFixture[str], args: list[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        synth.main(args)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('mocap_synth: error:')


def test_benchmark_prints_figures_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert synth.main(['--benchmark', '--frames', '5', '--gesture', 'rest']) == 0
    out = capsys.readouterr().out
    assert 'median' in out and 'p95' in out and 'fps' in out
    assert list(tmp_path.iterdir()) == []


def test_scene_set_up_is_recorded_in_the_bag_metadata(bag: Path) -> None:
    import yaml

    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    custom = info['custom_data']
    assert custom['mocap_synth.posture'] == 'seated'
    assert float(custom['mocap_synth.camera_height_m']) == 1.0
    assert float(custom['mocap_synth.person_height_m']) == pytest.approx(1.87)
    assert custom['mocap_synth.motion'] == 'reach' and custom['mocap_synth.seed'] == '7'
    assert custom['mocap_synth.command'].startswith('mocap_synth --gesture reach')


def _write_clip(tmp_path: Path, **kwargs: Any) -> Path:
    """``clip.bvh`` in ``tmp_path``: :func:`bvh_samples.arm_skeleton` of ``kwargs``."""
    from bvh_samples import arm_skeleton

    path = tmp_path / 'clip.bvh'
    path.write_text(arm_skeleton(**kwargs), encoding='utf-8')
    return path


FAST = ['--keep-collisions', '--compact', '--width', '32', '--height', '24']


def test_a_frame_time_that_looks_like_a_rate_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``Frame Time: 120`` would make the whole clip last 120 s per frame (a million frames)."""
    clip = _write_clip(tmp_path, frames=3, frame_time='120')
    assert synth.main(['--bvh', str(clip), '-o', str(tmp_path / 'out')]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('mocap_synth: error:')
    assert 'looks like a frame rate' in err and '--bvh-fps' in err
    assert not (tmp_path / 'out').exists()


@pytest.mark.parametrize('frame_time', ['0', '120', '-1'])
def test_bvh_fps_overrides_a_wrong_frame_time(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], frame_time: str
) -> None:
    clip = _write_clip(tmp_path, frames=5, frame_time=frame_time)
    out = tmp_path / 'out'
    assert synth.main(['--bvh', str(clip), '--bvh-fps', '60', *FAST, '-o', str(out)]) == 0
    err = capsys.readouterr().err
    # 5 frames at 60 fps: 1/15 s, so 3 frames at 30 fps (t = 0, 1/30, 1/15 s), none held.
    assert 'rendering 3 frames at 30 fps' in err and '60 fps from --bvh-fps' in err
    assert 'warning' not in err
    assert len(_read_all(out)['/ground_truth/right_hand']) == 3


def test_the_frame_count_is_printed_before_rendering(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    clip = _write_clip(tmp_path, frames=11, frame_time='0.05')
    assert synth.main(['--bvh', str(clip), *FAST, '-o', str(tmp_path / 'out')]) == 0
    lines = capsys.readouterr().err.splitlines()
    # The clip's last frame (t = 0.5 s) is the 16th at 30 fps.
    assert lines[0] == ('mocap_synth: rendering 16 frames at 30 fps (0.533 s) of the clip '
                        'clip.bvh (11 frames at 20 fps from its Frame Time: 0.500 s)')
    assert all('frames (' in line for line in lines[1:-1]) and 'wrote 16 frames' in lines[-1]


def test_a_rounded_frame_time_still_renders_the_last_frame(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 60 frames written at 0.0333333 s: the last at 1.9667 s, a hair short of 59 / 30 s.
    clip = _write_clip(tmp_path, frames=60, frame_time='0.0333333')
    assert synth.main(['--bvh', str(clip), *FAST, '-o', str(tmp_path / 'out')]) == 0
    err = capsys.readouterr().err
    assert 'rendering 60 frames at 30 fps' in err and 'warning' not in err


def test_quiet_prints_nothing_for_a_clip_within_its_length(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    clip = _write_clip(tmp_path, frames=11, frame_time='0.05')
    assert synth.main(['--bvh', str(clip), '--frames', '16', '--quiet', *FAST, '-o',
                       str(tmp_path / 'out')]) == 0
    assert capsys.readouterr().err == ''


@pytest.mark.parametrize('quiet', [[], ['--quiet']])
def test_a_pose_held_past_the_clip_end_is_reported(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], quiet: list[str]
) -> None:
    clip = _write_clip(tmp_path, frames=3, frame_time='0.05')  # ends at t = 0.1 s
    assert synth.main(['--bvh', str(clip), '--frames', '6', *quiet, *FAST, '-o',
                       str(tmp_path / 'out')]) == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if 'warning' in line]
    # Frames 4 and 5 (t = 0.133 and 0.167 s) show the last pose.
    assert warnings == ['mocap_synth: warning: the clip ends at t = 0.100 s: its last pose is '
                        'held for the last 2 of the 6 frames (0.067 s)']


@pytest.mark.parametrize(('root', 'said'), [
    ((100.0, 0.0, 0.0), 'walks up to 1.00 m'),  # Xposition, cm: a sideways walk
    ((0.0, 90.0, 0.0), 'turns by up to 90 deg'),  # Yrotation about the vertical
    ((0.0, 0.0, 40.0), 'leans up to 40 deg from the vertical'),  # Xrotation: a bow
    ((0.0, 30.0, 20.0), None),  # a small turn and lean: nothing to say
])
def test_trunk_motion_the_rendered_person_does_not_follow_is_reported(
    tmp_path: Path, capsys: pytest.CaptureFixture[str],
    root: tuple[float, float, float], said: str | None,
) -> None:
    from bvh_samples import arm_skeleton

    text = arm_skeleton(frames=11, frame_time='0.05')
    head, rows = text.split('Frame Time: 0.05\n')
    moved = []
    for k, row in enumerate(rows.splitlines()):
        values = row.split()
        x, yaw, pitch = (value * k / 10 for value in root)
        # Root channels: Xposition Yposition Zposition Zrotation Xrotation Yrotation.
        values[0], values[4], values[5] = f'{x:g}', f'{pitch:g}', f'{yaw:g}'
        moved.append(' '.join(values))
    clip = tmp_path / 'clip.bvh'
    clip.write_text(head + 'Frame Time: 0.05\n' + '\n'.join(moved) + '\n', encoding='utf-8')
    assert synth.main(['--bvh', str(clip), '--quiet', *FAST, '-o', str(tmp_path / 'out')]) == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if 'warning' in line]
    if said is None:
        assert warnings == []
    else:
        assert len(warnings) == 1 and said in warnings[0], warnings
        assert 'stays in place, upright and facing the camera' in warnings[0]


def test_a_single_frame_clip_needs_frames_or_duration(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    clip = _write_clip(tmp_path, frames=1)
    assert synth.main(['--bvh', str(clip), *FAST, '-o', str(tmp_path / 'out')]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('mocap_synth: error:')
    assert 'single frame' in err and '--frames' in err and 'must be positive' not in err
    assert synth.main(['--bvh', str(clip), '--frames', '2', *FAST, '-o',
                       str(tmp_path / 'held')]) == 0
    assert 'its pose is held for the last 1 of the 2 frames' in capsys.readouterr().err


@pytest.mark.parametrize(('bones', 'message'), [
    ({'upper_arm': 0.0}, 'the left upper arm (LeftArm -> LeftForeArm) has zero length'),
    ({'forearm': 0.0}, 'the left forearm (LeftForeArm -> LeftHand) has zero length'),
    ({'half_shoulders': 0.0}, 'the shoulders (LeftArm and RightArm) coincide'),
])
def test_a_degenerate_skeleton_gives_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], bones: dict[str, float], message: str
) -> None:
    clip = _write_clip(tmp_path, frames=3, **bones)
    assert synth.main(['--bvh', str(clip), *FAST, '-o', str(tmp_path / 'out')]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith(f'mocap_synth: error: {message}')


def test_a_person_beyond_the_back_wall_is_seen_the_wall_moves_behind(
        capsys: pytest.CaptureFixture[str]) -> None:
    """At 4.5 m the person stood behind the wall (3.5 m) and the bag showed an empty room."""
    from mocap_ros.core.synth.renderer import LABEL_HEAD
    from mocap_ros.core.synth.scene import ScenePlacement

    options = synth._wall_behind_the_person(RenderOptions.compact(), 4.5)
    assert options.background_depth == pytest.approx(5.5)
    assert 'the back wall is moved from 3.5 m to 5.5 m' in capsys.readouterr().err
    source = SyntheticStereoSource(640, 480, 'rest', options=options,
                                   placement=ScenePlacement(distance=4.5))
    source.next_frame()
    assert source.last_render is not None
    assert np.count_nonzero(source.last_render.left_labels == LABEL_HEAD) > 50
    # Nearer than 2.5 m the scene is as before; nearer than 1 m the user is told why.
    assert synth._wall_behind_the_person(RenderOptions(), 2.0) == RenderOptions()
    assert capsys.readouterr().err == ''
    synth._wall_behind_the_person(RenderOptions(), 0.8)
    assert 'nearer than the disparity node matches by default' in capsys.readouterr().err
