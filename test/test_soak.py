"""A short soak (about 40 s of the whole synthetic graph at 30 fps, a process per node and
then in one container): the run completes, the report has every figure, no process's RSS grows
by 5 % or more after the warm-up, and no head found by the attention node is lost without being
counted.

Latency creep is printed but not asserted here (no timing assertions in tests: the machine is
shared); the 10-minute run is ``mocap_soak --duration 600``.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mocap_ros.tools.graph_spec import CONTAINER_NAME, NODE_NAMES

pytestmark = [pytest.mark.dds, pytest.mark.slow]
REPO = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize(('graph_options', 'processes'), [
    pytest.param([], set(NODE_NAMES), id='a-process-per-node'),
    pytest.param(['--', '--container'], {CONTAINER_NAME}, id='container'),
])
def test_short_soak(tmp_path: Path, graph_options: list[str], processes: set[str]) -> None:
    report_path = tmp_path / 'soak.json'
    result = subprocess.run(
        [sys.executable, '-m', 'mocap_ros.tools.soak', '--duration', '40', '--warmup', '12',
         '--interval', '2', '--json', str(report_path), '--log', str(tmp_path / 'graph.log'),
         *graph_options],
        cwd=REPO, capture_output=True, text=True, timeout=240)
    text = f'{result.stdout}\n{result.stderr}\n' + (tmp_path / 'graph.log').read_text(
        errors='replace')[-4000:]
    assert result.returncode in (0, 1), text  # 1: a bound broken (checked below), 2: no run
    assert 'Traceback' not in result.stdout + result.stderr, text
    report = json.loads(report_path.read_text(encoding='utf-8'))
    for key in ('duration_s', 'warmup_s', 'load_average', 'rss', 'latency', 'frames',
                'graph_exit', 'failures'):
        assert key in report, key
    assert set(report['rss']) == processes, text
    for name, rss in report['rss'].items():
        assert len(rss['pids']) == 1, f'{name} restarted'
        assert rss['samples'] >= 10
        assert rss['growth_pct'] < 5.0, (name, rss)
    latency = report['latency']
    for key in ('first_p50_ms', 'first_p95_ms', 'last_p50_ms', 'last_p95_ms', 'creep_ms'):
        assert latency[key] >= 0.0 or key == 'creep_ms'
    frames = report['frames']
    assert frames['frames_out'] > 100 and frames['frames_in'] >= frames['frames_out'], frames
    assert frames['unexplained'] == 0, frames
    assert report['graph_exit'] == 0, text
    assert 'result: ' in result.stdout and 'RSS after warm-up' in result.stdout
    # Only latency creep may have failed (the machine is shared).
    assert all(f.startswith('latency creep') for f in report['failures']), report['failures']


def test_frames_from_before_the_probe_saw_an_input_are_not_counted() -> None:
    # A live driver publishes from its start; the probe's camera_info reader can match later
    # than its joint-state reader (seen in CI: 1208 frames out for 1195 in).
    import threading
    from types import SimpleNamespace

    from mocap_ros.tools.soak import frame_figures

    stamps = list(range(0, 100))
    probe = SimpleNamespace(
        lock=threading.Lock(),
        inputs={s: s for s in stamps[13:]},
        heads={s: s for s in stamps},
        outputs={s: s for s in stamps if s != 50},
        counters={'disparity': {'processed': 87, 'skipped': 0},
                  'attention': {'frames': 87, 'skipped': 0, 'heads_found': 87},
                  'pose_generator': {'skipped': 1}})
    frames = frame_figures(probe, cutoff_ns=1000)  # type: ignore[arg-type]
    assert (frames.frames_in, frames.heads, frames.frames_out) == (87, 87, 86)
    assert frames.heads_without_output == 1 and frames.unexplained == 0
