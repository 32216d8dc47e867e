"""Vectorised z-buffer triangle rasteriser for a pinhole camera (numpy only).

Triangles are projected with ``u = fx X / Z + cx``, ``v = fy Y / Z + cy`` (OpenCV convention:
pixel centres at integer coordinates) and sampled at pixel centres. Depth and attributes are
interpolated perspective-correctly (linear in ``1/Z`` on the image), so the depth buffer holds
the true ``Z`` of the visible surface at every pixel centre: the same 3D point seen by two
cameras lands exactly where ``f T / Z`` says, which is what makes the rendered disparity
physically right.

All triangles of one call are rasterised at once: every triangle's bounding box is enumerated
as candidate pixels, candidates outside the triangle or behind the depth buffer are dropped,
and the nearest candidate per pixel wins.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: Surfaces closer than this to the camera centre are not drawn (no clipping against z = 0).
NEAR_CLIP_M = 0.05


@dataclass(frozen=True)
class PinholeCamera:
    """A distortion-free pinhole camera (rectified image), intrinsics in pixels."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def project(self, points: FloatArray) -> FloatArray:
        """Project ``(N, 3)`` camera-frame points to ``(N, 2)`` pixel coordinates."""
        z = points[:, 2]
        return np.stack(
            [self.fx * points[:, 0] / z + self.cx, self.fy * points[:, 1] / z + self.cy], axis=1
        )


@dataclass(frozen=True)
class Fragments:
    """The visible samples of one rasterisation call.

    Attributes:
        pixels: flat pixel index ``row * width + column`` of each sample.
        depth: camera-frame ``Z`` of each sample, metres.
        attributes: ``(N, K)`` perspective-correct interpolated vertex attributes.
        triangles: index of the triangle each sample belongs to.

    """

    pixels: IntArray
    depth: FloatArray
    attributes: FloatArray
    triangles: IntArray


def front_facing(vertices: FloatArray, triangles: IntArray) -> npt.NDArray[np.bool_]:
    """Return which triangles face a camera at the origin (outward normals, CCW winding)."""
    v0 = vertices[triangles[:, 0]]
    normal = np.cross(vertices[triangles[:, 1]] - v0, vertices[triangles[:, 2]] - v0)
    return np.asarray(np.einsum('ij,ij->i', normal, v0) < 0.0)


def rasterize(
    camera: PinholeCamera,
    vertices: FloatArray,
    triangles: IntArray,
    attributes: FloatArray,
    depth_buffer: npt.NDArray[np.float32],
    cull_back_faces: bool = True,
) -> Fragments:
    """Rasterise triangles against ``depth_buffer`` and update it with the visible samples.

    Args:
        camera: the camera the vertices are expressed in.
        vertices: ``(V, 3)`` camera-frame positions.
        triangles: ``(T, 3)`` vertex indices, counter-clockwise seen from outside.
        attributes: ``(V, K)`` values interpolated over each triangle.
        depth_buffer: ``(height, width)`` depth so far (``inf`` where empty); updated in place.
        cull_back_faces: skip triangles facing away from the camera (closed meshes).

    Returns:
        The samples now visible, at most one per pixel (ties on equal depth are arbitrary).

    """
    width, height = camera.width, camera.height
    keep = np.all(vertices[triangles, 2] > NEAR_CLIP_M, axis=1)
    if cull_back_faces:
        keep &= front_facing(vertices, triangles)
    tri_index = np.flatnonzero(keep)
    tris = triangles[tri_index]
    pix = camera.project(vertices)
    x = pix[tris, 0]  # (T, 3)
    y = pix[tris, 1]
    x_min = np.maximum(np.ceil(x.min(axis=1)), 0).astype(np.int64)
    x_max = np.minimum(np.floor(x.max(axis=1)), width - 1).astype(np.int64)
    y_min = np.maximum(np.ceil(y.min(axis=1)), 0).astype(np.int64)
    y_max = np.minimum(np.floor(y.max(axis=1)), height - 1).astype(np.int64)
    box_w = np.maximum(x_max - x_min + 1, 0)
    box_h = np.maximum(y_max - y_min + 1, 0)
    area = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (y[:, 1] - y[:, 0]) * (x[:, 2] - x[:, 0])
    counts = np.where(np.abs(area) > 1e-12, box_w * box_h, 0)
    total = int(counts.sum())
    if total == 0:
        empty = np.zeros(0, dtype=np.int64)
        return Fragments(empty, np.zeros(0), np.zeros((0, attributes.shape[1])), empty)

    # Barycentric weights are affine in the pixel position: w_k = a_k u + b_k v + c_k, with
    # coefficients per triangle (the sign of the area absorbs the winding).
    inv_area = 1.0 / np.where(area != 0.0, area, 1.0)
    coefficients = np.empty((tris.shape[0], 6))
    for k, (i, j) in enumerate(((1, 2), (2, 0))):  # w0 from edge 1->2, w1 from edge 2->0
        dx, dy = x[:, j] - x[:, i], y[:, j] - y[:, i]
        coefficients[:, 3 * k] = -dy * inv_area
        coefficients[:, 3 * k + 1] = dx * inv_area
        coefficients[:, 3 * k + 2] = (dy * x[:, i] - dx * y[:, i]) * inv_area

    # Enumerate every triangle's bounding box as candidate pixel centres.
    owner = np.repeat(np.arange(tris.shape[0]), counts)
    starts = np.cumsum(counts) - counts
    local = np.arange(total) - starts[owner]
    bw = box_w[owner]
    row_in_box = local // bw
    px = x_min[owner] + (local - row_in_box * bw)
    py = y_min[owner] + row_in_box

    c = coefficients[owner]
    w0 = c[:, 0] * px + c[:, 1] * py + c[:, 2]
    w1 = c[:, 3] * px + c[:, 4] * py + c[:, 5]
    w2 = 1.0 - w0 - w1
    eps = -1e-9
    inside = (w0 >= eps) & (w1 >= eps) & (w2 >= eps)
    owner, px, py, w0, w1, w2 = (
        owner[inside],
        px[inside],
        py[inside],
        w0[inside],
        w1[inside],
        w2[inside],
    )

    corners = tris[owner]  # (N, 3) vertex indices
    inv_z = 1.0 / vertices[corners, 2]  # (N, 3)
    b0, b1, b2 = w0 * inv_z[:, 0], w1 * inv_z[:, 1], w2 * inv_z[:, 2]
    inv_depth = b0 + b1 + b2
    depth = 1.0 / inv_depth
    flat = py * width + px

    buffer = depth_buffer.reshape(-1)
    visible = depth < buffer[flat]
    flat, depth, owner, corners = flat[visible], depth[visible], owner[visible], corners[visible]
    b0, b1, b2 = b0[visible] * depth, b1[visible] * depth, b2[visible] * depth
    # Nearest sample per pixel: write the minimum, then keep the samples that equal it.
    np.minimum.at(buffer, flat, depth.astype(buffer.dtype))
    nearest = depth.astype(buffer.dtype) <= buffer[flat]
    flat, depth, owner, corners = flat[nearest], depth[nearest], owner[nearest], corners[nearest]
    b0, b1, b2 = b0[nearest], b1[nearest], b2[nearest]
    values = (
        b0[:, None] * attributes[corners[:, 0]]
        + b1[:, None] * attributes[corners[:, 1]]
        + b2[:, None] * attributes[corners[:, 2]]
    )
    return Fragments(flat, depth, values, tri_index[owner])
