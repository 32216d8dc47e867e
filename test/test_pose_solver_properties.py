"""Property tests: whatever the targets, the solver neither raises nor returns an invalid pose."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mocap_ros.core.body_model import arm_forward_kinematics, load_body_model
from mocap_ros.core.pose_solver import STATUSES, UpperBodySolver

MODEL = load_body_model()
LIMITS = MODEL.limits
SOLVER = UpperBodySolver(MODEL)  # one solver: state carries over between examples on purpose

coordinate = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),  # anything, incl. NaN, inf, 1e308, 5e-324
    st.floats(min_value=-2.0, max_value=2.0),  # near the body and out of reach
    st.sampled_from([0.0, -0.0, 0.18, -0.18, 0.48, 1e-300, 1e300]),
)
body_point = st.one_of(
    st.tuples(coordinate, coordinate, coordinate).map(lambda t: np.array(t, dtype=np.float64)),
    st.none(),
    st.sampled_from(
        [
            np.zeros(3),  # the hips origin
            np.array([0.0, 0.18, 0.48]),  # exactly on the left shoulder
            np.array([0.0, -0.18, 0.48]),  # exactly on the right shoulder
            np.array([0.0, 0.0, 0.3]),  # inside the torso
            np.array([0.0, 0.0, 0.69]),  # inside the head
        ]
    ),
)


def _assert_valid(solver: UpperBodySolver, left_hand: object, right_hand: object) -> None:
    result = solver.solve(left_hand, right_hand)  # type: ignore[arg-type]
    for side, arm in (('left', result.left), ('right', result.right)):
        assert arm.status in STATUSES
        pose = arm.pose
        for value in (pose.angles, pose.shoulder, pose.elbow, pose.hand):
            assert np.all(np.isfinite(value))
        assert LIMITS.contains(pose.angles)
        fk = arm_forward_kinematics(solver.dimensions, side, pose.angles)
        np.testing.assert_allclose(fk.hand, pose.hand, atol=1e-9)
        np.testing.assert_allclose(fk.elbow, pose.elbow, atol=1e-9)
    assert not solver.checker.collides(result.left.pose.angles, result.right.pose.angles)
    assert all(np.isfinite(result.joint_positions()))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(left=body_point, right=body_point)
def test_any_single_frame_gives_a_valid_pose(
    left: np.ndarray | None, right: np.ndarray | None
) -> None:
    _assert_valid(SOLVER, left, right)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(frames=st.lists(st.tuples(body_point, body_point), min_size=1, max_size=8))
def test_sequences_from_rest_stay_valid(
    frames: list[tuple[np.ndarray | None, np.ndarray | None]],
) -> None:
    solver = UpperBodySolver(MODEL)
    for left, right in frames:
        _assert_valid(solver, left, right)


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    ratio=st.floats(min_value=0.5, max_value=1.5),
    left=body_point,
    right=body_point,
)
def test_scaled_models_stay_valid(
    ratio: float, left: np.ndarray | None, right: np.ndarray | None
) -> None:
    solver = UpperBodySolver(MODEL)
    _assert_valid(solver, np.array([0.35, 0.3, 0.3]), np.array([0.35, -0.3, 0.3]))
    solver.set_scale(ratio)
    _assert_valid(solver, None, None)
    _assert_valid(solver, left, right)


@settings(max_examples=50, deadline=None)
@given(junk=st.one_of(st.text(max_size=3), st.lists(st.floats(), max_size=5), st.integers()))
def test_junk_targets_do_not_raise(junk: object) -> None:
    _assert_valid(SOLVER, junk, junk)


#: The pose_generator's configuration: the natural-swivel elbow prior, bounded swings.
PRIOR_SOLVER = UpperBodySolver(MODEL, elbow_prior='head', swivel_gravity_weight=1.0,
                               max_elbow_swing_rate=15.0, reacquire_after_s=0.25)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(frames=st.lists(st.tuples(body_point, body_point), min_size=1, max_size=8),
       dt=st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                    st.floats(min_value=0.0, max_value=0.2)))
def test_the_elbow_prior_keeps_every_pose_valid(
    frames: list[tuple[np.ndarray | None, np.ndarray | None]], dt: float
) -> None:
    for left, right in frames:
        result = PRIOR_SOLVER.solve(left, right, dt)  # type: ignore[arg-type]
        assert 'lowered' not in (result.left.status, result.right.status)
        _assert_valid(PRIOR_SOLVER, left, right)
