"""Frame sources: image folders, video files, rosbag2 (sqlite3 and MCAP), camera, synthetic."""

from __future__ import annotations

import itertools
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from mocap_ros.core.bag_source import BagSource, bag_image_to_array
from mocap_ros.core.camera_info import ideal_stereo
from mocap_ros.core.stereo_sources import (
    CameraSource,
    FrameError,
    ImageFolderSource,
    SourceError,
    VideoSource,
    split_side_by_side,
)

WIDTH, HEIGHT = 64, 48
START_NS = 1_700_000_000_000_000_000
PERIOD_NS = 50_000_000


def pair_images(index: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(index)
    left = rng.integers(0, 255, (HEIGHT, WIDTH, 3), dtype=np.uint8)
    return left, np.roll(left, -4, axis=1)


def write_folder(folder: Path, count: int, layout: str = 'flat') -> None:
    for i in range(count):
        left, right = pair_images(i)
        if layout == 'flat':
            paths = (folder / f'left{i:02d}.png', folder / f'right{i:02d}.png')
        else:
            paths = (folder / 'left' / f'{i:02d}.png', folder / 'right' / f'{i:02d}.png')
        for path, image in zip(paths, (left, right), strict=True):
            path.parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(path), image)


def test_image_folder_flat_and_subfolders(tmp_path: Path) -> None:
    write_folder(tmp_path / 'flat', 3)
    write_folder(tmp_path / 'sub', 3, layout='sub')
    for folder, patterns in ((tmp_path / 'flat', ('left*.png', 'right*.png')),
                             (tmp_path / 'sub', ('left/*.png', 'right/*.png'))):
        source = ImageFolderSource(folder, *patterns, rate_hz=15.0)
        assert source.rate_hz == 15.0 and source.finite
        frames = list(source)
        assert len(frames) == 3
        for i, frame in enumerate(frames):
            np.testing.assert_array_equal(frame.left, pair_images(i)[0])
            np.testing.assert_array_equal(frame.right, pair_images(i)[1])
        stamps = [f.stamp_ns for f in frames]
        assert stamps == sorted(stamps) and frames[0].play_offset_s is None
        assert source.read() is None


@pytest.mark.parametrize('name', ['run [2026-12-24]', 'take*1', 'what?'])
def test_an_image_folder_whose_name_has_glob_characters_is_read_as_named(tmp_path: Path,
                                                                         name: str) -> None:
    # The folder had been part of the glob: `run [2026-12-24]` matched no file, and `take*1`
    # took the files of its neighbour `take11` as well.
    write_folder(tmp_path / name, 2)
    write_folder(tmp_path / 'take11', 3)
    write_folder(tmp_path / 'whatx', 3)
    frames = list(ImageFolderSource(tmp_path / name, 'left*.png', 'right*.png', rate_hz=15.0))
    assert len(frames) == 2
    np.testing.assert_array_equal(frames[1].left, pair_images(1)[0])


