"""Hands: the two biggest skin regions in the silhouette, labelled and kept over time."""

from __future__ import annotations

import numpy as np
import pytest
from attention_scene import iou, make_scene

from mocap_ros.core.attention import AttentionParams, AttentionProcessor
from mocap_ros.core.face import Box
from mocap_ros.core.hands import (
    HandParams,
    HandTracker,
    hand_evidence,
    head_exclusion_box,
)
from mocap_ros.core.silhouette import SilhouetteParams, disparity_band, extract_silhouette
from mocap_ros.core.skin import SkinModel, SkinParams, to_ycrcb
from mocap_ros.core.triangulation import Point3, project

FACE = Box(145, 40, 30, 30)
SIZE = (240, 320)


def discs(*centres: tuple[float, float], radius: float = 9.0) -> np.ndarray:
    yy, xx = np.mgrid[0 : SIZE[0], 0 : SIZE[1]]
    mask = np.zeros(SIZE, np.uint8)
    for u, v in centres:
        mask[(xx - u) ** 2 + (yy - v) ** 2 <= radius**2] = 255
    return mask


def centroid_error(hand, u: float, v: float) -> float:  # type: ignore[no-untyped-def]
    return float(np.hypot(hand.centroid[0] - u, hand.centroid[1] - v))


@pytest.mark.parametrize('width', [320, 640])
def test_hands_found_and_labelled_in_generated_scene(width: int) -> None:
    scene = make_scene(width=width)
    height = scene.left.shape[0]
    ycrcb = to_ycrcb(scene.left)
    skin_model = SkinModel(SkinParams())
    skin_model.learn(ycrcb, scene.face_box)
    band = disparity_band(scene.head.z, scene.camera.fx, scene.camera.baseline_m, 1.0, 0.3)
    silhouette = extract_silhouette(scene.disparity, band, scene.face_box, SilhouetteParams())
    assert silhouette is not None
    params = HandParams()
    exclude = head_exclusion_box(scene.face_box, params.face_exclusion, params.hair_exclusion,
                                 params.neck_exclusion)
    evidence = hand_evidence(skin_model.segment(ycrcb), silhouette.mask, exclude)
    hands = HandTracker(params).update(evidence, scene.face_box)
    for side in ('left', 'right'):
        hand = hands[side]
        assert hand is not None, side
        u, v, _ = project(scene.hands[side], scene.camera)
        assert centroid_error(hand, u, v) < 1.0 * width / 320
        region = np.zeros((height, width), bool)
        region[hand.region.rows, hand.region.cols] = hand.region.mask > 0
        truth = scene.hand_masks[side]
        assert iou(region, truth) > 0.85
    # The person faces the camera: the person's left hand is on the image's right.
    assert hands['left'] is not None and hands['right'] is not None
    assert hands['left'].centroid[0] > hands['right'].centroid[0]


def test_skin_outside_the_silhouette_and_the_head_is_not_a_hand() -> None:
    # Skin-coloured poster far behind, object near the camera, face, hair and neck: none of
    # them is a hand, so with both hands hidden no hand is found.
    scene = make_scene(left_hand=None, right_hand=None)
    processor = AttentionProcessor(AttentionParams())
    for _ in range(3):
        result = processor.process(scene.left, scene.disparity, scene.confidence, scene.camera)
        assert result.head is not None
        assert result.hands == {'left': None, 'right': None}
        assert result.left_hand is None and result.right_hand is None


def test_small_specks_are_not_hands() -> None:
    tracker = HandTracker(HandParams(min_area_face_frac=0.05))
    # 0.05 x 900 px = 45 px: a 3 px radius speck (~29 px) is too small, a 9 px disc is not.
    hands = tracker.update(discs((60, 150), radius=3.0) | discs((250, 150)), FACE)
    assert hands['right'] is None
    assert hands['left'] is not None and centroid_error(hands['left'], 250, 150) < 0.5


def test_single_blob_takes_its_side_of_the_face() -> None:
    hands = HandTracker(HandParams()).update(discs((80, 150)), FACE)
    assert hands['left'] is None
    assert hands['right'] is not None


