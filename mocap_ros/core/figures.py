"""Pictures of a run, as the paper's Fig. 6 shows them (pure: arrays in, BGR images out).

One panel per frame, side by side: the left image with the head (yellow) and the hands (green)
marked where the graph found them (the true positions as small white crosses), the disparity
map colour-mapped (near = red, far = blue, invalid = black), and the body model drawn in the
estimated pose from a 3/4 front view (the true pose as a thin white skeleton over it).
:func:`joint_angle_plot` draws estimated vs true joint angles over time, one plot per joint.

Everything is drawn with OpenCV (no plotting library): flat-shaded triangles in depth order
are plenty for a model of seven convex links.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np
import numpy.typing as npt

from mocap_ros.core.body_model import BodyDimensions, FloatArray, Side, arm_forward_kinematics
from mocap_ros.core.meshes import link_meshes, link_transforms

if TYPE_CHECKING:
    from mocap_ros.core.attention import AttentionResult

ImageU8 = npt.NDArray[np.uint8]
Point3 = Sequence[float] | FloatArray

#: BGR colours of the marks (INTERFACES.md: head yellow, hands green).
HEAD_COLOUR = (0, 255, 255)
HAND_COLOUR = (0, 220, 0)
TRUTH_COLOUR = (255, 255, 255)
#: Link colours of the rendered model (BGR): the person's left arm orange, right arm blue.
LINK_COLOURS: dict[str, tuple[int, int, int]] = {
    'hips': (150, 150, 150),
    'torso': (170, 160, 140),
    'head': (140, 180, 225),
    'l_upper_arm': (40, 140, 250),
    'l_forearm': (60, 170, 255),
    'r_upper_arm': (230, 140, 40),
    'r_forearm': (255, 175, 70),
}
ESTIMATE_COLOURS = ((40, 140, 250), (230, 140, 40), (60, 200, 60), (200, 60, 200))
FONT = cv2.FONT_HERSHEY_SIMPLEX


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole projection of the left rectified camera (pixels)."""

    fx: float
    fy: float
    cx: float
    cy: float

    def project(self, point: Point3) -> tuple[int, int] | None:
        """Pixel of a 3D point in the optical frame, or None behind or at the camera."""
        x, y, z = (float(v) for v in point)
        if not np.isfinite([x, y, z]).all() or z <= 1e-3:
            return None
        return round(self.fx * x / z + self.cx), round(self.fy * y / z + self.cy)


