"""Regression on real human motion: a CMU clip rendered at test time, replayed through the graph.

The clip (``../shared/data/mocap/cmu_141_16_wave_hello.bvh``: a right-arm wave, the left arm
idle; it may not be committed, so the test skips where ``../shared`` is absent) is retargeted
onto the body model by ``mocap_synth --bvh`` with its default sensor noise and lighting (the
bag is not committed, so its size does not matter); 90 frames at 30 fps (3 s of the clip played at
the 60 fps subject 141 was captured at), replayed by ``mocap_graph --source bag --record``
at the committed bags' rate (``test_regression.REGRESSION_FPS``) and evaluated against the
rendered ground truth.

Bounds, and why:
* head and hands: median <= 3 cm, p95 <= 6 cm, as for the built-in gestures: the attention
  stage sees the same rendered scene, only the arm trajectories are real;
* elbow median <= 8 cm, as for the built-in gestures (measured 5.0 cm with the elbow prior;
  the waving right elbow alone 7.6 cm: a real wave swings the upper arm while the forearm
  stays raised, where the hand alone constrains the elbow least);
* a JointState for >= 95 % of the frames, no joint-limit violation, no self-collision
  (``mocap_synth`` frees retargeted frames of self-collisions by default).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from test_regression import REGRESSION_FPS

from mocap_ros.tools.demo import evaluate_replay, replay

pytestmark = [pytest.mark.dds, pytest.mark.slow, pytest.mark.serial]

CLIP = 'cmu_141_16_wave_hello.bvh'
FRAMES = 90
HEAD_HAND_MEDIAN_CM = 3.0
HEAD_HAND_P95_CM = 6.0
ELBOW_MEDIAN_CM = 8.0
MIN_OUT_RATIO = 0.95


def test_cmu_wave_through_the_graph(shared_mocap_dir: Path, tmp_path: Path) -> None:
    clip = shared_mocap_dir / CLIP
    if not clip.is_file():
        pytest.skip(f'{clip} not found')
    bag = tmp_path / 'cmu_wave'
    subprocess.run([sys.executable, '-m', 'mocap_ros.tools.synth', '--bvh', str(clip),
                    '--bvh-fps', '60', '--frames', str(FRAMES), '--quiet',
                    '-o', str(bag)], check=True, timeout=300)
    out = tmp_path / 'run'
    result = replay(bag, out, fps=REGRESSION_FPS, capture=True, timeout=240)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    metrics = evaluate_replay(bag, out)
    table = metrics['table']
    for region, values in metrics['regions'].items():
        assert values['error_cm']['count'] > 0, f'{region} never found\n{table}'
        assert values['error_cm']['median'] <= HEAD_HAND_MEDIAN_CM, table
        assert values['error_cm']['p95'] <= HEAD_HAND_P95_CM, table
    assert metrics['elbow_error_cm']['both']['median'] <= ELBOW_MEDIAN_CM, table
    assert metrics['frames']['in'] == FRAMES
    assert metrics['frames']['out'] >= MIN_OUT_RATIO * FRAMES, table
    assert metrics['limit_violations'] == 0, table
    assert metrics['collisions'] == 0, table
