"""A short soak (about 30 s of the whole synthetic graph at 30 fps, a process per node and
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

pytestmark = [pytest.mark.dds, pytest.mark.slow, pytest.mark.serial]
REPO = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize(('graph_options', 'processes'), [
    pytest.param([], set(NODE_NAMES), id='a-process-per-node'),
    pytest.param(['--', '--container'], {CONTAINER_NAME}, id='container'),
])
def test_short_soak(tmp_path: Path, graph_options: list[str], processes: set[str]) -> None:
    report_path = tmp_path / 'soak.json'
    result = subprocess.run(
        [sys.executable, '-m', 'mocap_ros.tools.soak', '--duration', '20', '--warmup', '8',
         '--interval', '1.5', '--json', str(report_path), '--log', str(tmp_path / 'graph.log'),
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


SECOND = 10**9
FPS = 30


def _probe(inputs: dict[int, int], heads: dict[int, int], outputs: dict[int, int]):  # type: ignore[no-untyped-def]
    import threading
    from types import SimpleNamespace

    from mocap_ros.tools.soak import CounterTrack

    tracks = {name: CounterTrack() for name in ('disparity', 'attention', 'pose_generator')}
    return SimpleNamespace(lock=threading.Lock(), inputs=inputs, heads=heads, outputs=outputs,
                           tracks=tracks)


def _steady_run(seconds: int, attention_missing: int = 0, incomplete: int = 0):  # type: ignore[no-untyped-def]
    """30 fps for ``seconds``: the probe sees every frame from 0.5 s on; disparity and the pose
    generator report running totals that include 40 frames from before the probe, attention
    reports per period, from 2.3 s on (its first message matched late); in its period ending at
    5.3 s it gets ``attention_missing`` frames fewer, ``incomplete`` of them incomplete."""
    frames = seconds * FPS
    arrival = {i: i * SECOND // FPS + 5 * 10**6 for i in range(frames)}  # stamp = index
    seen = {i: t for i, t in arrival.items() if t >= SECOND // 2}
    probe = _probe(inputs=seen, heads=dict(seen), outputs=dict(seen))
    for k in range(1, seconds):
        t = k * SECOND + 10**8
        done = sum(1 for a in arrival.values() if a <= t)
        probe.tracks['disparity'].add(t, {'processed': 40 + done, 'skipped': 0,
                                          'incomplete': 0})
        probe.tracks['pose_generator'].add(t, {'frames': 40 + done, 'skipped': 0})
    last = 0
    for k in range(2, seconds):
        t = k * SECOND + 3 * 10**8
        done = sum(1 for a in arrival.values() if a <= t)
        missing = attention_missing if k == 5 else 0
        probe.tracks['attention'].add(t, {'frames': done - last - missing, 'skipped': 0,
                                          'heads_found': done - last - missing,
                                          'incomplete': incomplete if k == 5 else 0},
                                      per_period=True)
        last = done
    return probe


def test_the_drops_are_counted_where_every_node_counted_frames() -> None:
    # Counted from the nodes' starts, disparity's totals held 40 frames attention's periods
    # never covered: they showed as dropped before attention (79 in a 10-minute soak where
    # every frame but the ones without a head gave a joint state).
    from mocap_ros.tools.soak import frame_figures

    frames = frame_figures(_steady_run(12), cutoff_ns=100 * SECOND)
    assert frames.drops == {'before_disparity, lost whole': 0,
                            'before_disparity, incomplete pair': 0, 'disparity_bad_pair': 0,
                            'before_attention, lost whole': 0,
                            'before_attention, incomplete frame': 0,
                            'attention_bad_frame': 0, 'attention_no_head': 0,
                            'pose_generator_skipped': 0}
    # From attention's first period with frames in it (3.3 s) to disparity's last message.
    assert frames.counted_s == pytest.approx(11.1 - 3.3)
    assert frames.counted_in == frames.counted_out == pytest.approx(7.8 * FPS, abs=1)


def test_frames_before_a_node_matched_the_driver_are_not_counted_as_lost() -> None:
    # One process per node: the probe can match the driver a second before disparity does, and
    # the frames between showed as 18-31 "lost whole before disparity" in soaks at 30 fps.
    from mocap_ros.tools.soak import CounterTrack, frame_figures

    probe = _steady_run(12)
    late = CounterTrack()
    for t, totals in zip(probe.tracks['disparity'].times, probe.tracks['disparity'].totals,
                         strict=True):
        before_match = t < 4 * SECOND
        late.add(t, {**totals, 'processed': 40 + 3 * FPS if before_match else totals['processed']})
    probe.tracks['disparity'] = late
    frames = frame_figures(probe, cutoff_ns=100 * SECOND)
    assert frames.drops['before_disparity, lost whole'] == 0
    assert frames.counted_s == pytest.approx(11.1 - 4.1)


def test_a_frame_attention_did_not_get_is_counted_before_it() -> None:
    from mocap_ros.tools.soak import frame_figures

    frames = frame_figures(_steady_run(12, attention_missing=3, incomplete=1),
                           cutoff_ns=100 * SECOND)
    assert frames.drops['before_attention, lost whole'] == 2
    assert frames.drops['before_attention, incomplete frame'] == 1
    assert frames.drops['before_disparity, lost whole'] == 0


def test_frames_from_before_the_probe_saw_an_input_are_not_counted() -> None:
    # A live driver publishes from its start; the probe's camera_info reader can match later
    # than its joint-state reader (seen in CI: 1208 frames out for 1195 in).
    from mocap_ros.tools.soak import frame_figures

    stamps = list(range(0, 100))
    probe = _probe(inputs={s: s for s in stamps[13:]}, heads={s: s for s in stamps},
                   outputs={s: s for s in stamps if s != 50})
    probe.tracks['pose_generator'].add(99, {'frames': 99, 'skipped': 1})
    frames = frame_figures(probe, cutoff_ns=1000)
    assert (frames.frames_in, frames.heads, frames.frames_out) == (87, 87, 86)
    assert frames.heads_without_output == 1 and frames.unexplained == 0


def test_the_soaked_graph_gets_a_frame_rate_only_for_the_synthetic_scene() -> None:
    """mocap_graph refuses --fps with a bag (it plays with its recorded timing)."""
    from pathlib import Path

    from mocap_ros.tools.soak import _graph_command

    params = Path('p.yaml')
    assert '--fps' in _graph_command(['--container'], 30.0, params)
    for extra in (['--bag', 'b'], ['--source', 'bag', '--bag', 'b'], ['--video', 'v.mp4']):
        assert '--fps' not in _graph_command(extra, 30.0, params), extra