def _label(image: ImageU8, text: str, origin: tuple[int, int], scale: float = 0.45,
           colour: tuple[int, int, int] = (255, 255, 255)) -> None:
    # A dark outline keeps the text legible on any background.
    cv2.putText(image, text, origin, FONT, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(image, text, origin, FONT, scale, colour, 1, cv2.LINE_AA)


def mark_regions(
    image: ImageU8,
    camera: Intrinsics,
    estimates: Mapping[str, Point3 | None],
    truth: Mapping[str, Point3 | None] | None = None,
    radius: int = 9,
) -> ImageU8:
    """Copy of ``image`` (BGR or mono) with the head and hands marked.

    Args:
        image: the left rectified image.
        camera: its intrinsics.
        estimates: ``head``, ``left_hand``, ``right_hand`` in the optical frame (None: not found).
        truth: the same names, true positions (drawn as small crosses), or None.
        radius: circle radius of the estimates, pixels.

    """
    out: ImageU8 = np.ascontiguousarray(
        cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image, dtype=np.uint8
    ).copy()
    for point in (truth or {}).values():
        pixel = camera.project(point) if point is not None else None
        if pixel is not None:
            cv2.drawMarker(out, pixel, TRUTH_COLOUR, cv2.MARKER_CROSS, 7, 1, cv2.LINE_AA)
    for name in ('head', 'left_hand', 'right_hand'):
        point = estimates.get(name)
        pixel = camera.project(point) if point is not None else None
        if pixel is None:
            continue
        colour = HEAD_COLOUR if name == 'head' else HAND_COLOUR
        size = radius + 3 if name == 'head' else radius
        cv2.circle(out, pixel, size, colour, 2, cv2.LINE_AA)
        tag = {'head': 'H', 'left_hand': 'L', 'right_hand': 'R'}[name]
        _label(out, tag, (pixel[0] + size + 1, pixel[1] - size), 0.4, colour)
    return out


def colour_disparity(disparity: FloatArray, min_disparity: float,
                     max_disparity: float) -> ImageU8:
    """Disparity colour-mapped (JET: large disparity = near = red), invalid pixels black.

    Args:
        disparity: float disparities, pixels; below ``min_disparity`` or non-finite = invalid.
        min_disparity: smallest valid disparity.
        max_disparity: disparity mapped to the top colour.

    """
    d = np.asarray(disparity, dtype=np.float32)
    valid = np.isfinite(d) & (d >= min_disparity)
    span = max(float(max_disparity) - float(min_disparity), 1e-6)
    level = np.clip((np.nan_to_num(d) - min_disparity) / span, 0.0, 1.0)
    out: ImageU8 = np.asarray(
        cv2.applyColorMap((level * 255).astype(np.uint8), cv2.COLORMAP_JET), dtype=np.uint8
    )
    out[~valid] = 0
    return out


# -- the model ----------------------------------------------------------------------------


@dataclass(frozen=True)
class View:
    """Orthographic 3/4 view of ``body`` (x forward, y left, z up) and the box it frames.

    Attributes:
        azimuth: turn of the viewer about the vertical from straight in front, radians
            (positive: the viewer stands towards the person's left).
        elevation: viewer above the horizontal, radians.
        y_range: body-frame y span framed, metres (so the scale is fixed across frames).
        z_range: body-frame z span framed, metres.

    """

    azimuth: float = -0.6
    elevation: float = 0.25
    y_range: tuple[float, float] = (-0.9, 0.9)
    z_range: tuple[float, float] = (-0.3, 1.2)

    def axes(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Screen right, screen up and towards-the-viewer unit vectors in ``body``."""
        ce, se = np.cos(self.elevation), np.sin(self.elevation)
        towards = np.array([ce * np.cos(self.azimuth), ce * np.sin(self.azimuth), se])
        right = np.cross([0.0, 0.0, 1.0], towards)
        right /= np.linalg.norm(right)
        up = np.cross(towards, right)
        return right, up, towards


Projector = Callable[[FloatArray], tuple[FloatArray, FloatArray]]


def _projector(view: View, size: tuple[int, int]) -> tuple[Projector, float]:
    width, height = size
    right, up, towards = view.axes()
    span_y = view.y_range[1] - view.y_range[0]
    span_z = view.z_range[1] - view.z_range[0]
    scale = 0.92 * min(width / span_y, height / span_z)
    centre_z = 0.5 * (view.z_range[0] + view.z_range[1])

    def project(points: FloatArray) -> tuple[FloatArray, FloatArray]:
        p = np.atleast_2d(points)
        u = width / 2 + scale * (p @ right)
        v = height / 2 - scale * (p @ up - centre_z * up[2])
        return np.stack([u, v], axis=1), p @ towards

    return project, scale


def _skeleton(dimensions: BodyDimensions, left: FloatArray,
              right: FloatArray) -> list[FloatArray]:
    chains = [np.array([[0.0, 0.0, 0.0], [0.0, 0.0, dimensions.shoulder[2]],
                        dimensions.head_center])]
    sides: tuple[tuple[Side, FloatArray], ...] = (('left', left), ('right', right))
    for side, angles in sides:
        pose = arm_forward_kinematics(dimensions, side, angles)
        sign = 1.0 if side == 'left' else -1.0
        shoulder = dimensions.shoulder * np.array([1.0, sign, 1.0])
        chains.append(np.array([[0.0, 0.0, dimensions.shoulder[2]], shoulder, pose.elbow,
                                pose.hand]))
    return chains


def render_model(
    dimensions: BodyDimensions,
    left_angles: FloatArray | None,
    right_angles: FloatArray | None,
    size: tuple[int, int] = (320, 240),
    truth: tuple[FloatArray, FloatArray] | None = None,
    view: View | None = None,
) -> ImageU8:
    """The body model in the given arm angles, flat shaded, from a 3/4 front view.

    Args:
        dimensions: the (scaled) model dimensions.
        left_angles: canonical ``theta1..theta4`` of the left arm; None: no estimate (the
            picture then says so and shows only the truth).
        right_angles: same for the right arm.
        size: ``(width, height)`` of the image.
        truth: true ``(left, right)`` canonical angles, drawn as a thin white skeleton.
        view: the viewpoint (default :class:`View`).

    """
    view = view or View()
    width, height = size
    out = np.full((height, width, 3), 40, dtype=np.uint8)
    project, scale = _projector(view, size)
    towards = view.axes()[2]
    floor = np.array([[x, y, view.z_range[0] + 0.05] for x in (-0.4, 0.4) for y in (-0.8, 0.8)])
    pix, _ = project(floor[[0, 1, 3, 2]])
    cv2.fillConvexPoly(out, np.round(pix).astype(np.int32), (60, 60, 60), cv2.LINE_AA)
    if left_angles is not None and right_angles is not None:
        _draw_links(out, dimensions, np.asarray(left_angles), np.asarray(right_angles),
                    project, scale, towards)
    else:
        _label(out, 'no estimate', (8, height - 10), 0.5, (0, 0, 255))
    if truth is not None:
        for chain in _skeleton(dimensions, np.asarray(truth[0]), np.asarray(truth[1])):
            pts, _ = project(chain)
            cv2.polylines(out, [np.round(pts).astype(np.int32)], False, TRUTH_COLOUR, 1,
                          cv2.LINE_AA)
    return out


def _draw_links(out: ImageU8, dimensions: BodyDimensions, left: FloatArray, right: FloatArray,
                project: Projector, scale: float, towards: FloatArray) -> None:
    meshes = link_meshes(dimensions)
    transforms = link_transforms(dimensions, left, right)
    faces: list[tuple[float, FloatArray, tuple[int, int, int]]] = []
    light = towards + np.array([0.0, 0.0, 0.6])
    light /= np.linalg.norm(light)
    for name, mesh in meshes.items():
        rotation, translation = transforms[name]
        vertices = mesh.vertices @ np.asarray(rotation).T + np.asarray(translation)
        tri = vertices[mesh.triangles]
        normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        norms = np.linalg.norm(normals, axis=1)
        normals = normals / np.maximum(norms, 1e-12)[:, None]
        base = np.array(LINK_COLOURS[name], dtype=np.float64)
        for k in np.flatnonzero(normals @ towards > 0.0):  # back faces are hidden
            shade = 0.45 + 0.55 * max(float(normals[k] @ light), 0.0)
            b, g, r = (int(c) for c in np.clip(base * shade, 0, 255))
            colour = (b, g, r)
            faces.append((float(tri[k].mean(axis=0) @ towards), tri[k], colour))
    sides: tuple[tuple[Side, FloatArray], ...] = (('left', left), ('right', right))
    for side, angles in sides:
        hand = arm_forward_kinematics(dimensions, side, angles).hand
        faces.append((float(hand @ towards) + 0.03, hand[None, :], HAND_COLOUR))
    faces.sort(key=lambda face: face[0])  # painter's algorithm: far to near
    for _, points, colour in faces:
        pix, _ = project(points)
        if len(points) == 1:
            cv2.circle(out, tuple(int(v) for v in np.round(pix[0])), max(3, int(0.045 * scale)),
                       colour, -1, cv2.LINE_AA)
        else:
            cv2.fillConvexPoly(out, np.round(pix).astype(np.int32), colour, cv2.LINE_AA)


def compose_panel(images: Sequence[ImageU8], titles: Sequence[str],
                  footer: str | None = None) -> ImageU8:
    """Images side by side (resized to the first one's height), a title on each.

    Args:
        images: BGR images.
        titles: one per image, written in its top-left corner.
        footer: optional line under the panel (e.g. the frame time and errors).

    """
    height = images[0].shape[0]
    resized = []
    for image in images:
        if image.shape[0] != height:
            width = round(image.shape[1] * height / image.shape[0])
            image = np.asarray(
                cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA), dtype=np.uint8
            )
        resized.append(image)
    for image, title in zip(resized, titles, strict=True):
        _label(image, title, (6, 16))
    gap = np.full((height, 4, 3), 255, dtype=np.uint8)
    row = np.hstack([part for image in resized for part in (image, gap)][:-1])
    if footer is None:
        return row
    strip = np.full((22, row.shape[1], 3), 20, dtype=np.uint8)
    _label(strip, footer, (6, 16), 0.45)
    return np.vstack([row, strip])


# -- joint angles over time ---------------------------------------------------------------


def _nice_step(span: float) -> float:
    raw = span / 4.0
    power = 10.0 ** np.floor(np.log10(max(raw, 1e-9)))
    return float(min((m * power for m in (1, 2, 5, 10) if m * power >= raw), default=power))


def joint_angle_plot(
    names: Sequence[str],
    truth_t: FloatArray,
    truth_deg: FloatArray,
    estimate_t: FloatArray,
    estimate_deg: FloatArray,
    size: tuple[int, int] = (1600, 760),
    title: str = '',
    columns: int = 4,
) -> ImageU8:
    """Estimated (coloured dots and line) vs true (black line) angles over time, one per joint.

    Args:
        names: joint names, one subplot each.
        truth_t: ``(M,)`` seconds of the true samples.
        truth_deg: ``(M, J)`` true angles, degrees.
        estimate_t: ``(N,)`` seconds of the estimates.
        estimate_deg: ``(N, J)`` estimated angles, degrees.
        size: ``(width, height)`` of the figure.
        title: line at the top.
        columns: subplots per row.

    """
    width, height = size
    out = np.full((height, width, 3), 255, dtype=np.uint8)
    top = 34 if title else 8
    if title:
        cv2.putText(out, title, (12, 24), FONT, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    rows = int(np.ceil(len(names) / columns))
    cell_w, cell_h = width // columns, (height - top) // rows
    t_all = np.concatenate([np.asarray(truth_t, float), np.asarray(estimate_t, float)])
    t0, t1 = (float(t_all.min()), float(t_all.max())) if t_all.size else (0.0, 1.0)
    t1 = t1 if t1 > t0 else t0 + 1.0
    for j, name in enumerate(names):
        x0, y0 = (j % columns) * cell_w, top + (j // columns) * cell_h
        series = [np.asarray(truth_deg, float)[:, j] if len(truth_t) else np.zeros(0),
                  np.asarray(estimate_deg, float)[:, j] if len(estimate_t) else np.zeros(0)]
        values = np.concatenate([s[np.isfinite(s)] for s in series])
        lo, hi = (float(values.min()), float(values.max())) if values.size else (-1.0, 1.0)
        pad = max(5.0, 0.08 * (hi - lo))
        lo, hi = lo - pad, hi + pad
        _subplot(out, (x0, y0, cell_w, cell_h), name, (t0, t1), (lo, hi),
                 (np.asarray(truth_t, float), series[0]),
                 (np.asarray(estimate_t, float), series[1]),
                 ESTIMATE_COLOURS[0 if name.startswith('l_') else 1])
    legend_y = 24  # in the title row, clear of the subplots
    cv2.line(out, (width - 330, legend_y - 4), (width - 300, legend_y - 4), (0, 0, 0), 2)
    cv2.putText(out, 'true', (width - 295, legend_y), FONT, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.circle(out, (width - 235, legend_y - 4), 3, ESTIMATE_COLOURS[0], -1)
    cv2.circle(out, (width - 225, legend_y - 4), 3, ESTIMATE_COLOURS[1], -1)
    cv2.putText(out, 'estimated (left / right arm)', (width - 215, legend_y), FONT, 0.45,
                (0, 0, 0), 1, cv2.LINE_AA)
    return out


def _subplot(out: ImageU8, box: tuple[int, int, int, int], name: str,
             t_range: tuple[float, float], v_range: tuple[float, float],
             truth: tuple[FloatArray, FloatArray], estimate: tuple[FloatArray, FloatArray],
             colour: tuple[int, int, int]) -> None:
    x0, y0, w, h = box
    left, right, upper, lower = x0 + 52, x0 + w - 12, y0 + 22, y0 + h - 34
    (t0, t1), (lo, hi) = t_range, v_range

    def px(t: FloatArray, v: FloatArray) -> npt.NDArray[np.int32]:
        x = left + (t - t0) / (t1 - t0) * (right - left)
        y = lower - (v - lo) / (hi - lo) * (lower - upper)
        return np.stack([x, y], axis=1).round().astype(np.int32)

    cv2.rectangle(out, (left, upper), (right, lower), (120, 120, 120), 1)
    cv2.putText(out, f'{name} (deg)', (left, y0 + 16), FONT, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    step = _nice_step(hi - lo)
    for tick in np.arange(np.ceil(lo / step) * step, hi, step):
        y = int(px(np.array([t0]), np.array([tick]))[0, 1])
        cv2.line(out, (left, y), (right, y), (225, 225, 225), 1)
        cv2.putText(out, f'{tick:g}', (x0 + 4, y + 4), FONT, 0.38, (60, 60, 60), 1, cv2.LINE_AA)
    t_step = _nice_step(t1 - t0)
    for tick in np.arange(np.ceil(t0 / t_step) * t_step, t1 + 1e-9, t_step):
        x = int(px(np.array([tick]), np.array([lo]))[0, 0])
        cv2.line(out, (x, lower), (x, lower + 4), (60, 60, 60), 1)
        cv2.putText(out, f'{tick:g}', (x - 8, lower + 16), FONT, 0.38, (60, 60, 60), 1,
                    cv2.LINE_AA)
    cv2.putText(out, 't (s)', (right - 30, lower + 28), FONT, 0.38, (60, 60, 60), 1,
                cv2.LINE_AA)
    t_true, v_true = truth
    ok = np.isfinite(v_true)
    if ok.sum() > 1:
        cv2.polylines(out, [px(t_true[ok], v_true[ok])], False, (0, 0, 0), 2, cv2.LINE_AA)
    t_est, v_est = estimate
    ok = np.isfinite(v_est)
    points = px(t_est[ok], v_est[ok])
    if len(points) > 1:
        cv2.polylines(out, [points], False, colour, 1, cv2.LINE_AA)
    for point in points:
        cv2.circle(out, (int(point[0]), int(point[1])), 2, colour, -1, cv2.LINE_AA)


def draw_attention(image: npt.NDArray[np.uint8], result: AttentionResult) -> ImageU8:
    """Return a bgr8 copy of ``image`` with the head marked yellow and the hands green."""
    canvas = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()
    if result.head_box is not None:
        b = result.head_box
        cv2.rectangle(canvas, (int(b.x), int(b.y)), (int(b.x + b.w), int(b.y + b.h)),
                      HEAD_COLOUR, 2)
    for hand in result.hands.values():
        if hand is None:
            continue
        b = hand.region.bbox
        cv2.rectangle(canvas, (int(b.x), int(b.y)), (int(b.x + b.w), int(b.y + b.h)),
                      HAND_COLOUR, 2)
        cv2.circle(canvas, (round(hand.centroid[0]), round(hand.centroid[1])), 2,
                   HAND_COLOUR, -1)
    return canvas  # type: ignore[return-value]
