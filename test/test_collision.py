"""Link meshes and collision checks, against an independent point-sampling ground truth."""

from __future__ import annotations

import math
from dataclasses import replace

import fcl
import numpy as np
import pytest

from mocap_ros.core.body_model import (
    BodyDimensions,
    Box,
    arm_forward_kinematics,
    load_body_model,
    rest_angles,
)
from mocap_ros.core.collision import (
    ARM_ARM_PAIRS,
    ARM_BODY_PAIRS,
    CollisionChecker,
    segment_distances,
)
from mocap_ros.core.meshes import LINK_NAMES, TriangleMesh, link_meshes, link_transforms

MODEL = load_body_model()
DIMS = MODEL.dimensions
LIMITS = MODEL.limits


# -- independent ground truth: dense samples of the limbs' cylinders ------------------------


def _cylinder_points(start: np.ndarray, end: np.ndarray, radius: float) -> np.ndarray:
    """Points filling the cylinder of ``radius`` around the segment (surface and inside)."""
    axis = end - start
    length = np.linalg.norm(axis)
    w = axis / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(w, helper)
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    ts = np.linspace(0.0, 1.0, 61)
    angles = np.linspace(0.0, 2 * math.pi, 16, endpoint=False)
    points = [start + np.outer(ts, axis)]
    for rho in (0.5 * radius, radius):
        ring = rho * (np.outer(np.cos(angles), u) + np.outer(np.sin(angles), v))
        points.append((start + np.outer(ts, axis))[:, None, :] + ring[None])
    return np.vstack([p.reshape(-1, 3) for p in points])


def limb_cylinders(
    dims: BodyDimensions, left: np.ndarray, right: np.ndarray
) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
    """Each limb's mesh extent as (start, end, radius) from the body model's FK alone."""
    out = {}
    for prefix, side, angles in (('l', 'left', left), ('r', 'right', right)):
        pose = arm_forward_kinematics(dims, side, angles)
        direction = (pose.elbow - pose.shoulder) / dims.upper_arm_length
        start = pose.shoulder + dims.upper_arm_mesh_start * direction
        out[f'{prefix}_upper_arm'] = (start, pose.elbow, dims.upper_arm_radius)
        forearm = (pose.hand - pose.elbow) / dims.forearm_length
        end = pose.hand - dims.forearm_mesh_end * forearm  # the hand itself may touch the body
        out[f'{prefix}_forearm'] = (pose.elbow, end, dims.forearm_radius)
    return out


def sampled_collisions(
    dims: BodyDimensions, left: np.ndarray, right: np.ndarray, margin: float = 1e-6
) -> set[tuple[str, str]]:
    """Pairs whose limb cylinders (inside the meshes) overlap a box or each other."""
    cylinders = limb_cylinders(dims, left, right)
    boxes = {'hips': dims.hips_box, 'torso': dims.torso_box, 'head': dims.head_box}
    found = set()
    for limb, (start, end, radius) in cylinders.items():
        points = _cylinder_points(start, end, radius)
        for name, box in boxes.items():
            low, high = box.bounds[0::2] + margin, box.bounds[1::2] - margin
            if np.any(np.all((points > low) & (points < high), axis=1)):
                found.add((limb, name))
    for a, b in ARM_ARM_PAIRS:
        start, end, radius = cylinders[a]
        points = _cylinder_points(start, end, radius)
        b_start, b_end, b_radius = cylinders[b]
        axis = b_end - b_start
        t = (points - b_start) @ axis / (axis @ axis)
        radial = np.linalg.norm(points - b_start - np.outer(t, axis), axis=1)
        if np.any((t > 0) & (t < 1) & (radial < b_radius - margin)):
            found.add((a, b))
    return found


