"""Property-based fuzzing of the core entry points (hypothesis).

Whatever the input, each entry point either returns a correct, finite result or raises its one
documented error:

* ``image_to_array`` / ``array_to_image``: an array equal to an independent decoding of the
  bytes, or ImageConversionError;
* ``AttentionProcessor.process``: finite 3D points (or None), or InputError, on random and
  degenerate images and on perturbed frames of a real face (so every stage runs);
* ``PosePipeline.process`` and ``PointFramePairer.add``: finite joint states and stamps in
  order, or ValueError (the solver itself: test_pose_solver_properties.py);
* ``parse_bvh`` on mutated real and minimal files and random text: a BvhClip, or ValueError;
* ``calibration_from_dict`` / ``load_camera_info`` and ``load_body_model`` on mutated YAML: a
  calibration (body model), or ValueError.

Profiles: ``ci`` (default, the whole file in well under a minute) and ``long``, 20 times the
examples: ``MOCAP_FUZZ=long .venv/bin/pytest test/test_fuzz.py``.
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from bvh_samples import MINIMAL_BVH
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mocap_ros.config_paths import config_path

FACTOR = 20 if os.environ.get('MOCAP_FUZZ', '') == 'long' else 1
settings.register_profile(
    'ci', deadline=None, print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                           HealthCheck.function_scoped_fixture])
settings.register_profile('long', settings.get_profile('ci'))
PROFILE = settings.get_profile('long' if FACTOR > 1 else 'ci')


def fuzz(examples: int) -> settings:
    """This file's settings with ``examples`` examples in CI (x20 in the long run)."""
    return settings(PROFILE, max_examples=examples * FACTOR)


# -- message conversion ----------------------------------------------------------------------

ENCODING_NAMES = ['mono8', 'bgr8', 'rgb8', 'mono16', '16UC1', '32FC1', 'yuv422', 'bayer_rggb8',
                  '', '8UC3', 'MONO8']


def reference_decode(encoding: str, width: int, height: int, step: int, data: bytes,
                     bigendian: bool) -> np.ndarray:
    """Decode row by row with plain Python slicing (what image_to_array must agree with)."""
    from mocap_ros.ros.image_conversion import ENCODINGS

    dtype, channels = ENCODINGS[encoding]
    dt = np.dtype(dtype).newbyteorder('>' if bigendian else '<')
    row_bytes = width * channels * dt.itemsize
    rows = [np.frombuffer(data[r * step: r * step + row_bytes], dtype=dt) for r in range(height)]
    out = np.stack(rows).astype(np.dtype(dtype))
    return out.reshape(height, width, channels) if channels > 1 else out.reshape(height, width)


@fuzz(300)
@given(encoding=st.sampled_from(ENCODING_NAMES), width=st.integers(0, 12),
       height=st.integers(0, 12), step_extra=st.integers(-8, 16),
       data_extra=st.integers(-40, 40), bigendian=st.booleans(), seed=st.integers(0, 2**16))
def test_image_to_array_is_correct_or_raises(encoding: str, width: int, height: int,
                                             step_extra: int, data_extra: int, bigendian: bool,
                                             seed: int) -> None:
    from sensor_msgs.msg import Image

    from mocap_ros.ros.image_conversion import ENCODINGS, ImageConversionError, image_to_array

    dtype, channels = ENCODINGS.get(encoding, (np.uint8, 1))
    step = max(0, width * channels * np.dtype(dtype).itemsize + step_extra)
    size = max(0, step * height + data_extra)
    data = np.random.default_rng(seed).integers(0, 256, size, dtype=np.uint8).tobytes()
    msg = Image(encoding=encoding, width=width, height=height, step=step,
                is_bigendian=bigendian, data=data)
    try:
        array = image_to_array(msg)
    except ImageConversionError:
        valid = (encoding in ENCODINGS and width > 0 and height > 0
                 and step >= width * channels * np.dtype(dtype).itemsize
                 and size >= step * height)
        assert not valid, 'a valid image was refused'
        return
    assert encoding in ENCODINGS
    expected = reference_decode(encoding, width, height, step, data, bigendian)
    assert array.dtype == expected.dtype and array.shape == expected.shape
    np.testing.assert_array_equal(array, expected)


