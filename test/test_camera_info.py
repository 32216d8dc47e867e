"""camera_info YAML read/write, stereo validation, scaling, and the CameraInfo message."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from mocap_ros.config_paths import config_path
from mocap_ros.core.camera_info import (
    CameraCalibration,
    StereoCalibration,
    calibration_to_dict,
    ideal_stereo,
    load_camera_info,
    load_stereo_calibration,
    save_camera_info,
)


def default_rig() -> StereoCalibration:
    return load_stereo_calibration(config_path('stereo_left.yaml'),
                                   config_path('stereo_right.yaml'))


def test_default_config_is_the_agreed_synthetic_rig() -> None:
    rig = default_rig()
    assert rig.size == (320, 240)
    for camera, name in ((rig.left, 'stereo_left'), (rig.right, 'stereo_right')):
        assert camera.camera_name == name
        assert camera.distortion_model == 'plumb_bob'
        np.testing.assert_array_equal(camera.K, [[300, 0, 159.5], [0, 300, 119.5], [0, 0, 1]])
        np.testing.assert_array_equal(camera.D, np.zeros(5))
        np.testing.assert_array_equal(camera.R, np.eye(3))
        assert camera.is_rectified
    assert rig.right.P[0, 3] == -36.0
    assert rig.baseline_m == pytest.approx(0.12)
    assert rig.focal_px == 300.0
    assert rig == ideal_stereo(320, 240, 300.0, 0.12)


def test_yaml_round_trip_and_standard_keys(tmp_path: Path) -> None:
    rig = default_rig()
    camera = replace(rig.left, D=np.array([-0.2, 0.05, 0.001, -0.002, 0.01]))
    path = tmp_path / 'sub' / 'cam.yaml'
    save_camera_info(camera, path)
    data = yaml.safe_load(path.read_text())
    assert list(data) == ['image_width', 'image_height', 'camera_name', 'camera_matrix',
                          'distortion_model', 'distortion_coefficients', 'rectification_matrix',
                          'projection_matrix']
    assert data['camera_matrix']['rows'] == 3 and data['projection_matrix']['cols'] == 4
    assert load_camera_info(path) == camera


def _write(tmp_path: Path, name: str, data: dict) -> Path:  # type: ignore[type-arg]
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize('mutate, message', [
    (lambda d: d['camera_matrix'].update(data=[0.0] * 9), 'uncalibrated'),
    (lambda d: d['projection_matrix'].update(data=[0.0] * 12), 'uncalibrated'),
    (lambda d: d.pop('camera_matrix'), 'camera_matrix'),
    (lambda d: d['camera_matrix'].update(rows=2), 'camera_matrix'),
    (lambda d: d['distortion_coefficients'].update(data=[0.0] * 3, cols=3), 'coefficients'),
    (lambda d: d.update(distortion_model='fancy'), 'distortion model'),
    (lambda d: d['rectification_matrix'].update(data=[2.0, 0, 0, 0, 1, 0, 0, 0, 1]),
     'rotation'),
    (lambda d: d.update(image_width=0), 'size'),
    (lambda d: d['camera_matrix'].update(data=[300, 0, 5000, 0, 300, 119.5, 0, 0, 1]),
     'principal point'),
])
def test_invalid_camera_info_is_a_clear_value_error(tmp_path: Path, mutate, message) -> None:  # type: ignore[no-untyped-def]
    data = calibration_to_dict(default_rig().left)
    mutate(data)
    with pytest.raises(ValueError, match=message):
        load_camera_info(_write(tmp_path, 'bad.yaml', data))


def test_missing_and_malformed_files(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match='cannot read'):
        load_camera_info(tmp_path / 'nope.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('image_width: [1, 2\n')
    with pytest.raises(ValueError, match='cannot read'):
        load_camera_info(bad)
    bad.write_text('- just a list\n')
    with pytest.raises(ValueError, match='not a mapping'):
        load_camera_info(bad)
    # One line, naming the file, for an image given in place of the YAML and for the
    # FileStorage files OpenCV's own calibration samples write.
    bad.write_bytes(b'\xff\xd8\xff\xe0 a JPEG')
    with pytest.raises(ValueError, match=r'bad\.yaml: not a YAML text file'):
        load_camera_info(bad)
    bad.write_text('%YAML:1.0\n---\nM1: !!opencv-matrix\n   rows: 3\n')
    with pytest.raises(ValueError, match='an OpenCV FileStorage file'):
        load_camera_info(bad)
    bad.write_text('<?xml version="1.0"?>\n<opencv_storage>\n<M1 type_id="opencv-matrix">'
                   '</M1>\n</opencv_storage>\n')
    with pytest.raises(ValueError, match='an OpenCV FileStorage XML file'):  # "not a mapping"
        load_camera_info(bad)
    bad.write_text('image_width: [1, 2\n')
    with pytest.raises(ValueError) as raised:
        load_camera_info(bad)
    assert '\n' not in str(raised.value)


def test_inconsistent_stereo_pairs() -> None:
    rig = default_rig()
    with pytest.raises(ValueError, match='sizes differ'):
        StereoCalibration(rig.left, rig.right.scaled(640, 480)).validate()
    wrong_side = rig.right.P.copy()
    wrong_side[0, 3] = 36.0
    with pytest.raises(ValueError, match=r'negative .*: the left and right cameras swapped'):
        StereoCalibration(rig.left, replace(rig.right, P=wrong_side)).validate()
    # The two files given the other way round.
    with pytest.raises(ValueError, match=r'Tx = Ty = 0 .*\(the left and right files swapped'):
        StereoCalibration(rig.right, rig.left).validate()
    other_focal = rig.right.P.copy()
    other_focal[0, 0] = other_focal[1, 1] = 310.0
    with pytest.raises(ValueError, match='not one rectified pair'):
        StereoCalibration(rig.left, replace(rig.right, P=other_focal)).validate()
    vertical = rig.right.P.copy()
    vertical[1, 3] = -36.0
    with pytest.raises(ValueError, match='vertical'):
        StereoCalibration(rig.left, replace(rig.right, P=vertical)).validate()


def test_scaling_keeps_pixel_centre_convention() -> None:
    big = default_rig().scaled(640, 480)
    big.validate()
    assert big.left.K[0, 0] == 600.0 and big.left.K[0, 2] == 319.5 and big.left.K[1, 2] == 239.5
    assert big.right.P[0, 3] == -72.0
    assert big.baseline_m == pytest.approx(0.12)
    assert big == ideal_stereo(640, 480, 600.0, 0.12)
    with pytest.raises(ValueError, match='aspect'):
        default_rig().left.scaled(640, 240)


def test_camera_info_message_round_trip() -> None:
    from builtin_interfaces.msg import Time

    from mocap_ros.ros.camera_info_msg import (
        calibration_to_msg,
        msg_to_calibration,
        msgs_to_stereo,
    )

    rig = default_rig()
    left = calibration_to_msg(rig.left, Time(sec=5, nanosec=7), 'stereo_left_optical_frame')
    right = calibration_to_msg(rig.right, Time(sec=5, nanosec=7), 'stereo_right_optical_frame')
    assert left.header.frame_id == 'stereo_left_optical_frame'
    assert left.header.stamp.sec == 5 and left.width == 320 and len(left.p) == 12
    assert msgs_to_stereo(left, right) == rig
    empty = calibration_to_msg(rig.left, Time(), 'x')
    empty.k = [0.0] * 9
    with pytest.raises(ValueError, match='uncalibrated'):
        msg_to_calibration(empty)
    with pytest.raises(ValueError):
        msgs_to_stereo(right, left)


def _distorted_rig_left() -> CameraCalibration:
    """A left camera whose maps are not the identity (rotated R), for map comparisons."""
    import cv2

    rotation, _ = cv2.Rodrigues(np.array([0.0, np.radians(2.0), 0.0]))
    return replace(default_rig().left, R=rotation)


@pytest.mark.parametrize('model, zeros', [('plumb_bob', 5), ('rational_polynomial', 8),
                                          ('equidistant', 4)])
def test_an_empty_distortion_vector_means_no_distortion(model: str, zeros: int) -> None:
    """As in image_geometry: drivers of rectified streams publish D = [] (here with R != I)."""
    from mocap_ros.core.rectification import StereoRectifier

    base = _distorted_rig_left()
    empty = replace(base, distortion_model=model, D=np.zeros(0))
    empty.validate()
    right = default_rig().right
    with_zeros = StereoRectifier(StereoCalibration(replace(empty, D=np.zeros(zeros)), right))
    with_empty = StereoRectifier(StereoCalibration(empty, right))
    image = np.random.default_rng(0).integers(0, 256, (base.height, base.width), np.uint8)
    rectified = with_empty.rectify_left(image)
    assert not np.array_equal(rectified, image)  # R is not the identity: maps were built
    np.testing.assert_array_equal(rectified, with_zeros.rectify_left(image))


def test_plumb_bob_takes_every_coefficient_count_opencv_reads() -> None:
    """Some drivers name 8 rational coefficients plumb_bob; OpenCV (and image_geometry) go by
    the count, so the result is that of rational_polynomial."""
    from mocap_ros.core.rectification import StereoRectifier

    coefficients = np.array([-0.2, 0.05, 0.001, -0.002, 0.01, 0.1, -0.05, 0.02])
    right = default_rig().right
    images = {}
    for model in ('plumb_bob', 'rational_polynomial'):
        camera = replace(_distorted_rig_left(), distortion_model=model, D=coefficients)
        camera.validate()
        image = np.random.default_rng(1).integers(0, 256, (camera.height, camera.width),
                                                  np.uint8)
        images[model] = StereoRectifier(StereoCalibration(camera, right)).rectify_left(image)
    np.testing.assert_array_equal(images['plumb_bob'], images['rational_polynomial'])
    for count, model in ((3, 'plumb_bob'), (5, 'equidistant')):
        with pytest.raises(ValueError, match='coefficients, got'):
            replace(default_rig().left, distortion_model=model, D=np.zeros(count)).validate()


def test_fisheye_is_read_as_equidistant(tmp_path: Path) -> None:
    """Kalibr and some camera SDKs write ``fisheye`` for the model ROS calls equidistant."""
    from mocap_ros.core.camera_info import calibration_from_fields

    left = default_rig().left
    data = calibration_to_dict(left)
    data['distortion_model'] = 'fisheye'
    data['distortion_coefficients'].update(data=[0.01, -0.02, 0.0, 0.0], cols=4)
    loaded = load_camera_info(_write(tmp_path, 'fisheye.yaml', data))
    assert loaded.distortion_model == 'equidistant'
    fields = calibration_from_fields(left.width, left.height, 'cam', 'fisheye', [0.0] * 4,
                                     left.K.reshape(-1), left.R.reshape(-1), left.P.reshape(-1))
    fields.validate()
    assert fields.distortion_model == 'equidistant'


def test_a_yaml_file_with_no_distortion_coefficients_loads(tmp_path: Path) -> None:
    data = calibration_to_dict(default_rig().left)
    data['distortion_coefficients'].update(data=[], cols=0)
    camera = load_camera_info(_write(tmp_path, 'rectified.yaml', data))
    assert camera.D.size == 0 and camera.is_rectified


def test_camera_info_urls_resolve_as_camera_info_manager_reads_local_ones(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from mocap_ros.config_paths import resolve_url

    own = config_path('stereo_left.yaml')
    assert resolve_url('', 'stereo_left.yaml') == own
    assert resolve_url('package://mocap_ros/config/stereo_left.yaml', 'x') == own
    assert resolve_url(f'file://{own}', 'x') == own
    assert resolve_url(str(tmp_path / 'cam.yaml'), 'x') == tmp_path / 'cam.yaml'
    # Another package, found through the ament index of AMENT_PREFIX_PATH.
    prefix = tmp_path / 'install'
    (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages').mkdir(parents=True)
    (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'my_rig').touch()
    (prefix / 'share' / 'my_rig' / 'calibration').mkdir(parents=True)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(prefix))
    assert resolve_url('package://my_rig/calibration/left.yaml', 'x') == (
        prefix / 'share' / 'my_rig' / 'calibration' / 'left.yaml')
    for url, message in (('package://no_such_package/left.yaml', "package 'no_such_package'"),
                         ('package://my_rig', 'is not package://<package>/<path>'),
                         ('http://example.org/left.yaml', 'only paths, file://')):
        with pytest.raises(ValueError, match=message):
            resolve_url(url, 'x')


def _fields(camera: CameraCalibration) -> tuple:  # type: ignore[type-arg]
    return (camera.width, camera.height, 'cam', camera.distortion_model, camera.D.ravel(),
            camera.K.ravel(), camera.R.ravel(), camera.P.ravel())


def test_a_binned_region_of_interest_rectifies_as_the_same_part_of_the_full_image() -> None:
    """A driver delivering pixels 2x2-binned from a region of the sensor (its camera_info
    says so in binning and roi): rectifying that image with the reduced calibration gives the
    same region, binned, of the full image rectified with the full calibration."""
    import cv2

    from mocap_ros.core.camera_info import calibration_from_fields
    from mocap_ros.core.rectification import StereoRectifier

    rig = default_rig()
    full = replace(rig.left.scaled(640, 480), D=np.array([-0.1, 0.02, 0.0, 0.0, 0.0]))
    full = replace(full, R=_distorted_rig_left().R)
    right = rig.right.scaled(640, 480)
    rng = np.random.default_rng(3)
    image = cv2.GaussianBlur(rng.integers(0, 256, (480, 640), np.uint8), (0, 0), 4.0)
    image = cv2.normalize(image, None, 0, 255, cv2.NORM_MINMAX)
    full_rect = StereoRectifier(StereoCalibration(full, right)).rectify_left(image)
    x, y, width, height = 96, 64, 480, 352

    def part(of: np.ndarray) -> np.ndarray:
        return cv2.resize(of[y:y + height, x:x + width], (width // 2, height // 2),
                          interpolation=cv2.INTER_AREA)

    reduced = calibration_from_fields(*_fields(full), 2, 2, (x, y, width, height))
    assert (reduced.width, reduced.height) == (240, 176)
    reduced_right = calibration_from_fields(*_fields(right), 2, 2, (x, y, width, height))
    rect = StereoRectifier(StereoCalibration(reduced, reduced_right)).rectify_left(part(image))
    inner = (slice(12, -12), slice(12, -12))
    error = np.abs(rect.astype(int) - part(full_rect))[inner].mean()
    assert error < 2.0
    # Ignoring the ROI offset would misplace it by tens of pixels.
    unshifted = calibration_from_fields(*_fields(full), 2, 2)
    wrong = StereoRectifier(StereoCalibration(
        replace(unshifted, width=240, height=176),
        replace(calibration_from_fields(*_fields(right), 2, 2), width=240, height=176)),
    ).rectify_left(part(image))
    assert np.abs(wrong.astype(int) - part(full_rect))[inner].mean() > 4 * error
    with pytest.raises(ValueError, match=r'roi .* is not inside'):
        calibration_from_fields(*_fields(full), 1, 1, (600, 0, 100, 480))


def test_the_attention_node_reads_the_delivered_image_from_a_binned_camera_info() -> None:
    from sensor_msgs.msg import CameraInfo
    from stereo_msgs.msg import DisparityImage

    from mocap_ros.nodes.attention import camera_from_messages

    info = CameraInfo(width=640, height=480, binning_x=2, binning_y=2)
    info.p = [600.0, 0.0, 330.0, 0.0, 0.0, 602.0, 250.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    info.roi.x_offset, info.roi.y_offset, info.roi.width, info.roi.height = 10, 20, 600, 440
    disparity = DisparityImage(f=300.0, t=0.12)  # the disparity node's, of the same image
    camera = camera_from_messages(disparity, info)
    assert (camera.fx, camera.fy, camera.cx, camera.cy) == (300.0, 301.0, 160.0, 115.0)
    plain = camera_from_messages(disparity, CameraInfo(p=info.p))
    assert (plain.fy, plain.cx, plain.cy) == (602.0, 330.0, 250.0)
    # The delivered image is the ROI binned: 300x220.
    assert camera_from_messages(disparity, info, (300, 220)) == camera


def test_the_attention_node_refuses_a_camera_info_of_another_image() -> None:
    from sensor_msgs.msg import CameraInfo
    from stereo_msgs.msg import DisparityImage

    from mocap_ros.nodes.attention import InputError, camera_from_messages
    from mocap_ros.ros.camera_info_msg import msg_to_calibration

    disparity = DisparityImage(f=300.0, t=0.12)
    p = [300.0, 0.0, 160.0, 0.0, 0.0, 300.0, 120.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    assert camera_from_messages(disparity, CameraInfo(width=320, height=240, p=p), (320, 240))
    with pytest.raises(InputError, match='describes a 640x480 image, the disparity is 320x240'):
        camera_from_messages(disparity, CameraInfo(width=640, height=480, p=p), (320, 240))
    binned = CameraInfo(width=320, height=240, binning_x=2, binning_y=2, p=p)
    with pytest.raises(InputError, match='a 160x120 image after its binning'):
        camera_from_messages(disparity, binned, (320, 240))
    outside = CameraInfo(width=320, height=240, p=p)
    outside.roi.x_offset, outside.roi.width, outside.roi.height = 5000, 10, 10
    with pytest.raises(InputError, match=r'roi \(5000, 0, 10, 10\) is not inside the 320x240'):
        camera_from_messages(disparity, outside, (10, 10))
    # An offset without a size: the disparity node refused it (core) and attention took it
    # for the whole sensor shifted by the offset; both refuse it now.
    offset_only = CameraInfo(width=320, height=240, p=p)
    offset_only.roi.x_offset = 10
    with pytest.raises(InputError, match=r'roi \(10, 0, 0, 0\) is not inside'):
        camera_from_messages(disparity, offset_only, (320, 240))
    with pytest.raises(ValueError, match=r'roi \(10, 0, 0, 0\) is not inside'):
        msg_to_calibration(offset_only)
