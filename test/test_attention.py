"""AttentionProcessor end to end on generated scenes: 3D head and hands against truth."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
import pytest
from attention_scene import make_scene

from mocap_ros.core.attention import (
    STAGES,
    AttentionParams,
    AttentionProcessor,
    InputError,
    validate_inputs,
)
from mocap_ros.core.figures import HAND_COLOUR, HEAD_COLOUR, draw_attention
from mocap_ros.core.region_depth import RegionDepthParams
from mocap_ros.core.triangulation import Point3, StereoCamera


def distance(a: Point3 | None, b: Point3) -> float:
    assert a is not None
    return float(np.linalg.norm(a.as_array() - b.as_array()))


@pytest.mark.parametrize('width', [320, 640])
def test_head_and_hands_in_3d(width: int) -> None:
    processor = AttentionProcessor(AttentionParams())
    for k in range(6):
        scene = make_scene(width=width, seed=k)
        result = processor.process(scene.left, scene.disparity, scene.confidence, scene.camera)
        # The head point is the face box centre at the face's depth.
        assert distance(result.head, scene.head) < 0.02, k
        assert distance(result.left_hand, scene.hands['left']) < 0.015, k
        assert distance(result.right_hand, scene.hands['right']) < 0.015, k
        assert set(result.timings_ms) == set(STAGES)
        assert all(t >= 0.0 for t in result.timings_ms.values())
        assert result.silhouette is not None
    assert result.head_source in ('face', 'template')


def test_the_head_search_apart_from_the_rest_gives_the_frames_of_process() -> None:
    """find_head as each image comes, locate when its disparity does: what process gives."""
    whole = AttentionProcessor(AttentionParams())
    halves = AttentionProcessor(AttentionParams())
    for k in range(8):
        scene = make_scene(seed=k % 3)
        expected = whole.process(scene.left, scene.disparity, scene.confidence, scene.camera)
        observed = halves.find_head(scene.left)
        assert observed.face == expected.head_box and observed.source == expected.head_source
        got = halves.locate(observed, scene.disparity, scene.confidence, scene.camera)
        for name in ('head', 'left_hand', 'right_hand'):
            a, b = getattr(expected, name), getattr(got, name)
            assert a is not None and b is not None, (k, name)
            assert np.array_equal(a.as_array(), b.as_array()), (k, name)
        assert set(got.timings_ms) == set(STAGES)
        assert got.timings_ms['total'] >= got.timings_ms['face']


def test_a_frame_refused_by_process_leaves_the_head_search_untouched() -> None:
    processor = AttentionProcessor(AttentionParams())
    scene = make_scene()
    with pytest.raises(InputError, match='size mismatch'):
        processor.process(scene.left, scene.disparity[:-1], scene.confidence, scene.camera)
    assert not processor.head_track.active
    observed = processor.find_head(scene.left)  # the image alone is fine
    assert observed.face is not None and processor.head_track.active
    with pytest.raises(InputError, match='size mismatch'):
        processor.locate(observed, scene.disparity[:-1], scene.confidence, scene.camera)
    with pytest.raises(InputError, match='mono8 or bgr8'):
        processor.find_head(scene.left.astype(np.float32))  # type: ignore[arg-type]


def test_the_paper_estimator_works_too_on_a_clean_region() -> None:
    params = AttentionParams(depth=RegionDepthParams(method='most_confident'))
    processor = AttentionProcessor(params)
    scene = make_scene()
    result = processor.process(scene.left, scene.disparity, scene.confidence, scene.camera)
    assert distance(result.head, scene.head) < 0.05


def test_uint8_confidence_gives_the_same_points() -> None:
    scene = make_scene()
    as_float = AttentionProcessor(AttentionParams()).process(
        scene.left, scene.disparity, scene.confidence, scene.camera
    )
    mono8 = np.round(scene.confidence * 255).astype(np.uint8)
    as_uint8 = AttentionProcessor(AttentionParams()).process(
        scene.left, scene.disparity, mono8, scene.camera
    )
    for a, b in ((as_float.head, as_uint8.head), (as_float.left_hand, as_uint8.left_hand)):
        assert a is not None and b is not None
        assert np.allclose(a.as_array(), b.as_array(), atol=0.005)


def test_missing_hand_is_none_for_that_frame() -> None:
    processor = AttentionProcessor(AttentionParams())
    scene = make_scene(right_hand=None)
    result = processor.process(scene.left, scene.disparity, scene.confidence, scene.camera)
    assert result.right_hand is None and result.hands['right'] is None
    assert distance(result.left_hand, scene.hands['left']) < 0.015


def test_no_person_no_points() -> None:
    scene = make_scene()
    empty = np.full_like(scene.left, 120)
    processor = AttentionProcessor(AttentionParams())
    for _ in range(4):
        result = processor.process(empty, scene.disparity, scene.confidence, scene.camera)
        assert result.head is None and result.left_hand is None and result.right_hand is None
        assert result.head_source == 'none'


def test_head_lost_then_found_again() -> None:
    processor = AttentionProcessor(AttentionParams(head_max_unconfirmed=3))
    scene = make_scene()
    empty = np.full_like(scene.left, 120)
    assert processor.process(scene.left, scene.disparity, scene.confidence,
                             scene.camera).head is not None
    for _ in range(8):
        result = processor.process(empty, scene.disparity, scene.confidence, scene.camera)
    assert result.head is None and not processor.head_track.active
    found = None
    for _ in range(processor.params.face.full_search_every):
        found = processor.process(scene.left, scene.disparity, scene.confidence,
                                  scene.camera).head or found
    assert found is not None and distance(found, scene.head) < 0.02


def test_mono_image_gives_head_only() -> None:
    scene = make_scene()
    grey = cv2.cvtColor(scene.left, cv2.COLOR_BGR2GRAY)
    result = AttentionProcessor(AttentionParams()).process(
        grey, scene.disparity, scene.confidence, scene.camera
    )
    assert distance(result.head, scene.head) < 0.02
    assert result.left_hand is None and result.right_hand is None


def test_face_without_valid_disparity_gives_no_points() -> None:
    scene = make_scene()
    disparity = scene.disparity.copy()
    box = scene.face_box.scaled_about_center(1.5).clipped_slices(320, 240)
    assert box is not None
    disparity[box] = np.nan
    result = AttentionProcessor(AttentionParams()).process(
        scene.left, disparity, scene.confidence, scene.camera
    )
    assert result.head_box is not None
    assert result.head is None and result.silhouette is None
    assert result.left_hand is None and result.right_hand is None


@pytest.mark.parametrize(('depth_factor', 'kept'), [(1.0, True), (1.3, True), (3.5, False),
                                                   (0.2, False)])
def test_a_face_too_wide_or_narrow_for_its_depth_is_no_head(depth_factor: float,
                                                             kept: bool) -> None:
    """The face's disparity says how wide its box is in metres: a textured wall taken for a
    face 3.5 m away came out 0.5 m wide, and was published as the head."""
    scene = make_scene()
    disparity = scene.disparity.copy()
    box = scene.face_box.scaled_about_center(1.5).clipped_slices(320, 240)
    assert box is not None
    disparity[box] /= depth_factor  # the face box (and only it) that much farther away
    processor = AttentionProcessor(AttentionParams())
    result = processor.process(scene.left, disparity, scene.confidence, scene.camera)
    if kept:  # the scene's face box is 18 cm wide at its depth: 23 cm is still a face
        assert result.rejected_face is None and result.head_box is not None
        return
    assert result.rejected_face is not None and 'not a face' in result.rejected_face
    assert result.head is None and result.head_box is None and result.silhouette is None
    assert result.left_hand is None and result.right_hand is None
    assert not processor.head_track.active and not processor.skin.learned
    # Off: the face is taken whatever its size.
    unchecked = AttentionProcessor(AttentionParams(face_width_range_m=(0.0, 0.0)))
    assert unchecked.process(scene.left, disparity, scene.confidence, scene.camera).head \
        is not None


@pytest.mark.parametrize(
    'change',
    ['disparity_size', 'confidence_size', 'disparity_dtype', 'confidence_dtype', 'no_valid',
     'image_channels'],
)
def test_bad_input_is_refused(change: str) -> None:
    scene = make_scene()
    left, disparity, confidence = scene.left, scene.disparity, scene.confidence
    if change == 'disparity_size':
        disparity = disparity[:-1]
    elif change == 'confidence_size':
        confidence = confidence[:, :-2]
    elif change == 'disparity_dtype':
        disparity = disparity.astype(np.float64)
    elif change == 'confidence_dtype':
        confidence = (confidence * 1000).astype(np.uint16)
    elif change == 'no_valid':
        disparity = np.full_like(disparity, -1.0)
    else:
        left = np.dstack([left, left[..., :1]])
    with pytest.raises(InputError):
        AttentionProcessor(AttentionParams()).process(left, disparity, confidence, scene.camera)


@pytest.mark.filterwarnings('error')
def test_a_threshold_beyond_float32_is_judged_without_overflow() -> None:
    left = np.zeros((4, 4), np.uint8)
    disparity = np.full((4, 4), 5.0, np.float32)
    confidence = np.zeros((4, 4), np.uint8)
    for threshold in (1e39, float('inf'), float('nan'), 6.0):
        with pytest.raises(InputError, match='no valid pixel'):
            validate_inputs(left, disparity, confidence, threshold)
    for threshold in (-1e39, float('-inf'), 5.0):
        validate_inputs(left, disparity, confidence, threshold)


def test_drawing_marks_head_yellow_and_hands_green() -> None:
    scene = make_scene()
    result = AttentionProcessor(AttentionParams()).process(
        scene.left, scene.disparity, scene.confidence, scene.camera
    )
    canvas = draw_attention(scene.left, result)
    assert canvas.shape == scene.left.shape and canvas is not scene.left
    yellow = np.all(canvas == HEAD_COLOUR, axis=2)
    green = np.all(canvas == HAND_COLOUR, axis=2)
    assert result.head_box is not None
    box = result.head_box.scaled_about_center(1.3).clipped_slices(320, 240)
    assert box is not None
    assert yellow[box].sum() > 0.9 * yellow.sum() > 0
    for hand in result.hands.values():
        assert hand is not None
        near = hand.region.bbox.scaled_about_center(1.5).clipped_slices(320, 240)
        assert near is not None and green[near].sum() > 20
    assert not np.array_equal(canvas, scene.left)
    assert np.array_equal(scene.left, make_scene().left)  # the input is untouched


def test_node_config_is_complete_and_matches_core_defaults() -> None:
    from mocap_ros.nodes.attention import PARAMS, attention_params
    from mocap_ros.ros.params import check_value, load_defaults

    defaults = load_defaults('attention')
    assert {spec.name for spec in PARAMS} == set(defaults)
    for spec in PARAMS:
        check_value(spec, defaults[spec.name])
        assert spec.description
    # The tests above run the core defaults: they must be what the node runs.
    assert attention_params(defaults) == AttentionParams()


def test_stream_validity_limit_is_respected() -> None:
    # A matcher searching from 17 px marks invalid pixels 16 (= min_disparity - 1), which
    # lies inside this person's band: unless the stream's limit is used, the "invalid"
    # background joins the silhouette.
    scene = make_scene(near_object=False, far_object=False)
    disparity = scene.disparity.copy()
    invalid = ~np.isfinite(disparity) | (disparity < 10.0)
    disparity[invalid] = 16.0
    strict = AttentionProcessor(AttentionParams()).process(
        scene.left, disparity, scene.confidence, scene.camera, min_disparity=17.0
    )
    assert strict.silhouette is not None
    assert np.count_nonzero((strict.silhouette.mask > 0) & invalid) == 0
    assert distance(strict.left_hand, scene.hands['left']) < 0.015
    loose = AttentionProcessor(AttentionParams()).process(
        scene.left, disparity, scene.confidence, scene.camera
    )
    assert loose.silhouette is not None
    assert np.count_nonzero((loose.silhouette.mask > 0) & invalid) > 10000


def rendered_person(width: int, height: int) -> tuple[Any, Any, Any, StereoCamera]:
    """The team's synthetic renderer with a person 2 m away, and its left camera."""
    from mocap_ros.core.synth.renderer import StereoIntrinsics, StereoRenderer
    from mocap_ros.core.synth.scene import Scene, ScenePlacement

    intrinsics = StereoIntrinsics.default(width, height)
    person = Scene(ScenePlacement(distance=2.0))
    renderer = StereoRenderer(intrinsics, person.dimensions, person.camera_from_body, seed=1)
    camera = StereoCamera(intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy,
                          intrinsics.baseline)
    return intrinsics, person, renderer, camera


