"""URDF generated from the body model: structure, limits, and FK agreement with the model.

``urdf_forward_kinematics`` below is a deliberately independent evaluator (XML parsing, rpy and
axis-angle written here, not imported from the generator); the DDS node test imports it too.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from mocap_ros.core.body_model import (
    JOINT_NAMES,
    angles_to_joint_positions,
    arm_forward_kinematics,
    load_body_model,
)
from mocap_ros.core.urdf import urdf_from_model


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def _rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    x, y, z = np.eye(3)
    return _axis_angle(z, yaw) @ _axis_angle(y, pitch) @ _axis_angle(x, roll)


def _floats(text: str | None, default: str) -> np.ndarray:
    return np.array([float(v) for v in (text or default).split()])


def urdf_forward_kinematics(
    urdf: str,
    positions: dict[str, float],
    root_rotation: np.ndarray | None = None,
    root_translation: np.ndarray | None = None,
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Pose ``(R, t)`` of every link, the root placed at ``(root_rotation, root_translation)``."""
    robot = ET.fromstring(urdf)
    links = [link.attrib['name'] for link in robot.findall('link')]
    joints = {}
    for joint in robot.findall('joint'):
        joints[joint.find('child').attrib['link']] = joint
    roots = [name for name in links if name not in joints]
    assert len(roots) == 1, roots
    poses = {
        roots[0]: (
            np.eye(3) if root_rotation is None else np.asarray(root_rotation),
            np.zeros(3) if root_translation is None else np.asarray(root_translation),
        )
    }

    def pose(link: str) -> tuple[np.ndarray, np.ndarray]:
        if link in poses:
            return poses[link]
        joint = joints[link]
        parent_r, parent_t = pose(joint.find('parent').attrib['link'])
        origin = joint.find('origin')
        xyz = _floats(None if origin is None else origin.get('xyz'), '0 0 0')
        rpy = _floats(None if origin is None else origin.get('rpy'), '0 0 0')
        rotation = parent_r @ _rpy(*rpy)
        translation = parent_t + parent_r @ xyz
        kind = joint.attrib['type']
        if kind in ('revolute', 'continuous'):
            axis_el = joint.find('axis')
            axis = _floats(None if axis_el is None else axis_el.get('xyz'), '1 0 0')
            rotation = rotation @ _axis_angle(axis, positions[joint.attrib['name']])
        else:
            assert kind == 'fixed', kind
        poses[link] = (rotation, translation)
        return poses[link]

    for name in links:
        pose(name)
    return poses


MODEL = load_body_model()


