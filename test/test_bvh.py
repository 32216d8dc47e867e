"""BVH reader: both CMU dialects, forward kinematics, roles, units, malformed files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from bvh_samples import ARM_NAMES, MINIMAL_BVH, arm_skeleton

from mocap_ros.core.bvh import BvhClip, hand_centre_positions, load_bvh, parse_bvh

CLIPS = {
    'cmu_141_16_wave_hello.bvh': (299, 'RightArm', 'RightForeArm', 'RightHand', 'Head'),
    'cmu_13_14_laugh_dazskel.bvh': (2425, 'rShldr', 'rForeArm', 'rHand', 'head'),
}

SMALL = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Yrotation Xrotation Zrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
  JOINT Arm
  {
    OFFSET 3 8 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {
      OFFSET 4 0 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
0 0 0 0 0 0 0 0 0 0 0 0
1 2 3 90 0 0 0 0 0 0 0 90
"""


@pytest.mark.parametrize('name', sorted(CLIPS))
def test_cmu_clips_parse(shared_mocap_dir: Path, name: str) -> None:
    frames, shoulder, elbow, wrist, head = CLIPS[name]
    clip = load_bvh(shared_mocap_dir / name)
    assert clip.frame_count == frames
    assert clip.frame_time == pytest.approx(1 / 120, rel=1e-3)
    names = clip.joint_names
    assert names[clip.role('right_shoulder')] == shoulder
    assert names[clip.role('right_elbow')] == elbow
    assert names[clip.role('right_wrist')] == wrist
    assert names[clip.role('head')] == head
    positions = clip.positions()
    assert positions.shape == (frames, len(names), 3)
    assert np.all(np.isfinite(positions))
    # Bone lengths are constant over the clip (rigid skeleton).
    for k, joint in enumerate(clip.joints):
        if joint.parent >= 0 and not any(c.endswith('position') for c in joint.channels):
            lengths = np.linalg.norm(positions[:, k] - positions[:, joint.parent], axis=1)
            assert np.ptp(lengths) < 1e-9, joint.name
    # Plausible adult proportions in metres, Y up.
    head_height = positions[:, clip.role('head'), 1] - positions[:, :, 1].min(axis=1)
    assert 1.2 < float(np.median(head_height)) < 1.9
    for side in ('left', 'right'):
        upper = np.linalg.norm(
            positions[0, clip.role(f'{side}_elbow')] - positions[0, clip.role(f'{side}_shoulder')]
        )
        assert 0.2 < upper < 0.4
        hand = hand_centre_positions(clip, side, positions)
        wrist_to_hand = np.linalg.norm(hand - positions[:, clip.role(f'{side}_wrist')], axis=1)
        assert np.all((wrist_to_hand > 0.01) & (wrist_to_hand < 0.12))


def test_units_guessed(shared_mocap_dir: Path) -> None:
    assert load_bvh(shared_mocap_dir / 'cmu_141_16_wave_hello.bvh').unit_scale() == (
        pytest.approx(0.0254 / 0.45)
    )
    assert load_bvh(shared_mocap_dir / 'cmu_13_14_laugh_dazskel.bvh').unit_scale() == 0.01


@pytest.mark.parametrize('name', sorted(CLIPS))
def test_units_guessed_whichever_axis_is_up(shared_mocap_dir: Path, name: str) -> None:
    """Exporters that write Z-up (or lay the rest pose along another axis): the guess goes by
    the skeleton's own hips-to-head direction, not by the file's Y axis."""
    import re

    text = (shared_mocap_dir / name).read_text(encoding='utf-8')

    def z_up(match: re.Match[str]) -> str:  # a quarter turn about x: y -> z, z -> -y
        x, y, z = (float(v) for v in match.group(2).split())
        return f'{match.group(1)}{x} {-z} {y}'

    rotated = re.sub(r'(OFFSET\s+)([-\d.eE+]+\s+[-\d.eE+]+\s+[-\d.eE+]+)', z_up, text)
    assert rotated != text
    assert parse_bvh(rotated).unit_scale() == pytest.approx(load_bvh(
        shared_mocap_dir / name).unit_scale())


