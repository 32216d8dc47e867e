"""mocap_bench runs in tiny configurations and reports the fields it promises (no timings)."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mocap_ros.tools import bench

MACHINE_FIELDS = {'cpu', 'cores', 'usable_cores', 'python', 'numpy', 'opencv', 'load_average',
                  'stereo_bm_reference_ms'}


def test_machine_info_describes_the_machine() -> None:
    info = bench.machine_info()
    assert set(info) >= MACHINE_FIELDS
    assert info['cores'] >= 1
    assert len(info['load_average']) == 3
    assert info['stereo_bm_reference_ms'] > 0.0


def test_speed_reference_matches_the_shifted_pair() -> None:
    """The reference times a real match: the pair's shift comes out as its disparity."""
    import cv2

    left, right = bench.reference_pair()
    disparity = cv2.StereoBM.create(48, 9).compute(left, right).astype(np.float32) / 16.0
    valid = disparity[:, 60:-20][disparity[:, 60:-20] > 0]
    assert valid.size > 0.9 * disparity[:, 60:-20].size
    assert np.median(valid) == pytest.approx(bench.REFERENCE_SHIFT_PX, abs=0.5)
    assert bench.speed_reference_ms(repeats=3) > 0.0


def test_every_benchmark_is_registered_and_in_the_bare_run() -> None:
    parser = bench.build_parser()
    for name in ('solver', 'stages', 'graph', 'peer'):
        args = parser.parse_args([name])
        assert callable(args.run) and callable(args.collect)
        assert callable(args.report) and callable(args.figures)
    assert set(bench.DEFAULT_RUN) == {'solver', 'stages', 'graph', 'peer'}