def test_rendered_person_from_the_synthetic_renderer() -> None:
    """The team's renderer (body model, real face texture, shaded sleeves and hands) with its
    true disparity plus noise: head and hand centres within the paper's 5 cm, mostly far
    better."""
    intrinsics, person, renderer, camera = rendered_person(320, 240)
    processor = AttentionProcessor(AttentionParams())
    rng = np.random.default_rng(0)
    errors: dict[str, list[float]] = {'head': [], 'left': [], 'right': []}
    for k in range(12):
        t = k / 30.0
        left = np.array([-0.6 - 0.5 * np.sin(2 * t), 0.3, 0.0, 1.0 + 0.3 * np.sin(3 * t)])
        right = np.array([-0.7 - 0.4 * np.cos(2 * t), 0.35, 0.0, 1.2])
        frame = renderer.render(left, right, time_s=t)
        truth = person.truth(left, right)
        disparity = intrinsics.disparity(frame.left_depth)
        disparity += rng.normal(0.0, 0.2, disparity.shape).astype(np.float32)
        disparity[~np.isfinite(frame.left_depth)] = -1.0
        confidence = np.full(disparity.shape, 0.9, np.float32)
        result = processor.process(frame.left, disparity, confidence, camera)
        for name, point, true in (('head', result.head, truth.head),
                                  ('left', result.left_hand, truth.left_hand),
                                  ('right', result.right_hand, truth.right_hand)):
            assert point is not None, (k, name)
            errors[name].append(float(np.linalg.norm(point.as_array() - true)))
    print('\nrendered person, 3D error median/max (m): ' + ', '.join(
        f'{name} {np.median(v):.3f}/{max(v):.3f}' for name, v in errors.items()))
    for name, values in errors.items():
        assert max(values) < 0.04, name
        assert np.median(values) < 0.02, name


