"""Relevant disparities and silhouette on generated scenes with known regions."""

from __future__ import annotations

import numpy as np
import pytest
from attention_scene import iou, make_scene

from mocap_ros.core.face import Box
from mocap_ros.core.silhouette import (
    SilhouetteParams,
    band_mask,
    disparity_band,
    extract_silhouette,
)

FT = 300.0 * 0.12


def band_for(scene, reach_m: float = 1.0) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    return disparity_band(scene.head.z, scene.camera.fx, scene.camera.baseline_m, reach_m, 0.3)


def test_band_is_face_depth_plus_minus_reach() -> None:
    assert disparity_band(2.0, 300.0, 0.12, 1.0, 0.3) == pytest.approx((FT / 3.0, FT / 1.0))
    # Near the camera the near limit is clamped, not negative.
    assert disparity_band(1.0, 300.0, 0.12, 1.0, 0.3) == pytest.approx((FT / 2.0, FT / 0.3))
    with pytest.raises(ValueError):
        disparity_band(0.0, 300.0, 0.12, 1.0, 0.3)


def test_band_mask_rejects_invalid_pixels() -> None:
    disparity = np.array([[np.nan, -1.0, 12.0, 20.0, 40.0, np.inf]], np.float32)
    assert (band_mask(disparity, (12.0, 36.0)) > 0).tolist() == [[False, False, True, True,
                                                                  False, False]]


@pytest.mark.parametrize('width', [320, 640])
def test_silhouette_matches_the_person(width: int) -> None:
    scene = make_scene(width=width)
    silhouette = extract_silhouette(scene.disparity, band_for(scene), scene.face_box,
                                    SilhouetteParams())
    assert silhouette is not None
    mask = silhouette.mask > 0
    # The true silhouette minus its invalid (NaN) pixels, which no method can label.
    truth = scene.silhouette & np.isfinite(scene.disparity)
    assert iou(mask, truth) > 0.95
    assert not (mask & scene.far_mask).any()
    assert not (mask & scene.near_mask).any()


def test_band_rejects_near_object_touching_the_person_and_far_background() -> None:
    # A skin-coloured object 0.6 m from the camera overlapping the torso's side, and the
    # background 5 m away: both adjacent to the person in the image, both outside +-1 m.
    scene = make_scene(near_box=(0.3, 0.55, 0.15, 0.3))
    assert np.count_nonzero(scene.near_mask & ~scene.silhouette) > 0
    band = band_for(scene)
    silhouette = extract_silhouette(scene.disparity, band, scene.face_box, SilhouetteParams())
    assert silhouette is not None
    mask = silhouette.mask > 0
    assert not (mask & scene.near_mask).any()
    assert iou(mask, scene.silhouette & np.isfinite(scene.disparity)) > 0.95
    # Without the band (everything valid is relevant) the person merges with the background.
    everything = extract_silhouette(scene.disparity, (0.5, 1e6), scene.face_box,
                                    SilhouetteParams())
    assert everything is not None
    assert iou(everything.mask > 0, scene.silhouette) < 0.5


def test_a_wider_reach_takes_the_near_object_in() -> None:
    scene = make_scene(near_box=(0.3, 0.55, 0.15, 0.3))
    # Face at 1.8 m, object at 0.6 m: inside a 1.3 m reach.
    band = disparity_band(scene.head.z, scene.camera.fx, scene.camera.baseline_m, 1.3, 0.3)
    silhouette = extract_silhouette(scene.disparity, band, scene.face_box, SilhouetteParams())
    assert silhouette is not None
    assert np.count_nonzero((silhouette.mask > 0) & scene.near_mask) > 0.9 * np.count_nonzero(
        scene.near_mask
    )


@pytest.mark.parametrize('levels', [0, 1, 2])
def test_component_search_resolution_does_not_change_the_answer(levels: int) -> None:
    scene = make_scene()
    silhouette = extract_silhouette(
        scene.disparity, band_for(scene), scene.face_box,
        SilhouetteParams(downsample_levels=levels, coarse_face_px=4.0),
    )
    assert silhouette is not None
    assert iou(silhouette.mask > 0, scene.silhouette & np.isfinite(scene.disparity)) > 0.95
    bbox = silhouette.bbox
    _, xs = np.nonzero(scene.silhouette)
    assert abs(bbox.x - xs.min()) <= 2**levels + 1
    assert abs(bbox.x + bbox.w - 1 - xs.max()) <= 2**levels + 1


def test_no_silhouette_when_the_face_is_outside_the_band() -> None:
    scene = make_scene()
    far_band = disparity_band(4.5, scene.camera.fx, scene.camera.baseline_m, 0.2, 0.3)
    assert extract_silhouette(scene.disparity, far_band, scene.face_box,
                              SilhouetteParams()) is None
    # A face box outside the image gives none either.
    assert extract_silhouette(scene.disparity, band_for(scene), Box(-100, -100, 10, 10),
                              SilhouetteParams()) is None



def _body_and_blob(gap_faces: float, area_faces: float, depth_m: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, Box]:
    """A person 2 m away (a rectangle, its face box at the top) on a background 6 m away, and
    a square region ``depth_m`` away, ``gap_faces`` face widths to its right, of
    ``area_faces`` face boxes. Returns disparity, person mask, blob mask, face box."""
    disparity = np.full((240, 320), FT / 6.0, np.float32)
    face = Box(130.0, 40.0, 20.0, 20.0)
    person = np.zeros(disparity.shape, bool)
    person[40:230, 110:170] = True
    side = round(float(np.sqrt(area_faces)) * face.w)
    x0 = 170 + round(gap_faces * face.w)
    blob = np.zeros(disparity.shape, bool)
    blob[100:100 + side, x0:x0 + side] = True
    disparity[person] = FT / 2.0
    disparity[blob] = FT / depth_m
    return disparity, person, blob, face


@pytest.mark.parametrize(('gap_faces', 'area_faces', 'depth_m', 'joins'), [
    (0.7, 0.5, 1.4, True),  # a hand held out, cut off by its unmatched forearm: joins
    (1.4, 0.5, 1.4, True),
    (3.0, 0.5, 1.4, False),  # too far from the person
    (0.7, 6.0, 1.4, False),  # too large: a surface, not a hand
    (0.7, 0.5, 2.0, False),  # at the person's depth, beside them: an object, not a hand
])
@pytest.mark.parametrize('levels', [0, 2])
def test_a_small_nearer_band_region_near_the_person_joins_the_silhouette(
    gap_faces: float, area_faces: float, depth_m: float, joins: bool, levels: int
) -> None:
    disparity, person, blob, face = _body_and_blob(gap_faces, area_faces, depth_m)
    band = disparity_band(2.0, 300.0, 0.12, 1.0, 0.3)
    params = SilhouetteParams(downsample_levels=levels, coarse_face_px=4.0)
    silhouette = extract_silhouette(disparity, band, face, params)
    assert silhouette is not None
    mask = silhouette.mask > 0
    assert mask[person].all()
    assert mask[blob].all() if joins else not mask[blob].any()
    right_edge = silhouette.bbox.x + silhouette.bbox.w
    assert right_edge >= np.nonzero(blob)[1].max() if joins else right_edge <= 172 + 2**levels
    alone = extract_silhouette(disparity, band, face,
                               SilhouetteParams(downsample_levels=levels, coarse_face_px=4.0,
                                                attach_max_area_faces=0.0))
    assert alone is not None and not (alone.mask[blob] > 0).any()
