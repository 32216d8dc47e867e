"""Few-triangle meshes of the model's links and their poses (paper section 3.1, Fig. 3).

Links: ``hips``, ``torso`` and ``head`` are the body model's boxes; each arm has an
``upper_arm`` and a ``forearm``, hexagonal prisms circumscribing the model's limb radius (so
the limb's cylinder lies inside the mesh). The upper-arm prism starts ``upper_arm_mesh_start``
from the shoulder joint so that it does not touch the torso it hangs from.

Local frames: a box link's frame is parallel to ``body`` at the box centre. The upper arm's is
frame 1 of the arm (origin at the shoulder joint, ``z`` along the bone); the forearm's is
frame 2 (origin at the elbow, ``z`` along the forearm to the hand). The right arm's frames are
the mirror images ``M R Mx`` of the left arm's (``M`` mirrors ``body`` y, ``Mx`` local x),
which are proper rotations; the prisms are symmetric under both mirrors, so the same local
vertices serve both sides. These are the frames of the URDF (right roll and yaw negated).

The meshes are shared by the collision checker, the synthetic renderer and the RViz markers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mocap_ros.core.body_model import (
    R_BODY_SHOULDER,
    BodyDimensions,
    Box,
    FloatArray,
    Side,
    rot_x,
    shoulder_rotation,
    side_sign,
)

IntArray = npt.NDArray[np.int64]
Transform = tuple[FloatArray, FloatArray]

BOX_LINKS: tuple[str, ...] = ('hips', 'torso', 'head')
ARM_LINKS: tuple[str, ...] = ('upper_arm', 'forearm')
LINK_NAMES: tuple[str, ...] = (
    'hips',
    'torso',
    'head',
    'l_upper_arm',
    'l_forearm',
    'r_upper_arm',
    'r_forearm',
)
#: Sides of the limb prisms.
PRISM_SIDES = 6

_MIRROR_LOCAL_X = np.diag([-1.0, 1.0, 1.0])
_MIRROR_BODY_Y = np.diag([1.0, -1.0, 1.0])


@dataclass(frozen=True)
class TriangleMesh:
    """Triangle mesh in a link's local frame.

    Attributes:
        vertices: ``(V, 3)`` float64 coordinates in metres.
        triangles: ``(T, 3)`` vertex indices, counter-clockwise seen from outside.

    """

    vertices: FloatArray
    triangles: IntArray


def box_mesh(size: FloatArray) -> TriangleMesh:
    """Box of edge lengths ``size`` centred on the origin, 8 vertices and 12 triangles."""
    half = 0.5 * np.asarray(size, dtype=np.float64)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    triangles = np.array(
        [
            [0, 1, 3], [0, 3, 2],  # x-
            [4, 6, 7], [4, 7, 5],  # x+
            [0, 4, 5], [0, 5, 1],  # y-
            [2, 3, 7], [2, 7, 6],  # y+
            [0, 2, 6], [0, 6, 4],  # z-
            [1, 5, 7], [1, 7, 3],  # z+
        ],
        dtype=np.int64,
    )  # fmt: skip
    return TriangleMesh(vertices=signs * half, triangles=triangles)


def prism_mesh(
    radius: float, z_start: float, z_end: float, sides: int = PRISM_SIDES
) -> TriangleMesh:
    """Return a closed regular prism along local ``z``, faces tangent to a circle of ``radius``.

    A vertex lies on local ``+x``, so the prism is symmetric under ``x -> -x`` and ``y -> -y``.
    """
    vertex_radius = radius / math.cos(math.pi / sides)
    angles = 2.0 * math.pi * np.arange(sides) / sides
    ring = np.column_stack((vertex_radius * np.cos(angles), vertex_radius * np.sin(angles)))
    bottom = np.column_stack((ring, np.full(sides, z_start)))
    top = np.column_stack((ring, np.full(sides, z_end)))
    vertices = np.vstack((bottom, top))
    triangles: list[list[int]] = []
    for i in range(sides):
        j = (i + 1) % sides
        triangles += [[i, j, sides + j], [i, sides + j, sides + i]]
    for i in range(1, sides - 1):
        triangles += [[0, i + 1, i], [sides, sides + i, sides + i + 1]]
    return TriangleMesh(vertices=vertices, triangles=np.array(triangles, dtype=np.int64))


def prism_vertex_radius(radius: float, sides: int = PRISM_SIDES) -> float:
    """Radius of the circle through the vertices of :func:`prism_mesh` (bounds the mesh)."""
    return radius / math.cos(math.pi / sides)


def link_meshes(dimensions: BodyDimensions) -> dict[str, TriangleMesh]:
    """Return the mesh of every link of :data:`LINK_NAMES` in its local frame."""
    boxes = {
        'hips': dimensions.hips_box,
        'torso': dimensions.torso_box,
        'head': dimensions.head_box,
    }
    meshes = {name: box_mesh(box.size) for name, box in boxes.items()}
    upper = prism_mesh(
        dimensions.upper_arm_radius, dimensions.upper_arm_mesh_start, dimensions.upper_arm_length
    )
    forearm = prism_mesh(
        dimensions.forearm_radius, 0.0, dimensions.forearm_length - dimensions.forearm_mesh_end
    )
    for prefix in ('l', 'r'):
        meshes[f'{prefix}_upper_arm'] = upper
        meshes[f'{prefix}_forearm'] = forearm
    return meshes


def box_transform(box: Box) -> Transform:
    """Pose of a box link: parallel to ``body``, at the box centre."""
    return np.eye(3), box.center


def side_rotation(side: Side, left_rotation: FloatArray) -> FloatArray:
    """Body-frame rotation of a right-arm link from its canonical (left) rotation."""
    if side == 'left':
        return left_rotation
    return np.asarray(_MIRROR_BODY_Y @ left_rotation @ _MIRROR_LOCAL_X)


def arm_link_transforms(
    dimensions: BodyDimensions, side: Side, angles: FloatArray
) -> dict[str, Transform]:
    """Body-frame poses of ``upper_arm`` and ``forearm`` of one arm from its canonical angles."""
    theta1, theta2, theta3, theta4 = (float(a) for a in angles)
    upper = R_BODY_SHOULDER @ shoulder_rotation(theta1, theta2, theta3)
    forearm = upper @ rot_x(-theta4)
    sign = side_sign(side)
    shoulder = dimensions.shoulder * np.array([1.0, sign, 1.0])
    elbow = dimensions.shoulder + upper @ np.array([0.0, 0.0, dimensions.upper_arm_length])
    elbow = elbow * np.array([1.0, sign, 1.0])
    return {
        'upper_arm': (side_rotation(side, upper), shoulder),
        'forearm': (side_rotation(side, forearm), elbow),
    }


def link_transforms(
    dimensions: BodyDimensions, left_angles: FloatArray, right_angles: FloatArray
) -> dict[str, Transform]:
    """Body-frame pose ``(R, t)`` of every link of :data:`LINK_NAMES` (``x_body = R x + t``)."""
    transforms = {
        'hips': box_transform(dimensions.hips_box),
        'torso': box_transform(dimensions.torso_box),
        'head': box_transform(dimensions.head_box),
    }
    sides: tuple[tuple[Side, FloatArray], ...] = (('left', left_angles), ('right', right_angles))
    for side, angles in sides:
        prefix = 'l' if side == 'left' else 'r'
        for name, transform in arm_link_transforms(dimensions, side, angles).items():
            transforms[f'{prefix}_{name}'] = transform
    return transforms