@fuzz(150)
@given(encoding=st.sampled_from(['mono8', 'bgr8', 'rgb8', 'mono16', '16UC1', '32FC1']),
       width=st.integers(1, 9), height=st.integers(1, 9), seed=st.integers(0, 2**16),
       transpose=st.booleans())
def test_array_to_image_round_trip(encoding: str, width: int, height: int, seed: int,
                                   transpose: bool) -> None:
    from builtin_interfaces.msg import Time

    from mocap_ros.ros.image_conversion import ENCODINGS, array_to_image, image_to_array

    dtype, channels = ENCODINGS[encoding]
    shape = (height, width, channels) if channels > 1 else (height, width)
    raw = np.random.default_rng(seed).integers(0, 256, int(np.prod(shape)) * np.dtype(
        dtype).itemsize, dtype=np.uint8)
    array = raw.view(dtype).reshape(shape)
    if transpose:  # a non-contiguous view
        array = np.swapaxes(np.swapaxes(array, 0, 1).copy(), 0, 1)
    msg = array_to_image(array, encoding, Time(), 'f')
    back = image_to_array(msg)
    np.testing.assert_array_equal(back.view(np.uint8), np.ascontiguousarray(array).view(
        np.uint8))


@fuzz(100)
@given(dtype=st.sampled_from([np.uint8, np.uint16, np.float32, np.float64, np.int8]),
       ndim=st.integers(1, 4), encoding=st.sampled_from(ENCODING_NAMES))
def test_array_to_image_refuses_what_does_not_fit(dtype: Any, ndim: int, encoding: str) -> None:
    from builtin_interfaces.msg import Time

    from mocap_ros.ros.image_conversion import ImageConversionError, array_to_image

    array = np.zeros((3,) * ndim, dtype=dtype)
    try:
        msg = array_to_image(array, encoding, Time(), 'f')
    except ImageConversionError:
        return
    assert msg.height == 3 and msg.width == 3 and msg.encoding == encoding


# -- attention -------------------------------------------------------------------------------


def _finite_or_none(point: Any) -> bool:
    return point is None or bool(np.all(np.isfinite(point.as_array())))


def _check_result(result: Any) -> None:
    for point in (result.head, result.left_hand, result.right_hand):
        assert _finite_or_none(point)
    assert result.face_disparity is None or np.isfinite(result.face_disparity)


SPECIAL_FLOATS = st.sampled_from([np.nan, np.inf, -np.inf, 0.0, -1.0, 1e30, -1e30, 1e-30])
camera_strategy = st.builds(
    lambda f, fy, cx, cy, t: (f, fy, cx, cy, t),
    st.floats(1.0, 2000.0), st.floats(1.0, 2000.0), st.floats(-50.0, 400.0),
    st.floats(-50.0, 400.0), st.floats(0.001, 2.0))


@st.composite
def attention_inputs(draw: Any) -> tuple[Any, ...]:
    height, width = draw(st.integers(1, 48)), draw(st.integers(1, 48))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    colour = draw(st.booleans())
    left_kind = draw(st.sampled_from(['random', 'zeros', 'constant', 'wrong_dtype',
                                      'wrong_shape']))
    shape = (height, width, 3) if colour else (height, width)
    left: np.ndarray = rng.integers(0, 256, shape, dtype=np.uint8)
    if left_kind == 'zeros':
        left[:] = 0
    elif left_kind == 'constant':
        left[:] = draw(st.integers(0, 255))
    elif left_kind == 'wrong_dtype':
        left = left.astype(np.float32)
    elif left_kind == 'wrong_shape':
        left = rng.integers(0, 256, (height, width, 4), dtype=np.uint8)
    disparity = rng.uniform(-5.0, 80.0, (height, width)).astype(np.float32)
    disparity_kind = draw(st.sampled_from(['random', 'special', 'all_nan', 'zeros',
                                           'mismatch', 'float64']))
    if disparity_kind == 'special':
        mask = rng.random((height, width)) < 0.3
        disparity[mask] = draw(SPECIAL_FLOATS)
    elif disparity_kind == 'all_nan':
        disparity[:] = np.nan
    elif disparity_kind == 'zeros':
        disparity[:] = 0.0
    elif disparity_kind == 'mismatch':
        disparity = disparity[: max(1, height - 1), :].copy()
    elif disparity_kind == 'float64':
        disparity = disparity.astype(np.float64)
    if draw(st.booleans()):
        confidence: np.ndarray = rng.integers(0, 256, (height, width), dtype=np.uint8)
    else:
        confidence = rng.uniform(-0.5, 1.5, (height, width)).astype(np.float32)
        if draw(st.booleans()):
            confidence[rng.random((height, width)) < 0.2] = np.nan
    min_disparity = draw(st.one_of(st.none(), st.floats(allow_nan=True, allow_infinity=True),
                                   st.floats(-5.0, 50.0)))
    return left, disparity, confidence, draw(camera_strategy), min_disparity


