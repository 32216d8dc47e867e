"""``mocap_bench peer``: the pose generator against ikpy on the same hand targets.

ikpy is the numerical IK solver ROS4HRI's ``hri_body_detect`` uses. It is called as that node
calls it: one :class:`ikpy.chain.Chain` per arm, read from the URDF of our own model
(:func:`mocap_ros.core.urdf.urdf_from_dimensions`, so both solvers share the kinematics and
the joint limits), and ``chain.inverse_kinematics(target, optimizer='scalar')`` (SciPy's
bounded L-BFGS-B on the position error) from all-zero angles; also warm-started from the
previous frame's solution. Ours is :class:`~mocap_ros.core.pose_solver.UpperBodySolver` (the
pose generator's solver with its ``config/pose_generator.yaml`` settings: analytic IK, limits,
collision checks, the alternatives of equation (1), the elbow prior) solving both arms per
frame. On ``random`` targets its swing-rate bound and its continuity with the last frame are
lifted (``reacquire_after_s`` 0: the paper's search of the whole elbow circle, any
representation of the angles): frames that are unrelated to each other are not a motion to keep
smooth, and with the bounds a held arm would be scored against a target no person could reach
in 33 ms.

Targets are known valid poses, so the errors have a ground truth:

* ``random``: forward kinematics of random collision-free angles within the limits (frames
  unrelated to each other: warm start helps little);
* ``gesture``: the synthetic ``slow_wave`` gesture sampled at 30 fps (smooth motion: what the
  warm start is for).

Per frame (both arms): wall milliseconds (median, p95), and the hand and elbow errors (distance
from the solution's forward kinematics to the true hand and elbow, median and p95, mm). The
speed ratio is ikpy's median per frame over ours; the target is ours >= 50x faster at equal or
better hand error. ikpy is an optional dependency (``pip install .[bench]``).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from mocap_ros.core.body_model import (
    SIDES,
    BodyModel,
    FloatArray,
    Side,
    arm_forward_kinematics,
    load_body_model,
)
from mocap_ros.tools.bench_args import count

#: Ours must be at least this many times faster than ikpy per frame.
SPEED_TARGET = 50.0
_FK_TOLERANCE_M = 1e-9
#: Hand errors within this of each other count as equal (the target asks for equal or better).
_HAND_ERROR_TIE_MM = 0.1


def ikpy_chains(model: BodyModel) -> dict[Side, Any]:
    """One ikpy chain per arm, from the URDF of ``model``, from ``body`` to the hand."""
    import warnings

    from ikpy.chain import Chain

    from mocap_ros.core.urdf import urdf_from_dimensions

    text = urdf_from_dimensions(model.dimensions, model.limits)
    chains = {}
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / 'upper_body.urdf'
        path.write_text(text, encoding='utf-8')
        for side in SIDES:
            s = side[0]
            base = ['body', 'torso_fixed', 'torso', f'{s}_p_shoulder']
            with warnings.catch_warnings():
                warnings.simplefilter('ignore')  # ikpy warns about fixed links it keeps
                chain = Chain.from_urdf_file(str(path), base_elements=base, name=f'{s}_arm')
                mask = [link.name.startswith(f'{s}_') and not link.name.endswith('_fixed')
                        for link in chain.links]
                chains[side] = Chain.from_urdf_file(str(path), base_elements=base,
                                                    active_links_mask=mask, name=f'{s}_arm')
    return chains


def _joint_indices(chain: Any, side: Side) -> list[int]:
    """Chain link indices of theta1..theta4 (p, r, y shoulder, elbow)."""
    names = [link.name for link in chain.links]
    s = side[0]
    return [names.index(f'{s}_{j}') for j in ('p_shoulder', 'r_shoulder', 'y_shoulder', 'elbow')]


def ikpy_positions(chain: Any, side: Side, angles: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Elbow and hand of the chain at canonical ``angles`` (by ikpy's own kinematics)."""
    joints = np.zeros(len(chain.links))
    joints[_joint_indices(chain, side)] = angles
    frames = chain.forward_kinematics(joints, full_kinematics=True)
    elbow_index = _joint_indices(chain, side)[3]
    return frames[elbow_index][:3, 3], frames[-1][:3, 3]


def check_chains(model: BodyModel, chains: dict[Side, Any], rng: np.random.Generator) -> float:
    """Largest distance between ikpy's and our forward kinematics on random angles (m).

    Raises:
        RuntimeError: the two disagree, so the comparison would not be on the same model.

    """
    worst = 0.0
    for side, chain in chains.items():
        for _ in range(20):
            angles = rng.uniform(model.limits.lower, model.limits.upper)
            ours = arm_forward_kinematics(model.dimensions, side, angles)
            elbow, hand = ikpy_positions(chain, side, angles)
            worst = max(worst, float(np.linalg.norm(elbow - ours.elbow)),
                        float(np.linalg.norm(hand - ours.hand)))
    if worst > _FK_TOLERANCE_M:
        raise RuntimeError(f'ikpy chain and body model disagree by {worst:.3g} m')
    return worst