def _random_angles(rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(MODEL.limits.lower, MODEL.limits.upper)


def test_links_and_joints() -> None:
    robot = ET.fromstring(urdf_from_model(MODEL))
    links = {link.attrib['name'] for link in robot.findall('link')}
    assert {'body', 'torso', 'head', 'l_hand', 'r_hand', 'l_upper_arm', 'l_forearm',
            'r_upper_arm', 'r_forearm'} <= links
    revolute = [j.attrib['name'] for j in robot.findall('joint') if j.attrib['type'] == 'revolute']
    assert sorted(revolute) == sorted(JOINT_NAMES)
    parent_of = {j.find('child').attrib['link']: j for j in robot.findall('joint')}
    for s in 'lr':
        # Walk up from the hand: elbow, y, r, p (chain order p -> r -> y -> elbow).
        chain = []
        link = f'{s}_hand'
        while link in parent_of:
            joint = parent_of[link]
            if joint.attrib['type'] == 'revolute':
                chain.append(joint.attrib['name'])
            link = joint.find('parent').attrib['link']
        assert link == 'body'
        assert chain[::-1] == [f'{s}_p_shoulder', f'{s}_r_shoulder', f'{s}_y_shoulder',
                               f'{s}_elbow']


def test_limits_are_the_canonical_intervals_on_both_sides() -> None:
    robot = ET.fromstring(urdf_from_model(MODEL, 1.1))
    theta = {'p_shoulder': 0, 'r_shoulder': 1, 'y_shoulder': 2, 'elbow': 3}
    for joint in robot.findall('joint'):
        if joint.attrib['type'] != 'revolute':
            continue
        k = theta[joint.attrib['name'][2:]]
        limit = joint.find('limit')
        assert float(limit.attrib['lower']) == pytest.approx(MODEL.limits.lower[k], abs=1e-9)
        assert float(limit.attrib['upper']) == pytest.approx(MODEL.limits.upper[k], abs=1e-9)


@pytest.mark.parametrize('ratio', [0.8, 1.0, 1.17])
def test_urdf_fk_matches_model_fk_for_both_arms(ratio: float) -> None:
    rng = np.random.default_rng(int(ratio * 100))
    scaled = MODEL.scaled(ratio).dimensions
    urdf = urdf_from_model(MODEL, ratio)
    for _ in range(200):
        left, right = _random_angles(rng), _random_angles(rng)
        positions = dict(zip(JOINT_NAMES, angles_to_joint_positions(left, right), strict=True))
        root_r = _axis_angle(rng.normal(size=3), rng.uniform(0, np.pi))
        root_t = rng.normal(size=3)
        poses = urdf_forward_kinematics(urdf, positions, root_r, root_t)
        for side, angles in (('left', left), ('right', right)):
            arm = arm_forward_kinematics(scaled, side, angles)
            s = side[0]
            np.testing.assert_allclose(poses[f'{s}_hand'][1], root_r @ arm.hand + root_t,
                                       atol=1e-6)
            np.testing.assert_allclose(poses[f'{s}_forearm'][1], root_r @ arm.elbow + root_t,
                                       atol=1e-6)
            np.testing.assert_allclose(poses[f'{s}_upper_arm'][1],
                                       root_r @ arm.shoulder + root_t, atol=1e-6)


def test_right_arm_is_the_mirror_of_the_left() -> None:
    rng = np.random.default_rng(3)
    urdf = urdf_from_model(MODEL)
    mirror = np.diag([1.0, -1.0, 1.0])
    for _ in range(100):
        angles = _random_angles(rng)
        positions = dict(zip(JOINT_NAMES, angles_to_joint_positions(angles, angles), strict=True))
        poses = urdf_forward_kinematics(urdf, positions)
        for link in ('hand', 'forearm', 'upper_arm'):
            np.testing.assert_allclose(poses[f'r_{link}'][1], mirror @ poses[f'l_{link}'][1],
                                       atol=1e-9)
            # Orientations mirror too: R_r = M R_l D with D the x flip of the link frame.
            np.testing.assert_allclose(
                poses[f'r_{link}'][0], mirror @ poses[f'l_{link}'][0] @ np.diag([-1.0, 1, 1]),
                atol=1e-9,
            )


def test_scaled_geometry() -> None:
    urdf = urdf_from_model(MODEL, 1.2)
    poses = urdf_forward_kinematics(urdf, dict.fromkeys(JOINT_NAMES, 0.0))
    d = MODEL.scaled(1.2).dimensions
    np.testing.assert_allclose(poses['head'][1], d.head_center, atol=1e-9)
    # Straight arm hangs down: hand at shoulder - (l1 + l2) z.
    np.testing.assert_allclose(poses['l_hand'][1], d.shoulder - [0, 0, d.reach], atol=1e-9)
    with pytest.raises(ValueError):
        urdf_from_model(MODEL, float('nan'))


@pytest.mark.parametrize('args, ratio', [([], 1.0), (['--scale', '1.1'], 1.1),
                                         (['--height', '1.53'], 0.9)])
def test_mocap_urdf_prints_what_the_pose_generator_publishes(
        args: list[str], ratio: float, capsys: pytest.CaptureFixture[str]) -> None:
    from mocap_ros.core.pose_pipeline import PosePipeline
    from mocap_ros.tools.urdf_tool import main

    assert main(args) == 0
    printed = capsys.readouterr().out
    pipeline = PosePipeline(MODEL)
    pipeline.set_scale(ratio)
    assert printed == pipeline.urdf()
    robot = ET.fromstring(printed)
    revolute = {j.attrib['name'] for j in robot.findall('joint') if j.attrib['type'] == 'revolute'}
    assert revolute == set(JOINT_NAMES)
    # The hand hangs at the scaled arm's length below the shoulder when every angle is zero.
    poses = urdf_forward_kinematics(printed, dict.fromkeys(JOINT_NAMES, 0.0))
    arm = (MODEL.dimensions.upper_arm_length + MODEL.dimensions.forearm_length) * ratio
    drop = poses['l_shoulder_pitch_link'][1] - poses['l_hand'][1]
    np.testing.assert_allclose(drop, [0.0, 0.0, arm], atol=1e-9)


def test_mocap_urdf_writes_a_file(tmp_path: Path) -> None:
    from mocap_ros.tools.urdf_tool import main

    out = tmp_path / 'upper_body.urdf'
    assert main(['--height', '1.87', '--name', 'person', '-o', str(out)]) == 0
    robot = ET.fromstring(out.read_text(encoding='utf-8'))
    assert robot.attrib['name'] == 'person'
    assert robot.find('link').attrib['name'] == 'body'


def test_a_reader_that_stops_early_gets_no_error() -> None:
    # `mocap_urdf | head -c 300`: the pipe closes before the document is written out.
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, '-m', 'mocap_ros.tools.urdf_tool'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # before the tool writes: it meets a closed pipe
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0, err
    assert err == ''
