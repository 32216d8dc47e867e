"""Face stage: Viola-Jones finds the real faces, near a prediction and over the whole image."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from attention_scene import make_scene

from mocap_ros.core.face import Box, FaceDetector, FaceParams, skin_face_candidates

FACES = Path(__file__).resolve().parent / 'data' / 'faces'
#: Faces labelled by hand (hairline or brow to chin, cheek to cheek), not by the detector.
EXPECTED = {
    'skimage_astronaut.png': Box(180, 75, 88, 90),
    'matplotlib_grace_hopper.jpg': Box(160, 130, 205, 195),
}


def grey(name: str) -> np.ndarray:
    image = cv2.imread(str(FACES / name), cv2.IMREAD_GRAYSCALE)
    assert image is not None, name
    return image


@pytest.mark.parametrize('name', sorted(EXPECTED))
def test_full_search_finds_the_real_face(name: str) -> None:
    face = FaceDetector(FaceParams()).detect_full(grey(name))
    assert face is not None
    assert face.iou(EXPECTED[name]) > 0.6


@pytest.mark.parametrize('name', sorted(EXPECTED))
def test_near_search_follows_a_displaced_prediction(name: str) -> None:
    # Tracking predicts last frame's detection moved by the head's motion (about a tenth of
    # a face width per frame at 30 fps) and the face may change size a little.
    detector = FaceDetector(FaceParams())
    truth = EXPECTED[name]
    image = grey(name)
    previous = detector.detect_full(image)
    assert previous is not None
    for du, dv, scale in (
        (0.15, -0.15, 1.0), (-0.15, 0.1, 1.1), (0.0, 0.15, 0.9), (0.2, 0.0, 1.0), (0.0, -0.2, 1.0)
    ):
        predicted = previous.shifted(du * previous.w, dv * previous.h).scaled_about_center(scale)
        face = detector.detect_near(image, predicted)
        assert face is not None, (du, dv, scale)
        assert face.iou(truth) > 0.6


@pytest.mark.parametrize('name', sorted(EXPECTED))
@pytest.mark.parametrize('face_px', [30, 60, 100, 150])
@pytest.mark.parametrize('box_scale', [1.0, 1.4])
def test_a_tracked_face_is_found_again_at_any_size(name: str, face_px: int,
                                                    box_scale: float) -> None:
    # The photo scaled so its face is face_px wide: a person near a 320x240 camera, up to one
    # near a 1280x720 one. The detector's own box, which tracking predicts from, can be 1.4
    # times as wide as the face (the astronaut's hair).
    truth = EXPECTED[name]
    scale = face_px / truth.w
    interpolation = cv2.INTER_AREA if scale < 1.0 else cv2.INTER_LINEAR
    image = cv2.resize(grey(name), None, fx=scale, fy=scale, interpolation=interpolation)
    expected = Box(truth.x * scale, truth.y * scale, truth.w * scale, truth.h * scale)
    predicted = expected.scaled_about_center(box_scale)
    face = FaceDetector(FaceParams()).detect_near(
        image, predicted, min_neighbors=FaceParams.tracked_min_neighbors)
    assert face is not None
    assert face.iou(expected) > 0.4


def test_near_search_does_not_look_elsewhere() -> None:
    image = grey('skimage_astronaut.png')
    # A prediction over the flag, far from the face: nothing there, nothing found.
    assert FaceDetector(FaceParams()).detect_near(image, Box(10, 300, 90, 90)) is None


def test_no_face_in_a_blank_image() -> None:
    image = np.full((240, 320), 128, np.uint8)
    assert FaceDetector(FaceParams()).detect_full(image) is None


@pytest.mark.parametrize('width', [320, 640])
def test_pasted_face_found_in_generated_scene(width: int) -> None:
    scene = make_scene(width=width)
    image = cv2.cvtColor(scene.left, cv2.COLOR_BGR2GRAY)
    face = FaceDetector(FaceParams()).detect_full(image)
    assert face is not None
    assert face.iou(scene.face_box) > 0.6


def test_whole_search_only_every_k_frames_while_lost(monkeypatch: pytest.MonkeyPatch) -> None:
    detector = FaceDetector(FaceParams(full_search_every=3))
    calls: list[int] = []
    monkeypatch.setattr(detector, 'detect_full', lambda image, focal_px: calls.append(1))
    image = np.zeros((240, 320), np.uint8)
    for _ in range(9):
        assert detector.find(image, None) is None
    assert len(calls) == 3


def test_find_uses_the_prediction_when_tracked(monkeypatch: pytest.MonkeyPatch) -> None:
    detector = FaceDetector(FaceParams())
    monkeypatch.setattr(detector, 'detect_full',
                        lambda image, focal_px: pytest.fail('full search'))
    image = grey('skimage_astronaut.png')
    face = detector.find(image, EXPECTED['skimage_astronaut.png'])
    assert face is not None and face.iou(EXPECTED['skimage_astronaut.png']) > 0.6


def test_box_geometry() -> None:
    box = Box(10, 20, 30, 40)
    assert box.center == (24.5, 39.5)
    assert box.scaled_about_center(2.0) == Box(-5, 0, 60, 80)
    assert box.iou(box) == 1.0
    assert box.iou(Box(100, 100, 5, 5)) == 0.0
    assert box.clipped_slices(25, 100) == (slice(20, 60), slice(10, 25))
    assert Box(-50, -50, 10, 10).clipped_slices(100, 100) is None


@pytest.mark.parametrize('width', [320, 640])
def test_lost_face_found_on_skin_blobs_without_whole_image_search(
    width: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    from mocap_ros.core.skin import SkinModel, SkinParams, to_ycrcb

    scene = make_scene(width=width)
    image = cv2.cvtColor(scene.left, cv2.COLOR_BGR2GRAY)
    skin = SkinModel(SkinParams()).segment(to_ycrcb(scene.left))  # the prior: no face seen
    candidates = skin_face_candidates(skin, 24.0, 3)
    assert any(box.iou(scene.face_box) > 0.3 for box in candidates)
    detector = FaceDetector(FaceParams())
    monkeypatch.setattr(detector, 'detect_full',
                        lambda image, focal_px: pytest.fail('full search'))
    detector._lost_frames = 1  # not the first lost frame: the whole-image search is not due
    face = detector.find(image, None, skin)
    assert face is not None and face.iou(scene.face_box) > 0.6


def test_skin_candidates_skip_blobs_narrower_than_a_face() -> None:
    skin = np.zeros((240, 320), np.uint8)
    skin[100:110, 50:60] = 255  # a 10 px hand-sized blob
    skin[40:90, 150:190] = 255  # a 40 px face-sized blob (with neck)
    boxes = skin_face_candidates(skin, 24.0, 3)
    assert len(boxes) == 1
    assert boxes[0].x == pytest.approx(150, abs=2) and boxes[0].w == pytest.approx(40, abs=3)


def test_a_face_2_m_from_a_1080p_camera_is_found_with_the_focal_length() -> None:
    # About 100 px wide (fx 1400 px, 2 m): below face_min_width_frac of 1920 (144 px), so the
    # fraction alone misses it; with the focal length the search goes down to a face 4 m away.
    face = EXPECTED['skimage_astronaut.png']
    crop = grey('skimage_astronaut.png')[int(face.y) - 60:int(face.y + face.h) + 60,
                                         int(face.x) - 60:int(face.x + face.w) + 60]
    scale = 100.0 / face.w
    crop = cv2.resize(crop, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    canvas = np.random.default_rng(0).integers(90, 140, (1080, 1920), np.uint8)
    canvas[400:400 + crop.shape[0], 900:900 + crop.shape[1]] = crop
    truth = Box(900 + 60 * scale, 400 + 60 * scale, face.w * scale, face.h * scale)
    detector = FaceDetector(FaceParams())
    assert detector.smallest_face_px(1920) == pytest.approx(144.0)
    assert detector.smallest_face_px(1920, focal_px=1400.0) == pytest.approx(52.5)
    assert detector.smallest_face_px(320, focal_px=300.0) == 24.0  # the cascade's window
    assert detector.detect_full(canvas) is None
    found = detector.detect_full(canvas, focal_px=1400.0)
    assert found is not None and found.iou(truth) > 0.6
