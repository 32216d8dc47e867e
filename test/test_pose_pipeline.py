"""Processor of the pose_generator: frame pairing, root + solver, outputs in the camera frame."""

from __future__ import annotations

import numpy as np
import pytest
from test_urdf import urdf_forward_kinematics

from mocap_ros.core.body_model import (
    JOINT_NAMES,
    arm_forward_kinematics,
    load_body_model,
    rest_angles,
)
from mocap_ros.core.pose_pipeline import (
    PointFrame,
    PointFramePairer,
    PosePipeline,
    rotation_to_quaternion_xyzw,
)

MODEL = load_body_model()
P = np.array([0.1, -0.1, 2.0])


# --- pairing -------------------------------------------------------------------------------


def test_complete_frame_is_emitted_at_once_in_any_arrival_order() -> None:
    pairer = PointFramePairer(timeout_s=0.1)
    assert pairer.add('left', 10, P, 'cam', 0.0) == ([], None)
    assert pairer.add('head', 10, P, 'cam', 0.0) == ([], None)
    frames, reason = pairer.add('right', 10, P, 'cam', 0.01)
    assert reason is None and len(frames) == 1
    assert frames[0].stamp_ns == 10 and frames[0].complete() and frames[0].frame_id == 'cam'


def test_missing_hand_after_timeout_or_next_head() -> None:
    pairer = PointFramePairer(timeout_s=0.1)
    pairer.add('head', 10, P, 'cam', 0.0)
    pairer.add('left', 10, P, 'cam', 0.0)
    assert pairer.poll(0.05) == []
    frames = pairer.poll(0.11)
    assert [f.stamp_ns for f in frames] == [10]
    assert frames[0].hands['right'] is None and frames[0].hands['left'] is not None
    # Next head stamp releases the previous frame without waiting.
    pairer.add('head', 20, P, 'cam', 1.0)
    frames, _ = pairer.add('head', 30, P, 'cam', 1.001)
    assert [f.stamp_ns for f in frames] == [20]
    assert frames[0].hands == {'left': None, 'right': None}


def test_the_wait_for_hands_starts_at_the_head() -> None:
    pairer = PointFramePairer(timeout_s=0.1)
    pairer.add('left', 10, P, 'cam', 0.0)
    assert pairer.next_deadline() is None  # no head: nothing to time out
    pairer.add('head', 10, P, 'cam', 0.2)
    assert pairer.next_deadline() == pytest.approx(0.3)
    assert pairer.poll(0.25) == []  # 0.25 s after the hand, but only 0.05 s after the head
    deadline = pairer.next_deadline()
    assert deadline is not None
    frames = pairer.poll(deadline)  # what the node does when its timer fires
    assert [f.stamp_ns for f in frames] == [10] and frames[0].hands['right'] is None
    assert pairer.next_deadline() is None
    # Frames leave in stamp order: an older head still waiting holds a newer one back.
    pairer.add('head', 20, P, 'cam', 1.0)
    pairer.add('left', 30, P, 'cam', 1.05)
    assert pairer.next_deadline() == pytest.approx(1.1)
    assert pairer.poll(1.09) == []
    assert [f.stamp_ns for f in pairer.poll(1.11)] == [20]


def test_only_a_head_waiting_for_its_hands_needs_a_poll() -> None:
    pairer = PointFramePairer(timeout_s=0.1)
    pairer.add('left', 10, P, 'cam', 0.0)
    assert not pairer.waiting  # hands wait for their head without a timeout of their own
    pairer.add('head', 10, P, 'cam', 0.0)
    assert pairer.waiting
    assert [f.stamp_ns for f in pairer.poll(0.11)] == [10]
    assert not pairer.waiting
    # Stale head-less hands are dropped by the next point's add, with no poll in between.
    pairer.add('right', 20, P, 'cam', 1.0)
    frames, _ = pairer.add('head', 30, P, 'cam', 2.0)
    assert frames == [] and pairer.dropped == 1 and pairer.waiting