def capsules_apart(dims: BodyDimensions, left: np.ndarray, right: np.ndarray) -> bool:
    """Conservative 'free': the limbs' bounding capsules clear the boxes and each other."""
    cylinders = limb_cylinders(dims, left, right)
    grow = 1.0 / math.cos(math.pi / 6)  # hexagon vertex radius
    for start, end, radius in cylinders.values():
        points = start + np.outer(np.linspace(0, 1, 400), end - start)
        for box in (dims.hips_box, dims.torso_box, dims.head_box):
            low, high = box.bounds[0::2], box.bounds[1::2]
            gap = np.linalg.norm(np.maximum(np.maximum(low - points, points - high), 0), axis=1)
            if gap.min() <= grow * radius + 1e-3:
                return False
    for a, b in ARM_ARM_PAIRS:
        (s0, e0, r0), (s1, e1, r1) = cylinders[a], cylinders[b]
        if float(segment_distances(s0, e0 - s0, s1, e1 - s1)) <= grow * (r0 + r1) + 1e-3:
            return False
    return True


def random_angles(rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(LIMITS.lower, LIMITS.upper)


# -- meshes --------------------------------------------------------------------------------


def _signed_volume(mesh: TriangleMesh) -> float:
    v = mesh.vertices[mesh.triangles]
    return float(np.einsum('ij,ij->i', v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0)


def test_meshes_are_closed_outward_and_small() -> None:
    meshes = link_meshes(DIMS)
    assert set(meshes) == set(LINK_NAMES)
    for name, mesh in meshes.items():
        assert mesh.vertices.dtype == np.float64 and mesh.vertices.shape[1] == 3
        assert mesh.triangles.shape[1] == 3 and len(mesh.triangles) <= 20
        edges: dict[tuple[int, int], int] = {}
        for tri in mesh.triangles:
            for a, b in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])):
                edges[(int(a), int(b))] = edges.get((int(a), int(b)), 0) + 1
        assert all(edges.get((b, a)) == 1 for a, b in edges), name  # closed, consistent winding
        assert _signed_volume(mesh) > 0, name  # outward normals
    box = DIMS.torso_box
    assert _signed_volume(meshes['torso']) == pytest.approx(float(np.prod(box.size)))
    forearm = meshes['l_forearm']
    hexagon_area = 2 * math.sqrt(3) * DIMS.forearm_radius**2  # apothem = radius
    forearm_mesh_length = DIMS.forearm_length - DIMS.forearm_mesh_end
    assert _signed_volume(forearm) == pytest.approx(hexagon_area * forearm_mesh_length)
    upper = meshes['l_upper_arm'].vertices
    assert upper[:, 2].min() == pytest.approx(DIMS.upper_arm_mesh_start)
    assert upper[:, 2].max() == pytest.approx(DIMS.upper_arm_length)


def test_link_transforms_agree_with_forward_kinematics() -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        left, right = random_angles(rng), random_angles(rng)
        transforms = link_transforms(DIMS, left, right)
        for prefix, side, angles in (('l', 'left', left), ('r', 'right', right)):
            pose = arm_forward_kinematics(DIMS, side, angles)
            R, t = transforms[f'{prefix}_upper_arm']
            assert np.linalg.det(R) == pytest.approx(1.0)
            np.testing.assert_allclose(t, pose.shoulder, atol=1e-12)
            np.testing.assert_allclose(
                R @ [0, 0, DIMS.upper_arm_length] + t, pose.elbow, atol=1e-12
            )
            R, t = transforms[f'{prefix}_forearm']
            assert np.linalg.det(R) == pytest.approx(1.0)
            np.testing.assert_allclose(t, pose.elbow, atol=1e-12)
            np.testing.assert_allclose(R @ [0, 0, DIMS.forearm_length] + t, pose.hand, atol=1e-12)
    R, t = transforms['torso']
    np.testing.assert_allclose(t, DIMS.torso_box.center)
    np.testing.assert_allclose(R, np.eye(3))


# -- collisions ------------------------------------------------------------------------------


