"""Generated stereo frames of a person with known regions, for the attention tests.

A person stands facing the camera: a real face (the NASA astronaut portrait, so Viola-Jones
fires) on a head, a shirt-coloured torso and sleeves, skin-coloured hands; behind, a textured
background plane far away; optionally a skin-coloured poster on the background (beyond the
band) and a skin-coloured object near the camera (in front of the band). The disparity is the
exact one of each surface plus noise, invalid pixels and outliers; the confidence is random.
Ground truth: face box, silhouette and hand masks, the 3D head and hand centres.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from mocap_ros.core.attention import AttentionParams
from mocap_ros.core.face import Box
from mocap_ros.core.triangulation import Point3, StereoCamera, project

FACES = Path(__file__).resolve().parent / 'data' / 'faces'
#: The cascade's face box in the astronaut portrait (detectMultiScale(gray, 1.1, 5)).
ASTRONAUT_FACE = (177, 66, 95, 95)
FACE_WIDTH_M = 0.18
HAND_SIZE_M = (0.09, 0.11)
SHIRT_BGR = (120, 60, 30)
BACKGROUND_Z_M = 5.0
#: Visible surfaces lie this far in front of the centres the truth gives (head, hands).
HEAD_SURFACE_M = AttentionParams().head_depth_offset_m
HAND_SURFACE_M = AttentionParams().hand_depth_offset_m
NEAR_OBJECT_Z_M = 0.6


@lru_cache(maxsize=1)
def astronaut() -> np.ndarray:
    image = cv2.imread(str(FACES / 'skimage_astronaut.png'), cv2.IMREAD_COLOR)
    assert image is not None
    return image


@lru_cache(maxsize=1)
def skin_bgr() -> tuple[float, float, float]:
    """Mean colour of the astronaut's cheeks (what a hand of this person looks like)."""
    x, y, w, h = ASTRONAUT_FACE
    patch = astronaut()[y + h // 2 : y + 3 * h // 4, x + w // 4 : x + 3 * w // 4]
    b, g, r = patch.reshape(-1, 3).mean(axis=0)
    return float(b), float(g), float(r)


def default_camera(width: int = 320) -> StereoCamera:
    scale = width / 320.0
    return StereoCamera(fx=300.0 * scale, fy=300.0 * scale, cx=(width - 1) / 2.0,
                        cy=(width * 0.75 - 1) / 2.0, baseline_m=0.12)


@dataclass
class Scene:
    left: np.ndarray
    disparity: np.ndarray
    confidence: np.ndarray
    camera: StereoCamera
    face_box: Box
    head: Point3
    hands: dict[str, Point3]
    silhouette: np.ndarray
    hand_masks: dict[str, np.ndarray] = field(default_factory=dict)
    near_mask: np.ndarray | None = None
    far_mask: np.ndarray | None = None


def _paint(image: np.ndarray, disparity: np.ndarray, mask: np.ndarray, colour: object,
           d: float | np.ndarray) -> None:
    image[mask] = colour
    disparity[mask] = d if np.isscalar(d) else np.asarray(d)[mask]


HEAD = Point3(0.03, -0.30, 1.8)
LEFT_HAND = Point3(0.30, 0.05, 1.5)
RIGHT_HAND = Point3(-0.28, 0.10, 1.55)


def make_scene(
    width: int = 320,
    head: Point3 = HEAD,
    left_hand: Point3 | None = LEFT_HAND,
    right_hand: Point3 | None = RIGHT_HAND,
    near_object: bool = True,
    far_object: bool = True,
    seed: int = 0,
    disparity_noise_px: float = 0.15,
    invalid_fraction: float = 0.03,
    hand_order: tuple[str, str] = ('right', 'left'),
    near_box: tuple[float, float, float, float] = (0.0, 0.75, 0.16, 0.25),
) -> Scene:
    """Render one frame.

    ``hand_order``: the later hand is drawn in front. ``near_box``: the near object's
    ``(x, y, w, h)`` as fractions of the image size.
    """
    rng = np.random.default_rng(seed)
    camera = default_camera(width)
    height = width * 3 // 4
    f = camera.fx
    v_grid, u_grid = np.mgrid[0:height, 0:width]

    def px(point: Point3, surface_m: float = 0.0) -> tuple[float, float, float]:
        """Pixel of ``point``, and the disparity of the surface ``surface_m`` in front."""
        u, v, _ = project(point, camera)
        return u, v, camera.disparity(point.z - surface_m)

    # Background: textured plane far behind.
    image = np.clip(rng.normal(135.0, 18.0, (height, width, 3)), 0, 255).astype(np.uint8)
    image = cv2.GaussianBlur(image, (5, 5), 0)
    disparity = np.full((height, width), camera.disparity(BACKGROUND_Z_M), np.float32)
    far_mask = np.zeros((height, width), bool)
    if far_object:
        far_mask[height // 12 : height * 7 // 24, width // 32 : width * 3 // 16] = True
        _paint(image, disparity, far_mask, skin_bgr(), camera.disparity(BACKGROUND_Z_M))

    person = np.zeros((height, width), bool)
    # Torso.
    hu, hv, hd = px(head, HEAD_SURFACE_M)
    torso_z = head.z - HEAD_SURFACE_M + 0.05
    tu, tv_top, td = px(Point3(head.x, head.y + 0.15, torso_z))
    _, tv_bottom, _ = px(Point3(head.x, head.y + 0.85, torso_z))
    half_w = 0.21 * f / torso_z
    torso = (np.abs(u_grid - tu) <= half_w) & (v_grid >= tv_top) & (v_grid <= tv_bottom)
    shirt = np.clip(rng.normal(0.0, 8.0, (height, width, 3)) + SHIRT_BGR, 0, 255)
    image[torso] = shirt[torso].astype(np.uint8)
    disparity[torso] = td
    person |= torso

    hands = {'left': left_hand, 'right': right_hand}
    # Sleeves from the shoulders to the hands (person's left shoulder at +x).
    for side, hand in hands.items():
        if hand is None:
            continue
        sign = 1.0 if side == 'left' else -1.0
        shoulder = Point3(head.x + sign * 0.18, head.y + 0.22, torso_z)
        su, sv, sd = px(shoulder)
        eu, ev, ed = px(hand, HAND_SURFACE_M)
        sleeve = np.zeros((height, width), np.uint8)
        thickness = max(2, round(0.08 * f / hand.z))
        cv2.line(sleeve, (round(su), round(sv)), (round(eu), round(ev)), 255, thickness)
        sleeve_mask = sleeve > 0
        # Disparity along the sleeve varies linearly from shoulder to hand.
        seg = np.array([eu - su, ev - sv])
        t = ((u_grid - su) * seg[0] + (v_grid - sv) * seg[1]) / max(float(seg @ seg), 1e-9)
        sleeve_d = (sd + np.clip(t, 0.0, 1.0) * (ed - sd)).astype(np.float32)
        image[sleeve_mask] = shirt[sleeve_mask].astype(np.uint8)
        disparity[sleeve_mask] = sleeve_d[sleeve_mask]
        person |= sleeve_mask

    # Head: the astronaut's face, scaled so its cascade box is FACE_WIDTH_M wide.
    face_px = FACE_WIDTH_M * f / (head.z - HEAD_SURFACE_M)
    x0, y0, w0, _ = ASTRONAUT_FACE
    scale = face_px / w0
    margin = 0.4 * w0
    crop = astronaut()[int(y0 - margin) : int(y0 + w0 + margin * 1.3),
                       int(x0 - margin) : int(x0 + w0 + margin)]
    patch = cv2.resize(crop, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    face_box = Box(hu + 0.5 - face_px / 2.0, hv + 0.5 - face_px / 2.0, face_px, face_px)
    px0 = round(face_box.x - margin * scale)
    py0 = round(face_box.y - margin * scale)
    ph, pw = patch.shape[:2]
    rows = slice(max(0, py0), min(height, py0 + ph))
    cols = slice(max(0, px0), min(width, px0 + pw))
    image[rows, cols] = patch[rows.start - py0 : rows.stop - py0,
                              cols.start - px0 : cols.stop - px0]
    head_mask = np.zeros((height, width), bool)
    head_mask[rows, cols] = True
    disparity[head_mask] = hd
    person |= head_mask

    hand_masks: dict[str, np.ndarray] = {}
    base = np.array(skin_bgr())
    for side in hand_order:
        hand = hands[side]
        if hand is None:
            continue
        u, v, d = px(hand, HAND_SURFACE_M)
        a = 0.5 * HAND_SIZE_M[0] * f / hand.z
        b = 0.5 * HAND_SIZE_M[1] * f / hand.z
        mask = ((u_grid - u) / a) ** 2 + ((v_grid - v) / b) ** 2 <= 1.0
        texture = np.clip(base + rng.normal(0.0, 5.0, (height, width, 3)), 0, 255)
        image[mask] = texture[mask].astype(np.uint8)
        disparity[mask] = d
        for other in hand_masks.values():
            other &= ~mask
        hand_masks[side] = mask
        person |= mask

    near_mask = np.zeros((height, width), bool)
    if near_object:
        nx, ny, nw, nh = near_box
        near_mask[round(ny * height) : round((ny + nh) * height),
                  round(nx * width) : round((nx + nw) * width)] = True
        _paint(image, disparity, near_mask, skin_bgr(), camera.disparity(NEAR_OBJECT_Z_M))
        person &= ~near_mask
        for mask in hand_masks.values():
            mask &= ~near_mask

    disparity = disparity + rng.normal(0.0, disparity_noise_px, disparity.shape).astype(
        np.float32
    )
    invalid = rng.random(disparity.shape) < invalid_fraction
    disparity[invalid] = np.nan
    confidence = rng.uniform(0.6, 1.0, disparity.shape).astype(np.float32)
    confidence[invalid] = 0.0
    return Scene(
        left=image, disparity=disparity.astype(np.float32), confidence=confidence,
        camera=camera, face_box=face_box, head=head,
        hands={s: h for s, h in hands.items() if h is not None}, silhouette=person,
        hand_masks=hand_masks, near_mask=near_mask, far_mask=far_mask,
    )


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.count_nonzero(a | b)
    return np.count_nonzero(a & b) / union if union else 0.0
