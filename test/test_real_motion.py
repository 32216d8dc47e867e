"""Real human motion (CMU BVH clips) through the pose generator's pipeline.

For each clip: forward kinematics gives the real head, elbows and hands; the skeleton is scaled
to the model's 1.70 m (the ratio the model scaler would estimate: standing head-centre height
over the model's); a virtual level camera 1.3 m above the floor looks at the subject from 2.5 m
in front of its hips (facing taken from the shoulders at frame 0); the head centre and both
hand centres, in that camera's optical frame, go frame by frame through
:class:`PosePipeline` (root estimator + solver) with the pose_generator's default parameters.

Point choices (documented, they matter for the elbow figure):
- head centre: 8 cm (subject scale, before scaling) beyond the head joint along the
  neck -> head bone; both dialects put ``Head``/``head`` at the top of the neck, and the
  ears/eyes sit about that far above it.
- hand centre: midway from the wrist to the middle-finger base where the skeleton has one
  (DAZ ``lMid1``); cgspeed's ``LeftFingerBase`` coincides with the wrist, so there the wrist is
  extended along the forearm by a third of the forearm length (the palm centre, about 8 cm);
  see :func:`mocap_ros.core.bvh.hand_centre_positions`.

Reachable: the target's distance from the model's shoulder (the one the solver uses, placed by
the root estimator) lies within ``[d_min, l1 + l2]`` (``d_min`` at the largest elbow flexion
the limits allow) and the arm's status is not ``held``/``no_target``. There, the model's hand
must be within 1 cm of the target.

Elbow flips: a flip is the elbow swinging around the shoulder-hand axis while the hand barely
moves. Per frame, the elbow's displacement relative to the shoulder must stay below
``FLIP_FLOOR_M + FLIP_GAIN * (hand displacement relative to the shoulder)``, and the shoulder
rotation's geodesic change below ``FLIP_ROTATION_FLOOR_RAD + FLIP_ROTATION_GAIN * (hand
displacement / reach)``. A frame that follows a held frame is a re-acquisition (the arm
stood still while its target moved on; the pose generator's ``reacquire_after_s``): its
jump is counted apart, as ``reacquisitions``, and is not a flip of a tracking arm. Joint-angle
flips: the shoulder angles jump to another representation of nearly the same arm, so that a
robot moving its joints linearly from one frame's angles to the next swings its arm round
(``test_joint_continuity.joint_path_sweep`` over ``SWEEP_M``; not after a held frame).

Run ``.venv/bin/python test/test_real_motion.py`` to print the figures.
"""

from __future__ import annotations

import functools
import sys
from dataclasses import dataclass
from pathlib import Path

import fcl
import numpy as np
import pytest
from test_joint_continuity import SWEEP_M, joint_path_sweep

from mocap_ros.core.arm_ik import reach_limits
from mocap_ros.core.body_model import (
    R_BODY_SHOULDER,
    SIDES,
    BodyDimensions,
    load_body_model,
    shoulder_rotation,
)
from mocap_ros.core.bvh import BvhClip, hand_centre_positions, load_bvh
from mocap_ros.core.meshes import link_meshes, link_transforms
from mocap_ros.core.pose_pipeline import PosePipeline
from mocap_ros.ros.params import load_defaults

CLIPS = ('cmu_141_16_wave_hello.bvh', 'cmu_13_14_laugh_dazskel.bvh')
CAMERA_DISTANCE_M = 2.5
CAMERA_HEIGHT_M = 1.3
HEAD_CENTRE_OFFSET_M = 0.08
HAND_TOLERANCE_M = 0.01
FLIP_FLOOR_M = 0.03
FLIP_GAIN = 3.0
FLIP_ROTATION_FLOOR_RAD = 0.25
FLIP_ROTATION_GAIN = 6.0

MODEL = load_body_model()
_COLLISION_PAIRS = [
    (f'{s}_{link}', body) for s in 'lr' for link in ('upper_arm', 'forearm')
    for body in ('hips', 'torso', 'head')
] + [(f'l_{a}', f'r_{b}') for a in ('upper_arm', 'forearm') for b in ('upper_arm', 'forearm')]


