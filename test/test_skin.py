"""Skin stage: prior, learning from the face, adaptation to a colour cast, against true masks."""

from __future__ import annotations

import cv2
import numpy as np
from attention_scene import iou, make_scene

from mocap_ros.core.skin import PRIOR_MEAN_CRCB, PRIOR_STD_CRCB, SkinModel, SkinParams, to_ycrcb


def hands_mask(scene) -> np.ndarray:  # type: ignore[no-untyped-def]
    return scene.hand_masks['left'] | scene.hand_masks['right']


def not_skin_mask(scene) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Pixels that are certainly not skin: background, shirt and sleeves (not the face)."""
    head = np.zeros_like(scene.silhouette)
    box = scene.face_box.scaled_about_center(2.2)
    slices = box.clipped_slices(head.shape[1], head.shape[0])
    head[slices] = True
    return ~(hands_mask(scene) | scene.near_mask | scene.far_mask | head)


def clothes_mask(scene) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Silhouette pixels that are clothes (where a false skin pixel could become a hand)."""
    return scene.silhouette & not_skin_mask(scene)


def colour_cast(image: np.ndarray, gains_bgr: tuple[float, float, float]) -> np.ndarray:
    return np.clip(image.astype(np.float32) * np.array(gains_bgr), 0, 255).astype(np.uint8)


def test_prior_finds_the_hands_before_any_face() -> None:
    scene = make_scene(near_object=False, far_object=False)
    model = SkinModel(SkinParams())
    assert not model.learned
    skin = model.segment(to_ycrcb(scene.left)) > 0
    assert iou(skin & ~not_skin_mask(scene) & hands_mask(scene), hands_mask(scene)) > 0.9
    assert np.count_nonzero(skin & not_skin_mask(scene)) < 0.01 * skin.size


def test_learning_from_the_face_moves_the_model_to_the_face_colour() -> None:
    scene = make_scene()
    ycrcb = to_ycrcb(scene.left)
    model = SkinModel(SkinParams())
    assert model.learn(ycrcb, scene.face_box)
    core = scene.face_box.scaled_about_center(0.5).clipped_slices(320, 240)
    assert core is not None
    face_crcb = np.median(ycrcb[core].reshape(-1, 3)[:, 1:], axis=0)
    assert np.abs(model.mean - face_crcb).max() < 3.0
    assert np.abs(model.mean - PRIOR_MEAN_CRCB).max() > 3.0
    skin = model.segment(ycrcb) > 0
    assert iou(skin & hands_mask(scene), hands_mask(scene)) > 0.9
    assert np.count_nonzero(skin & not_skin_mask(scene)) < 0.01 * skin.size


def test_colour_cast_needs_no_tuning_once_a_face_is_seen() -> None:
    """Under a strong blue-green cast the prior misses the hands; the learned model does not."""
    scene = make_scene(near_object=False, far_object=False)
    cast = colour_cast(scene.left, (1.35, 1.1, 0.7))
    ycrcb = to_ycrcb(cast)
    prior = SkinModel(SkinParams())
    prior_iou = iou(prior.segment(ycrcb) > 0, hands_mask(scene))
    learned = SkinModel(SkinParams())
    assert learned.learn(ycrcb, scene.face_box)
    skin = learned.segment(ycrcb) > 0
    learned_iou = iou(skin & hands_mask(scene), hands_mask(scene))
    clothes = np.count_nonzero(skin & clothes_mask(scene)) / np.count_nonzero(clothes_mask(scene))
    print(f'\ncolour cast: hands IoU prior {prior_iou:.2f}, learned {learned_iou:.2f}, '
          f'clothes taken for skin {clothes:.4f}')
    assert prior_iou < 0.3
    assert learned_iou > 0.9
    # The grey background turns skin-like under this cast, but only the silhouette matters.
    assert clothes < 0.01


def test_learning_rate_blends_old_and_new() -> None:
    scene = make_scene()
    ycrcb = to_ycrcb(scene.left)
    model = SkinModel(SkinParams(learning_rate=0.25))
    model.learn(ycrcb, scene.face_box)
    first = model.mean.copy()
    shifted = to_ycrcb(colour_cast(scene.left, (1.3, 1.0, 0.8)))
    model.learn(shifted, scene.face_box)
    single = SkinModel(SkinParams())
    single.learn(shifted, scene.face_box)
    # One update moves a quarter of the way towards the new face colour.
    assert np.allclose(model.mean, 0.75 * first + 0.25 * single.mean)