def test_stages_prints_every_stage_and_writes_json(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'stages.json'
    status = bench.main(['stages', '--sizes', '160x120', '--frames', '3', '--repeat', '1',
                         '--json', str(out)])
    assert status == 0
    text = capsys.readouterr().out
    for stage in ('disparity', 'face', 'silhouette', 'skin', 'tracking', '3d', 'attention',
                  'messages', 'vision'):
        assert f' {stage} ' in text, stage
    data = json.loads(out.read_text(encoding='utf-8'))
    assert set(data['machine']) >= MACHINE_FIELDS
    rows = data['stages']['rows']
    assert {row['stage'] for row in rows} >= {'disparity', 'attention', 'vision'}
    for row in rows:
        assert row['size'] == '160x120'
        assert row['samples'] == 4  # ping-pong over 3 frames: 0 1 2 1
        assert 0.0 < row['median_ms'] <= row['p99_ms']
        # The attention processor times its stages by the wall clock alone: no CPU figure
        # (it had been the wall time again, under the CPU heading).
        lap = row['stage'] in ('face', 'silhouette', 'skin', 'tracking', '3d')
        assert (row['cpu_median_ms'] is None) == lap, row


def test_paced_stages_start_frames_on_a_clock(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'paced.json'
    started = time.monotonic()
    status = bench.main(['stages', '--sizes', '160x120', '--frames', '3', '--repeat', '3',
                         '--pace', '20', '--json', str(out)])
    elapsed = time.monotonic() - started
    assert status == 0
    assert 'frames started at 20 fps' in capsys.readouterr().out
    data = json.loads(out.read_text(encoding='utf-8'))['stages']
    assert data['pace_hz'] == 20.0
    rows = {row['stage']: row for row in data['rows']}
    # Warm-up pass back to back, then 3 passes of 4 frames, one every 50 ms.
    assert elapsed >= 12 * 0.05 - 0.05
    assert rows['pipeline']['samples'] == 12
    assert rows['pipeline']['median_ms'] >= rows['vision']['median_ms']
    for row in rows.values():
        assert row['median_ms'] <= row['p95_ms'] <= row['p99_ms']
    with pytest.raises(SystemExit):
        bench.main(['stages', '--pace', '-1'])


def test_peer_compares_with_ikpy_on_the_same_targets(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip('ikpy', reason='ikpy is the optional peer of the benchmark')
    out = tmp_path / 'peer.json'
    assert bench.main(['peer', '--frames', '3', '--cases', 'gesture', '--json',
                       str(out)]) == 0
    assert 'ikpy' in capsys.readouterr().out
    data = json.loads(out.read_text(encoding='utf-8'))['peer']
    assert data['fk_agreement_m'] < 1e-9  # same kinematics on both sides
    solvers = {row['solver']: row for row in data['rows']}
    assert set(solvers) == {'ours', 'ikpy zeros', 'ikpy warm'}
    for name in ('ikpy zeros', 'ikpy warm'):
        row = solvers[name]
        assert row['frames'] == 3
        assert row['speed_ratio'] > 0.0
        assert {'hand_error_median_mm', 'elbow_error_median_mm', 'p95_ms'} <= set(row)
    # Targets are reachable valid poses: our analytic solver lands on them.
    assert solvers['ours']['hand_error_median_mm'] < 1.0


def test_bare_run_prints_one_summary_and_writes_all(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'all.json'
    status = bench.main(['--only', 'solver,stages', '--json', str(out), '--frames', '3',
                         '--sizes', '160x120', '--repeat', '1'])
    assert status == 0
    text = capsys.readouterr().out
    assert text.count('== summary') == 1
    assert 'load average' in text
    data = json.loads(out.read_text(encoding='utf-8'))
    assert {'machine', 'figures', 'solver', 'stages'} <= set(data)
    groups = {figure['group'] for figure in data['figures']}
    assert groups == {'solver', 'stages'}
    for figure in data['figures']:
        assert {'name', 'value', 'unit'} <= set(figure)


def test_a_bad_option_is_a_usage_error() -> None:
    with pytest.raises(SystemExit) as exc:
        bench.main(['stages', '--sizes', '12'])
    assert exc.value.code == 2
    with pytest.raises(SystemExit):
        bench.main(['--only', 'nonsense'])


@pytest.mark.parametrize('args, said', [
    # A traceback and exit 1 before, or accepted: a row of nan, or a run that never ended.
    (['graph', '--rates', '-30'], "argument --rates: -30 is not in (0, 1000]"),
    (['graph', '--rates', '0'], 'is not in (0, 1000]'),
    (['graph', '--seconds', '-1'], "argument --seconds: -1 is not in (0, 3600]"),
    (['graph', '--seconds', 'nan'], 'is not in (0, 3600]'),
    (['graph', '--seconds', '1e9'], 'is not in (0, 3600]'),
    (['graph', '--warmup', '-1'], 'is not in [0, 600]'),
    (['graph', '--bag-frames', '0'], 'is not in [1, 100000]'),
    (['graph', '--gesture', 'dance'], "no gesture 'dance' (one of"),
    (['solver', '--frames', '0'], 'is not in [1, 1000000]'),
    (['solver', '--alternatives', '0'], 'is not in [1, 200]'),
    (['peer', '--frames', 'x'], "'x' is not an integer"),
    (['stages', '--repeat', '0'], 'is not in [1, 1000]'),
    (['stages', '--sizes', '100000x100000'], 'is too large (4096x4096 at most)'),
])
def test_a_bad_value_is_one_line_and_exit_2(args: list[str], said: str,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        bench.main(args)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert said in err and 'Traceback' not in err, err


def test_pss_is_sampled_over_the_window_and_a_gone_process_adds_nothing() -> None:
    import math
    import subprocess
    import sys

    from mocap_ros.tools import bench_graph

    child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(30)'])
    try:
        pids = {'me': os.getpid(), 'child': child.pid}
        started = time.monotonic()
        peaks, total = bench_graph._watch_pss(pids, 0.3)
        assert time.monotonic() - started >= 0.3
        assert peaks['me'] > peaks['child'] > 0
        assert max(peaks.values()) < total <= sum(peaks.values()) + 1e-6
    finally:
        child.kill()
        child.wait()
    assert math.isnan(bench_graph._pss_mb(child.pid))
    peaks, total = bench_graph._watch_pss({'me': os.getpid(), 'child': child.pid}, 0.0)
    assert peaks['child'] == 0.0 and total == peaks['me'] > 0


@pytest.mark.dds
@pytest.mark.serial
def test_graph_measures_a_short_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip('psutil', reason='psutil measures the node processes')
    out = tmp_path / 'graph.json'
    status = bench.main(['graph', '--sizes', '320x240', '--rates', '30', '--seconds', '1',
                         '--warmup', '1', '--bag-frames', '30', '--keep-dir',
                         str(tmp_path / 'work'), '--json', str(out)])
    assert status == 0
    assert 'latency' in capsys.readouterr().out
    sizes = json.loads(out.read_text(encoding='utf-8'))['graph']['sizes']
    # Both layouts by default: a process per node, then all of them in one container.
    processes = {'processes': {'stereo_driver', 'disparity', 'attention', 'model_scaler',
                               'pose_generator'},
                 'container': {'container'}}
    assert [size['layout'] for size in sizes] == list(processes)
    for size in sizes:
        run = size['runs'][0]
        assert run['frames'] > 0
        assert run['joint_states'] + run['dropped'] == run['frames']
        assert set(run['cpu_percent']) == processes[size['layout']]
        assert all(v > 0 for v in run['peak_rss_mb'].values())
        # A node's PSS counts its share of the pages it shares, so it is below its RSS.
        for name, pss in run['peak_pss_mb'].items():
            assert 0 < pss <= run['peak_rss_mb'][name]
        assert max(run['peak_pss_mb'].values()) <= run['peak_pss_mb_total']
        assert run['peak_pss_mb_total'] <= sum(run['peak_pss_mb'].values()) + 1e-6
        assert {'p50_ms', 'p95_ms', 'p99_ms'} <= set(run['latency'])


@pytest.mark.dds
@pytest.mark.serial
def test_frozen_graph_measures_the_messaging_alone(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str],
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip('psutil', reason='psutil measures the node processes')
    from mocap_ros.tools import graph
    from mocap_ros.tools.bench_graph import graph_figures

    started: list[tuple[str, ...]] = []
    plan_run = graph.plan_run

    def recording_plan_run(args: Any) -> Any:
        plan = plan_run(args)
        started.extend(process.argv for process in plan.processes)
        return plan

    monkeypatch.setattr(graph, 'plan_run', recording_plan_run)
    out = tmp_path / 'frozen.json'
    status = bench.main(['graph', '--sizes', '320x240', '--rates', '30', '--seconds', '1',
                         '--warmup', '1', '--bag-frames', '30', '--layouts', 'processes',
                         '--frozen', '--keep-dir', str(tmp_path / 'work'), '--json', str(out)])
    assert status == 0
    assert 'the figures are the messaging alone' in capsys.readouterr().out
    result = json.loads(out.read_text(encoding='utf-8'))['graph']
    (size,) = result['sizes']
    assert size['frozen'] is True and size['layout'] == 'processes'
    run = size['runs'][0]
    # Every frame still goes through all five nodes and comes out under its own stamp.
    assert run['frames'] > 0
    assert run['joint_states'] + run['dropped'] == run['frames']
    assert run['joint_states'] >= run['frames'] // 2
    assert set(run['cpu_percent']) == {'stereo_driver', 'disparity', 'attention',
                                       'model_scaler', 'pose_generator'}
    figures = graph_figures(result)
    assert figures and all('target' not in figure for figure in figures)
    assert all('frozen' in figure['name'] for figure in figures)
    # The nodes started were the frozen ones.
    modules = {argv[2] for argv in started if argv[1] == '-m'}
    assert {f'mocap_ros.tools.frozen_nodes.{name}' for name in run['cpu_percent']} <= modules


@pytest.mark.dds
@pytest.mark.serial
def test_transport_counts_what_it_received(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'transport.json'
    assert bench.main(['transport', '--rates', '100', '--seconds', '1', '--json',
                       str(out)]) == 0
    assert 'ms cpu / message' in capsys.readouterr().out
    result = json.loads(out.read_text(encoding='utf-8'))['transport']
    (row,) = result['rows']
    # About 100 messages in the 1 s window; the publisher's sleep only lowers the rate.
    assert 30 <= row['messages'] <= 110
    assert row['ms_per_message'] is not None and row['ms_per_message'] >= 0.0
    with pytest.raises(SystemExit):
        bench.main(['transport', '--rates', '0'])


def test_our_solver_reaches_every_target_of_the_peer_comparison() -> None:
    """Unrelated random frames are no motion: the comparison lifts the swing bound and the
    continuity of the angles, else a held arm is scored against a target it could not follow
    (hand p95 407 mm on 100 frames when continuity came in, with the bound already lifted)."""
    import numpy as np

    from mocap_ros.core.body_model import load_body_model
    from mocap_ros.tools.bench_peer import _targets, run_ours

    model = load_body_model()
    for case in ('random', 'gesture'):
        _, truth = _targets(model, case, 60, np.random.default_rng(0))
        ours = run_ours(model, truth, 20, unrelated_frames=case == 'random')
        assert ours['hand_error_p95_mm'] < 1.0, (case, ours)