def test_a_truncated_jpeg_in_an_image_folder_is_a_skipped_frame(tmp_path: Path) -> None:
    """It had been published with its missing part grey."""
    for side, image in zip(('left', 'right'), pair_images(0), strict=True):
        cv2.imwrite(str(tmp_path / f'{side}0.jpg'), image)
        cv2.imwrite(str(tmp_path / f'{side}1.jpg'), image)
    data = (tmp_path / 'right1.jpg').read_bytes()
    (tmp_path / 'right1.jpg').write_bytes(data[: len(data) // 2])
    source = ImageFolderSource(tmp_path, 'left*', 'right*', 10.0)
    assert source.read() is not None
    with pytest.raises(FrameError, match=r'right1\.jpg is a truncated JPEG'):
        source.read()


def test_image_folder_loop_and_errors(tmp_path: Path) -> None:
    write_folder(tmp_path, 2)
    for cache_bytes in (256 << 20, 0):  # decoded once and kept, or decoded every time
        looping = ImageFolderSource(tmp_path, 'left*', 'right*', rate_hz=10.0, loop=True,
                                    cache_bytes=cache_bytes)
        assert not looping.finite
        for i in range(5):
            frame = looping.read()
            assert frame is not None
            np.testing.assert_array_equal(frame.left, pair_images(i % 2)[0])
    with pytest.raises(SourceError, match='not found'):
        ImageFolderSource(tmp_path / 'missing', 'left*', 'right*', 10.0)
    with pytest.raises(SourceError, match='no images match'):
        ImageFolderSource(tmp_path, 'x*', 'y*', 10.0)
    (tmp_path / 'left99.png').write_bytes(b'not a png')
    with pytest.raises(SourceError, match=r'left images without a right one: left99\.png'):
        ImageFolderSource(tmp_path, 'left*', 'right*', 10.0)
    (tmp_path / 'right99.png').write_bytes(b'not a png either')
    source = ImageFolderSource(tmp_path, 'left*', 'right*', 10.0)
    assert source.read() is not None and source.read() is not None
    with pytest.raises(FrameError, match='cannot decode'):
        source.read()
    assert len(list(ImageFolderSource(tmp_path, 'left*', 'right*', 10.0))) == 2  # skips it


def test_image_folder_pairs_files_by_name_not_by_position(tmp_path: Path) -> None:
    # Pair 2 lost its right image and pair 3 its left one: in sorted order, left04 would go
    # with right03 and so on, a wrong pairing that a calibration cannot tell.
    write_folder(tmp_path, 5)
    (tmp_path / 'right02.png').unlink()
    (tmp_path / 'left03.png').unlink()
    with pytest.raises(SourceError, match=r'left images without a right one: left02\.png; '
                       r'right images without a left one: right03\.png'):
        ImageFolderSource(tmp_path, 'left*', 'right*', 10.0)
    (tmp_path / 'left02.png').unlink()
    (tmp_path / 'right03.png').unlink()
    # Not images, so not counted: the calibration files beside OpenCV's chessboard pairs.
    (tmp_path / 'left_intrinsics.yml').write_text('%YAML:1.0\n')
    (tmp_path / 'right_notes.txt').write_text('notes\n')
    # The key is what the wildcards matched, without the extension: 04.png pairs with 04.jpg.
    left04, right04 = pair_images(4)
    (tmp_path / 'right04.png').unlink()
    cv2.imwrite(str(tmp_path / 'right04.jpg'), right04)
    source = ImageFolderSource(tmp_path, 'left*', 'right*', 10.0)
    assert source.paired_by_name
    assert [Path(p).name for p in source.right_files] == ['right00.png', 'right01.png',
                                                          'right04.jpg']
    frames = list(source)
    np.testing.assert_array_equal(frames[1].right, pair_images(1)[1])
    np.testing.assert_array_equal(frames[2].left, left04)


def test_image_folder_with_no_name_in_common_pairs_equal_lists_in_order(tmp_path: Path) -> None:
    for i in range(3):
        left, right = pair_images(i)
        cv2.imwrite(str(tmp_path / f'cam0_{1000 + i}.png'), left)
        cv2.imwrite(str(tmp_path / f'cam1_{2000 + i}.png'), right)
    source = ImageFolderSource(tmp_path, 'cam0_*', 'cam1_*', 10.0)
    assert not source.paired_by_name
    np.testing.assert_array_equal(list(source)[2].right, pair_images(2)[1])
    cv2.imwrite(str(tmp_path / 'cam1_2999.png'), pair_images(0)[1])
    with pytest.raises(SourceError, match=r'3 left images .* but 4 right ones .* no name in'):
        ImageFolderSource(tmp_path, 'cam0_*', 'cam1_*', 10.0)


def test_image_folder_plays_unpadded_numbers_in_numeric_order(tmp_path: Path) -> None:
    # left1 .. left12: sorted as text, left10-12 would play between left1 and left2.
    for i in range(1, 13):
        left, right = pair_images(i)
        cv2.imwrite(str(tmp_path / f'left{i}.png'), left)
        cv2.imwrite(str(tmp_path / f'right{i}.png'), right)
    source = ImageFolderSource(tmp_path, 'left*.png', 'right*.png', 10.0)
    assert source.pair_names == [f'left{i}.png' for i in range(1, 13)]
    for i, frame in enumerate(source, start=1):
        np.testing.assert_array_equal(frame.right, pair_images(i)[1])
    # The same for lists paired by position, with no name in common.
    for path in tmp_path.glob('right*.png'):
        path.rename(tmp_path / f'cam1_x{path.stem[5:]}.png')
    by_position = ImageFolderSource(tmp_path, 'left*.png', 'cam1_*.png', 10.0)
    assert not by_position.paired_by_name
    for i, frame in enumerate(by_position, start=1):
        np.testing.assert_array_equal(frame.right, pair_images(i)[1])


def test_image_folder_plays_timestamped_names_in_time_order(tmp_path: Path) -> None:
    # Names from time.time(): the digits after the point are a fraction, not a number.
    stamps = ['1703412345.123', '1703412345.45', '1703412345.5', '1703412346.02', '1703412346.1']
    for i, stamp in enumerate(reversed(stamps)):
        left, right = pair_images(i)
        cv2.imwrite(str(tmp_path / f'left_{stamp}.png'), left)
        cv2.imwrite(str(tmp_path / f'right_{stamp}.png'), right)
    source = ImageFolderSource(tmp_path, 'left_*.png', 'right_*.png', 10.0)
    assert source.pair_names == [f'left_{stamp}.png' for stamp in stamps]


def test_image_folder_reads_16_bit_images_scaled_to_8_bits(tmp_path: Path) -> None:
    # As mono16 camera images are read: 255/65535 (a 16-bit BGRA image used to be cast to 8
    # bits modulo 256: noise; then it was refused).
    deep = np.full((HEIGHT, WIDTH), 40_000, np.uint16)
    for name, image in (('mono', deep), ('bgra', np.dstack([deep] * 4))):
        for side in ('left', 'right'):
            cv2.imwrite(str(tmp_path / f'{side}_{name}.png'), image)
    source = ImageFolderSource(tmp_path, 'left_*', 'right_*', 10.0)
    expected = round(40_000 * 255 / 65535)
    for shape in ((HEIGHT, WIDTH, 3), (HEIGHT, WIDTH)):  # bgra_ sorts before mono_
        frame = source.read()
        assert frame is not None and frame.left.dtype == np.uint8
        assert frame.left.shape == shape and int(frame.left.max()) == expected


def test_image_pairs_wildcards_and_ambiguous_names(tmp_path: Path) -> None:
    from mocap_ros.core.image_pairs import pair_image_files

    for name in ('L_a1.png', 'L_b2.png', 'R_a1.png', 'R_b2.png', 'R_c3.png'):
        cv2.imwrite(str(tmp_path / name), np.zeros((4, 4), np.uint8))
    pairs = pair_image_files(tmp_path, 'L_??.png', 'R_[ab]?.png')
    assert [Path(p).name for p in pairs.right] == ['R_a1.png', 'R_b2.png'] and pairs.by_name
    cv2.imwrite(str(tmp_path / 'L_a1.jpg'), np.zeros((4, 4), np.uint8))
    with pytest.raises(ValueError, match=r"L_a1\.jpg and L_a1\.png both match 'L_\*' with 'a1'"):
        pair_image_files(tmp_path, 'L_*', 'R_*')


def test_image_folder_rejects_pairs_of_different_sizes(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / 'left0.png'), np.zeros((48, 64), np.uint8))
    cv2.imwrite(str(tmp_path / 'right0.png'), np.zeros((48, 62), np.uint8))
    with pytest.raises(FrameError, match='differ'):
        ImageFolderSource(tmp_path, 'left*', 'right*', 10.0).read()


def test_side_by_side_split() -> None:
    frame = np.arange(4 * 10, dtype=np.uint8).reshape(4, 10)
    left, right = split_side_by_side(frame)
    np.testing.assert_array_equal(left, frame[:, :5])
    np.testing.assert_array_equal(right, frame[:, 5:])
    with pytest.raises(FrameError, match='odd'):
        split_side_by_side(np.zeros((4, 9), np.uint8))
    with pytest.raises(FrameError, match='empty'):
        split_side_by_side(np.zeros((0, 0), np.uint8))


def write_video(path: Path, frames: list[np.ndarray], fps: float = 12.0) -> None:
    height, width = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), fps, (width, height))
    assert writer.isOpened()
    for frame in frames:
        writer.write(frame)
    writer.release()