@lru_cache(maxsize=1)
def _processor() -> Any:
    from mocap_ros.core.attention import AttentionParams, AttentionProcessor

    return AttentionProcessor(AttentionParams())  # state carries over between examples


@fuzz(250)
@given(inputs=attention_inputs())
def test_attention_on_random_images(inputs: tuple[Any, ...]) -> None:
    from mocap_ros.core.attention import InputError
    from mocap_ros.core.triangulation import StereoCamera

    left, disparity, confidence, (f, fy, cx, cy, t), min_disparity = inputs
    camera = StereoCamera(fx=f, fy=fy, cx=cx, cy=cy, baseline_m=t)
    try:
        result = _processor().process(left, disparity, confidence, camera, min_disparity)
    except InputError:
        return
    _check_result(result)


@lru_cache(maxsize=3)
def _scene(seed: int) -> Any:
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from attention_scene import make_scene

    return make_scene(seed=seed)


@fuzz(40)
@given(seed=st.integers(0, 2), noise_seed=st.integers(0, 2**16),
       invalid_fraction=st.floats(0.0, 1.0), disparity_scale=st.floats(0.2, 3.0),
       offset=st.floats(-20.0, 20.0), brightness=st.integers(-120, 120),
       crop=st.integers(0, 120), frames=st.integers(1, 3))
def test_attention_on_perturbed_real_frames(seed: int, noise_seed: int,
                                            invalid_fraction: float, disparity_scale: float,
                                            offset: float, brightness: int, crop: int,
                                            frames: int) -> None:
    """A real face, so that the silhouette, skin, hands and 3D stages all run."""
    from mocap_ros.core.attention import AttentionParams, AttentionProcessor, InputError

    scene = _scene(seed)
    rng = np.random.default_rng(noise_seed)
    processor = AttentionProcessor(AttentionParams())
    for _ in range(frames):
        left = np.clip(scene.left.astype(np.int16) + brightness, 0, 255).astype(np.uint8)
        disparity = (scene.disparity * disparity_scale + offset).astype(np.float32)
        disparity[rng.random(disparity.shape) < invalid_fraction] = np.nan
        confidence = scene.confidence.copy()
        if crop:
            left, disparity, confidence = (a[:, crop:].copy() for a in
                                           (left, disparity, confidence))
        try:
            result = processor.process(left, disparity, confidence, scene.camera, 0.0)
        except InputError:
            continue
        _check_result(result)


# -- pose pipeline ---------------------------------------------------------------------------

coordinate = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-3.0, 3.0),
                       st.sampled_from([0.0, -0.0, 1e-300, 1e300]))
camera_point = st.one_of(
    st.tuples(coordinate, coordinate, coordinate).map(lambda t: np.array(t)),
    st.tuples(st.floats(-0.6, 0.6), st.floats(-0.6, 0.8), st.floats(0.5, 3.5)).map(
        lambda t: np.array(t)),
)


def _pipeline() -> Any:
    from mocap_ros.core.pose_pipeline import PosePipeline
    from mocap_ros.ros.params import load_defaults

    return PosePipeline.from_params(_model(), load_defaults('pose_generator'))


@lru_cache(maxsize=1)
def _model() -> Any:
    from mocap_ros.core.body_model import load_body_model

    return load_body_model()