def _targets(model: BodyModel, case: str, frames: int,
             rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
    """Angle sets ``(F, 2, 4)`` and their true (elbow, hand) ``(F, 2, 2, 3)``."""
    if case == 'random':
        from mocap_ros.tools.bench import _valid_angle_sets

        angle_sets = _valid_angle_sets(model, frames, rng)
    else:
        from mocap_ros.core.synth.gestures import get_gesture, sample

        left, right = sample(get_gesture('slow_wave'), np.arange(frames) / 30.0)
        angle_sets = np.stack((left, right), axis=1)
    truth = np.array([
        [[arm_forward_kinematics(model.dimensions, side, pair[i]).elbow,
          arm_forward_kinematics(model.dimensions, side, pair[i]).hand]
         for i, side in enumerate(SIDES)]
        for pair in angle_sets
    ])
    return angle_sets, truth


def _summary(times_ms: list[float], hand_mm: list[float], elbow_mm: list[float]) -> dict[str, Any]:
    return {
        'frames': len(times_ms),
        'median_ms': float(np.median(times_ms)),
        'p95_ms': float(np.percentile(times_ms, 95)),
        'max_ms': float(np.max(times_ms)),
        'hand_error_median_mm': float(np.median(hand_mm)),
        'hand_error_p95_mm': float(np.percentile(hand_mm, 95)),
        'elbow_error_median_mm': float(np.median(elbow_mm)),
        'elbow_error_p95_mm': float(np.percentile(elbow_mm, 95)),
    }


def run_ours(model: BodyModel, truth: FloatArray, alternatives: int,
             unrelated_frames: bool = False) -> dict[str, Any]:
    """Our solver on the hand targets of ``truth``, one frame (both arms) at a time.

    ``unrelated_frames`` lifts the elbow swing-rate bound and the continuity of the angles
    (see the module docstring).
    """
    from mocap_ros.core.pose_solver import UpperBodySolver
    from mocap_ros.ros.params import load_defaults

    params = {**load_defaults('pose_generator'), 'alternatives': alternatives}
    if unrelated_frames:
        params['max_elbow_swing_rate_rad_s'] = float('inf')
        params['reacquire_after_s'] = 0.0
    solver = UpperBodySolver.from_params(model, params)
    for frame in truth[: min(20, len(truth))]:  # warm-up
        solver.solve(frame[0, 1], frame[1, 1])
    solver.reset()
    times, hands, elbows = [], [], []
    clock = time.perf_counter_ns
    for frame in truth:
        start = clock()
        result = solver.solve(frame[0, 1], frame[1, 1])
        times.append((clock() - start) * 1e-6)
        for i, arm in enumerate((result.left, result.right)):
            hands.append(1e3 * float(np.linalg.norm(arm.pose.hand - frame[i, 1])))
            elbows.append(1e3 * float(np.linalg.norm(arm.pose.elbow - frame[i, 0])))
    return _summary(times, hands, elbows)


def run_ikpy(chains: dict[Side, Any], truth: FloatArray, warm: bool) -> dict[str, Any]:
    """Ikpy on the same targets: both arms per frame, from zeros or from the last solution."""
    import warnings

    previous = {side: np.zeros(len(chain.links)) for side, chain in chains.items()}
    times, solve_times, hands, elbows = [], [], [], []
    clock = time.perf_counter_ns
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        for frame in truth:
            frame_ms = 0.0
            for i, side in enumerate(SIDES):
                chain = chains[side]
                initial = previous[side] if warm else None
                start = clock()
                joints = chain.inverse_kinematics(frame[i, 1], initial_position=initial,
                                                  optimizer='scalar')
                elapsed = (clock() - start) * 1e-6
                frame_ms += elapsed
                solve_times.append(elapsed)
                previous[side] = joints
                angles = np.asarray(joints)[_joint_indices(chain, side)]
                elbow, hand = ikpy_positions(chain, side, angles)
                hands.append(1e3 * float(np.linalg.norm(hand - frame[i, 1])))
                elbows.append(1e3 * float(np.linalg.norm(elbow - frame[i, 0])))
            times.append(frame_ms)
    out = _summary(times, hands, elbows)
    out['solve_median_ms'] = float(np.median(solve_times))
    out['solve_p95_ms'] = float(np.percentile(solve_times, 95))
    return out


def collect_peer(args: argparse.Namespace) -> dict[str, Any]:
    """Both solvers on both target sets; rows and ratios."""
    try:
        import ikpy  # noqa: F401
    except ImportError as exc:
        raise RuntimeError('ikpy is not installed (pip install ikpy, or the bench extra)') \
            from exc
    model = load_body_model()
    rng = np.random.default_rng(args.seed)
    chains = ikpy_chains(model)
    fk_gap = check_chains(model, chains, rng)
    rows = []
    for case in args.cases:
        _, truth = _targets(model, case, args.frames, rng)
        ours = run_ours(model, truth, args.alternatives, unrelated_frames=case == 'random')
        rows.append({'case': case, 'solver': 'ours', **ours})
        for warm in (False, True):
            peer = run_ikpy(chains, truth, warm)
            peer['speed_ratio'] = peer['median_ms'] / ours['median_ms']
            peer['hand_error_ratio'] = (peer['hand_error_median_mm']
                                        / max(ours['hand_error_median_mm'], 1e-6))
            rows.append({'case': case, 'solver': 'ikpy warm' if warm else 'ikpy zeros', **peer})
    import ikpy as ikpy_module

    return {'ikpy_version': getattr(ikpy_module, '__version__', 'unknown'),
            'fk_agreement_m': fk_gap, 'frames': args.frames, 'rows': rows}


def print_peer(result: dict[str, Any]) -> None:
    """Print the comparison table."""
    print(f'ikpy {result["ikpy_version"]} (optimizer="scalar", URDF joint limits) vs ours, '
          f'{result["frames"]} frames per case, both arms per frame; forward kinematics agree '
          f'to {result["fk_agreement_m"]:.1e} m')
    header = (f'{"case":8s} {"solver":11s} {"median ms":>9s} {"p95 ms":>8s} {"hand mm":>8s} '
              f'{"hand p95":>8s} {"elbow mm":>8s} {"elbow p95":>9s} {"x slower":>8s}')
    print(header)
    print('-' * len(header))
    for row in result['rows']:
        ratio = f'{row["speed_ratio"]:8.0f}' if 'speed_ratio' in row else f'{"1":>8s}'
        print(f'{row["case"]:8s} {row["solver"]:11s} {row["median_ms"]:9.3f} '
              f'{row["p95_ms"]:8.3f} {row["hand_error_median_mm"]:8.3f} '
              f'{row["hand_error_p95_mm"]:8.3f} {row["elbow_error_median_mm"]:8.1f} '
              f'{row["elbow_error_p95_mm"]:9.1f} {ratio}')


def peer_figures(result: dict[str, Any]) -> list[dict[str, Any]]:
    """Summary rows: speed ratio and hand errors per case and ikpy mode."""
    figures = []
    ours = {row['case']: row for row in result['rows'] if row['solver'] == 'ours'}
    for row in result['rows']:
        if row['solver'] == 'ours':
            figures.append({'group': 'peer', 'name': f'ours {row["case"]} per frame',
                            'value': row['median_ms'], 'unit': 'ms median',
                            'detail': f'p95 {row["p95_ms"]:.3f} ms, hand error median '
                                      f'{row["hand_error_median_mm"]:.2f} mm'})
            continue
        mine = ours[row['case']]
        equal_or_better = (mine['hand_error_median_mm']
                           <= row['hand_error_median_mm'] + _HAND_ERROR_TIE_MM)
        figures.append({
            'group': 'peer', 'name': f'{row["solver"]} / ours, {row["case"]}',
            'value': row['speed_ratio'], 'unit': 'x (time ratio)', 'target': '>= 50',
            'ok': bool(row['speed_ratio'] >= SPEED_TARGET and equal_or_better),
            'detail': f'ikpy {row["median_ms"]:.2f} ms (p95 {row["p95_ms"]:.1f}), hand error '
                      f'p95 ikpy {row["hand_error_p95_mm"]:.2f} mm vs ours '
                      f'{mine["hand_error_p95_mm"]:.2f} mm',
        })
    return figures


def run_peer(args: argparse.Namespace) -> int:
    """``mocap_bench peer``."""
    from mocap_ros.tools.bench import finish_run

    result = collect_peer(args)
    print_peer(result)
    return finish_run(args, {'peer': result})


def add_peer_parser(subparsers: Any) -> None:
    """Register ``mocap_bench peer``."""
    parser = subparsers.add_parser('peer', help='pose generator vs ikpy (hri_body_detect)')
    parser.add_argument('--frames', type=count(100_000), default=100,
                        help='frames per target set')
    parser.add_argument('--cases', nargs='+', choices=('random', 'gesture'),
                        default=['random', 'gesture'], help='target sets')
    parser.add_argument('--alternatives', type=count(200), default=20, help='N of equation (1)')
    parser.add_argument('--seed', type=int, default=0, help='random seed')
    parser.add_argument('--json', default=None, metavar='PATH', help='write JSON')
    parser.set_defaults(run=run_peer, collect=collect_peer, report=print_peer,
                        figures=peer_figures)
