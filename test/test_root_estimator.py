"""Root pose from the head: facing orientation, pitch, smoothing and jump reset."""

from __future__ import annotations

import numpy as np
import pytest

from mocap_ros.core.body_model import R_CAMERA_BODY_FACING, load_body_model
from mocap_ros.core.root_estimator import RootEstimator, camera_up, facing_rotation

DIMS = load_body_model().dimensions


def test_level_camera_straight_ahead_is_the_facing_rotation() -> None:
    pose = RootEstimator().update(np.array([0.0, -0.2, 2.5]), DIMS)
    np.testing.assert_allclose(pose.rotation, R_CAMERA_BODY_FACING, atol=1e-12)
    # The head centre of the model lands on the measured head.
    np.testing.assert_allclose(pose.to_camera(DIMS.head_center), [0.0, -0.2, 2.5], atol=1e-12)
    np.testing.assert_allclose(pose.to_body(pose.to_camera(DIMS.shoulder)), DIMS.shoulder)


@pytest.mark.parametrize('pitch', [0.0, 0.2, -0.3])
@pytest.mark.parametrize('head', [[0.5, -0.1, 2.0], [-1.0, 0.4, 3.0], [0.0, 0.0, 1.2]])
def test_upright_and_facing_the_camera(pitch: float, head: list[float]) -> None:
    head_arr = np.array(head)
    pose = RootEstimator(camera_pitch_rad=pitch, facing='camera').update(
        head_arr, DIMS.scaled(1.1)
    )
    r = pose.rotation
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    up = camera_up(pitch)
    np.testing.assert_allclose(r[:, 2], up, atol=1e-12)  # body z = world up
    # body x is horizontal and points from the head toward the camera.
    toward = -head_arr - (-head_arr @ up) * up
    np.testing.assert_allclose(r[:, 0], toward / np.linalg.norm(toward), atol=1e-12)
    np.testing.assert_allclose(
        pose.to_camera(DIMS.scaled(1.1).head_center), head_arr, atol=1e-12
    )


def test_camera_up_pitch_direction() -> None:
    # A camera pitched down sees a point on its optical axis below its own height.
    pitch = 0.3
    point_on_axis = np.array([0.0, 0.0, 2.0])
    assert point_on_axis @ camera_up(pitch) < 0.0
    np.testing.assert_allclose(camera_up(0.0), [0.0, -1.0, 0.0])


def test_smoothing_reduces_noise_and_tracks_slow_motion() -> None:
    rng = np.random.default_rng(0)
    estimator = RootEstimator(smoothing=0.8)
    raw, smooth = [], []
    for k in range(300):
        truth = np.array([0.001 * k, -0.2, 2.5])
        head = truth + rng.normal(scale=0.01, size=3)
        raw.append(head - truth)
        pose = estimator.update(head, DIMS)
        smooth.append(pose.to_camera(DIMS.head_center) - truth)
    raw_err = np.linalg.norm(np.array(raw[50:]), axis=1).mean()
    smooth_err = np.linalg.norm(np.array(smooth[50:]), axis=1).mean()
    assert smooth_err < 0.6 * raw_err


def test_jump_resets_instead_of_gliding() -> None:
    estimator = RootEstimator(smoothing=0.9, reset_distance_m=0.5)
    for _ in range(10):
        estimator.update(np.array([0.0, -0.2, 2.5]), DIMS)
    pose = estimator.update(np.array([1.5, -0.2, 3.0]), DIMS)
    np.testing.assert_allclose(pose.to_camera(DIMS.head_center), [1.5, -0.2, 3.0], atol=1e-12)
    assert estimator.resets == 1
    # A small step is smoothed (does not jump).
    pose = estimator.update(np.array([1.6, -0.2, 3.0]), DIMS)
    assert pose.to_camera(DIMS.head_center)[0] == pytest.approx(1.51)


def test_bad_points_raise_and_degenerate_direction_keeps_yaw() -> None:
    estimator = RootEstimator(facing='camera')
    with pytest.raises(ValueError):
        estimator.update(np.array([np.nan, 0.0, 1.0]), DIMS)
    with pytest.raises(ValueError):
        estimator.update(np.array([0.0, 1.0]), DIMS)
    assert facing_rotation(np.array([0.0, -2.0, 0.0]), camera_up(0.0)) is None
    first = estimator.update(np.array([0.3, -0.2, 2.0]), DIMS)
    estimator.reset()
    estimator = RootEstimator(reset_distance_m=10.0, facing='camera')
    estimator.update(np.array([0.3, -0.2, 2.0]), DIMS)
    above = estimator.update(np.array([0.0, -2.0, 0.0]), DIMS)  # straight above the camera
    np.testing.assert_allclose(above.rotation, first.rotation)
    with pytest.raises(ValueError):
        RootEstimator(smoothing=1.0)


@pytest.mark.parametrize('head', [[0.5, -0.1, 2.0], [-1.0, 0.4, 3.0], [0.2, 0.1, 2.0]])
def test_by_default_the_person_sits_square_to_the_camera(head: list[float]) -> None:
    pose = RootEstimator().update(np.array(head), DIMS)
    # Wherever in the image: body x is the optical axis reversed, as for a centred person.
    np.testing.assert_allclose(pose.rotation, R_CAMERA_BODY_FACING, atol=1e-12)
    np.testing.assert_allclose(pose.to_camera(DIMS.head_center), head, atol=1e-12)
    turned = RootEstimator(facing='camera').update(np.array(head), DIMS)
    assert not np.allclose(turned.rotation, R_CAMERA_BODY_FACING, atol=1e-3)
    with pytest.raises(ValueError):
        RootEstimator(facing='sideways')
