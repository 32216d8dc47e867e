"""3D from (u, v, d): projecting known points and recovering them."""

from __future__ import annotations

import numpy as np
import pytest

from mocap_ros.core.triangulation import Point3, StereoCamera, depth_step_m, project, triangulate

RIG = StereoCamera(fx=300.0, fy=300.0, cx=159.5, cy=119.5, baseline_m=0.12)


def test_known_point_by_hand() -> None:
    # X = 0.3 m right, 0.2 m up, 2 m ahead: u = 159.5 + 300 * 0.15, v = 119.5 - 300 * 0.1,
    # d = 300 * 0.12 / 2.
    point = triangulate(204.5, 89.5, 18.0, RIG)
    assert point.as_array() == pytest.approx([0.3, -0.2, 2.0], abs=1e-12)
    assert project(Point3(0.3, -0.2, 2.0), RIG) == pytest.approx((204.5, 89.5, 18.0))


def test_round_trip_random_points_anisotropic_camera() -> None:
    camera = StereoCamera(fx=612.3, fy=598.7, cx=331.2, cy=236.9, baseline_m=0.0951)
    rng = np.random.default_rng(3)
    for xyz in rng.uniform([-1.5, -1.2, 0.4], [1.5, 1.2, 6.0], size=(200, 3)):
        u, v, d = project(Point3(*xyz), camera)
        assert triangulate(u, v, d, camera).as_array() == pytest.approx(xyz, abs=1e-9)


def test_depth_and_disparity_are_inverse() -> None:
    assert RIG.depth(RIG.disparity(1.7)) == pytest.approx(1.7)
    assert RIG.disparity(1.5) == pytest.approx(24.0)


def test_scaled_camera_sees_the_same_point() -> None:
    point = Point3(-0.4, 0.25, 2.2)
    u, v, d = project(point, RIG)
    big = RIG.scaled(2.0)
    u2, v2, d2 = project(point, big)
    assert (u2, v2, d2) == pytest.approx((2 * (u + 0.5) - 0.5, 2 * (v + 0.5) - 0.5, 2 * d))


@pytest.mark.parametrize('disparity', [0.0, -1.0, float('nan')])
def test_non_positive_disparity_is_rejected(disparity: float) -> None:
    with pytest.raises(ValueError):
        triangulate(10.0, 10.0, disparity, RIG)


def test_bad_calibration_is_rejected() -> None:
    with pytest.raises(ValueError):
        StereoCamera(fx=0.0, fy=300.0, cx=0.0, cy=0.0, baseline_m=0.1)
    with pytest.raises(ValueError):
        StereoCamera(fx=300.0, fy=300.0, cx=0.0, cy=0.0, baseline_m=-0.1)


def test_one_pixel_of_disparity_spans_the_depth_step_it_is_said_to() -> None:
    camera = StereoCamera(fx=300.0, fy=300.0, cx=160.0, cy=120.0, baseline_m=0.12)
    focal_baseline = camera.fx * camera.baseline_m
    for depth in (1.0, 2.0, 5.0):
        d = camera.disparity(depth)
        exact = camera.depth(d - 0.5) - camera.depth(d + 0.5)
        assert depth_step_m(depth, focal_baseline) == pytest.approx(exact, rel=0.01)
    with pytest.raises(ValueError, match='f T must be positive'):
        depth_step_m(2.0, 0.0)