def test_forward_kinematics_and_channel_order() -> None:
    clip = parse_bvh(SMALL)
    assert clip.joint_names == ['Hips', 'Chest', 'Chest_end', 'Arm', 'Arm_end']
    p = clip.positions(scale=1.0)
    np.testing.assert_allclose(p[0, 4], [7, 8, 0])
    np.testing.assert_allclose(p[0, 2], [0, 15, 0])
    # Frame 1: root at (1,2,3) rotated 90 deg about Z: local y -> -x, local x -> y.
    np.testing.assert_allclose(p[1, 1], [1 - 10, 2, 3], atol=1e-12)
    np.testing.assert_allclose(p[1, 2], [1 - 15, 2, 3], atol=1e-12)
    # Arm: offset (3,8,0) -> (-8,3,0); then its own Xrotation 90 leaves the x offset alone,
    # so the end site is (4,0,0) rotated by the root only -> (0,4,0).
    np.testing.assert_allclose(p[1, 3], [1 - 8, 2 + 3, 3], atol=1e-12)
    np.testing.assert_allclose(p[1, 4], [1 - 8, 2 + 3 + 4, 3], atol=1e-12)
    # z-up option is the axis rotation (X, Y, Z) -> (Z, X, Y).
    np.testing.assert_allclose(clip.positions(scale=1.0, z_up=True), p[..., [2, 0, 1]])


@pytest.mark.parametrize('turn', ['z_up', 'facing_minus_z'])
def test_z_up_positions_follow_the_skeleton_not_the_file_axes(turn: str) -> None:
    """A Z-up file, or one whose subject faces -Z, gives what CMU's Y-up, +Z-facing one does."""
    import re

    text = arm_skeleton(legs=True)

    def rotate(match: re.Match[str]) -> str:
        x, y, z = (float(v) for v in match.group(2).split())
        # A quarter turn about x (y -> z), or a half turn about y.
        turned = (x, -z, y) if turn == 'z_up' else (-x, y, -z)
        return match.group(1) + ' '.join(str(v) for v in turned)

    rotated = re.sub(r'(OFFSET\s+)([-\d.eE+]+\s+[-\d.eE+]+\s+[-\d.eE+]+)', rotate, text)
    assert rotated != text
    original = parse_bvh(text)
    expected = original.positions(scale=0.01, z_up=True)
    np.testing.assert_allclose(parse_bvh(rotated).positions(scale=0.01, z_up=True), expected,
                               atol=1e-12)
    # Up is +z, the subject's left +y.
    head, hips = expected[0, original.role('head')], expected[0, original.role('hips')]
    left, right = (expected[0, original.role(f'{side}_shoulder')] for side in ('left', 'right'))
    assert head[2] > hips[2] + 0.3 and left[1] > right[1] + 0.2


def test_a_rig_stood_up_by_its_root_rotation_reads_like_one_written_upright() -> None:
    """A Y-up rig exported Z-up by a quarter turn of its root in every frame (its offsets still
    Y-up): up comes from the frames, not the rest pose, so the clip reads as the upright one."""
    from mocap_ros.core.synth.retarget import subject_arms_from_clip, trunk_motion

    text = arm_skeleton(legs=True, frames=3)
    head, motion = text.split('Frame Time: 0.0333333\n')
    rows = []
    for line in motion.split('\n'):
        if line.strip():
            channels = line.split()
            channels[4] = '90'  # the root's Xrotation (Zrotation Xrotation Yrotation: R = Rx)
            rows.append(' '.join(channels))
    stood_up = parse_bvh(f'{head}Frame Time: 0.0333333\n' + '\n'.join(rows) + '\n')
    upright = parse_bvh(text)

    def about_the_hips(clip: BvhClip) -> np.ndarray:
        positions = clip.positions(scale=0.01, z_up=True)
        return positions - positions[:, [clip.role('hips')]]

    np.testing.assert_allclose(about_the_hips(stood_up), about_the_hips(upright), atol=1e-12)
    assert trunk_motion(subject_arms_from_clip(stood_up)).lean_rad < 1e-9


