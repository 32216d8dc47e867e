"""Dense triangle meshes of round shapes for rendering: capsules, ellipsoids, elliptic tubes.

Every mesh is closed, with counter-clockwise triangles seen from outside (outward normals), so
back faces can be culled. Each vertex carries surface coordinates ``(s, t)`` in metres (arc
length around and along the shape) that textures are sampled with, so a pattern keeps its
physical size whatever the shape's size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class SurfaceMesh:
    """A triangle mesh in its local frame with per-vertex surface coordinates.

    Attributes:
        vertices: ``(V, 3)`` positions, metres.
        triangles: ``(T, 3)`` vertex indices, counter-clockwise seen from outside.
        surface: ``(V, 2)`` texture coordinates ``(s, t)`` in metres.

    """

    vertices: FloatArray
    triangles: IntArray
    surface: FloatArray

    def transformed(self, rotation: FloatArray, translation: FloatArray) -> SurfaceMesh:
        """Return the mesh with vertices mapped by ``rotation @ v + translation``."""
        return SurfaceMesh(self.vertices @ rotation.T + translation, self.triangles, self.surface)


def merge(meshes: list[SurfaceMesh]) -> tuple[SurfaceMesh, IntArray]:
    """Concatenate meshes; also return, per triangle, the index of the mesh it came from."""
    offsets = np.cumsum([0] + [m.vertices.shape[0] for m in meshes[:-1]])
    triangles = np.concatenate([m.triangles + o for m, o in zip(meshes, offsets, strict=True)])
    part = np.concatenate(
        [np.full(m.triangles.shape[0], k, dtype=np.int64) for k, m in enumerate(meshes)]
    )
    merged = SurfaceMesh(
        np.concatenate([m.vertices for m in meshes]),
        triangles,
        np.concatenate([m.surface for m in meshes]),
    )
    return merged, part


def _grid_triangles(rows: int, columns: int) -> IntArray:
    """Triangles of a ``(rows + 1) x (columns + 1)`` vertex grid, two per cell."""
    r, c = np.meshgrid(np.arange(rows), np.arange(columns), indexing='ij')
    a = (r * (columns + 1) + c).ravel()
    b = a + 1
    d = a + columns + 1
    e = d + 1
    return np.concatenate([np.stack([a, b, d], 1), np.stack([b, e, d], 1)]).astype(np.int64)


def _revolve(
    profile_radius: FloatArray, profile_z: FloatArray, radii: tuple[float, float], around: int
) -> SurfaceMesh:
    """Surface of revolution about z of a profile running from the bottom to the top.

    ``radii`` stretch the unit cross-section along x and y (an ellipse). The seam column is
    duplicated so the ``s`` coordinate does not wrap inside a triangle.
    """
    angle = np.linspace(0.0, 2.0 * np.pi, around + 1)
    ring_r = profile_radius[:, None]
    x = radii[0] * ring_r * np.cos(angle)[None, :]
    y = radii[1] * ring_r * np.sin(angle)[None, :]
    z = np.broadcast_to(profile_z[:, None], x.shape)
    vertices = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    mean_radius = 0.5 * (radii[0] + radii[1])
    s = np.broadcast_to(angle[None, :] * mean_radius * np.max(profile_radius), x.shape)
    step = np.hypot(np.diff(profile_radius) * mean_radius, np.diff(profile_z))
    t = np.broadcast_to(np.concatenate([[0.0], np.cumsum(step)])[:, None], x.shape)
    surface = np.stack([s, t], axis=-1).reshape(-1, 2)
    # Grid rows go up the profile and columns around z: (a, b, d) is counter-clockwise outside.
    triangles = _grid_triangles(profile_z.shape[0] - 1, around)
    return SurfaceMesh(vertices, triangles, np.ascontiguousarray(surface))


def capsule(
    length: float, radius: float, around: int = 16, cap_rings: int = 4, body_rings: int = 6
) -> SurfaceMesh:
    """Capsule whose axis runs along local +z from ``0`` to ``length`` (hemispherical ends)."""
    bottom = np.linspace(-np.pi / 2, 0.0, cap_rings + 1)
    top = np.linspace(0.0, np.pi / 2, cap_rings + 1)
    body = np.linspace(0.0, length, body_rings + 1)
    profile_r = np.concatenate([np.cos(bottom), np.ones(body_rings - 1), np.cos(top)])
    profile_z = np.concatenate(
        [radius * np.sin(bottom), body[1:-1], length + radius * np.sin(top)]
    )
    return _revolve(profile_r * radius, profile_z, (1.0, 1.0), around)


def ellipsoid(semi_axes: FloatArray, around: int = 32, rings: int = 24) -> SurfaceMesh:
    """Ellipsoid centred at the origin with semi-axes ``(a, b, c)`` along x, y, z."""
    latitude = np.linspace(-np.pi / 2, np.pi / 2, rings + 1)
    a, b, c = (float(v) for v in semi_axes)
    mesh = _revolve(np.cos(latitude), c * np.sin(latitude), (a, b), around)
    return mesh


def elliptic_tube(
    semi_x: float,
    semi_y: float,
    z_min: float,
    z_max: float,
    around: int = 32,
    rings: int = 8,
    edge: float = 0.02,
) -> SurfaceMesh:
    """Build a closed elliptic cylinder along z, with its rims rounded by ``edge`` metres."""
    edge = min(edge, 0.25 * (z_max - z_min), 0.5 * min(semi_x, semi_y))
    corner = np.linspace(0.0, np.pi / 2, 4)
    scale = max(semi_x, semi_y)
    shrink = 1.0 - edge / scale
    # Profile in units of the ellipse size: flat bottom cap, rounded rim, side, rim, flat top.
    bottom_r = np.concatenate([[0.0], shrink + (1.0 - shrink) * np.sin(corner)])
    bottom_z = np.concatenate([[z_min], z_min + edge * (1.0 - np.cos(corner))])
    side_z = np.linspace(z_min + edge, z_max - edge, rings + 1)[1:-1]
    top_r = bottom_r[::-1]
    top_z = (z_max + z_min) - bottom_z[::-1]
    profile_r = np.concatenate([bottom_r, np.ones(side_z.shape[0]), top_r])
    profile_z = np.concatenate([bottom_z, side_z, top_z])
    return _revolve(profile_r, profile_z, (semi_x, semi_y), around)


def frame_from_axis(axis: FloatArray, reference: FloatArray) -> FloatArray:
    """Rotation whose z column is ``axis`` and whose x column is ``reference`` made orthogonal."""
    z = axis / np.linalg.norm(axis)
    x = reference - np.dot(reference, z) * z
    norm = np.linalg.norm(x)
    if norm < 1e-9:
        x = np.cross(z, [1.0, 0.0, 0.0])
        if np.linalg.norm(x) < 1e-9:
            x = np.cross(z, [0.0, 1.0, 0.0])
        norm = np.linalg.norm(x)
    x = x / norm
    return np.stack([x, np.cross(z, x), z], axis=1)