def test_too_dark_pixels_are_never_skin() -> None:
    model = SkinModel(SkinParams(min_luma=40))
    ycrcb = np.zeros((4, 4, 3), np.uint8)
    ycrcb[..., 1:] = PRIOR_MEAN_CRCB
    ycrcb[:2, :, 0] = 20
    ycrcb[2:, :, 0] = 120
    skin = model.segment(ycrcb)
    assert not skin[:2].any() and skin[2:].all()


def test_learning_from_a_box_outside_the_image_is_refused() -> None:
    model = SkinModel(SkinParams())
    from mocap_ros.core.face import Box

    ycrcb = cv2.cvtColor(np.zeros((50, 50, 3), np.uint8), cv2.COLOR_BGR2YCrCb)
    assert not model.learn(ycrcb, Box(100, 100, 20, 20))
    assert not model.learned


def test_a_noisy_face_does_not_widen_the_model_past_the_prior() -> None:
    """Sensor noise (or a Bayer camera's demosaicing) triples a face's chroma spread; learned
    as is, the model took clothes for skin and a hand was placed on the torso."""
    scene = make_scene(near_object=False, far_object=False)
    rng = np.random.default_rng(3)
    noisy = np.clip(scene.left + rng.normal(0.0, 15.0, scene.left.shape), 0, 255).astype(np.uint8)
    ycrcb = to_ycrcb(noisy)
    capped, uncapped = SkinModel(SkinParams()), SkinModel(SkinParams(max_std_of_prior=0.0))
    assert capped.learn(ycrcb, scene.face_box) and uncapped.learn(ycrcb, scene.face_box)
    prior = np.asarray(PRIOR_STD_CRCB)
    assert np.all(np.sqrt(np.diag(uncapped.cov)) > prior)  # the noise widened it
    assert np.all(np.sqrt(np.diag(capped.cov)) <= prior + 1e-9)
    assert np.allclose(capped.mean, uncapped.mean)
    clothes = clothes_mask(scene)
    false_capped = np.count_nonzero((capped.segment(ycrcb) > 0) & clothes) / clothes.sum()
    false_uncapped = np.count_nonzero((uncapped.segment(ycrcb) > 0) & clothes) / clothes.sum()
    assert false_capped < 0.5 * false_uncapped, (false_capped, false_uncapped)
    hands = hands_mask(scene)
    assert np.count_nonzero((capped.segment(ycrcb) > 0) & hands) > 0.6 * hands.sum()


def test_smoothing_the_colour_keeps_noisy_clothes_from_being_skin_in_specks() -> None:
    """Under heavy sensor noise single clothing pixels fell inside the skin colour (in the
    synthetic scene at 11-15 grey levels the hand search's pyramid merged them into a blob on
    the torso bigger than the hand, 40 cm off), and the hands' own pixels fell out of it."""
    import pytest

    scene = make_scene(near_object=False, far_object=False)
    rng = np.random.default_rng(5)  # any seed: 0-5 give the same picture
    noisy = np.clip(scene.left + rng.normal(0.0, 25.0, scene.left.shape), 0, 255).astype(np.uint8)
    smooth, raw = SkinModel(SkinParams()), SkinModel(SkinParams(chroma_blur_px=0))
    for model in (smooth, raw):
        assert model.learn(model.ycrcb(noisy), scene.face_box)
    clothes, hands = clothes_mask(scene), hands_mask(scene)
    specks, found = {}, {}
    for name, model in (('smooth', smooth), ('raw', raw)):
        skin = model.segment(model.ycrcb(noisy)) > 0
        specks[name] = np.count_nonzero(skin & clothes) / clothes.sum()
        found[name] = np.count_nonzero(skin & hands) / hands.sum()
    assert specks['raw'] > 0.001 and specks['smooth'] < 0.1 * specks['raw'], specks
    assert found['smooth'] > 0.9 and found['raw'] < 0.8, found  # the hands whole again
    with pytest.raises(ValueError, match='must be odd'):
        SkinModel(SkinParams(chroma_blur_px=4))
