"""The main job on a short run: Fig. 6 PNG frames, the GIF, the joint-angle plot, metrics.json.

A 24-frame ``mocap_synth`` bag (slow wave, 15 fps) goes through the real graph (processes,
DDS) exactly as ``mocap_graph --demo`` replays the committed bag; the pictures are read back
and checked for what a person looks at: three panels, the head mark yellow and the hand
marks green where the true head and hands are, an animated GIF, one plot per joint.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from mocap_ros.core import figures as fig
from mocap_ros.tools.demo import bag_frame_rate, run_demo, strip_demo_option

FRAMES = 24


@pytest.fixture(scope='module')
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    root = tmp_path_factory.mktemp('demo')
    bag = root / 'bag'
    subprocess.run([sys.executable, '-m', 'mocap_ros.tools.synth', '--gesture', 'slow_wave',
                    '--fps', '15', '--frames', str(FRAMES), '--compact', '--quiet',
                    '-o', str(bag)], check=True, timeout=120)
    outdir = root / 'out'
    status = run_demo(outdir, bag)
    return outdir, status


@pytest.mark.dds
@pytest.mark.slow
def test_demo_writes_pictures_and_metrics(demo: tuple[Path, int]) -> None:
    outdir, status = demo
    assert status == 0
    frames = sorted((outdir / 'frames').glob('*.png'))
    metrics = json.loads((outdir / 'metrics.json').read_text(encoding='utf-8'))
    assert metrics['frames']['in'] == FRAMES
    assert len(frames) == len({*frames}) and len(frames) >= FRAMES // 2
    assert metrics['frames']['out'] >= len(frames)
    head = metrics['regions']['head']
    assert 0.0 <= head['error_cm']['median'] < 5.0, 'the synthetic head is found within cm'
    assert metrics['pose_frames'] > 0 and metrics['limit_violations'] == 0
    assert 'table' not in metrics, 'the printed table is not part of the JSON'

    panel = cv2.imread(str(frames[0]))
    assert panel is not None
    assert panel.shape[1] == 3 * 320 + 2 * 4, 'left image | disparity | model'
    left = panel[:240, :320]
    assert (np.all(left == fig.HEAD_COLOUR, axis=2)).sum() > 20, 'head marked yellow'
    assert (np.all(left == fig.HAND_COLOUR, axis=2)).sum() > 20, 'hands marked green'
    disparity = panel[30:240, 324:644]
    assert disparity.std() > 10, 'a colour-mapped disparity, not an empty panel'

    from PIL import Image

    with Image.open(outdir / 'demo.gif') as gif:
        assert gif.n_frames >= 2
        assert gif.size == (panel.shape[1], panel.shape[0])

    plot = cv2.imread(str(outdir / 'joint_angles.png'))
    assert plot is not None and plot.shape[:2] == (760, 1600)
    for colour in fig.ESTIMATE_COLOURS[:2]:
        assert np.all(plot == colour, axis=2).sum() > 50, 'estimates of both arms plotted'


@pytest.mark.dds
@pytest.mark.slow
def test_demo_head_mark_sits_on_the_true_head(demo: tuple[Path, int]) -> None:
    from mocap_ros.tools.eval import read_run

    outdir, _ = demo
    _, truth, _ = read_run(outdir.parent / 'bag')
    info = _first_camera_info(outdir.parent / 'bag')
    camera = fig.Intrinsics(info.p[0], info.p[5], info.p[2], info.p[6])
    true_pixels = np.array([camera.project(p) for p in truth['head'].values])
    panel = cv2.imread(str(sorted((outdir / 'frames').glob('*.png'))[0]))
    yellow = np.argwhere(np.all(panel[:240, :320] == fig.HEAD_COLOUR, axis=2))
    assert yellow.size
    centre_xy = yellow.mean(axis=0)[::-1]
    assert np.min(np.linalg.norm(true_pixels - centre_xy, axis=1)) < 6, 'ring around the head'


def _first_camera_info(bag: Path):  # type: ignore[no-untyped-def]
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.topic == '/stereo/left/camera_info']
        for connection, _, raw in reader.messages(connections=connections):
            return reader.deserialize(raw, connection.msgtype)
    raise AssertionError('no camera_info')


def test_bag_frame_rate_from_metadata(tmp_path: Path) -> None:
    bag = tmp_path / 'b'
    bag.mkdir()
    (bag / 'metadata.yaml').write_text(
        'rosbag2_bagfile_information:\n'
        '  duration: {nanoseconds: 2000000000}\n'
        '  topics_with_message_count:\n'
        '  - message_count: 31\n'
        '    topic_metadata: {name: /stereo/left/camera_info}\n', encoding='utf-8')
    assert bag_frame_rate(bag) == pytest.approx(15.0)
    with pytest.raises(ValueError, match='metadata'):
        bag_frame_rate(tmp_path / 'missing')


def test_demo_refuses_a_path_that_is_not_a_bag(tmp_path: Path) -> None:
    assert run_demo(tmp_path / 'out', tmp_path / 'nothing') == 2


def test_demo_option_is_stripped_from_the_graph_arguments() -> None:
    assert strip_demo_option(['--demo', 'out', '--duration', '5']) == ['--duration', '5']
    assert strip_demo_option(['--quiet', '--demo=out/demo']) == ['--quiet']


def test_mocap_graph_demo_option_runs_the_demo(monkeypatch: pytest.MonkeyPatch,
                                               tmp_path: Path) -> None:
    from mocap_ros.tools import demo as demo_module
    from mocap_ros.tools import graph

    calls: list[tuple[Path, list[str]]] = []

    def fake_run_demo(outdir: Path, graph_args: list[str]) -> int:
        calls.append((outdir, list(graph_args)))
        return 7

    monkeypatch.setattr(demo_module, 'run_demo', fake_run_demo)
    assert graph.main(['--demo', str(tmp_path / 'd'), '--duration', '5']) == 7
    assert calls == [(tmp_path / 'd', ['--duration', '5'])]