@fuzz(200)
@given(frames=st.lists(st.tuples(
    st.integers(-5, 5), st.one_of(st.none(), camera_point), st.one_of(st.none(), camera_point),
    st.one_of(st.none(), camera_point), st.sampled_from(['cam', 'cam', 'other'])),
    min_size=1, max_size=6),
    scale=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(0.5, 1.4),
                    st.sampled_from([1e-200, 1e-5, 0.25, 2.5, 1e208])))
def test_pose_pipeline_on_random_camera_points(frames: list[tuple[Any, ...]],
                                               scale: float) -> None:
    from mocap_ros.core.pose_pipeline import SCALE_RANGE, PointFrame

    pipeline = _pipeline()  # fresh for each example, so that a failure reproduces
    try:
        pipeline.set_scale(scale)
    except ValueError:
        assert not SCALE_RANGE[0] <= scale <= SCALE_RANGE[1]
    stamp = 1_000_000_000
    for step, head, left, right, hand_frame in frames:
        stamp += step * 33_000_000
        frame = PointFrame(stamp_ns=stamp, frame_id='cam', head=head)
        for side, point in (('left', left), ('right', right)):
            if point is not None:
                frame.hands[side] = point  # type: ignore[index]
                frame.hand_frame_ids[side] = hand_frame  # type: ignore[index]
        try:
            result = pipeline.process(frame)
        except ValueError:
            assert head is None or pipeline.check_point(head) is not None
            continue
        assert np.all(np.isfinite(result.joint_positions))
        assert np.all(np.isfinite(result.root.translation))
        assert np.all(np.isfinite(result.root_quaternion_xyzw))


@fuzz(200)
@given(events=st.lists(st.tuples(
    st.sampled_from(['head', 'left', 'right']), st.integers(0, 8),
    st.floats(0.0, 0.2)), max_size=40), timeout=st.floats(0.0, 0.1))
def test_point_pairer_emits_each_stamp_once_in_order(events: list[tuple[Any, ...]],
                                                     timeout: float) -> None:
    from mocap_ros.core.pose_pipeline import PointFramePairer

    pairer = PointFramePairer(timeout, max_pending=5)
    now = 0.0
    emitted: list[int] = []
    for stream, stamp, dt in events:
        now += dt
        frames, _ = pairer.add(stream, stamp, np.zeros(3), 'cam', now)
        emitted += [f.stamp_ns for f in frames]
        assert all(f.head is not None for f in frames)
    emitted += [f.stamp_ns for f in pairer.poll(now + 10.0)]
    assert emitted == sorted(set(emitted))


# -- BVH -------------------------------------------------------------------------------------

BVH_WORDS = ['HIERARCHY', 'ROOT', 'JOINT', 'End', 'Site', 'OFFSET', 'CHANNELS', 'MOTION',
             'Frames:', 'Frame', 'Time:', '{', '}', 'nan', 'inf', '-1', '0', '1e400', '3',
             'Xrotation', 'Zposition', '\n', ' ']


def short_clip(text: str, frames: int = 5) -> str:
    """The hierarchy of a real file with its first ``frames`` frames."""
    head, _, motion = text.partition('MOTION')
    rows = [line for line in motion.splitlines()[3:] if line.strip()][:frames]
    return f'{head}MOTION\nFrames: {len(rows)}\nFrame Time: 0.0083333\n' + '\n'.join(rows)


@st.composite
def mutated(draw: Any, base: str) -> str:
    text = base
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(['delete', 'insert', 'word', 'truncate', 'duplicate',
                                   'replace_number']))
        i = draw(st.integers(0, len(text)))
        j = draw(st.integers(i, min(len(text), i + 40)))
        if op == 'delete':
            text = text[:i] + text[j:]
        elif op == 'insert':
            text = text[:i] + draw(st.text(max_size=10)) + text[i:]
        elif op == 'word':
            text = text[:i] + draw(st.sampled_from(BVH_WORDS)) + text[j:]
        elif op == 'truncate':
            text = text[:i]
        elif op == 'duplicate':
            text = text[:j] + text[i:j] + text[j:]
        else:
            text = text.replace(draw(st.sampled_from(['0.0', '10.0', '6', '3', '2', '5.0'])),
                                draw(st.sampled_from(['x', '-3', 'nan', '1e999', '', '0'])), 1)
    return text