def crossing(tracker: HandTracker, steps: int, dv: float) -> list[tuple[float, float]]:
    """Two discs swapping sides; returns per frame (error of left, error of right)."""
    errors = []
    for k in range(steps):
        t = k / (steps - 1)
        left_u = 230.0 - 140.0 * t  # the person's left hand starts on the image's right
        right_u = 90.0 + 140.0 * t
        left, right = (left_u, 150.0), (right_u, 150.0 + dv)
        hands = tracker.update(discs(left, right), FACE)
        assert hands['left'] is not None and hands['right'] is not None, k
        errors.append((centroid_error(hands['left'], *left),
                       centroid_error(hands['right'], *right)))
    return errors


@pytest.mark.parametrize(('steps', 'dv'), [(25, 0.0), (12, 0.0), (15, 6.0), (9, -4.0)])
def test_labels_stay_with_the_hands_when_they_cross(steps: int, dv: float) -> None:
    errors = np.array(crossing(HandTracker(HandParams()), steps, dv))
    # Merged frames report the prediction, within a few pixels; separated frames are exact.
    assert errors.max() < 6.0
    assert np.median(errors) < 1.0


def test_crossing_hands_in_rendered_scenes_keep_labels() -> None:
    processor = AttentionProcessor(AttentionParams())
    steps = 16
    for k in range(steps):
        x = 0.30 - 0.60 * k / (steps - 1)
        truth = {'left': Point3(x, 0.05, 1.5), 'right': Point3(-x, 0.07, 1.53)}
        scene = make_scene(left_hand=truth['left'], right_hand=truth['right'], seed=k,
                           hand_order=('right', 'left') if k % 2 else ('left', 'right'))
        result = processor.process(scene.left, scene.disparity, scene.confidence, scene.camera)
        for side, point in truth.items():
            hand = result.hands[side]
            assert hand is not None, (k, side)
            u, v, _ = project(point, scene.camera)
            assert centroid_error(hand, u, v) < 6.0, (k, side)
        # Where the hands are apart, their 3D points are right too.
        if abs(x) > 0.1:
            for side, point in truth.items():
                measured = result.hand_point(side)  # type: ignore[arg-type]
                assert measured is not None
                assert np.linalg.norm(measured.as_array() - point.as_array()) < 0.03


def test_a_hidden_hand_is_reacquired_on_its_side() -> None:
    tracker = HandTracker(HandParams())
    tracker.update(discs((250, 150), (70, 150)), FACE)
    for _ in range(10):  # the right hand goes behind the back
        hands = tracker.update(discs((250, 150)), FACE)
        assert hands['right'] is None
        assert hands['left'] is not None
    hands = tracker.update(discs((250, 150), (90, 170)), FACE)
    assert hands['right'] is not None and centroid_error(hands['right'], 90, 170) < 0.5
    assert 'right' in tracker.acquired and 'left' not in tracker.acquired


def test_motion_beyond_the_search_window_is_not_followed() -> None:
    params = HandParams(max_motion_face_widths=1.0)  # 30 px per frame
    tracker = HandTracker(params)
    tracker.update(discs((250, 150), (70, 150)), FACE)
    # The right hand "jumps" 60 px up in one frame: outside its window, not matched.
    hands = tracker.update(discs((250, 150), (70, 90)), FACE)
    assert hands['right'] is None
    assert hands['left'] is not None
    # After max_misses frames it is dropped and re-acquired by detection where it is.
    for _ in range(params.track.max_misses + 1):
        hands = tracker.update(discs((250, 150), (70, 90)), FACE)
    assert hands['right'] is not None and centroid_error(hands['right'], 70, 90) < 0.5


def test_head_exclusion_box_covers_hair_and_neck() -> None:
    box = head_exclusion_box(Box(100, 100, 40, 40), 1.5, 0.5, 0.75)
    assert (box.x, box.y, box.w, box.h) == pytest.approx((90, 80, 60, 90))