def test_rotation_channels_apply_in_file_order() -> None:
    # Arm rotated Z 90 then X 90 (file order Z, Y, X: R = Rz Rx) vs the X-first order.
    zyx = SMALL.replace('1 2 3 90 0 0 0 0 0 0 0 90', '0 0 0 0 0 0 0 0 0 90 0 90')
    xyz = zyx.replace('Zrotation Yrotation Xrotation', 'Xrotation Yrotation Zrotation')
    xyz = xyz.replace('0 0 0 0 0 0 0 0 0 90 0 90', '0 0 0 0 0 0 0 0 0 90 0 90')
    a = parse_bvh(zyx).positions(scale=1.0)[1, 4] - parse_bvh(zyx).positions(scale=1.0)[1, 3]
    b = parse_bvh(xyz).positions(scale=1.0)[1, 4] - parse_bvh(xyz).positions(scale=1.0)[1, 3]
    # Rz Rx (4,0,0) = Rz (4,0,0) = (0,4,0); Rx Rz (4,0,0) = Rx (0,4,0) = (0,0,4).
    np.testing.assert_allclose(a, [0, 4, 0], atol=1e-12)
    np.testing.assert_allclose(b, [0, 0, 4], atol=1e-12)


def test_role_errors() -> None:
    clip = parse_bvh(SMALL)
    with pytest.raises(ValueError, match=r"role 'left_elbow' \(named one of leftforearm, .*"
                       r"its joints: Hips, Chest, Arm$"):
        clip.role('left_elbow')
    with pytest.raises(ValueError, match='unknown joint role'):
        clip.role('tail')


@pytest.mark.parametrize(
    ('text', 'message'),
    [
        (SMALL[: SMALL.index('1 2 3 90')], 'truncated'),
        (SMALL[: SMALL.index('MOTION')], 'MOTION'),
        (SMALL[: SMALL.index('JOINT Arm')], 'end of file|MOTION'),
        (SMALL.replace('CHANNELS 3 Yrotation', 'CHANNELS 4 Yrotation'), 'channel'),
        (SMALL.replace('CHANNELS 3 Yrotation', 'CHANNELS x Yrotation'), 'integer'),
        (SMALL.replace('CHANNELS 3 Yrotation', 'CHANNELS 9 Yrotation'), 'channel count'),
        (SMALL.replace('0 0 0 0 0 0 0 0 0 0 0 0', '0 0 0 0 0 0 0 0 0 0 0'), '11 values'),
        (SMALL.replace('1 2 3 90 0 0', '1 2 3 abc 0 0'), "'abc' is not a number"),
        (SMALL.replace('OFFSET 0 10 0', 'OFFSET 0 ten 0'), 'number'),
        (SMALL.replace('Frame Time: 0.5', 'Frame Time: -1'), 'frame time'),
        (SMALL.replace('Frames: 2', 'Frames: 3'), 'truncated'),
        (SMALL.replace('Frames: 2', 'Frames: 1'), 'says 1 frames'),
        (SMALL.replace('HIERARCHY', 'HIERARCH'), 'HIERARCHY'),
        (SMALL.replace('  OFFSET 0 0 0\n', ''), 'OFFSET'),
        ('', 'MOTION'),
        (SMALL.replace('1 2 3 90 0 0', '1 2 3 nan 0 0'),
         'frame 1: value 4 of the row, nan, is not finite'),
    ],
)
def test_malformed_files_raise_value_error(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse_bvh(text, 'bad.bvh')


def test_load_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match='cannot read'):
        load_bvh(tmp_path / 'nope.bvh')