def test_rest_pose_is_free_and_adjacent_links_are_not_reported() -> None:
    checker = CollisionChecker(DIMS)
    rest = rest_angles()
    assert checker.colliding_pairs(rest, rest) == []
    assert checker.colliding_pairs(rest, rest, use_pretest=False) == []
    # upper arm hanging straight down touches neither the torso nor its own forearm
    straight = np.array([0.0, 0.0, 0.0, 0.0])
    assert checker.colliding_pairs(straight, straight) == []


def test_forearm_through_the_torso_is_a_collision() -> None:
    checker = CollisionChecker(DIMS)
    for theta3 in (1.5, -1.5):
        angles = np.array([0.0, 0.0, theta3, math.pi / 2])
        hand = arm_forward_kinematics(DIMS, 'left', angles).hand
        if hand[1] < 0:  # forearm swung medially, across the torso
            pairs = checker.colliding_pairs(angles, rest_angles())
            assert ('l_forearm', 'torso') in pairs
            assert ('l_forearm', 'torso') in sampled_collisions(DIMS, angles, rest_angles())
            return
    pytest.fail('no medial forearm pose found')


def test_collision_checker_against_point_sampling() -> None:
    checker = CollisionChecker(DIMS)
    rng = np.random.default_rng(8)
    counts = {'sampled': 0, 'free': 0}
    for _ in range(400):
        left, right = random_angles(rng), random_angles(rng)
        reported = set(checker.colliding_pairs(left, right))
        sampled = sampled_collisions(DIMS, left, right)
        assert sampled <= reported, (left, right)  # no real overlap is missed
        if capsules_apart(DIMS, left, right):
            assert not reported, (left, right)  # nothing reported where nothing can touch
            counts['free'] += 1
        counts['sampled'] += bool(sampled)
        # the pre-test never overrules FCL on a surface intersection
        assert set(checker.colliding_pairs(left, right, use_pretest=False)) <= reported
    assert counts['sampled'] > 50 and counts['free'] > 20  # both kinds were exercised


def test_arm_against_arm_collision() -> None:
    checker = CollisionChecker(DIMS)
    rng = np.random.default_rng(9)
    hits = 0
    for _ in range(3000):
        left, right = random_angles(rng), random_angles(rng)
        sampled = {p for p in sampled_collisions(DIMS, left, right) if p in ARM_ARM_PAIRS}
        if sampled:
            assert sampled <= set(checker.colliding_pairs(left, right))
            hits += 1
            if hits >= 10:
                break
    assert hits >= 10


def test_limb_inside_a_box_is_caught_by_the_pretest_not_by_fcl_alone() -> None:
    # A torso so large that the whole left arm lies inside it: no surfaces intersect.
    big = replace(DIMS, torso_box=Box(np.array([-2.0, 2.0, 0.05, 2.0, -2.0, 2.0])))
    checker = CollisionChecker(big)
    rest = rest_angles()
    pairs = checker.colliding_pairs(rest, rest)
    assert ('l_forearm', 'torso') in pairs and ('l_upper_arm', 'torso') in pairs
    assert ('l_forearm', 'torso') not in checker.colliding_pairs(rest, rest, use_pretest=False)


def test_pairs_cover_arm_body_and_arm_arm() -> None:
    assert len(ARM_BODY_PAIRS) == 12 and len(ARM_ARM_PAIRS) == 4
    assert ('l_upper_arm', 'l_forearm') not in ARM_BODY_PAIRS + ARM_ARM_PAIRS


def test_solver_never_rebuilds_bvh_models(monkeypatch: pytest.MonkeyPatch) -> None:
    from mocap_ros.core.pose_solver import UpperBodySolver

    solver = UpperBodySolver(MODEL)
    built = []
    original = fcl.BVHModel
    monkeypatch.setattr(fcl, 'BVHModel', lambda *a: built.append(1) or original(*a))
    rng = np.random.default_rng(10)
    for _ in range(100):
        solver.solve(DIMS.shoulder + rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.3)
    assert built == []
    solver.set_scale(1.1)
    assert len(built) == len(LINK_NAMES)  # once per scale