@dataclass
class ClipReport:
    name: str
    frames: int
    scale_to_model: float
    reachable: dict[str, np.ndarray]  # per side, (F,) bool
    hand_error: dict[str, np.ndarray]  # per side, (F,) metres
    elbow_error: dict[str, np.ndarray]
    elbow_floor: dict[str, np.ndarray]  # distance of the real elbow from the elbow circle
    shoulder_offset: dict[str, np.ndarray]  # real shoulder - model shoulder, metres
    statuses: dict[str, list[str]]
    limit_violations: int
    collisions: int
    flip_frames: dict[str, list[int]]
    angle_flip_frames: dict[str, list[int]]  # joints moved linearly swing the arm round
    max_joint_sweep: dict[str, float]
    reacquisition_frames: dict[str, list[int]]
    max_elbow_step: dict[str, float]
    max_rotation_step: dict[str, float]


def _head_centre(clip: BvhClip, positions: np.ndarray, metres_per_unit: float) -> np.ndarray:
    head = clip.role('head')
    neck = clip.joints[head].parent
    bone = positions[:, head] - positions[:, neck]
    bone /= np.linalg.norm(bone, axis=1)[:, None]
    return np.asarray(positions[:, head] + HEAD_CENTRE_OFFSET_M * bone)


def _camera_from_world(positions: np.ndarray, clip: BvhClip) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (rows: camera axes in world) and centre of the virtual camera (z-up world)."""
    left = positions[0, clip.role('left_shoulder')] - positions[0, clip.role('right_shoulder')]
    up = np.array([0.0, 0.0, 1.0])
    left[2] = 0.0
    left /= np.linalg.norm(left)
    forward = np.cross(left, up)  # body x = y cross z
    hips = positions[0, clip.role('hips')]
    floor = float(positions[0, :, 2].min())
    centre = hips + CAMERA_DISTANCE_M * forward
    centre[2] = floor + CAMERA_HEIGHT_M
    z_cam = -forward
    y_cam = -up
    x_cam = np.cross(y_cam, z_cam)
    return np.array([x_cam, y_cam, z_cam]), centre


def _distance_to_elbow_circle(
    shoulder: np.ndarray, hand: np.ndarray, elbow: np.ndarray, dims: BodyDimensions
) -> float:
    """Distance of ``elbow`` from the model's elbow circle for this shoulder and hand.

    No elbow the model can adopt with its hand on the target is closer to the real elbow: the
    part of the elbow error that the model's shoulder placement and proportions force.
    """
    l1, l2 = dims.upper_arm_length, dims.forearm_length
    axis = hand - shoulder
    d = float(np.linalg.norm(axis))
    axis /= d
    b = (d * d + l1 * l1 - l2 * l2) / (2.0 * d)
    r = np.sqrt(max(l1 * l1 - b * b, 0.0))
    offset = elbow - (shoulder + b * axis)
    along = float(offset @ axis)
    across = float(np.linalg.norm(offset - along * axis))
    return float(np.hypot(along, across - r))


def _rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    cos = (np.trace(a.T @ b) - 1.0) / 2.0
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


class _Collider:
    def __init__(self, dimensions: BodyDimensions) -> None:
        self.dimensions = dimensions
        self.objects = {}
        for name, mesh in link_meshes(dimensions).items():
            model = fcl.BVHModel()
            model.beginModel(len(mesh.vertices), len(mesh.triangles))
            model.addSubModel(np.asarray(mesh.vertices, float), np.asarray(mesh.triangles))
            model.endModel()
            self.objects[name] = fcl.CollisionObject(model, fcl.Transform())

    def collides(self, left: np.ndarray, right: np.ndarray) -> bool:
        for name, (rotation, translation) in link_transforms(
            self.dimensions, left, right
        ).items():
            self.objects[name].setTransform(fcl.Transform(np.asarray(rotation),
                                                          np.asarray(translation)))
        request = fcl.CollisionRequest()
        return any(
            fcl.collide(self.objects[a], self.objects[b], request, fcl.CollisionResult()) > 0
            for a, b in _COLLISION_PAIRS
        )


@functools.cache
def run_clip(path: str) -> ClipReport:
    clip = load_bvh(path)
    metres_per_unit = clip.unit_scale()
    world = clip.positions(scale=metres_per_unit, z_up=True)
    floor = float(world[0, :, 2].min())
    head = _head_centre(clip, world, metres_per_unit)
    # Scale to the model: the ratio the model scaler would estimate (standing, frame 0).
    model = MODEL.dimensions
    model_head_standing = model.hip_height_standing + model.head_center[2]
    ratio = (head[0, 2] - floor) / model_head_standing  # subject height / 1.70
    world = world / ratio
    head = head / ratio
    rotation, centre = _camera_from_world(world, clip)

    def to_camera(points: np.ndarray) -> np.ndarray:
        return np.asarray((points - centre) @ rotation.T)

    head_c = to_camera(head)
    hands_c = {s: to_camera(hand_centre_positions(clip, s, world)) for s in SIDES}
    elbows_c = {s: to_camera(world[:, clip.role(f'{s}_elbow')]) for s in SIDES}
    shoulders_c = {s: to_camera(world[:, clip.role(f'{s}_shoulder')]) for s in SIDES}

    params = load_defaults('pose_generator')
    pipeline = PosePipeline.from_params(MODEL, {**params, 'camera_pitch_rad': 0.0})
    dims = pipeline.dimensions
    limits = reach_limits(dims.upper_arm_length, dims.forearm_length,
                          float(MODEL.limits.lower[3]), float(MODEL.limits.upper[3]))
    collider = _Collider(dims)
    frames = clip.frame_count
    report = ClipReport(
        name=Path(path).name, frames=frames, scale_to_model=float(1.0 / ratio),
        reachable={s: np.zeros(frames, bool) for s in SIDES},
        hand_error={s: np.zeros(frames) for s in SIDES},
        elbow_error={s: np.zeros(frames) for s in SIDES},
        elbow_floor={s: np.full(frames, np.nan) for s in SIDES},
        shoulder_offset={s: np.zeros(frames) for s in SIDES},
        statuses={s: [] for s in SIDES}, limit_violations=0, collisions=0,
        flip_frames={s: [] for s in SIDES}, reacquisition_frames={s: [] for s in SIDES},
        angle_flip_frames={s: [] for s in SIDES}, max_joint_sweep=dict.fromkeys(SIDES, 0.0),
        max_elbow_step=dict.fromkeys(SIDES, 0.0),
        max_rotation_step=dict.fromkeys(SIDES, 0.0),
    )
    previous: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for f in range(frames):
        stamp_ns = round(f * clip.frame_time * 1e9)
        result = pipeline.solve_camera_points(
            stamp_ns, head_c[f], hands_c['left'][f], hands_c['right'][f], 'camera'
        )
        arms = {'left': result.solution.left, 'right': result.solution.right}
        for side in SIDES:
            arm = arms[side]
            report.statuses[side].append(arm.status)
            if not MODEL.limits.contains(arm.pose.angles):
                report.limit_violations += 1
            shoulder = result.root.to_camera(arm.pose.shoulder)
            distance = float(np.linalg.norm(hands_c[side][f] - shoulder))
            report.reachable[side][f] = (
                limits.d_min <= distance <= limits.d_max
                and arm.status not in ('held', 'no_target', 'unreachable')
                and not arm.target_clamped and not arm.hand_on_body
            )
            report.hand_error[side][f] = np.linalg.norm(result.hands_camera[side]
                                                        - hands_c[side][f])
            report.elbow_error[side][f] = np.linalg.norm(result.elbows_camera[side]
                                                         - elbows_c[side][f])
            report.shoulder_offset[side][f] = np.linalg.norm(shoulder - shoulders_c[side][f])
            if report.reachable[side][f]:
                report.elbow_floor[side][f] = _distance_to_elbow_circle(
                    shoulder, hands_c[side][f], elbows_c[side][f], dims
                )
            # Flip check in the model's own body frame (root motion removed).
            elbow_rel = arm.pose.elbow - arm.pose.shoulder
            hand_rel = arm.pose.hand - arm.pose.shoulder
            upper = R_BODY_SHOULDER @ shoulder_rotation(*arm.pose.angles[:3])
            if side in previous:
                prev_elbow, prev_hand, prev_upper, prev_angles = previous[side]
                hand_step = float(np.linalg.norm(hand_rel - prev_hand))
                elbow_step = float(np.linalg.norm(elbow_rel - prev_elbow))
                rotation_step = _rotation_angle(prev_upper, upper)
                report.max_elbow_step[side] = max(report.max_elbow_step[side], elbow_step)
                report.max_rotation_step[side] = max(report.max_rotation_step[side],
                                                     rotation_step)
                if (elbow_step > FLIP_FLOOR_M + FLIP_GAIN * hand_step
                        or rotation_step > FLIP_ROTATION_FLOOR_RAD
                        + FLIP_ROTATION_GAIN * hand_step / dims.reach):
                    after_hold = report.statuses[side][f - 1] == 'held'
                    jumps = report.reacquisition_frames if after_hold else report.flip_frames
                    jumps[side].append(f)
                sweep = joint_path_sweep(dims, side, prev_angles, arm.pose.angles)
                report.max_joint_sweep[side] = max(report.max_joint_sweep[side], sweep)
                # From frame 0 the DAZ laugh clip's hands move 20-50 times faster than later
                # (its first frames blend from the skeleton's rest pose): not tracking.
                if sweep > SWEEP_M and report.statuses[side][f - 1] != 'held' and f > 1:
                    report.angle_flip_frames[side].append(f)
            previous[side] = (elbow_rel, hand_rel, upper, arm.pose.angles)
        if collider.collides(arms['left'].pose.angles, arms['right'].pose.angles):
            report.collisions += 1
    return report


def summary(report: ClipReport) -> str:
    lines = [f'{report.name}: {report.frames} frames, skeleton scaled by '
             f'{report.scale_to_model:.3f} to 1.70 m']
    for side in SIDES:
        reach = report.reachable[side]
        statuses = {s: report.statuses[side].count(s) for s in sorted(set(report.statuses[side]))}
        hand = report.hand_error[side]
        elbow = report.elbow_error[side]
        lines.append(
            f'  {side:5s}: reachable {100 * reach.mean():5.1f} %, hand error where reachable '
            f'max {1e3 * (hand[reach].max() if reach.any() else 0):.3f} mm, '
            f'elsewhere median {1e2 * (np.median(hand[~reach]) if (~reach).any() else 0):.1f} cm; '
            f'elbow error median {1e2 * np.median(elbow):.1f} cm, p95 '
            f'{1e2 * np.percentile(elbow, 95):.1f} cm (reachable frames: median '
            f'{1e2 * (np.median(elbow[reach]) if reach.any() else np.nan):.1f}, p95 '
            f'{1e2 * (np.percentile(elbow[reach], 95) if reach.any() else np.nan):.1f} cm); '
            f'floor (real elbow to the model elbow circle) median '
            f'{1e2 * np.nanmedian(report.elbow_floor[side]):.1f} cm; '
            f'shoulder offset median {1e2 * np.median(report.shoulder_offset[side]):.1f} cm; '
            f'max step elbow {1e2 * report.max_elbow_step[side]:.2f} cm, shoulder rotation '
            f'{np.degrees(report.max_rotation_step[side]):.2f} deg, joint path sweep '
            f'{1e2 * report.max_joint_sweep[side]:.1f} cm; statuses {statuses}'
        )
    lines.append(f'  limit violations {report.limit_violations}, self-collisions '
                 f'{report.collisions}, flips {sum(len(v) for v in report.flip_frames.values())}, '
                 f'joint-angle flips {sum(len(v) for v in report.angle_flip_frames.values())}, '
                 f're-acquisitions after a hold '
                 f'{sum(len(v) for v in report.reacquisition_frames.values())}')
    return '\n'.join(lines)


@pytest.fixture(scope='module', params=CLIPS)
def report(request: pytest.FixtureRequest, shared_mocap_dir: Path) -> ClipReport:
    result = run_clip(str(shared_mocap_dir / request.param))
    print('\n' + summary(result))
    return result


def test_hands_reproduced_where_reachable(report: ClipReport) -> None:
    for side in SIDES:
        reach = report.reachable[side]
        assert reach.any(), f'{side}: no reachable frame (the test would be vacuous)'
        worst = float(report.hand_error[side][reach].max())
        assert worst <= HAND_TOLERANCE_M, f'{side}: hand error {worst:.4f} m'


def test_no_limit_violation_or_collision(report: ClipReport) -> None:
    assert report.limit_violations == 0
    assert report.collisions == 0


def test_no_elbow_flips(report: ClipReport) -> None:
    assert report.flip_frames == {'left': [], 'right': []}
    assert report.angle_flip_frames == {'left': [], 'right': []}


def test_elbow_follows_the_real_elbow(report: ClipReport) -> None:
    # Loose sanity bound on the frames the arm is solved: a swapped side or mirrored arm puts
    # the elbow a shoulder width or more away. The figures themselves are reported above; the
    # floor (real elbow to the model's elbow circle) shows how much of them the model's
    # shoulder placement and proportions force.
    for side in SIDES:
        reach = report.reachable[side]
        assert float(np.median(report.elbow_error[side][reach])) < 0.20, side


if __name__ == '__main__':
    mocap = Path(__file__).resolve().parent.parent.parent / 'shared' / 'data' / 'mocap'
    if not mocap.is_dir():
        sys.exit(f'CMU clips not found at {mocap}')
    for name in CLIPS:
        print(summary(run_clip(str(mocap / name))))