def test_video_two_files_and_side_by_side(tmp_path: Path) -> None:
    # Flat frames of distinct brightness survive MJPG compression recognisably.
    pairs = [(np.full((HEIGHT, WIDTH, 3), 30 + 50 * i, np.uint8),
              np.full((HEIGHT, WIDTH, 3), 40 + 50 * i, np.uint8)) for i in range(4)]
    write_video(tmp_path / 'l.avi', [p[0] for p in pairs])
    write_video(tmp_path / 'r.avi', [p[1] for p in pairs])
    write_video(tmp_path / 'sbs.avi', [np.hstack(p) for p in pairs])
    two = VideoSource(str(tmp_path / 'l.avi'), str(tmp_path / 'r.avi'), loop=False)
    assert two.rate_hz == pytest.approx(12.0) and two.finite
    frames = list(two)
    assert len(frames) == 4 and frames[0].left.shape == (HEIGHT, WIDTH, 3)
    for frame, (left, right) in zip(frames, pairs, strict=True):
        assert np.abs(frame.left.astype(int) - left).mean() < 4
        assert np.abs(frame.right.astype(int) - right).mean() < 4
    assert two.end_note == ''
    write_video(tmp_path / 'r_short.avi', [p[1] for p in pairs[:2]])
    short = VideoSource(str(tmp_path / 'l.avi'), str(tmp_path / 'r_short.avi'), loop=False)
    assert len(list(short)) == 2
    assert short.end_note == 'the right video ended after 2 frames, before the left one'
    assert two.warnings == []
    assert short.warnings == ['the left video has 4 frames and the right one 2: pairs are taken '
                              'frame by frame, so only the first 2 of each are played']
    # Looping, the left video's last two frames were never played, without a word.
    looping = VideoSource(str(tmp_path / 'l.avi'), str(tmp_path / 'r_short.avi'), loop=True)
    assert looping.warnings[-1].endswith('only the first 2 of each are played, over and over')
    once = VideoSource(str(tmp_path / 'sbs.avi'), '', loop=False)
    assert len(list(once)) == 4 and once.end_note == ''  # one file: no "left before right"
    write_video(tmp_path / 'r_fast.avi', [p[1] for p in pairs], fps=24.0)
    drifting = VideoSource(str(tmp_path / 'l.avi'), str(tmp_path / 'r_fast.avi'), loop=False)
    assert drifting.warnings == ['the left video is 12 fps and the right one 24 fps: frames '
                                 'are paired one by one, so the pairs drift apart in time; '
                                 'record both at one rate']
    sbs = VideoSource(str(tmp_path / 'sbs.avi'), '', loop=True, rate_hz=5.0)
    assert sbs.rate_hz == 5.0
    looped = [sbs.read() for _ in range(9)]
    assert all(f is not None and f.left.shape == (HEIGHT, WIDTH, 3) for f in looped)
    brightness = [int(f.left.mean() + 0.5) for f in looped]  # type: ignore[union-attr]
    assert brightness[4] == brightness[0] and brightness[8] == brightness[0]  # rewound
    assert abs(looped[1].right.mean() - 90) < 4  # type: ignore[union-attr]
    with pytest.raises(SourceError, match='not found'):
        VideoSource(str(tmp_path / 'none.avi'), '', loop=False)
    (tmp_path / 'junk.avi').write_bytes(b'\x00' * 100)
    with pytest.raises(SourceError):
        VideoSource(str(tmp_path / 'junk.avi'), '', loop=False)