def test_repeated_and_out_of_order_stamps_are_dropped() -> None:
    pairer = PointFramePairer(timeout_s=0.0)
    frames, _ = pairer.add('head', 20, P, 'cam', 0.0)
    assert [f.stamp_ns for f in frames] == [20]
    frames, reason = pairer.add('head', 20, P, 'cam', 0.1)
    assert frames == [] and 'repeated' in (reason or '')
    frames, reason = pairer.add('head', 10, P, 'cam', 0.1)
    assert frames == [] and 'out of order' in (reason or '')
    _, reason = pairer.add('left', 20, P, 'cam', 0.1)  # its frame went without it
    assert 'came after its frame was posed' in (reason or '')
    _, reason = pairer.add('left', 15, P, 'cam', 0.1)  # no frame 15 was posed: out of order
    assert reason is not None and 'is out of order (0.0 ms older than the last frame' in reason
    _, reason = pairer.add('right', 0, P, 'cam', 0.1)
    assert reason is not None and 'stamp 0 (its publisher did not stamp it' in reason
    assert pairer.dropped == 5
    # A stamp 0 is no jump back: the pairing goes on from frame 20.
    frames, reason = pairer.add('head', 30, P, 'cam', 0.2)
    assert [f.stamp_ns for f in frames] == [30] and reason is None and pairer.restarts == 0