@pytest.mark.parametrize('tracked_min_neighbors, lost', [(4, True), (2, False)])
def test_a_tracked_face_in_jpeg_frames_is_not_lost_when_the_cascade_count_dips(
        tracked_min_neighbors: int, lost: bool) -> None:
    """slow_wave's frames through JPEG (quality 95, as image_transport records them): with the
    full search's 4 neighbours near the tracked face too, the head was lost at frames 62-64 as
    the hand waved by, and found again three frames later."""
    from dataclasses import replace

    from test_stereo_sources import TOPICS

    from mocap_ros.core.bag_source import BagSource
    from mocap_ros.core.disparity import DisparityParams, DisparityProcessor
    from mocap_ros.core.triangulation import StereoCamera
    from mocap_ros.nodes.attention import attention_params
    from mocap_ros.ros.params import load_defaults
    from mocap_ros.tools.demo import bags_dir

    source = BagSource(bags_dir() / 'slow_wave', *TOPICS)
    calibration = source.calibration
    assert calibration is not None
    frames = [frame for index, frame in enumerate(source) if index < 70]
    left_p = calibration.left.P
    camera = StereoCamera(left_p[0, 0], left_p[1, 1], left_p[0, 2], left_p[1, 2],
                          calibration.baseline_m)
    params = attention_params(load_defaults('attention'))
    params = replace(params, face=replace(params.face,
                                          tracked_min_neighbors=tracked_min_neighbors))
    attention = AttentionProcessor(params)
    disparity = DisparityProcessor(calibration,
                                   DisparityParams.from_mapping(load_defaults('disparity')))
    missing = []
    try:
        for index, frame in enumerate(frames):
            left, right = (cv2.imdecode(cv2.imencode('.jpg', image,
                                                     [cv2.IMWRITE_JPEG_QUALITY, 95])[1],
                                        cv2.IMREAD_COLOR) for image in (frame.left, frame.right))
            matched = disparity.process(left, right)
            found = attention.process(matched.rect_left, matched.disparity, matched.confidence,
                                      camera, matched.min_disparity)
            if found.head is None:
                missing.append(index)
    finally:
        disparity.close()
    assert bool(missing) == lost, missing


