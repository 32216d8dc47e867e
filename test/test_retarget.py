"""Direction-based retarget of real motion capture onto the body model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mocap_ros.core.body_model import MIRROR_BODY, load_body_model
from mocap_ros.core.synth.retarget import (
    SubjectArms,
    arm_angles_from_directions,
    avoid_collisions,
    model_directions,
    retarget_arms,
    retarget_clip,
    subject_arms_from_clip,
)

MODEL = load_body_model()
LIMITS = MODEL.limits
CLIPS = ('cmu_141_16_wave_hello.bvh', 'cmu_13_14_laugh_dazskel.bvh')


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-3.2, 1.0), st.floats(-1.3, 3.1), st.floats(-1.9, 1.9), st.floats(0.3, 2.5)
)
def test_directions_of_any_pose_within_limits_are_reproduced(
    t1: float, t2: float, t3: float, t4: float
) -> None:
    upper, forearm = model_directions(MODEL.dimensions, np.array([t1, t2, t3, t4]))
    angles = arm_angles_from_directions(upper, forearm, LIMITS)
    assert LIMITS.contains(angles)
    upper2, forearm2 = model_directions(MODEL.dimensions, angles)
    assert _angle_deg(upper, upper2) < 0.05 and _angle_deg(forearm, forearm2) < 0.05


def test_previous_frame_keeps_the_solution_continuous() -> None:
    # Sweep the arm over the head sideways: theta2 passes pi/2 (where theta1 is degenerate).
    previous = None
    out = []
    for t2 in np.linspace(0.3, 2.9, 200):
        upper, forearm = model_directions(MODEL.dimensions, np.array([-0.2, t2, 0.3, 1.0]))
        previous = arm_angles_from_directions(upper, forearm, LIMITS, previous)
        out.append(previous)
    steps = np.abs(np.diff(np.array(out), axis=0))
    assert steps.max() < 0.15


def test_a_clip_starting_at_a_limit_of_one_representation_stays_in_the_other() -> None:
    # In (theta1 + pi, pi - theta2, theta3 + pi) this arm starts at theta3 = -114 deg, at its
    # limit (-114.6), and is nearer small angles there; then theta3 turns past the limit.
    frames = 11
    angles = np.radians([[-146.0, 70.0, 66.0 - 2.0 * k, 72.0] for k in range(frames)])
    first_other = np.radians([34.0, 110.0, -114.0, 72.0])
    assert LIMITS.contains(first_other)
    assert np.sum(np.abs(first_other[:3])) < np.sum(np.abs(angles[0, :3]))
    shoulder = np.array([0.0, 0.2, 0.5])
    dims = MODEL.dimensions
    elbows, hands = [], []
    for row in angles:
        upper, forearm = model_directions(dims, row)
        elbows.append(shoulder + dims.upper_arm_length * upper)
        hands.append(elbows[-1] + dims.forearm_length * forearm)
    left_elbow, left_hand = np.array(elbows), np.array(hands)
    left_shoulder = np.tile(shoulder, (frames, 1))
    arms = SubjectArms(
        np.zeros((frames, 3)), left_shoulder, left_shoulder @ MIRROR_BODY, left_elbow,
        left_elbow @ MIRROR_BODY, left_hand, left_hand @ MIRROR_BODY,
    )
    for side_angles in retarget_arms(arms, LIMITS):
        assert np.abs(np.diff(side_angles, axis=0)).max() < np.radians(5.0)
        np.testing.assert_allclose(side_angles, angles, atol=1e-6)


def test_mirrored_subject_gives_the_same_angles_on_both_arms() -> None:
    frames = 5
    rng = np.random.default_rng(2)
    hips = np.zeros((frames, 3))
    left_shoulder = np.tile([0.0, 0.2, 0.5], (frames, 1))
    left_elbow = left_shoulder + np.array([0.05, 0.1, -0.25]) + 0.02 * rng.standard_normal((5, 3))
    left_hand = left_elbow + np.array([0.25, 0.0, 0.05])
    arms = SubjectArms(
        hips, left_shoulder, left_shoulder @ MIRROR_BODY, left_elbow, left_elbow @ MIRROR_BODY,
        left_hand, left_hand @ MIRROR_BODY,
    )
    left, right = retarget_arms(arms, LIMITS)
    assert np.allclose(left, right)
    upper, forearm = arms.directions('left')
    for k in range(frames):
        got_upper, got_forearm = model_directions(MODEL.dimensions, left[k])
        assert _angle_deg(upper[k], got_upper) < 0.1 and _angle_deg(forearm[k], got_forearm) < 0.1


def test_subject_leaning_does_not_change_the_arm_angles() -> None:
    # The retarget works in the subject's own body frame: rotate the whole subject.
    frames = 1
    pts = {
        'hips': [0.0, 0.0, 0.0], 'ls': [0.0, 0.2, 0.5], 'rs': [0.0, -0.2, 0.5],
        'le': [0.1, 0.3, 0.25], 're': [0.2, -0.25, 0.3], 'lh': [0.4, 0.3, 0.3],
        'rh': [0.3, -0.1, 0.5],
    }
    c, s = np.cos(0.4), np.sin(0.4)
    lean = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])

    def arms(rotation: np.ndarray) -> SubjectArms:
        p = {k: (np.array(v) @ rotation.T)[None].repeat(frames, 0) for k, v in pts.items()}
        return SubjectArms(p['hips'], p['ls'], p['rs'], p['le'], p['re'], p['lh'], p['rh'])

    upright = retarget_arms(arms(np.eye(3)), LIMITS)
    leaning = retarget_arms(arms(lean), LIMITS)
    assert np.allclose(upright[0], leaning[0]) and np.allclose(upright[1], leaning[1])


def test_collisions_are_resolved_by_raising_the_arm() -> None:
    collision = pytest.importorskip('mocap_ros.core.collision')
    checker = collision.CollisionChecker(MODEL.dimensions)
    # Forearm folded straight through the torso.
    inside = np.array([[-0.3, -0.2, 1.2, 2.3]])
    free = np.array([[0.0, 0.3, 0.0, 1.5]])
    assert checker.collides(inside[0], free[0])
    left, right, adjusted = avoid_collisions(inside, free, checker.colliding_pairs, LIMITS)
    assert adjusted == 1 and not checker.collides(left[0], right[0])
    assert left[0, 1] > inside[0, 1] and np.allclose(right, free)
    assert np.allclose(left[0, [0, 2, 3]], inside[0, [0, 2, 3]])


@pytest.mark.parametrize('name', CLIPS)
def test_cmu_clip_retarget_within_limits_and_directions(shared_mocap_dir: Path, name: str):
    from mocap_ros.core.bvh import load_bvh

    clip = load_bvh(shared_mocap_dir / name)
    motion = retarget_clip(clip, LIMITS)
    arms = subject_arms_from_clip(clip)
    assert motion.left.shape == motion.right.shape == (clip.frame_count, 4)
    for side, angles in (('left', motion.left), ('right', motion.right)):
        assert all(LIMITS.contains(a) for a in angles)
        upper, forearm = arms.directions(side)  # type: ignore[arg-type]
        model = [model_directions(MODEL.dimensions, a) for a in angles]
        upper_err = _angle_deg(upper, np.array([m[0] for m in model]))
        forearm_err = _angle_deg(forearm, np.array([m[1] for m in model]))
        assert np.median(upper_err) < 1.0 and np.percentile(upper_err, 95) < 5.0
        assert np.median(forearm_err) < 1.0 and np.percentile(forearm_err, 95) < 5.0
    # Interpolated playback at the clip's own rate, held at the ends.
    assert np.allclose(motion(0.0)[0], motion.left[0])
    assert np.allclose(motion(motion.duration + 5.0)[1], motion.right[-1])


def test_cmu_clip_retarget_can_be_made_collision_free(shared_mocap_dir: Path) -> None:
    collision = pytest.importorskip('mocap_ros.core.collision')
    from mocap_ros.core.bvh import load_bvh

    checker = collision.CollisionChecker(MODEL.dimensions)
    clip = load_bvh(shared_mocap_dir / 'cmu_13_14_laugh_dazskel.bvh')
    motion = retarget_clip(clip, LIMITS, colliding_pairs=checker.colliding_pairs)
    frames = range(0, clip.frame_count, 7)
    assert not any(checker.collides(motion.left[k], motion.right[k]) for k in frames)
    assert all(LIMITS.contains(a) for a in np.concatenate([motion.left, motion.right]))


def test_bad_frame_time_is_rejected(shared_mocap_dir: Path) -> None:
    from mocap_ros.core.bvh import load_bvh

    clip = load_bvh(shared_mocap_dir / CLIPS[0])
    with pytest.raises(ValueError, match='frame time'):
        retarget_clip(clip, LIMITS, frame_time=0.0)


@pytest.mark.parametrize(('bones', 'message'), [
    ({'upper_arm': 0.0}, r'^the left upper arm \(LeftArm -> LeftForeArm\) has zero length'),
    ({'upper_arm': 0.2}, r'^the left upper arm \(LeftArm -> LeftForeArm\) has almost zero\b'),
    ({'forearm': 0.0}, r'^the left forearm \(LeftForeArm -> LeftHand\) has zero length'),
    ({'upper_arm': 0.0, 'forearm': 0.0}, 'the left upper arm .* and both arms have zero length'),
    ({'half_shoulders': 0.0}, r'^the shoulders \(LeftArm and RightArm\) coincide'),
    ({'shoulder_height': 0.0}, r'^the hips \(Hips\) and the middle of the shoulders coincide'),
])
def test_a_degenerate_skeleton_is_refused(bones: dict[str, float], message: str) -> None:
    """Zero-length bones or coinciding shoulders would give angles of exactly 0: garbage."""
    from bvh_samples import arm_skeleton

    from mocap_ros.core.bvh import parse_bvh

    clip = parse_bvh(arm_skeleton(**bones))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=message):
        retarget_clip(clip, LIMITS)


def test_a_short_but_real_bone_is_accepted() -> None:
    from bvh_samples import arm_skeleton

    from mocap_ros.core.bvh import parse_bvh

    # 1 % of the 53 cm shoulder-to-wrist length is 5.3 mm: a 1 cm forearm still has a direction.
    motion = retarget_clip(parse_bvh(arm_skeleton(forearm=1.0, half_shoulders=1.0)), LIMITS)
    assert np.all(np.isfinite(motion.left)) and np.all(np.isfinite(motion.right))


def test_joints_moved_onto_each_other_by_translation_channels_are_refused() -> None:
    from bvh_samples import arm_skeleton

    from mocap_ros.core.bvh import BvhClip, BvhJoint, parse_bvh

    clip = parse_bvh(arm_skeleton(frames=3))
    channels = clip.motion.shape[1]
    elbow = clip.role('left_elbow')
    joints = list(clip.joints)
    # The elbow gets translation channels of its own, after every other joint's columns.
    joints[elbow] = BvhJoint(joints[elbow].name, joints[elbow].parent, joints[elbow].offset,
                             ('Xposition', 'Yposition', 'Zposition'), channels)
    motion = np.zeros((3, channels + 3))
    motion[1, channels:] = [-28.0, 0.0, 0.0]  # frame 1: the elbow on the shoulder
    moved = BvhClip(tuple(joints), clip.frame_time, motion)
    retarget_clip(BvhClip(tuple(joints), clip.frame_time, np.zeros((3, channels + 3))), LIMITS)
    with pytest.raises(ValueError, match=r'left upper arm .* has zero length in frame 1'):
        retarget_clip(moved, LIMITS)