def test_truncated_real_file(shared_mocap_dir: Path, tmp_path: Path) -> None:
    text = (shared_mocap_dir / 'cmu_141_16_wave_hello.bvh').read_text()
    cut = tmp_path / 'cut.bvh'
    cut.write_text(text[: len(text) // 2])
    with pytest.raises(ValueError, match=r'truncated|values'):
        load_bvh(cut)


SKELETON_DIALECTS = {
    '3ds Max Biped': {
        'hips': 'Bip01_Pelvis', 'head': 'Bip01_Head', 'left_shoulder': 'Bip01_L_UpperArm',
        'left_elbow': 'Bip01_L_Forearm', 'left_wrist': 'Bip01_L_Hand',
        'left_finger_base': 'Bip01_L_Finger2', 'right_shoulder': 'Bip01_R_UpperArm',
        'right_elbow': 'Bip01_R_Forearm', 'right_wrist': 'Bip01_R_Hand',
        'right_finger_base': 'Bip01_R_Finger2'},
    'Unreal': {
        'hips': 'pelvis', 'head': 'head', 'left_shoulder': 'upperarm_l',
        'left_elbow': 'lowerarm_l', 'left_wrist': 'hand_l', 'left_finger_base': 'middle_01_l',
        'right_shoulder': 'upperarm_r', 'right_elbow': 'lowerarm_r', 'right_wrist': 'hand_r',
        'right_finger_base': 'middle_01_r'},
    'Rigify': {
        'hips': 'hips', 'head': 'head', 'left_shoulder': 'upper_arm.L',
        'left_elbow': 'forearm.L', 'left_wrist': 'hand.L', 'left_finger_base': 'f_middle.01.L',
        'right_shoulder': 'upper_arm.R', 'right_elbow': 'forearm.R', 'right_wrist': 'hand.R',
        'right_finger_base': 'f_middle.01.R'},
    'Mixamo': {
        'hips': 'mixamorig:Hips', 'head': 'mixamorig:Head', 'left_shoulder': 'mixamorig:LeftArm',
        'left_elbow': 'mixamorig:LeftForeArm', 'left_wrist': 'mixamorig:LeftHand',
        'left_finger_base': 'mixamorig:LeftHandMiddle1',
        'right_shoulder': 'mixamorig:RightArm', 'right_elbow': 'mixamorig:RightForeArm',
        'right_wrist': 'mixamorig:RightHand', 'right_finger_base': 'mixamorig:RightHandMiddle1'},
    # The names 3ds Max itself writes: spaces inside, so a name is the rest of its line.
    '3ds Max Biped, names with spaces': {
        'hips': 'Bip01 Pelvis', 'head': 'Bip01 Head', 'left_shoulder': 'Bip01 L UpperArm',
        'left_elbow': 'Bip01 L Forearm', 'left_wrist': 'Bip01 L Hand',
        'left_finger_base': 'Bip01 L Finger2', 'right_shoulder': 'Bip01 R UpperArm',
        'right_elbow': 'Bip01 R Forearm', 'right_wrist': 'Bip01 R Hand',
        'right_finger_base': 'Bip01 R Finger2'},
    # Blender's BVH export turns Mixamo's "mixamorig:" namespace into "mixamorig_".
    'Mixamo via Blender': {role: f'mixamorig_{name}' for role, name in ARM_NAMES.items()},
    'Mixamo via Blender, second character': {
        role: f'mixamorig1_{name}' for role, name in ARM_NAMES.items()},
    'Rigify deform bones': {
        'hips': 'DEF-hips', 'head': 'DEF-head', 'left_shoulder': 'DEF-upper_arm.L',
        'left_elbow': 'DEF-forearm.L', 'left_wrist': 'DEF-hand.L',
        'left_finger_base': 'DEF-f_middle.01.L', 'right_shoulder': 'DEF-upper_arm.R',
        'right_elbow': 'DEF-forearm.R', 'right_wrist': 'DEF-hand.R',
        'right_finger_base': 'DEF-f_middle.01.R'},
    'Unity and Xsens': {
        'hips': 'Hips', 'head': 'Head', 'left_shoulder': 'LeftUpperArm',
        'left_elbow': 'LeftLowerArm', 'left_wrist': 'LeftHand',
        'left_finger_base': 'LeftMiddle1', 'right_shoulder': 'RightUpperArm',
        'right_elbow': 'RightLowerArm', 'right_wrist': 'RightHand',
        'right_finger_base': 'RightMiddle1'},
    'Daz Genesis 8': {
        'hips': 'hip', 'head': 'head', 'left_shoulder': 'lShldrBend',
        'left_elbow': 'lForearmBend', 'left_wrist': 'lHand', 'left_finger_base': 'lMid1',
        'right_shoulder': 'rShldrBend', 'right_elbow': 'rForearmBend', 'right_wrist': 'rHand',
        'right_finger_base': 'rMid1'},
    'VRoid': {
        'hips': 'J_Bip_C_Hips', 'head': 'J_Bip_C_Head', 'left_shoulder': 'J_Bip_L_UpperArm',
        'left_elbow': 'J_Bip_L_LowerArm', 'left_wrist': 'J_Bip_L_Hand',
        'left_finger_base': 'J_Bip_L_Middle1', 'right_shoulder': 'J_Bip_R_UpperArm',
        'right_elbow': 'J_Bip_R_LowerArm', 'right_wrist': 'J_Bip_R_Hand',
        'right_finger_base': 'J_Bip_R_Middle1'},
    'Character Creator': {
        'hips': 'CC_Base_Hip', 'head': 'CC_Base_Head', 'left_shoulder': 'CC_Base_L_Upperarm',
        'left_elbow': 'CC_Base_L_Forearm', 'left_wrist': 'CC_Base_L_Hand',
        'left_finger_base': 'CC_Base_L_Mid1', 'right_shoulder': 'CC_Base_R_Upperarm',
        'right_elbow': 'CC_Base_R_Forearm', 'right_wrist': 'CC_Base_R_Hand',
        'right_finger_base': 'CC_Base_R_Mid1'},
    'Kinect': {
        'hips': 'SpineBase', 'head': 'Head', 'left_shoulder': 'ShoulderLeft',
        'left_elbow': 'ElbowLeft', 'left_wrist': 'WristLeft', 'left_finger_base': 'HandLeft',
        'right_shoulder': 'ShoulderRight', 'right_elbow': 'ElbowRight',
        'right_wrist': 'WristRight', 'right_finger_base': 'HandRight'},
    'side suffixes': {
        'hips': 'Hips', 'head': 'Head', 'left_shoulder': 'Shoulder_L', 'left_elbow': 'Elbow_L',
        'left_wrist': 'Wrist_L', 'left_finger_base': 'Middle01_L', 'right_shoulder': 'Shoulder_R',
        'right_elbow': 'Elbow_R', 'right_wrist': 'Wrist_R', 'right_finger_base': 'Middle01_R'},
    'SMPL': {
        'hips': 'Pelvis', 'head': 'Head', 'left_shoulder': 'Left_shoulder',
        'left_elbow': 'Left_elbow', 'left_wrist': 'Left_wrist', 'left_finger_base': 'Left_hand',
        'right_shoulder': 'Right_shoulder', 'right_elbow': 'Right_elbow',
        'right_wrist': 'Right_wrist', 'right_finger_base': 'Right_hand'},
}


#: Dialects whose joint below the wrist is named like a wrist too (Kinect's HandLeft, SMPL's
#: Left_hand): no finger base of theirs is recognised.
_HAND_BELOW_THE_WRIST = {'Kinect', 'SMPL'}


@pytest.mark.parametrize('dialect', sorted(SKELETON_DIALECTS))
def test_the_joint_roles_of_other_exporters_resolve(dialect: str) -> None:
    names = SKELETON_DIALECTS[dialect]
    clip = parse_bvh(arm_skeleton(names), dialect)
    for role, name in names.items():
        if role.endswith('finger_base') and dialect in _HAND_BELOW_THE_WRIST:
            continue
        assert clip.joint_names[clip.role(role)] == name, (dialect, role)


def test_of_a_wrist_and_a_hand_below_it_the_wrist_is_the_one_nearest_the_elbow() -> None:
    # SMPL: Left_elbow -> Left_wrist -> Left_hand, each named for the wrist ('lefthand' is the
    # first pattern tried).
    clip = parse_bvh(arm_skeleton(SKELETON_DIALECTS['SMPL']))
    rest = clip.rest_positions()
    for side in ('left', 'right'):
        wrist = clip.role(f'{side}_wrist')
        assert clip.joint_names[wrist] == f'{side.capitalize()}_wrist'
        forearm = rest[wrist] - rest[clip.role(f'{side}_elbow')]
        assert np.linalg.norm(forearm) == pytest.approx(25.0)


@pytest.mark.parametrize(('clavicles', 'shoulders'), [
    # cgspeed and Mixamo: the clavicle is LeftShoulder, the upper arm LeftArm.
    (('LeftShoulder', 'RightShoulder'), ('LeftArm', 'RightArm')),
    # A clavicle named like a shoulder above an upper arm named as one too.
    (('L_Shoulder', 'R_Shoulder'), ('L_UpperArm', 'R_UpperArm')),
    # The upper arm named LeftShoulder, below a LeftCollar.
    (('LeftCollar', 'RightCollar'), ('LeftShoulder', 'RightShoulder')),
])
def test_the_shoulder_is_the_named_joint_nearest_above_the_elbow(
    clavicles: tuple[str, str], shoulders: tuple[str, str]
) -> None:
    names = {**ARM_NAMES, 'left_shoulder': shoulders[0], 'right_shoulder': shoulders[1]}
    clip = parse_bvh(arm_skeleton(names, clavicles=clavicles))
    assert clip.joint_names[clip.role('left_shoulder')] == shoulders[0]
    assert clip.joint_names[clip.role('right_shoulder')] == shoulders[1]
    # The shoulder found is the one the elbow hangs from: the upper arm is 28 cm long.
    rest = clip.rest_positions()
    upper = rest[clip.role('left_elbow')] - rest[clip.role('left_shoulder')]
    assert np.linalg.norm(upper) == pytest.approx(28.0)


def test_an_arm_joint_outside_its_arm_chain_is_refused() -> None:
    # The elbows' names swapped: the joint named LeftForeArm hangs from the right arm.
    names = {**ARM_NAMES, 'left_elbow': 'RightForeArm', 'right_elbow': 'LeftForeArm'}
    clip = parse_bvh(arm_skeleton(names))
    for role in ('left_shoulder', 'left_elbow'):
        with pytest.raises(ValueError, match=r"role 'left_elbow' \(LeftForeArm\) lies above "
                                             r"the joint 'LeftHand' playing 'left_wrist'"):
            clip.role(role)


def test_a_prop_named_like_a_hand_is_not_the_wrist() -> None:
    # A joint called Prop:LeftHand hangs from the hips, listed before the arms.
    prop = ('  JOINT Prop:LeftHand\n  {\n    OFFSET 0 10 20\n    CHANNELS 0\n'
            '    End Site\n    {\n      OFFSET 0 1 0\n    }\n  }\n')
    text = arm_skeleton()
    first_joint = text.index('  JOINT ')
    clip = parse_bvh(text[:first_joint] + prop + text[first_joint:])
    assert clip.joint_names[clip.role('left_wrist')] == 'LeftHand'
    assert clip.joint_names[clip.role('left_shoulder')] == 'LeftArm'


def test_without_a_named_hips_joint_the_root_plays_the_hips() -> None:
    clip = parse_bvh(arm_skeleton({**ARM_NAMES, 'hips': 'Body'}))
    assert clip.joint_names[clip.role('hips')] == 'Body'
    assert clip.unit_scale() == 0.01


def test_a_joint_name_is_the_rest_of_its_line() -> None:
    text = MINIMAL_BVH.replace('ROOT Hips\n{', 'ROOT Bip01  Pelvis \t\n{')
    text = text.replace('JOINT Chest\n  {', 'JOINT Bip01 Spine1 {')
    clip = parse_bvh(text)
    assert clip.joint_names == ['Bip01  Pelvis', 'Bip01 Spine1', 'Bip01 Spine1_end']
    assert clip.joint_names[clip.role('hips')] == 'Bip01  Pelvis'
    with pytest.raises(ValueError, match='line 7: expected a joint name on the same line'):
        parse_bvh(MINIMAL_BVH.replace('JOINT Chest', 'JOINT\nChest'), 'bad.bvh')


def test_a_biped_clip_with_spaces_in_names_reads_like_the_original(
    shared_mocap_dir: Path,
) -> None:
    text = (shared_mocap_dir / 'cmu_141_16_wave_hello.bvh').read_text(encoding='utf-8')
    renamed = text.replace('JOINT LeftArm\n', 'JOINT Bip01 L UpperArm\n')
    assert renamed != text
    clip = parse_bvh(renamed)
    assert clip.joint_names[clip.role('left_shoulder')] == 'Bip01 L UpperArm'
    np.testing.assert_array_equal(clip.positions(), parse_bvh(text).positions())


@pytest.mark.parametrize('frame_time', ['120', '30', '8.333', '1e300', '1e-300', '0.00001'])
def test_a_frame_time_no_mocap_records_at_is_refused(frame_time: str) -> None:
    text = SMALL.replace('Frame Time: 0.5', f'Frame Time: {frame_time}')
    with pytest.raises(ValueError, match=r'^bad.bvh: Frame Time .* s per frame is .*--bvh-fps$'):
        parse_bvh(text, 'bad.bvh')


@pytest.mark.parametrize('frame_time', ['1', '0.0001', '0.00833333'])
def test_frame_times_within_1_hz_to_10_khz_are_accepted(frame_time: str) -> None:
    text = SMALL.replace('Frame Time: 0.5', f'Frame Time: {frame_time}')
    assert parse_bvh(text).frame_time == float(frame_time)


@pytest.mark.parametrize('frame_time', ['0', '-1', '120', 'nan', 'unknown'])
def test_a_frame_time_override_replaces_the_file_value_unchecked(
    tmp_path: Path, frame_time: str
) -> None:
    text = SMALL.replace('Frame Time: 0.5', f'Frame Time: {frame_time}')
    assert parse_bvh(text, frame_time=1 / 60).frame_time == 1 / 60
    path = tmp_path / 'rate.bvh'
    path.write_text(text, encoding='utf-8')
    assert load_bvh(path, frame_time=0.01).frame_time == 0.01
    with pytest.raises(ValueError, match=r'frame time override 0\.0 is not a positive number'):
        parse_bvh(text, 'bad.bvh', frame_time=0.0)


def test_a_utf16_or_utf32_file_reads_like_its_utf8_original(tmp_path: Path) -> None:
    utf16 = tmp_path / 'utf16.bvh'
    utf16.write_text(SMALL, encoding='utf-16')  # with its byte-order mark
    clip = load_bvh(utf16)
    np.testing.assert_array_equal(clip.motion, parse_bvh(SMALL).motion)
    utf32 = tmp_path / 'utf32.bvh'
    utf32.write_text(SMALL, encoding='utf-32')  # its mark begins with UTF-16's
    np.testing.assert_array_equal(load_bvh(utf32).motion, parse_bvh(SMALL).motion)
    bare = tmp_path / 'utf16le.bvh'
    bare.write_bytes(SMALL.encode('utf-16-le'))  # no mark: not guessed, but said
    with pytest.raises(ValueError, match='NUL bytes: binary, or UTF-16'):
        load_bvh(bare)


def test_windows_byte_order_mark_and_end_of_file_character(tmp_path: Path) -> None:
    expected = parse_bvh(SMALL).positions(scale=1.0)
    path = tmp_path / 'notepad.bvh'
    path.write_text(SMALL.replace('\n', '\r\n') + '\x1a', encoding='utf-8-sig')
    assert path.read_bytes().startswith(b'\xef\xbb\xbf')
    np.testing.assert_array_equal(load_bvh(path).positions(scale=1.0), expected)
    for text in ('\ufeff' + SMALL, SMALL + '\x1a', SMALL + '\x1a\n', SMALL.rstrip() + '\x1a'):
        clip = parse_bvh(text)
        assert clip.frame_count == 2
        np.testing.assert_array_equal(clip.positions(scale=1.0), expected)
    # Classic Mac OS: a carriage return alone ends each line.
    np.testing.assert_array_equal(parse_bvh(SMALL.replace('\n', '\r')).positions(scale=1.0),
                                  expected)
    # Ctrl-Z only ends the file: anywhere else it is still an error.
    with pytest.raises(ValueError, match='not a number'):
        parse_bvh(SMALL.replace('1 2 3 90', '1 2 3 \x1a'))


UNITS = {'cm': 1.0, 'inch': 1 / 2.54, 'metre': 0.01, 'mm': 10.0, 'cgspeed': 0.45 / 2.54}


@pytest.mark.parametrize('legs', [True, False], ids=['whole body', 'upper body'])
@pytest.mark.parametrize('unit', sorted(UNITS))
def test_the_unit_guess_of_an_upper_body_goes_by_the_arms(unit: str, legs: bool) -> None:
    """Head over lowest joint is the stature only down to the feet: without legs the arms
    (shoulder to wrist about a third of the stature) tell the unit."""
    clip = parse_bvh(arm_skeleton(scale=UNITS[unit], legs=legs))
    assert clip.unit_scale() == pytest.approx(0.01 / UNITS[unit])


@pytest.mark.parametrize(('name', 'unit'), [('cmu_141_16_wave_hello.bvh', 0.0254 / 0.45),
                                            ('cmu_13_14_laugh_dazskel.bvh', 0.01)])
def test_the_unit_of_a_real_clip_without_its_legs(
    shared_mocap_dir: Path, name: str, unit: float
) -> None:
    clip = load_bvh(shared_mocap_dir / name)
    keep = [k for k, joint in enumerate(clip.joints)
            if not any(part in joint.name.lower() for part in ('leg', 'hip', 'thigh', 'shin',
                                                               'foot', 'toe', 'buttock'))
            or k == clip.role('hips')]
    legless = _without_joints(clip, keep)
    assert min(legless.rest_positions()[:, 1]) >= legless.rest_positions()[0, 1] - 1e-9
    assert legless.unit_scale() == pytest.approx(unit)


def _without_joints(clip, keep: list[int]):  # type: ignore[no-untyped-def]
    """The clip's skeleton reduced to the joints ``keep`` (whose parents are all kept)."""
    from mocap_ros.core.bvh import BvhJoint

    new_index = {old: new for new, old in enumerate(keep)}
    joints = []
    for old in keep:
        joint = clip.joints[old]
        assert joint.parent < 0 or joint.parent in new_index, joint.name
        joints.append(BvhJoint(joint.name, new_index.get(joint.parent, -1), joint.offset,
                               joint.channels, joint.channel_start, joint.end_site))
    return BvhClip(tuple(joints), clip.frame_time, clip.motion)