def test_a_large_image_finds_the_head_from_its_first_frame() -> None:
    """At 1280x720 a search without the focal length looks for faces of a tenth of the image
    width, shrinking the image until the person's face is below the cascade's window: the head
    was found only at the tenth frame, the next full search."""
    intrinsics, _person, renderer, camera = rendered_person(1280, 720)
    rest = np.array([-1.4, 0.2, 0.0, 0.3])
    frames = [renderer.render(rest, rest, time_s=k / 30.0) for k in range(2)]
    disparities = [intrinsics.disparity(f.left_depth) for f in frames]
    for d, f in zip(disparities, frames, strict=True):
        d[~np.isfinite(f.left_depth)] = -1.0
    confidence = np.full(disparities[0].shape, 0.9, np.float32)
    # process() knows the focal length at once.
    result = AttentionProcessor(AttentionParams()).process(frames[0].left, disparities[0],
                                                           confidence, camera)
    assert result.head_box is not None and result.head is not None
    # A node finds the head before the frame's disparity (and focal length) comes: the first
    # frame's coarse search misses, and the next frame searches the whole image again.
    split = AttentionProcessor(AttentionParams())
    first = split.find_head(frames[0].left)
    assert first.face is None
    split.locate(first, disparities[0], confidence, camera)
    assert split.find_head(frames[1].left).face is not None


def test_a_large_image_keeps_its_head_by_the_cascade() -> None:
    """At 1280x720 the face is about 100 px wide. Shrunk to the cascade's size beforehand, the
    tracked search never found it again: the head was followed by its template alone for 10
    frames, then lost."""
    intrinsics, _person, renderer, camera = rendered_person(1280, 720)
    processor = AttentionProcessor(AttentionParams())
    confidence = np.full((720, 1280), 0.9, np.float32)
    sources = []
    for k in range(13):
        t = k / 30.0
        arm = np.array([-0.6 - 0.5 * np.sin(2 * t), 0.3, 0.0, 1.0])
        frame = renderer.render(arm, arm, time_s=t)
        disparity = intrinsics.disparity(frame.left_depth)
        disparity[~np.isfinite(frame.left_depth)] = -1.0
        sources.append(processor.process(frame.left, disparity, confidence, camera).head_source)
    assert 'none' not in sources, sources
    # The cascade confirms the head every face_redetect_every frames.
    assert sources.count('face') >= len(sources) // AttentionParams().face_redetect_every