def _parse_or_value_error(text: str) -> None:
    from mocap_ros.core.bvh import BvhClip, parse_bvh

    try:
        clip = parse_bvh(text)
    except ValueError:
        return
    assert isinstance(clip, BvhClip)
    assert np.all(np.isfinite(clip.motion)) and clip.frame_time > 0


@fuzz(300)
@given(text=mutated(MINIMAL_BVH))
def test_bvh_mutated_minimal(text: str) -> None:
    _parse_or_value_error(text)


@fuzz(150)
@given(text=st.one_of(st.text(max_size=200),
                      st.lists(st.sampled_from(BVH_WORDS), max_size=60).map(' '.join)))
def test_bvh_random_text(text: str) -> None:
    _parse_or_value_error(text)


@pytest.fixture(scope='module')
def real_bvh(shared_mocap_dir: Path) -> str:
    files = sorted(shared_mocap_dir.glob('*.bvh'))
    if not files:
        pytest.skip(f'no BVH file in {shared_mocap_dir}')
    return short_clip(files[0].read_text(encoding='utf-8'))


@fuzz(100)
@given(data=st.data())
def test_bvh_mutated_real_file(real_bvh: str, data: Any) -> None:
    _parse_or_value_error(real_bvh)  # unmutated it parses
    _parse_or_value_error(data.draw(mutated(real_bvh)))


# -- calibration and body model YAML ---------------------------------------------------------

yaml_value = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
              st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8)),
    lambda children: st.one_of(st.lists(children, max_size=12),
                               st.dictionaries(st.text(max_size=6), children, max_size=4)),
    max_leaves=20)


@st.composite
def mutated_mapping(draw: Any, base: dict[str, Any]) -> Any:
    """``base`` with a few values replaced, keys deleted or nested values changed."""
    data = yaml.safe_load(yaml.safe_dump(base))
    for _ in range(draw(st.integers(1, 3))):
        node = data
        path = []
        while isinstance(node, (dict, list)) and node and draw(st.booleans()):
            key = draw(st.sampled_from(sorted(node)) if isinstance(node, dict)
                       else st.integers(0, len(node) - 1))
            path.append((node, key))
            node = node[key]
        if not path:
            key = draw(st.sampled_from(sorted(data)))
            path.append((data, key))
        parent, key = path[-1]
        if isinstance(parent, dict) and draw(st.booleans()):
            del parent[key]
        else:
            parent[key] = draw(yaml_value)
    return data


CAMERA_INFO = yaml.safe_load(config_path('stereo_left.yaml').read_text(encoding='utf-8'))
BODY_MODEL = yaml.safe_load(config_path('body_model.yaml').read_text(encoding='utf-8'))


@fuzz(300)
@given(data=mutated_mapping(CAMERA_INFO))
def test_calibration_from_mutated_dict(data: Any) -> None:
    from mocap_ros.core.camera_info import CameraCalibration, calibration_from_dict

    try:
        calibration = calibration_from_dict(data)
        calibration.validate()
    except ValueError:
        return
    assert isinstance(calibration, CameraCalibration)


@fuzz(150)
@given(text=mutated(config_path('stereo_left.yaml').read_text(encoding='utf-8')))
def test_load_camera_info_mutated_yaml(tmp_path_factory: pytest.TempPathFactory,
                                       text: str) -> None:
    from mocap_ros.core.camera_info import CameraCalibration, load_camera_info

    path = tmp_path_factory.mktemp('cal') / 'info.yaml'
    path.write_text(text, encoding='utf-8', errors='surrogatepass')
    try:
        calibration = load_camera_info(path)
    except ValueError:
        return
    assert isinstance(calibration, CameraCalibration)


@fuzz(150)
@given(data=mutated_mapping(BODY_MODEL))
def test_body_model_from_mutated_dict(data: Any) -> None:
    from mocap_ros.core.body_model import BodyModel, body_model_from_dict

    try:
        model = body_model_from_dict(data)
    except ValueError:
        return
    assert isinstance(model, BodyModel)