def test_missing_camera_device() -> None:
    with pytest.raises(SourceError, match='cannot open camera'):
        CameraSource('/dev/video_does_not_exist', '', 320, 240, 30.0)


def test_a_camera_that_stops_delivering_is_opened_again(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """A camera unplugged: "camera grab failed" had come every frame, forever. A side-by-side
    video file stands for the device (OpenCV opens both alike): at its end grabs fail, and
    opened again it delivers from its start."""
    from mocap_ros.core import stereo_sources

    monkeypatch.setattr(stereo_sources, 'CAMERA_REOPEN_AFTER', 3)
    pairs = [pair_images(i) for i in range(2)]
    video = tmp_path / 'camera.avi'
    write_video(video, [np.hstack(pair) for pair in pairs])
    camera = CameraSource(str(video), '', WIDTH, HEIGHT, 30.0)
    assert camera.read() is not None and camera.read() is not None
    for count in (1, 2):
        with pytest.raises(FrameError, match=rf'camera grab failed \({count} in a row\)'):
            camera.read()
    with pytest.raises(FrameError, match='failed 3 times in a row: the device was opened again') \
            as reopened:
        camera.read()
    assert reopened.value.notable  # said each time, not throttled as skipped frames are
    assert camera.read() is not None  # from the start again
    video.unlink()  # unplugged for good
    camera.read()
    for _ in range(2):
        with pytest.raises(FrameError, match='in a row'):
            camera.read()
    with pytest.raises(FrameError, match='cannot be opened again'):
        camera.read()
    with pytest.raises(FrameError, match=r'\(4 in a row; the device could not be opened again\)'):
        camera.read()  # and no crash while it stays away
    camera.close()


class FakeCapture:
    """cv2.VideoCapture of a device that keeps what was asked of it, in order."""

    def __init__(self, device: int | str) -> None:
        self.device, self.asked = device, []

    def isOpened(self) -> bool:  # noqa: N802 - OpenCV's name
        return True

    def set(self, prop: int, value: float) -> bool:
        self.asked.append((prop, value))
        return True

    def release(self) -> None:
        pass


def test_two_cameras_are_asked_for_the_pixel_format_before_the_size(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import cv2

    from mocap_ros.core import stereo_sources

    monkeypatch.setattr(stereo_sources.cv2, 'VideoCapture', FakeCapture)
    source = CameraSource('0', '/dev/video2', 640, 480, 30.0, fourcc='MJPG')
    captures = source._captures
    assert [c.device for c in captures] == [0, '/dev/video2']
    for capture in captures:
        props = [prop for prop, _ in capture.asked]
        assert props[0] == cv2.CAP_PROP_FOURCC
        assert capture.asked[0][1] == cv2.VideoWriter.fourcc(*'MJPG')
        assert props.index(cv2.CAP_PROP_FOURCC) < props.index(cv2.CAP_PROP_FRAME_WIDTH)
    plain = CameraSource('0', '', 320, 240, 30.0)  # side by side, the driver's format
    assert cv2.CAP_PROP_FOURCC not in [prop for prop, _ in plain._captures[0].asked]
    assert (cv2.CAP_PROP_FRAME_WIDTH, 640) in plain._captures[0].asked
    with pytest.raises(SourceError, match="fourcc 'MJPEG' is not four characters"):
        CameraSource('0', '1', 320, 240, 30.0, fourcc='MJPEG')


def write_bag(path: Path, count: int, storage: str = 'mcap', with_info: bool = True,
              truncate: int | None = None, shuffle_right: bool = False,
              namespace: str = '/stereo', compressed: str = '', right_offset_ns: int = 0,
              drop_right: frozenset[int] = frozenset(), unstamped: frozenset[int] = frozenset(),
              info_sides: tuple[str, ...] = ('left', 'right'), zero_k: bool = False,
              recalibrated_from: int | None = None, info_connections: bool = True,
              stamp_index: tuple[int, ...] | None = None) -> None:
    """Write a stereo bag; ``compressed``: a CompressedImage format, its topics' images.

    ``info_connections`` False: no camera_info topic for a side outside ``info_sides`` (True:
    the topic, without messages). ``stamp_index``: frame i is stamped as frame
    ``stamp_index[i]`` (recorded at frame i's time).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    Image = ts.types['sensor_msgs/msg/Image']
    Compressed = ts.types['sensor_msgs/msg/CompressedImage']
    image_type = Compressed if compressed else Image
    suffix = '/compressed' if compressed else ''
    CameraInfo = ts.types['sensor_msgs/msg/CameraInfo']
    Header = ts.types['std_msgs/msg/Header']
    Time = ts.types['builtin_interfaces/msg/Time']
    RegionOfInterest = ts.types['sensor_msgs/msg/RegionOfInterest']
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    rig = ideal_stereo(WIDTH, HEIGHT, 60.0, 0.1)
    other_rig = ideal_stereo(WIDTH, HEIGHT, 90.0, 0.12)
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conns = {topic: writer.add_connection(f'{namespace}{topic}', kind.__msgtype__,
                                              typestore=ts)
                 for topic, kind in ((f'/left/image_raw{suffix}', image_type),
                                     (f'/right/image_raw{suffix}', image_type),
                                     ('/left/camera_info', CameraInfo),
                                     ('/right/camera_info', CameraInfo))
                 if info_connections or not topic.endswith('camera_info')
                 or topic.split('/')[1] in info_sides}
        for i in range(count):
            log_ns = START_NS + i * PERIOD_NS
            stamp_ns = START_NS + (stamp_index[i] if stamp_index else i) * PERIOD_NS
            header = Header(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9),
                            frame_id='cam')
            images = pair_images(i)
            order = ['right', 'left'] if shuffle_right and i % 2 else ['left', 'right']
            for side in order:
                if side == 'right' and i in drop_right:
                    continue
                image = images[0] if side == 'left' else images[1]
                side_ns = stamp_ns + (right_offset_ns if side == 'right' else 0)
                header_ns = 0 if i in unstamped else side_ns
                side_header = Header(stamp=Time(sec=header_ns // 10**9,
                                                nanosec=header_ns % 10**9), frame_id='cam')
                if compressed:
                    codec = '.jpg' if 'jpeg' in compressed else '.png'
                    data = np.frombuffer(cv2.imencode(codec, image)[1].tobytes(), np.uint8)
                    msg = Compressed(header=side_header, format=compressed, data=data)
                else:
                    data = image.reshape(-1)
                    msg = Image(header=side_header, height=HEIGHT, width=WIDTH,
                                encoding='bgr8', is_bigendian=0, step=WIDTH * 3, data=data)
                if truncate is not None and i == truncate:
                    msg.data = data[:100]
                writer.write(conns[f'/{side}/image_raw{suffix}'],
                             log_ns + side_ns - stamp_ns + 1000,
                             ts.serialize_cdr(msg, image_type.__msgtype__))
            if with_info:
                cameras = other_rig if recalibrated_from is not None and i >= recalibrated_from \
                    else rig
                for side, camera in (('left', cameras.left), ('right', cameras.right)):
                    if side not in info_sides:
                        continue
                    k = camera.K.reshape(-1) * (0.0 if zero_k else 1.0)
                    info = CameraInfo(
                        header=header, height=HEIGHT, width=WIDTH, distortion_model='plumb_bob',
                        d=camera.D.copy(), k=k.copy(),
                        r=camera.R.reshape(-1).copy(), p=camera.P.reshape(-1).copy(),
                        binning_x=0, binning_y=0,
                        roi=RegionOfInterest(x_offset=0, y_offset=0, height=0, width=0,
                                             do_rectify=False))
                    writer.write(conns[f'/{side}/camera_info'], stamp_ns + 2000,
                                 ts.serialize_cdr(info, CameraInfo.__msgtype__))


TOPICS = ('/stereo/left/image_raw', '/stereo/right/image_raw', '/stereo/left/camera_info',
          '/stereo/right/camera_info')


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_bag_replays_original_stamps_and_calibration(tmp_path: Path, storage: str) -> None:
    bag = tmp_path / 'bag'
    write_bag(bag, 5, storage=storage, shuffle_right=True)
    source = BagSource(bag, *TOPICS, rate_factor=2.0)
    assert source.calibration == ideal_stereo(WIDTH, HEIGHT, 60.0, 0.1)
    assert source.calibration is not None
    assert source.calibration.baseline_m == pytest.approx(0.1)
    assert source.rate_hz == pytest.approx(2.0 * 1e9 / PERIOD_NS)
    frames = list(source)
    assert [f.stamp_ns for f in frames] == [START_NS + i * PERIOD_NS for i in range(5)]
    assert [f.play_offset_s for f in frames] == pytest.approx(
        [i * PERIOD_NS / 1e9 / 2.0 for i in range(5)])
    for i, frame in enumerate(frames):
        np.testing.assert_array_equal(frame.left, pair_images(i)[0])
        np.testing.assert_array_equal(frame.right, pair_images(i)[1])
    source.close()


def test_bag_loop_keeps_time_moving_forward(tmp_path: Path) -> None:
    write_bag(tmp_path / 'bag', 3, with_info=False)
    source = BagSource(tmp_path / 'bag', *TOPICS, loop=True)
    assert source.calibration is None
    stamps = [source.read().stamp_ns for _ in range(7)]  # type: ignore[union-attr]
    assert stamps[:3] == [START_NS + i * PERIOD_NS for i in range(3)]
    assert stamps[3] == START_NS + 3 * PERIOD_NS  # one period after the last frame
    assert all(b - a == PERIOD_NS for a, b in itertools.pairwise(stamps))


def test_bag_errors(tmp_path: Path) -> None:
    with pytest.raises(SourceError, match='bag not found'):
        BagSource(tmp_path / 'none', *TOPICS)
    write_bag(tmp_path / 'bag', 2)
    with pytest.raises(SourceError, match=r"no image topic '/cam/left'.*CompressedImage; "
                                          r'image topics: /stereo/left/image_raw'):
        BagSource(tmp_path / 'bag', '/cam/left', *TOPICS[1:])
    corrupt = tmp_path / 'corrupt'
    corrupt.mkdir()
    (corrupt / 'metadata.yaml').write_text('rosbag2_bagfile_information: [garbage\n')
    with pytest.raises(SourceError, match='cannot open bag'):
        BagSource(corrupt, *TOPICS)
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'\x89MCAP0\r\n' + b'\x00' * 64)
    with pytest.raises(SourceError):
        BagSource(junk, *TOPICS)


def test_bag_truncated_frame_is_skipped(tmp_path: Path) -> None:
    write_bag(tmp_path / 'bag', 4, truncate=1)
    source = BagSource(tmp_path / 'bag', *TOPICS)
    assert source.read() is not None
    with pytest.raises(FrameError, match='truncated'):
        source.read()
    rest = list(source)
    assert [f.stamp_ns for f in rest] == [START_NS + 2 * PERIOD_NS, START_NS + 3 * PERIOD_NS]


def test_bag_of_compressed_images_is_read_from_the_compressed_topics(tmp_path: Path) -> None:
    # image_transport records image_raw/compressed; the driver's default topics find them.
    write_bag(tmp_path / 'bag', 3, compressed='bgr8; png compressed bgr8', shuffle_right=True)
    source = BagSource(tmp_path / 'bag', *TOPICS)
    assert source.topics == ('/stereo/left/image_raw/compressed',
                             '/stereo/right/image_raw/compressed')
    assert any("image_transport's compressed topics /stereo/left/image_raw/compressed and " in note
               for note in source.notes), source.notes
    assert source.calibration is not None and not source.pairing.approximate
    frames = list(source)
    assert [f.stamp_ns for f in frames] == [START_NS + i * PERIOD_NS for i in range(3)]
    for i, frame in enumerate(frames):  # PNG is lossless
        np.testing.assert_array_equal(frame.left, pair_images(i)[0])
        np.testing.assert_array_equal(frame.right, pair_images(i)[1])
    named = BagSource(tmp_path / 'bag', '/stereo/left/image_raw/compressed',
                      '/stereo/right/image_raw/compressed', *TOPICS[2:])
    assert not named.notes and len(list(named)) == 3


def test_bag_of_a_damaged_compressed_frame_skips_that_frame(tmp_path: Path) -> None:
    write_bag(tmp_path / 'bag', 3, compressed='rgb8; jpeg compressed bgr8', truncate=1)
    source = BagSource(tmp_path / 'bag', *TOPICS)
    first = source.read()
    assert first is not None and first.left.shape == (HEIGHT, WIDTH, 3)
    with pytest.raises(FrameError, match='compressed image: truncated JPEG'):
        source.read()
    assert [f.stamp_ns for f in source] == [START_NS + 2 * PERIOD_NS]


def test_bag_of_cameras_stamped_one_by_one_pairs_by_nearest_stamp(tmp_path: Path) -> None:
    # Two drivers stamp their frames 7 ms apart; the right camera lost frame 2.
    bag = tmp_path / 'bag'
    write_bag(bag, 6, right_offset_ns=7_000_000, drop_right=frozenset({2}))
    source = BagSource(bag, *TOPICS)
    assert source.pairing.approximate and source.pairing.tolerance_ns == PERIOD_NS // 2
    assert source.pairing.median_offset_ns == 7_000_000
    assert any('nearest stamp within 25.0 ms, right +7.0 ms' in note and '5 pairs of 6' in note
               for note in source.notes), source.notes
    frames = list(source)
    kept = [0, 1, 3, 4, 5]  # frame 2 has no right image: not paired with frame 1's or 3's
    assert [f.stamp_ns for f in frames] == [START_NS + i * PERIOD_NS for i in kept]
    for i, frame in zip(kept, frames, strict=True):
        np.testing.assert_array_equal(frame.left, pair_images(i)[0])
        np.testing.assert_array_equal(frame.right, pair_images(i)[1])
    with pytest.raises(SourceError, match=r'no left and right frames of the bag pair \(6 left, '
                       r'5 right.*differ by \+7\.0 ms \(median\): pair them with bag_pairing '
                       r'approximate'):
        BagSource(bag, *TOPICS, pairing='exact')
    with pytest.raises(SourceError, match=r'none is within 5\.0 ms'):
        BagSource(bag, *TOPICS, pairing='approximate', pairing_tolerance_s=0.005)
    with pytest.raises(SourceError, match="bag pairing 'nearest' is not one of auto, exact"):
        BagSource(bag, *TOPICS, pairing='nearest')
    write_bag(tmp_path / 'exact', 3)
    nearest = BagSource(tmp_path / 'exact', *TOPICS, pairing='approximate')
    assert nearest.pairing.median_offset_ns == 0 and len(list(nearest)) == 3


def test_bag_images_stamped_0_take_their_recording_time(tmp_path: Path) -> None:
    # A driver that does not stamp: header stamp 0 (before, the replay waited for ever).
    write_bag(tmp_path / 'bag', 4, unstamped=frozenset({0, 2}))
    source = BagSource(tmp_path / 'bag', *TOPICS)
    assert any('4 images are stamped 0' in note for note in source.warnings), source.warnings
    frames = list(source)
    recorded = [START_NS + i * PERIOD_NS + 1000 for i in range(4)]  # write_bag's log times
    assert [f.stamp_ns for f in frames] == [recorded[0], START_NS + PERIOD_NS, recorded[2],
                                            START_NS + 3 * PERIOD_NS]
    # Played at recording time, whatever the stamps.
    assert [f.play_offset_s for f in frames] == pytest.approx(
        [i * PERIOD_NS / 1e9 for i in range(4)])


def test_bag_with_camera_info_on_one_side_or_unused(tmp_path: Path) -> None:
    write_bag(tmp_path / 'left_only', 2, info_sides=('left',))
    source = BagSource(tmp_path / 'left_only', *TOPICS)
    assert source.calibration is None
    assert source.missing_info_topics == ['/stereo/right/camera_info']
    # No camera_info topic at all (before, rosbags read every topic for the empty connection
    # list, and an Image was taken for a CameraInfo).
    for sides in ((), ('left',), ('right',)):
        name = f'no_info_topic_{"_".join(sides)}'
        write_bag(tmp_path / name, 2, info_sides=sides, info_connections=False)
        source = BagSource(tmp_path / name, *TOPICS)
        assert source.calibration is None
        assert source.missing_info_topics == [f'/stereo/{side}/camera_info'
                                              for side in ('left', 'right') if side not in sides]
        assert len(list(source)) == 2
    write_bag(tmp_path / 'both', 2)
    assert BagSource(tmp_path / 'both', *TOPICS, use_camera_info=False).calibration is None
    write_bag(tmp_path / 'uncalibrated', 2, zero_k=True)
    with pytest.raises(SourceError, match='give left_camera_info_url and right_camera_info_url'):
        BagSource(tmp_path / 'uncalibrated', *TOPICS)
    assert len(list(BagSource(tmp_path / 'uncalibrated', *TOPICS, use_camera_info=False))) == 2


def test_bag_whose_camera_info_changes_part_way_says_so(tmp_path: Path) -> None:
    write_bag(tmp_path / 'bag', 4, recalibrated_from=2)
    source = BagSource(tmp_path / 'bag', *TOPICS)
    assert source.calibration == ideal_stereo(WIDTH, HEIGHT, 60.0, 0.1)
    change = START_NS + 2 * PERIOD_NS
    assert any(f'camera_info on /stereo/left/camera_info changes at stamp {change} ns: the '
               'first one is used' in note for note in source.warnings), source.warnings


def test_bag_says_how_many_left_frames_had_no_right_one(tmp_path: Path) -> None:
    write_bag(tmp_path / 'bag', 5, drop_right=frozenset({1, 3}))
    source = BagSource(tmp_path / 'bag', *TOPICS)
    assert not source.pairing.approximate
    assert '2 of 5 left frames have no right frame with their stamp: they are skipped' in (
        source.warnings)
    assert len(list(source)) == 3


def test_ros1_bag_with_its_camera_info(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    Image, Info = ts.types['sensor_msgs/msg/Image'], ts.types['sensor_msgs/msg/CameraInfo']
    Header, Time = ts.types['std_msgs/msg/Header'], ts.types['builtin_interfaces/msg/Time']
    Roi = ts.types['sensor_msgs/msg/RegionOfInterest']
    rig = ideal_stereo(WIDTH, HEIGHT, 60.0, 0.1)
    path = tmp_path / 'cam.bag'
    with Writer(path) as writer:
        conns = {topic: writer.add_connection(topic, kind.__msgtype__, typestore=ts)
                 for topic, kind in zip(TOPICS, (Image, Image, Info, Info), strict=True)}
        for i in range(3):
            stamp_ns = START_NS + i * PERIOD_NS
            header = Header(seq=i, stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9),
                            frame_id='cam')
            for topic, image in zip(TOPICS[:2], pair_images(i), strict=True):
                msg = Image(header=header, height=HEIGHT, width=WIDTH, encoding='bgr8',
                            is_bigendian=0, step=WIDTH * 3, data=image.reshape(-1))
                writer.write(conns[topic], stamp_ns, ts.serialize_ros1(msg, Image.__msgtype__))
            for topic, camera in zip(TOPICS[2:], (rig.left, rig.right), strict=True):
                info = Info(header=header, height=HEIGHT, width=WIDTH,
                            distortion_model='plumb_bob', D=camera.D.copy(),
                            K=camera.K.reshape(-1).copy(), R=camera.R.reshape(-1).copy(),
                            P=camera.P.reshape(-1).copy(), binning_x=0, binning_y=0,
                            roi=Roi(x_offset=0, y_offset=0, height=0, width=0,
                                    do_rectify=False))
                writer.write(conns[topic], stamp_ns, ts.serialize_ros1(info, Info.__msgtype__))
    source = BagSource(path, *TOPICS)
    assert source.calibration == rig
    frames = list(source)
    assert len(frames) == 3
    np.testing.assert_array_equal(frames[2].right, pair_images(2)[1])


def test_bag_image_decoding() -> None:
    class Msg:
        def __init__(self, encoding: str, data: np.ndarray, width: int = 4, height: int = 2,
                     step: int | None = None) -> None:
            self.encoding, self.data, self.width, self.height = encoding, data, width, height
            channels = 1 if encoding == 'mono8' else 3
            self.step = step if step is not None else width * channels

    rgb = np.arange(24, dtype=np.uint8)
    bgr = bag_image_to_array(Msg('rgb8', rgb))
    np.testing.assert_array_equal(bgr[..., ::-1].reshape(-1), rgb)
    padded = np.arange(2 * 6, dtype=np.uint8)  # step 6 for 4 mono pixels
    np.testing.assert_array_equal(bag_image_to_array(Msg('mono8', padded, step=6)),
                                  padded.reshape(2, 6)[:, :4])
    with pytest.raises(FrameError, match="unsupported encoding '8UC3'"):
        bag_image_to_array(Msg('8UC3', rgb))
    with pytest.raises(FrameError, match='empty'):
        bag_image_to_array(Msg('mono8', rgb, width=0))
    with pytest.raises(FrameError, match='truncated'):
        bag_image_to_array(Msg('rgb8', rgb[:-1]))


def test_bag_images_from_other_cameras_come_out_bgr() -> None:
    """bgra8 (as a ZED gives), Bayer (machine-vision cameras), YUYV (webcams), mono16 (BE)."""
    class Msg:
        def __init__(self, encoding: str, pixels: np.ndarray, bigendian: bool = False) -> None:
            self.encoding, self.height, self.width = encoding, *pixels.shape[:2]
            self.is_bigendian = bigendian
            self.data = np.ascontiguousarray(pixels).view(np.uint8).reshape(-1)
            self.step = self.data.size // self.height

    bgr = np.zeros((4, 6, 3), np.uint8)
    bgr[..., 0], bgr[..., 1], bgr[..., 2] = 200, 120, 40  # one colour: demosaicing is exact
    bgra = np.dstack([bgr, np.full((4, 6), 255, np.uint8)])
    np.testing.assert_array_equal(bag_image_to_array(Msg('bgra8', bgra)), bgr)
    rggb = np.empty((4, 6), np.uint8)
    rggb[0::2, 0::2], rggb[1::2, 1::2] = 40, 200  # red and blue sites
    rggb[0::2, 1::2] = rggb[1::2, 0::2] = 120
    np.testing.assert_array_equal(bag_image_to_array(Msg('bayer_rggb8', rggb)), bgr)
    yuyv = np.empty((4, 6, 2), np.uint8)
    yuyv[..., 0], yuyv[:, 0::2, 1], yuyv[:, 1::2, 1] = 126, 128, 128  # grey
    grey = bag_image_to_array(Msg('yuyv', yuyv))
    assert grey.shape == (4, 6, 3) and np.ptp(grey) == 0 and abs(int(grey[0, 0, 0]) - 128) <= 1
    grey_levels = np.arange(24, dtype=np.uint16).reshape(4, 6) * 10
    sixteen = (grey_levels * 257).astype('>u2')  # 257 n is n in 8 bits
    np.testing.assert_array_equal(bag_image_to_array(Msg('mono16', sixteen, bigendian=True)),
                                  grey_levels.astype(np.uint8))


def test_synthetic_source() -> None:
    pytest.importorskip('mocap_ros.core.synth.live')
    from mocap_ros.core.stereo_sources import SyntheticSource

    source = SyntheticSource(160, 120, 'slow_wave', 1, 30.0)
    before = time.time_ns()
    first, second = source.read(), source.read()
    after = time.time_ns()
    assert first is not None and second is not None
    assert first.left.shape == (120, 160, 3) and first.left.dtype == np.uint8
    # Stamped like a camera: the wall clock when each pair was taken.
    assert before <= first.stamp_ns < second.stamp_ns <= after
    assert not np.array_equal(first.left, second.left)  # the scene moved on by one frame
    assert source.calibration is not None and source.calibration.size == (160, 120)
    assert source.calibration.baseline_m == pytest.approx(0.12)


def test_bag_stamps_that_go_back_or_repeat_are_reported(tmp_path: Path) -> None:
    # Frames 2 and 3 swapped, frame 5 stamped as frame 4: played as recorded, said so.
    write_bag(tmp_path / 'bag', 6, stamp_index=(0, 1, 3, 2, 4, 4))
    source = BagSource(tmp_path / 'bag', *TOPICS)
    assert any(w.startswith('1 left images are stamped earlier than the one recorded before')
               for w in source.warnings), source.warnings
    assert any(w.startswith('1 left images repeat the stamp of an earlier one')
               for w in source.warnings), source.warnings
    write_bag(tmp_path / 'in_order', 3)
    assert BagSource(tmp_path / 'in_order', *TOPICS).warnings == []
