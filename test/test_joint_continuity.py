"""The published joint angles stay continuous while the arm moves smoothly.

Every rotation of the shoulder has two Euler representations (and 2 pi shifts). When the one
continuous with the last frame leaves the joint limits, the other may still be within them:
the same arm, but reaching it turns the shoulder joints by about pi in one frame, and a robot
that follows the angles swings its arm half a turn. On the ``slow_wave`` bag's true points the
pose generator did that 12 times in 150 frames (``r_y_shoulder`` at its -2 rad limit); it must
search another elbow position instead, as the paper does for any invalid pose.

The committed bags' ground-truth head and hands go through :class:`PosePipeline` with the
pose generator's default parameters. A robot moves its joints from one frame's angles to the
next's along a straight line in joint space; a frame is a joint flip when on that path the
model's elbow or hand strays more than :data:`SWEEP_M` from the straight line between where
they were and where they end (:func:`joint_path_sweep`). Through the singularity (upper arm
raised sideways to horizontal) theta1 and theta3 turn fast in opposite directions, and the
arm on that path stays near its ends; a flip swings it round.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mocap_ros.core.body_model import (
    SIDES,
    BodyDimensions,
    Side,
    arm_forward_kinematics,
    load_body_model,
)
from mocap_ros.core.pose_pipeline import PosePipeline
from mocap_ros.ros.params import load_defaults
from mocap_ros.tools.demo import BAG_NAMES, bags_dir
from mocap_ros.tools.eval import read_run

#: Far from the singularity a flip sweeps the elbow or hand 13-24 cm off its path (slow_wave
#: before the fix); within about 10 degrees of it, where the two representations meet, a
#: change of representation sweeps 5-7 cm (two frames of the CMU laugh clip), less than the
#: fast turns of theta1 and theta3 that the singularity forces anyway.
SWEEP_M = 0.08
#: Issue 4's bound on the elbow error (median), here on true points.
ELBOW_MEDIAN_M = 0.08
POINTS = ('head', 'left_hand', 'right_hand', 'left_elbow', 'right_elbow')


def true_points(bag: Path) -> list[tuple[int, dict[str, np.ndarray]]]:
    """(stamp, {point name: camera-frame position}) of the bag's ground truth, by stamp."""
    truth = read_run(bag)[1]
    frames: dict[int, dict[str, np.ndarray]] = {}
    for name in POINTS:
        for stamp, value in zip(truth[name].stamps, truth[name].values, strict=True):
            frames.setdefault(int(stamp), {})[name] = value
    return sorted(frames.items())


def joint_path_sweep(dimensions: BodyDimensions, side: Side, start: np.ndarray,
                     end: np.ndarray, steps: int = 24) -> float:
    """How far the elbow and hand stray from straight lines, joints moved linearly, metres."""
    first = arm_forward_kinematics(dimensions, side, start)
    last = arm_forward_kinematics(dimensions, side, end)
    sweep = 0.0
    for t in np.linspace(0.0, 1.0, steps + 1)[1:-1]:
        pose = arm_forward_kinematics(dimensions, side, (1.0 - t) * start + t * end)
        for point, a, b in ((pose.elbow, first.elbow, last.elbow),
                            (pose.hand, first.hand, last.hand)):
            sweep = max(sweep, float(np.linalg.norm(point - ((1.0 - t) * a + t * b))))
    return sweep


@pytest.mark.parametrize('name', BAG_NAMES)
def test_shoulder_angles_do_not_flip_while_the_arm_moves_smoothly(name: str) -> None:
    pipeline = PosePipeline.from_params(load_body_model(), load_defaults('pose_generator'))
    frames = true_points(bags_dir() / name)
    assert len(frames) >= 60, f'{name}: ground truth missing'
    flips: list[tuple[int, str, float]] = []
    elbow_errors: list[float] = []
    previous: dict[str, tuple[np.ndarray, str]] = {}
    for index, (stamp, points) in enumerate(frames):
        result = pipeline.solve_camera_points(stamp, points['head'], points['left_hand'],
                                              points['right_hand'])
        for side in SIDES:
            arm = getattr(result.solution, side)
            if side in previous and previous[side][1] != 'held':
                sweep = joint_path_sweep(pipeline.dimensions, side, previous[side][0],
                                         arm.pose.angles)
                if sweep > SWEEP_M:
                    flips.append((index, side, round(sweep, 3)))
            previous[side] = (arm.pose.angles, arm.status)
            elbow_errors.append(float(np.linalg.norm(result.elbows_camera[side]
                                                     - points[f'{side}_elbow'])))
    assert flips == [], f'{name}: joint flips (frame, arm, sweep m) {flips}'
    assert float(np.median(elbow_errors)) <= ELBOW_MEDIAN_M
