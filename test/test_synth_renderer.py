"""Synthetic stereo renderer: geometry, disparity, depth order, face detection, ground truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mocap_ros.core.body_model import (
    arm_forward_kinematics,
    joint_positions_to_angles,
    rest_angles,
)
from mocap_ros.core.synth.calibration import (
    calibration_from_intrinsics,
    intrinsics_from_calibration,
)
from mocap_ros.core.synth.gestures import GESTURES, get_gesture
from mocap_ros.core.synth.live import SyntheticStereoSource
from mocap_ros.core.synth.raster import rasterize
from mocap_ros.core.synth.renderer import (
    LABEL_BODY,
    LABEL_HEAD,
    LABEL_LEFT_ARM,
    LABEL_LEFT_HAND,
    LABEL_RIGHT_ARM,
    LABEL_RIGHT_HAND,
    LABEL_WALL,
    RenderOptions,
    StereoIntrinsics,
    StereoRenderer,
)
from mocap_ros.core.synth.scene import Scene, ScenePlacement

INTRINSICS = StereoIntrinsics.default()
CASCADE = cv2.CascadeClassifier(
    cv2.data.haarcascades + 'haarcascade_frontalface_default.xml'  # type: ignore[attr-defined]
)


@pytest.fixture(scope='module')
def scene() -> Scene:
    return Scene()


@pytest.fixture(scope='module')
def renderer(scene: Scene) -> StereoRenderer:
    return StereoRenderer(INTRINSICS, scene.dimensions, scene.camera_from_body, seed=3)


def _square(z: float, half: float, x: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    vertices = np.array(
        [[x - half, -half, z], [x + half, -half, z], [x + half, half, z], [x - half, half, z]]
    )
    return vertices, np.array([[0, 1, 2], [0, 2, 3]])


def _draw(vertices: np.ndarray, triangles: np.ndarray, offset: float = 0.0) -> np.ndarray:
    depth = np.full((INTRINSICS.height, INTRINSICS.width), np.inf, dtype=np.float32)
    shifted = vertices - np.array([offset, 0.0, 0.0])
    rasterize(INTRINSICS.camera, shifted, triangles, vertices[:, :2], depth, cull_back_faces=False)
    return depth


def test_default_intrinsics_scale_with_the_image() -> None:
    assert (INTRINSICS.fx, INTRINSICS.cx, INTRINSICS.cy) == (300.0, 159.5, 119.5)
    big = StereoIntrinsics.default(640, 480)
    assert (big.fx, big.fy, big.cx, big.cy, big.baseline) == (600.0, 600.0, 319.5, 239.5, 0.12)
    with pytest.raises(ValueError):
        StereoIntrinsics.default(0, 240)


def test_calibration_round_trip() -> None:
    calibration = calibration_from_intrinsics(INTRINSICS)
    calibration.validate()
    assert calibration.baseline_m == pytest.approx(0.12)
    assert intrinsics_from_calibration(calibration) == INTRINSICS


@pytest.mark.parametrize('z', [1.0, 2.0, 3.6])
def test_a_plane_shifts_by_f_t_over_z_between_the_cameras(z: float) -> None:
    vertices, triangles = _square(z, 0.3)
    left = np.isfinite(_draw(vertices, triangles))
    right = np.isfinite(_draw(vertices, triangles, INTRINSICS.baseline))
    expected = INTRINSICS.fx * INTRINSICS.baseline / z
    columns = np.arange(INTRINSICS.width)
    row = INTRINSICS.height // 2
    left_centre = columns[left[row]].mean()
    right_centre = columns[right[row]].mean()
    # Edge columns are quantised to pixel centres: the centre of the run is good to 0.5 px.
    assert left_centre - right_centre == pytest.approx(expected, abs=0.5)
    assert np.allclose(_draw(vertices, triangles)[left], z, rtol=1e-6)


def test_projected_surface_points_land_where_disparity_says(renderer: StereoRenderer) -> None:
    frame = renderer.render(rest_angles(), rest_angles(), clean=True)
    rows, cols = np.nonzero(np.isfinite(frame.left_depth))
    rng = np.random.default_rng(0)
    checked = 0
    for k in rng.choice(rows.size, 400, replace=False):
        v, u = rows[k], cols[k]
        z = float(frame.left_depth[v, u])
        u_right = u - INTRINSICS.fx * INTRINSICS.baseline / z
        near = [c for c in (int(np.floor(u_right)), int(np.ceil(u_right)))
                if 0 <= c < INTRINSICS.width]
        # The same 3D point, seen by the right camera, at the same depth (unless occluded).
        if any(abs(float(frame.right_depth[v, c]) - z) < 0.005 for c in near):
            checked += 1
    assert checked > 360


def test_nearest_surface_wins_whatever_the_drawing_order() -> None:
    near_v, near_t = _square(1.5, 0.2)
    far_v, far_t = _square(2.5, 0.5)
    for first, second in (((near_v, near_t), (far_v, far_t)), ((far_v, far_t), (near_v, near_t))):
        depth = np.full((INTRINSICS.height, INTRINSICS.width), np.inf, dtype=np.float32)
        for vertices, triangles in (first, second):
            rasterize(INTRINSICS.camera, vertices, triangles, vertices[:, :2], depth, False)
        assert depth[INTRINSICS.height // 2, INTRINSICS.width // 2] == pytest.approx(1.5)
        assert depth[INTRINSICS.height // 2, 45 + INTRINSICS.width // 2] == pytest.approx(2.5)


def test_arm_in_front_occludes_the_torso(scene: Scene, renderer: StereoRenderer) -> None:
    # Reaching towards the camera: the hand is nearer than the torso behind it (its visible
    # tip is half the hand length plus its radius in front of the hand centre).
    reach = np.array([-1.4, 0.3, 0.0, 0.15])
    frame = renderer.render(reach, rest_angles(), clean=True)
    truth = scene.truth(reach, rest_angles())
    u, v = INTRINSICS.camera.project(truth.left_hand[None])[0]
    depth = float(frame.left_depth[round(v), round(u)])
    assert 0.0 < truth.left_hand[2] - depth < 0.1
    assert depth < scene.translation[2] - 0.2


def test_block_matching_agrees_with_the_true_disparity(renderer: StereoRenderer) -> None:
    angles = get_gesture('slow_wave')(1.0)
    frame = renderer.render(*angles, time_s=1.0)
    grey = [cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) for image in (frame.left, frame.right)]
    matcher = cv2.StereoBM_create(numDisparities=48, blockSize=11)
    measured = matcher.compute(grey[0], grey[1]).astype(np.float32) / 16.0
    truth = INTRINSICS.disparity(frame.left_depth)
    # Leave out depth edges (the block straddles two surfaces there) and the image border.
    edges = cv2.dilate((cv2.Canny(truth.astype(np.uint8) * 4, 1, 1) > 0).astype(np.uint8),
                       np.ones((11, 11), np.uint8)) > 0
    usable = ~edges
    usable[:, :60] = False
    valid = usable & (measured > 0)
    assert valid.sum() > 0.5 * usable.sum()
    within = np.abs(measured[valid] - truth[valid]) <= 1.0
    assert within.mean() > 0.95


def test_disparity_of_depth_is_f_t_over_z() -> None:
    depth = np.array([[2.0, 3.5, np.inf]], dtype=np.float32)
    assert np.allclose(INTRINSICS.disparity(depth), [[18.0, 36.0 / 3.5, 0.0]])


def _faces(image: np.ndarray) -> np.ndarray:
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return np.asarray(CASCADE.detectMultiScale(grey, 1.1, 4, minSize=(24, 24)))


@pytest.mark.parametrize('name', sorted(GESTURES))
def test_viola_jones_finds_the_face_in_most_frames(
    name: str, scene: Scene, renderer: StereoRenderer
) -> None:
    gesture = get_gesture(name)
    head = INTRINSICS.camera.project(scene.truth(rest_angles(), rest_angles()).head[None])[0]
    hits = 0
    times = np.linspace(0.0, gesture.period, 8, endpoint=False)
    for t in times:
        faces = _faces(renderer.render(*gesture(t), time_s=t).left)
        # The face found must be the rendered head, not something else.
        hits += any(
            x <= head[0] <= x + w and y <= head[1] <= y + h for x, y, w, h in faces.reshape(-1, 4)
        )
    assert hits >= 0.75 * times.size


def test_ground_truth_points_project_onto_their_body_parts(
    scene: Scene, renderer: StereoRenderer
) -> None:
    gesture = get_gesture('slow_wave')
    skin = renderer._textures.skin_bgr  # the hands' base colour
    good_hands = good_elbows = total = 0
    for t in np.linspace(0.0, gesture.period, 6, endpoint=False):
        left, right = gesture(t)
        frame = renderer.render(left, right, clean=True)
        truth = scene.truth(left, right)
        for hand, elbow in ((truth.left_hand, truth.left_elbow),
                            (truth.right_hand, truth.right_elbow)):
            total += 1
            u, v = np.round(INTRINSICS.camera.project(np.stack([hand, elbow]))).astype(int)
            hand_depth = frame.left_depth[u[1], u[0]]
            colour = frame.left[u[1], u[0]].astype(float)
            # Hand centre: behind the visible skin by at most the hand's half length.
            if 0.0 < hand[2] - hand_depth < 0.1 and np.linalg.norm(colour - skin) < 90:
                good_hands += 1
            # Elbow joint: inside the arm, behind its surface (or a forearm pointing at us).
            if 0.0 < elbow[2] - frame.left_depth[v[1], v[0]] < 0.09:
                good_elbows += 1
    assert good_hands >= total - 1
    assert good_elbows >= total - 1
    head = scene.truth(left, right).head
    u, v = np.round(INTRINSICS.camera.project(head[None])[0]).astype(int)
    semi_x = scene.dimensions.head_box.size[0] / 2
    assert frame.left_depth[v, u] == pytest.approx(head[2] - semi_x, abs=0.02)


def test_ground_truth_angles_reproduce_the_points(scene: Scene) -> None:
    gesture = get_gesture('fast_large')
    for t in np.linspace(0.0, 2.0, 7):
        left, right = gesture(t)
        truth = scene.truth(left, right, stamp_ns=5)
        back_left, back_right = joint_positions_to_angles(truth.joint_positions)
        assert np.allclose(back_left, left) and np.allclose(back_right, right)
        for side, angles, hand, elbow in (
            ('left', back_left, truth.left_hand, truth.left_elbow),
            ('right', back_right, truth.right_hand, truth.right_elbow),
        ):
            pose = arm_forward_kinematics(scene.dimensions, side, angles)  # type: ignore[arg-type]
            assert np.allclose(scene.to_camera(pose.hand), hand)
            assert np.allclose(scene.to_camera(pose.elbow), elbow)
    assert truth.model_scale == 1.0 and truth.stamp_ns == 5


def test_person_height_scales_the_model_and_the_truth() -> None:
    tall = Scene(ScenePlacement(person_height=1.87))
    assert tall.truth(rest_angles(), rest_angles()).model_scale == pytest.approx(1.1)
    assert tall.dimensions.forearm_length == pytest.approx(0.33 * 1.1)
    with pytest.raises(ValueError):
        ScenePlacement(person_height=-1.0)


def test_arm_segments_follow_the_shared_link_transforms(scene: Scene, renderer: StereoRenderer):
    meshes = pytest.importorskip('mocap_ros.core.meshes')
    left, right = get_gesture('fast_large')(0.3)
    links = meshes.link_transforms(scene.dimensions, left, right)
    for side, prefix, angles in (('left', 'l', left), ('right', 'r', right)):
        rotations, origins = renderer._arm_frames(side, angles)
        for k, link in enumerate(('upper_arm', 'forearm')):
            rotation, origin = links[f'{prefix}_{link}']
            assert np.allclose(origins[k], origin)
            assert np.allclose(rotations[k][:, 2], rotation[:, 2])  # the segment axis


def test_rendering_is_deterministic_and_noisy_by_seed(scene: Scene) -> None:
    a = StereoRenderer(INTRINSICS, scene.dimensions, scene.camera_from_body, seed=1)
    b = StereoRenderer(INTRINSICS, scene.dimensions, scene.camera_from_body, seed=1)
    c = StereoRenderer(INTRINSICS, scene.dimensions, scene.camera_from_body, seed=2)
    pose = get_gesture('reach')(0.7)
    fa, fb, fc = (r.render(*pose, time_s=0.7) for r in (a, b, c))
    assert np.array_equal(fa.left, fb.left) and np.array_equal(fa.right, fb.right)
    assert not np.array_equal(fa.left, fc.left)
    clean = a.render(*pose, clean=True).left.astype(int)
    noise = fa.left.astype(int) - clean
    assert 0.5 < np.std(noise - np.median(noise)) < 6.0


def test_lighting_drifts_slowly(renderer: StereoRenderer) -> None:
    gains = [renderer._lighting(t)[0] for t in np.arange(0.0, 20.0, 1 / 30)]
    assert max(gains) - min(gains) > 0.03
    assert np.max(np.abs(np.diff(gains))) < 0.01


def test_compact_options_give_identical_static_pixels(scene: Scene) -> None:
    compact = StereoRenderer(
        INTRINSICS, scene.dimensions, scene.camera_from_body, RenderOptions.compact()
    )
    a = compact.render(rest_angles(), rest_angles(), time_s=0.0).left
    b = compact.render(rest_angles(), rest_angles(), time_s=5.0).left
    assert np.array_equal(a, b)


def test_live_source_frames_stamps_and_truth() -> None:
    source = SyntheticStereoSource(gesture='reach', seed=4, rate_hz=25.0, start_ns=1_000)
    stamps = []
    for _ in range(3):
        left, right, stamp = source.next_frame()
        assert left.shape == right.shape == (240, 320, 3) and left.dtype == np.uint8
        assert source.ground_truth is not None and source.ground_truth.stamp_ns == stamp
        stamps.append(stamp)
    assert np.diff(stamps).tolist() == [40_000_000, 40_000_000]
    assert source.intrinsics == INTRINSICS
    assert source.last_render is not None and np.array_equal(source.last_render.left, left)
    assert source.calibration.baseline_m == pytest.approx(0.12)
    expected = get_gesture('reach')(2 / 25.0)
    assert np.allclose(source.ground_truth.left_angles, expected[0])
    with pytest.raises(ValueError, match='known gestures'):
        SyntheticStereoSource(gesture='moonwalk')
    with pytest.raises(ValueError):
        SyntheticStereoSource(rate_hz=0.0)


def test_live_source_other_sizes() -> None:
    source = SyntheticStereoSource(640, 480, gesture='both_arms_up')
    left, right, _ = source.next_frame()
    assert left.shape == right.shape == (480, 640, 3) and source.intrinsics.fx == 600.0
    assert len(_faces(left)) >= 1


def test_pitched_camera_and_standing_person_keep_truth_and_image_consistent() -> None:
    placement = ScenePlacement(posture='standing', camera_height=1.75, camera_pitch=0.15,
                               distance=2.2, lateral_offset=0.1, person_height=1.80)
    scene = Scene(placement)
    renderer = StereoRenderer(INTRINSICS, scene.dimensions, scene.camera_from_body, seed=5)
    left, right = get_gesture('both_arms_up')(1.0)
    frame = renderer.render(left, right, clean=True)
    truth = scene.truth(left, right)
    u, v = np.round(INTRINSICS.camera.project(truth.head[None])[0]).astype(int)
    semi_x = scene.dimensions.head_box.size[0] / 2
    # Seen from above at an angle the head surface is a little farther than its front pole.
    assert 0.0 < truth.head[2] - frame.left_depth[v, u] <= semi_x + 0.005
    # The camera looks down: the optical axis meets the person below the level of the camera.
    hips = scene.to_camera(np.zeros(3))
    assert hips[1] > 0 and truth.head[1] < hips[1]
    faces = _faces(frame.left).reshape(-1, 4)
    assert any(x <= u <= x + w and y <= v <= y + h for x, y, w, h in faces)


def test_part_labels_match_the_ground_truth_points(scene: Scene, renderer: StereoRenderer):
    gesture = get_gesture('slow_wave')
    for t in np.linspace(0.0, gesture.period, 5, endpoint=False):
        left, right = gesture(t)
        frame = renderer.render(left, right, time_s=t)
        truth = scene.truth(left, right)
        labels = frame.left_labels
        for point, label in ((truth.left_hand, LABEL_LEFT_HAND),
                             (truth.right_hand, LABEL_RIGHT_HAND), (truth.head, LABEL_HEAD)):
            u, v = np.round(INTRINSICS.camera.project(point[None])[0]).astype(int)
            assert labels[v, u] == label
        present = set(np.unique(labels).tolist())
        assert {LABEL_WALL, LABEL_BODY, LABEL_LEFT_ARM, LABEL_RIGHT_ARM} <= present
        assert np.all(np.isfinite(frame.left_depth))  # the wall fills the whole view
        assert frame.right_labels.shape == labels.shape


def test_only_the_face_and_the_hands_look_like_skin(renderer: StereoRenderer) -> None:
    skin = pytest.importorskip('mocap_ros.core.skin')
    model = skin.SkinModel(skin.SkinParams())
    for name in ('slow_wave', 'hands_near_body', 'fast_large'):
        pose = get_gesture(name)(0.4)
        frame = renderer.render(*pose, time_s=0.4)
        mask = model.segment(skin.to_ycrcb(frame.left)) > 0
        labels = frame.left_labels
        skin_parts = np.isin(labels, (LABEL_HEAD, LABEL_LEFT_HAND, LABEL_RIGHT_HAND))
        assert mask.sum() > 100
        assert (mask & ~skin_parts).sum() < 0.02 * mask.sum()
        for hand in (LABEL_LEFT_HAND, LABEL_RIGHT_HAND):
            visible = labels == hand
            assert (mask & visible).sum() > 0.5 * visible.sum()
