"""A user's mistake on the command line: non-zero exit, a one-line message, no traceback.

Each tool and each node's console entry point is run as a subprocess with a missing file, a
bad option value, or a wrong bag. Tools built on argparse print their usage before the error
line; every other message is exactly one line on stderr.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


def run(script: str, module: str, args: list[str], cwd: Path = REPO,
        timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    """Run the console script (or its module when the script is not installed)."""
    command = [str(BIN / script)] if (BIN / script).is_file() else [sys.executable, '-m', module]
    return subprocess.run(command + args, cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, 'PYTHONUNBUFFERED': '1'})


def assert_one_line_error(result: subprocess.CompletedProcess[str], fragment: str,
                          usage: bool = False) -> None:
    text = f'stdout:\n{result.stdout}\nstderr:\n{result.stderr}'
    assert result.returncode != 0, text
    assert 'Traceback' not in result.stderr + result.stdout, text
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert lines, text
    assert fragment in lines[-1], text
    if usage:
        assert lines[0].startswith('usage:') and 'error:' in lines[-1], text
    else:
        errors = [line for line in lines if 'error' in line.lower()]
        assert errors == [lines[-1]], text


@pytest.fixture(scope='module')
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from test_stereo_sources import write_bag

    root = tmp_path_factory.mktemp('cli')
    out = {'root': root}
    (root / 'bad.yaml').write_text('image_width: [320\n', encoding='utf-8')
    (root / 'list.yaml').write_text('- 1\n', encoding='utf-8')
    (root / 'bad.bvh').write_text('HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n', encoding='utf-8')
    (root / 'junk.mcap').write_bytes(os.urandom(300))
    (root / 'empty').mkdir()
    write_bag(root / 'stereo_only', 2)
    cut = root / 'cut'
    cut.mkdir()
    storage = next((root / 'stereo_only').glob('*.mcap'))
    (cut / 'metadata.yaml').write_bytes((root / 'stereo_only' / 'metadata.yaml').read_bytes())
    (cut / storage.name).write_bytes(storage.read_bytes()[: storage.stat().st_size // 2])
    for name in ('bad.yaml', 'list.yaml', 'bad.bvh', 'junk.mcap', 'empty', 'stereo_only',
                 'cut'):
        out[name] = root / name
    return out


GRAPH_CASES = [
    (['--domain-id', '999'], '--domain-id must be within 0..232', False),
    (['--source', 'bag'], '--source bag needs --bag PATH', False),
    (['--source', 'bag', '--bag', '/nonexistent_bag'], 'does not exist', False),
    (['--source', 'bag', '--bag', '{empty}'], 'no metadata.yaml; give the .mcap', False),
    (['--source', 'bag', '--bag', '{cut}'], 'mcap recover FILE', False),
    (['--params-file', '/nonexistent.yaml'], 'not found', False),
    (['--params-file', '{bad.yaml}'], 'is not valid YAML', False),
    (['--params-file', '{list.yaml}'], 'is not a mapping', False),
    (['--nodes', 'foo'], "unknown node 'foo'", False),
    (['--fps', 'fast'], "invalid float value: 'fast'", True),
    (['--on-failure', 'explode'], 'invalid choice', True),
]


def _fill(args: list[str], files: dict[str, Path]) -> list[str]:
    """Replace ``{name}`` in each argument by the path of that test file."""
    out = []
    for arg in args:
        for name, path in files.items():
            arg = arg.replace(f'{{{name}}}', str(path))
        out.append(arg)
    return out


@pytest.mark.dds
@pytest.mark.parametrize('args, fragment, usage', GRAPH_CASES)
def test_graph_errors(files, args, fragment, usage) -> None:  # type: ignore[no-untyped-def]
    result = run('mocap_graph', 'mocap_ros.tools.graph', [*_fill(args, files), '--duration', '3'])
    assert_one_line_error(result, fragment, usage)


#: BVH clips of test_synth_errors (arguments of bvh_samples.arm_skeleton), written on demand.
SYNTH_CLIPS: dict[str, dict[str, object]] = {
    'rate_as_frame_time.bvh': {'frames': 3, 'frame_time': '120'},
    'one_frame.bvh': {'frames': 1},
    'zero_upper_arm.bvh': {'frames': 2, 'upper_arm': 0.0},
    'zero_forearm.bvh': {'frames': 2, 'forearm': 0.0},
    'shoulders_coincide.bvh': {'frames': 2, 'half_shoulders': 0.0},
}


@pytest.mark.parametrize('args, fragment, usage', [
    (['--bvh', '/nonexistent.bvh'], 'cannot read BVH file', False),
    (['--bvh', '{bad.bvh}'], 'no MOTION section', False),
    (['--frames', '-3'], '--frames must be positive', False),
    (['--gesture', 'nosuch'], "unknown gesture 'nosuch'", False),
    (['--fps', 'x'], "invalid float value: 'x'", False),  # one line, with '(see --help)'
    (['--bvh', '{rate_as_frame_time.bvh}'], 'looks like a frame rate', False),
    (['--bvh', '{one_frame.bvh}'], 'single frame, so no duration', False),
    (['--bvh', '{zero_upper_arm.bvh}'], 'left upper arm (LeftArm -> LeftForeArm) has zero',
     False),
    (['--bvh', '{zero_forearm.bvh}'], 'left forearm (LeftForeArm -> LeftHand) has zero', False),
    (['--bvh', '{shoulders_coincide.bvh}'], 'the shoulders (LeftArm and RightArm) coincide',
     False),
])
def test_synth_errors(files, args, fragment, usage) -> None:  # type: ignore[no-untyped-def]
    from bvh_samples import arm_skeleton

    out = files['root'] / 'synth_out'
    clips = {}
    for name, options in SYNTH_CLIPS.items():
        if any(f'{{{name}}}' in arg for arg in args):
            clips[name] = files['root'] / name
            clips[name].write_text(arm_skeleton(**options), encoding='utf-8')  # type: ignore
    result = run('mocap_synth', 'mocap_ros.tools.synth',
                 [*_fill(args, {**files, **clips}), '-o', str(out)])
    assert_one_line_error(result, fragment, usage)
    assert not (out / 'metadata.yaml').exists()


@pytest.mark.parametrize('args, fragment, usage', [
    (['/nonexistent_bag'], 'does not exist', False),
    (['{empty}'], 'cannot open bag', False),
    (['{junk.mcap}'], 'File magic is invalid.; not an MCAP file', False),
    (['{cut}'], 'cannot open bag', False),
    (['{stereo_only}'], 'has no /ground_truth/* topic', False),
    ([], 'the following arguments are required: bag', True),
])
def test_eval_errors(files, args, fragment, usage) -> None:  # type: ignore[no-untyped-def]
    result = run('mocap_eval', 'mocap_ros.tools.eval', _fill(args, files))
    assert_one_line_error(result, fragment, usage)


@pytest.mark.parametrize('args, fragment, usage', [
    (['--images', '/nonexistent'], 'image folder not found', False),
    (['--images', '{empty}'], 'no images match', False),
    (['--images', '{empty}', '--board', '3'], 'board must be COLSxROWS', True),
    (['--camera', '/dev/no_such_camera', '--timeout', '2'], 'cannot open camera', False),
    ([], 'one of the arguments --images --camera is required', True),
])
def test_calibrate_errors(files, args, fragment, usage) -> None:  # type: ignore[no-untyped-def]
    result = run('mocap_calibrate', 'mocap_ros.tools.calibrate', _fill(args, files),
                 cwd=files['root'])
    assert_one_line_error(result, fragment, usage)


def test_disparity_tool_errors(tmp_path: Path) -> None:
    result = run('mocap_disparity', 'mocap_ros.tools.disparity_tool',
                 [str(tmp_path / 'left.png'), str(tmp_path / 'right.png')])
    assert_one_line_error(result, 'left.png not found')
    (tmp_path / 'left.png').write_text('not an image')
    result = run('mocap_disparity', 'mocap_ros.tools.disparity_tool',
                 [str(tmp_path / 'left.png'), str(tmp_path / 'right.png')])
    assert_one_line_error(result, 'cannot read the image')


@pytest.mark.parametrize('args, fragment, usage', [
    (['--scale', '9'], 'model scale of 9, outside the range', False),
    (['--height', '0.2'], 'outside the range the pose generator accepts', False),
    (['--scale', '1.1', '--height', '1.8'], 'not allowed with argument', True),
    (['--body-model', '/nonexistent.yaml'], 'cannot read body model', False),
    (['-o', '/nonexistent_dir/u.urdf'], 'No such file or directory', False),
])
def test_urdf_tool_errors(args, fragment, usage) -> None:  # type: ignore[no-untyped-def]
    result = run('mocap_urdf', 'mocap_ros.tools.urdf_tool', args)
    assert_one_line_error(result, fragment, usage)


@pytest.mark.parametrize('args, fragment', [
    (['solver', '--frames', 'many'], "argument --frames: 'many' is not an integer"),
    (['--only', 'nosuch'], 'unknown benchmark nosuch'),
    (['nosuch_command_or_option', '--only', 'nosuch'],
     "unknown benchmark 'nosuch_command_or_option'"),
    (['nosuch'], "unknown benchmark 'nosuch' (one of solver, stages"),  # not the whole suite
    (['--nope'], 'unrecognized arguments: --nope'),
    (['--only', 'solver', '--sizes', '320x240'], 'unrecognized arguments: --sizes'),
])
def test_bench_errors(args, fragment) -> None:  # type: ignore[no-untyped-def]
    result = run('mocap_bench', 'mocap_ros.tools.bench', args)
    assert_one_line_error(result, fragment, usage=True)


RIGHT_INFO = ['-p', 'right_camera_info_url:=config/stereo_right.yaml']
NODE_CASES = [
    ('pose_generator', ['-p', 'alternatives:=1000'], 'alternatives'),
    ('pose_generator', ['-p', 'markers_rate_hz:=fast'], 'markers_rate_hz'),
    ('model_scaler', ['-p', 'posture:=lying'], "parameter 'posture'"),
    ('model_scaler', ['--params-file', '{bad.yaml}'], "Couldn't parse params file"),
    ('attention', ['-p', 'min_confidence:=2.0'], 'min_confidence'),
    ('disparity', ['-p', 'block_size:=8'], 'block_size 8 must be odd'),
    ('disparity', ['-p', 'algorithm:=magic'], "parameter 'algorithm'"),
    ('stereo_driver', ['-p', 'source:=bag', '-p', 'bag_path:={junk.mcap}'], 'cannot open bag'),
    # Unset, they had named the current directory ("cannot open bag '.'").
    ('stereo_driver', ['-p', 'source:=bag'], 'source bag needs bag_path (-p bag_path:=PATH)'),
    ('stereo_driver', ['-p', 'source:=images'], 'source images needs image_folder'),
    ('stereo_driver', ['-p', 'source:=video'], 'source video needs left_video'),
    ('stereo_driver', ['-p', 'source:=bag', '-p', 'bag_path:={cut}'], 'cannot open bag'),
    ('stereo_driver', ['-p', 'source:=bag', '-p', 'bag_path:={stereo_only}',
                       '-p', 'left_topic:=/camera/left'], "no image topic '/camera/left'"),
    ('stereo_driver', ['-p', 'source:=images', '-p', 'image_folder:=test/data/opencv_chessboard',
                       '-p', 'left_camera_info_url:={bad.yaml}', *RIGHT_INFO],
     'cannot read camera_info'),
    ('stereo_driver', ['-p', 'source:=images', '-p', 'image_folder:=test/data/opencv_chessboard',
                       '-p', 'left_camera_info_url:={list.yaml}', *RIGHT_INFO], 'camera_info'),
    ('stereo_driver', ['-p', 'source:=images', '-p', 'image_folder:=test/data/opencv_chessboard',
                       '-p', 'left_camera_info_url:=package://no_such_rig/left.yaml',
                       *RIGHT_INFO], "package 'no_such_rig' not found"),
    # One camera's file alone: the other would silently take the synthetic rig's.
    ('stereo_driver', ['-p', 'source:=images', '-p', 'image_folder:=test/data/opencv_chessboard',
                       *RIGHT_INFO],
     'right_camera_info_url is set but left_camera_info_url is not'),
]


@pytest.mark.dds
@pytest.mark.parametrize('node, args, fragment', NODE_CASES)
def test_node_start_errors(files, node, args, fragment) -> None:  # type: ignore[no-untyped-def]
    result = run(node, f'mocap_ros.nodes.{node}', ['--ros-args', *_fill(args, files)],
                 timeout=30.0)
    text = f'stdout:\n{result.stdout}\nstderr:\n{result.stderr}'
    assert result.returncode == 1, text
    assert 'Traceback' not in result.stderr + result.stdout, text
    # rcl logs its own [ERROR] line for an unparsable params file; the node says one line.
    errors = [line for line in result.stderr.splitlines() if line.startswith('error: ')]
    assert len(errors) == 1 and fragment in errors[0], text