def test_a_jump_back_of_the_stamps_restarts_the_pairing() -> None:
    """A bag replayed with its own stamps: frames are posed again at once, not dropped until
    the clock passes the old stamps."""
    second = 1_000_000_000
    pairer = PointFramePairer(timeout_s=0.0)
    frames, _ = pairer.add('head', 100 * second, P, 'cam', 0.0)
    assert len(frames) == 1
    # Half a second back: a late point, dropped.
    frames, reason = pairer.add('head', 100 * second - second // 2, P, 'cam', 0.1)
    assert frames == [] and 'out of order' in (reason or '') and pairer.restarts == 0
    # Twenty seconds back: the hands come first and restart the pairing; the head completes.
    _, reason = pairer.add('left', 80 * second, P, 'cam', 0.2)
    assert 'the stamps jumped back' in (reason or '') and pairer.restarts == 1
    pairer.add('right', 80 * second, P, 'cam', 0.2)
    frames, reason = pairer.add('head', 80 * second, P, 'cam', 0.2)
    assert [f.stamp_ns for f in frames] == [80 * second] and frames[0].complete()
    assert reason is None


def test_headless_stamps_do_not_block_or_emit() -> None:
    pairer = PointFramePairer(timeout_s=0.05)
    pairer.add('left', 5, P, 'cam', 0.0)
    pairer.add('head', 6, P, 'cam', 0.0)
    frames = pairer.poll(0.06)
    assert [f.stamp_ns for f in frames] == [6]
    assert pairer.dropped == 1 and pairer.headless == 1
    # Two hands whose head never comes: dropped once stale, both counted as headless.
    pairer.add('left', 7, P, 'cam', 1.0)
    pairer.add('right', 7, P, 'cam', 1.0)
    assert pairer.poll(2.0) == [] and (pairer.dropped, pairer.headless) == (3, 3)


# --- pipeline ------------------------------------------------------------------------------


def _camera_points(pipeline: PosePipeline, left: np.ndarray, right: np.ndarray,
                   head: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hands of the given angles for a person whose head is at ``head`` (camera frame)."""
    from mocap_ros.core.root_estimator import RootEstimator

    root = RootEstimator().update(head, pipeline.dimensions)
    d = pipeline.dimensions
    return (head, root.to_camera(arm_forward_kinematics(d, 'left', left).hand),
            root.to_camera(arm_forward_kinematics(d, 'right', right).hand))


def test_reachable_hands_are_reproduced_and_urdf_agrees() -> None:
    pipeline = PosePipeline(MODEL)
    pipeline.set_scale(1.1)
    urdf = pipeline.urdf()
    rng = np.random.default_rng(5)
    left = rest_angles()
    for k in range(60):
        # Small random walk of valid-looking poses in front of the body.
        left = np.clip(left + rng.normal(scale=0.05, size=4), [-1.5, -0.2, -0.5, 0.3],
                       [0.3, 1.0, 0.5, 2.2])
        right = left * np.array([1.0, 1.0, -1.0, 1.0])
        head = np.array([0.2, -0.3, 2.4])
        head_c, lh, rh = _camera_points(pipeline, left, right, head)
        result = pipeline.solve_camera_points(k, head_c, lh, rh, 'cam')
        positions = dict(zip(JOINT_NAMES, result.joint_positions, strict=True))
        poses = urdf_forward_kinematics(urdf, positions, result.root.rotation,
                                        result.root.translation)
        for side, target in (('left', lh), ('right', rh)):
            arm = getattr(result.solution, side)
            np.testing.assert_allclose(poses[f'{side[0]}_hand'][1], result.hands_camera[side],
                                       atol=1e-6)
            if arm.status != 'held' and not (arm.target_clamped or arm.hand_on_body):
                np.testing.assert_allclose(result.hands_camera[side], target, atol=1e-6)
            assert MODEL.limits.contains(arm.pose.angles)


def test_bad_points_hold_the_arm_or_skip_the_frame() -> None:
    pipeline = PosePipeline(MODEL, max_point_distance_m=8.0)
    head = np.array([0.0, -0.3, 2.0])
    first = pipeline.solve_camera_points(1, head, head + np.array([0.2, 0.5, -0.3]), None, 'cam')
    assert first.solution.right.status in ('held', 'no_target')
    for bad in ([np.nan, 0, 1], [0, 0, -1.0], [0, 0, 100.0], [np.inf, 0, 1]):
        result = pipeline.solve_camera_points(2, head, np.array(bad), None, 'cam')
        assert result.solution.left.status in ('held', 'no_target')
        assert result.warnings and 'left hand' in result.warnings[0]
        np.testing.assert_allclose(result.solution.left.pose.angles,
                                   first.solution.left.pose.angles)
        with pytest.raises(ValueError, match='head'):
            pipeline.solve_camera_points(3, np.array(bad), None, None, 'cam')
    frame = PointFrame(stamp_ns=4, frame_id='cam', head=head)
    frame.hands['left'] = head + np.array([0.2, 0.5, -0.3])
    frame.hand_frame_ids['left'] = 'other'
    result = pipeline.process(frame)
    assert 'frame_id' in result.warnings[0]
    with pytest.raises(ValueError):
        pipeline.process(PointFrame(stamp_ns=5))


def test_far_points_are_refused_without_overflow() -> None:
    """Points beyond max_point_distance_m are refused, also where their norm overflows."""
    import warnings

    pipeline = PosePipeline(MODEL, max_point_distance_m=8.0)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        assert 'more than 8.0 m away' in str(pipeline.check_point(np.array([1e308, 0, 1e308])))
        assert '8.1 m away (max 8.0)' in str(pipeline.check_point(np.array([4.7, 4.7, 4.7])))
        assert pipeline.check_point(np.array([4.0, 4.0, 4.0])) is None


def test_scale_threshold() -> None:
    pipeline = PosePipeline(MODEL, scale_change_threshold=0.01)
    assert not pipeline.set_scale(1.005)
    assert pipeline.scale == 1.0
    assert pipeline.set_scale(1.05)
    assert pipeline.dimensions.upper_arm_length == pytest.approx(1.05 * 0.30)
    with pytest.raises(ValueError):
        pipeline.set_scale(0.0)


def test_a_new_scale_is_reached_gradually_once_frames_are_posed() -> None:
    """A person 1.9 m tall: until the size estimate the hands are out of the default model's
    reach and the elbows straight. The estimate applied at once bent the left elbow by 1 rad
    in one frame (a tester's replay), faster than the URDF's 10 rad/s."""
    period = 1_000_000_000 // 30
    truth = PosePipeline(MODEL)
    truth.set_scale(1.9 / 1.70)
    bent = np.array([-0.3, 0.2, 0.1, 1.4])
    head, left, right = _camera_points(truth, bent, bent * np.array([1, 1, -1, 1]),
                                       np.array([0.0, -0.3, 2.0]))

    def elbow_steps(rate: float) -> tuple[list[float], list[bool]]:
        pipeline = PosePipeline(MODEL, max_scale_rate_per_s=rate)
        elbows, rescaled = [], []
        for k in range(40):
            if k == 5:  # the model scaler's estimate
                assert not pipeline.set_scale(1.9 / 1.70) or rate == np.inf
            result = pipeline.solve_camera_points(k * period, head, left, right, 'cam')
            elbows.append(result.solution.left.pose.angles[3])
            rescaled.append(result.rescaled)
        assert pipeline.scale == pytest.approx(1.9 / 1.70)
        return list(np.abs(np.diff(elbows))), rescaled

    at_once, _ = elbow_steps(np.inf)
    gradual, rescaled = elbow_steps(0.25)
    print(f'\nlargest elbow step: {max(at_once):.3f} rad at once, {max(gradual):.3f} gradually')
    assert max(at_once) > 0.3  # measured 0.41 rad in one frame: 12 rad/s
    assert max(gradual) * 30 < 2.0, max(gradual) * 30  # rad/s; measured 1.1
    # The ramp: 1.0 -> 1.12 takes about 0.45 s, each of its frames with a new URDF.
    assert not any(rescaled[:5]) and all(rescaled[5:15]) and not any(rescaled[25:])
    # Before the first frame a scale applies at once.
    fresh = PosePipeline(MODEL, max_scale_rate_per_s=0.25)
    assert fresh.set_scale(1.2) and fresh.scale == 1.2


def test_quaternion() -> None:
    rng = np.random.default_rng(2)
    for _ in range(50):
        q, _r = np.linalg.qr(rng.normal(size=(3, 3)))
        q *= np.sign(np.linalg.det(q))
        x, y, z, w = rotation_to_quaternion_xyzw(q)
        rebuilt = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ])
        np.testing.assert_allclose(rebuilt, q, atol=1e-12)
    assert rotation_to_quaternion_xyzw(np.diag([1.0, -1.0, -1.0]))[0] == pytest.approx(1.0)


def test_mesh_triangles_in_camera_frame() -> None:
    pipeline = PosePipeline(MODEL)
    head = np.array([0.0, -0.3, 2.0])
    result = pipeline.solve_camera_points(1, head, None, None, 'cam')
    meshes = pipeline.mesh_triangles(result)
    assert {'hips', 'torso', 'head', 'l_forearm', 'r_forearm'} <= set(meshes)
    for corners in meshes.values():
        assert corners.ndim == 2 and corners.shape[1] == 3 and corners.shape[0] % 3 == 0
        assert np.all(corners[:, 2] > 1.5)  # in front of the camera, around the person
    # The head mesh surrounds the measured head.
    assert np.linalg.norm(meshes['head'].mean(axis=0) - head) < 0.1


@pytest.mark.parametrize('module', ['pose_generator', 'model_scaler'])
def test_node_config_defaults_match_their_specs(module: str) -> None:
    import importlib

    from mocap_ros.ros.params import check_value, load_defaults

    specs = importlib.import_module(f'mocap_ros.nodes.{module}').PARAMS
    defaults = load_defaults(module)
    assert sorted(defaults) == sorted(spec.name for spec in specs)
    for spec in specs:
        assert spec.description
        check_value(spec, defaults[spec.name])
        if isinstance(defaults[spec.name], (int, float)) and not isinstance(
            defaults[spec.name], bool
        ):
            assert spec.min_value is not None and spec.max_value is not None, spec.name
