"""Chessboard stereo calibration on OpenCV's sample pairs, and the mocap_calibrate tool."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from mocap_ros.core.camera_info import load_stereo_calibration
from mocap_ros.core.rectification import StereoRectifier
from mocap_ros.core.stereo_calibration import Board, calibrate_stereo, find_corners
from mocap_ros.tools.calibrate import main as calibrate_main

DATA = Path(__file__).resolve().parent / 'data' / 'opencv_chessboard'
NAMES = [f'{i:02d}' for i in (1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14)]


@pytest.fixture(scope='module')
def pairs() -> list[tuple[str, np.ndarray, np.ndarray]]:
    return [(n, cv2.imread(str(DATA / f'left{n}.jpg'), 0),
             cv2.imread(str(DATA / f'right{n}.jpg'), 0)) for n in NAMES]


@pytest.fixture(scope='module')
def result(pairs):  # type: ignore[no-untyped-def]
    return calibrate_stereo(pairs, Board(9, 6, 0.025))


def test_board_found_in_all_13_pairs(result) -> None:  # type: ignore[no-untyped-def]
    assert len(result.detections) == 13
    assert all(d.usable for d in result.detections)
    assert result.pairs_used == 13


def test_stereo_rms_is_sub_half_pixel_and_baseline_plausible(result) -> None:  # type: ignore[no-untyped-def]
    # Measured: RMS left 0.178, right 0.182, stereo 0.196 px; baseline 0.0832 m (0.409,
    # 0.459, 0.448 px and 0.0836 m with the fixed 23 px refinement window). OpenCV's
    # stereo_calib sample reports T of about 3.3 squares for these images (~83 mm at 25 mm).
    print(f'RMS {result.rms_left:.3f} {result.rms_right:.3f} {result.rms_stereo:.3f} px, '
          f'baseline {result.baseline_m:.4f} m, T {result.translation_m}')
    assert result.rms_stereo < 0.5
    assert result.rms_left < 0.5 and result.rms_right < 0.5
    assert 0.075 < result.baseline_m < 0.095
    # The right camera sits to the right (negative x of T), nearly no vertical offset.
    assert result.translation_m[0] < 0 and abs(result.translation_m[1]) < 0.005
    stereo = result.calibration
    assert stereo.baseline_m == pytest.approx(result.baseline_m, rel=1e-6)
    assert stereo.size == (640, 480)


def test_a_small_board_image_is_refined_without_reaching_the_next_corner(pairs) -> None:  # type: ignore[no-untyped-def]
    # The pairs at 320x240, the package's default size: squares 14-20 px apart. The fixed
    # 23 px refinement window pulled corners towards their neighbours: stereo RMS 1.78 px, fx
    # 276 against the 266 of the full-size fit halved.
    small = [(name, cv2.resize(left, (320, 240), interpolation=cv2.INTER_AREA),
              cv2.resize(right, (320, 240), interpolation=cv2.INTER_AREA))
             for name, left, right in pairs]
    result = calibrate_stereo(small, Board(9, 6, 0.025))
    assert result.pairs_used >= 12
    assert result.rms_stereo < 0.3
    assert result.calibration.left.K[0, 0] == pytest.approx(533.2 / 2, rel=0.01)


def test_rectified_corners_share_rows(pairs, result) -> None:  # type: ignore[no-untyped-def]
    """After rectification a corner lies on the same row in both images (epipolar check)."""
    rectifier = StereoRectifier(result.calibration)
    errors = []
    for _, left, right in pairs[:4]:
        left_rect, right_rect = rectifier.rectify(left, right)
        a, b = find_corners(left_rect, Board()), find_corners(right_rect, Board())
        assert a is not None and b is not None
        errors.append(np.abs(a[:, 0, 1] - b[:, 0, 1]))
        assert np.all(a[:, 0, 0] - b[:, 0, 0] > 0)  # positive disparity
    assert np.median(np.concatenate(errors)) < 0.5


def test_estimated_intrinsics_variant(pairs) -> None:  # type: ignore[no-untyped-def]
    joint = calibrate_stereo(pairs, Board(), fix_intrinsics=False)
    assert joint.rms_stereo < 0.5
    assert joint.baseline_m == pytest.approx(0.0836, abs=0.005)


def test_too_few_boards_is_a_value_error(pairs) -> None:  # type: ignore[no-untyped-def]
    blank = np.full((480, 640), 128, np.uint8)
    with pytest.raises(ValueError, match='found in both images of only 0'):
        calibrate_stereo([('a', blank, blank)] * 3, Board())
    with pytest.raises(ValueError, match='only 0'):
        calibrate_stereo(pairs[:3], Board(7, 5, 0.03))  # wrong board size: none found
    with pytest.raises(ValueError, match='no image pairs'):
        calibrate_stereo([], Board())


def test_tool_writes_yaml_that_round_trips(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    rc = calibrate_main(['--images', str(DATA), '--left-pattern', 'left*.jpg',
                         '--right-pattern', 'right*.jpg', '--board', '9x6', '--square', '0.025',
                         '--out', str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert out.count('-> ok') == 13
    assert 'baseline 0.08' in out and re.search(r'stereo 0\.[0-4]', out)
    stereo = load_stereo_calibration(tmp_path / 'stereo_left.yaml', tmp_path / 'stereo_right.yaml')
    assert stereo.left.camera_name == 'stereo_left'
    assert 0.075 < stereo.baseline_m < 0.095
    assert not stereo.left.is_rectified  # carries R and P of the rectification
    StereoRectifier(stereo)


@pytest.mark.parametrize('args, message', [
    (['--images', '/nonexistent/folder'], 'image folder not found'),
    (['--images', str(DATA), '--left-pattern', 'nothing*'], "but none match 'nothing*'"),
    (['--images', str(DATA), '--board', '7x5'], 'board was found'),
    (['--images', str(DATA), '--square', '-1'], 'square'),
    (['--images', str(DATA), '--square', 'nan'], '--square must be a size in metres'),
    (['--images', str(DATA), '--square', 'inf'], 'at most 1, got inf'),
])
def test_tool_user_mistakes_exit_1_with_one_line(tmp_path: Path, capsys, args, message) -> None:  # type: ignore[no-untyped-def]
    rc = calibrate_main([*args, '--out', str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 1
    assert err.startswith('error: ') and message in err
    assert err.count('\n') == 1 and 'Traceback' not in err
    assert not (tmp_path / 'stereo_left.yaml').exists()


def test_tool_live_source_collects_pairs_with_the_board(tmp_path: Path, monkeypatch,  # type: ignore[no-untyped-def]
                                                        capsys, pairs) -> None:
    """A live source (faked with the sample pairs, plus frames without a board)."""
    from mocap_ros.core.stereo_sources import StereoFrame
    from mocap_ros.tools import calibrate

    blank = np.full((480, 640), 90, np.uint8)
    frames = [StereoFrame(blank, blank, 0)] + [StereoFrame(left, right, 0)
                                              for _, left, right in pairs]
    opened = []

    class FakeCamera:
        def __init__(self, left: str, right: str, width: int, height: int, fps: float) -> None:
            opened.append((left, right, width, height))
            self.frames = iter(frames)

        def read(self) -> StereoFrame | None:
            return next(self.frames, None)

        def close(self) -> None:
            pass

    monkeypatch.setattr(calibrate, 'CameraSource', FakeCamera)
    rc = calibrate.main(['--camera', '0', '--right-camera', '1', '--pairs', '8', '--interval',
                         '0', '--out', str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert opened == [('0', '1', 640, 480)]
    assert 'kept pair 8/8' in out and 'pairs used: 8/8' in out
    stereo = load_stereo_calibration(tmp_path / 'stereo_left.yaml', tmp_path / 'stereo_right.yaml')
    assert 0.07 < stereo.baseline_m < 0.1


def _board_folder(tmp_path: Path, pairs: int) -> Path:
    """The first ``pairs`` of OpenCV's pairs, copied into a folder of their own."""
    folder = tmp_path / 'boards'
    folder.mkdir()
    for n in NAMES[:pairs]:
        for side in ('left', 'right'):
            (folder / f'{side}{n}.jpg').write_bytes((DATA / f'{side}{n}.jpg').read_bytes())
    return folder


def test_default_patterns_take_the_image_files_of_opencvs_folder(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """``left*`` / ``right*`` as shipped: the folder also holds ``left_intrinsics.yml``."""
    folder = _board_folder(tmp_path, 4)
    (folder / 'left_intrinsics.yml').write_text('%YAML:1.0\n')
    assert calibrate_main(['--images', str(folder), '--out', str(tmp_path)]) == 0
    assert capsys.readouterr().out.count('-> ok') == 4


def test_a_pair_with_a_partner_missing_is_refused_not_shifted(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    folder = _board_folder(tmp_path, 5)
    (folder / 'left03.jpg').unlink()
    (folder / 'right04.jpg').unlink()
    assert calibrate_main(['--images', str(folder), '--out', str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert 'left images without a right one: left04.jpg' in err
    assert 'right images without a left one: right03.jpg' in err
    assert not (tmp_path / 'stereo_left.yaml').exists()


def test_an_unreadable_or_odd_sized_pair_is_skipped(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    folder = _board_folder(tmp_path, 5)
    (folder / 'right02.jpg').write_text('not an image')
    small = cv2.resize(cv2.imread(str(folder / 'left04.jpg')), (320, 240))
    for side in ('left', 'right'):
        cv2.imwrite(str(folder / f'{side}04.jpg'), small)
    assert calibrate_main(['--images', str(folder), '--out', str(tmp_path)]) == 0
    captured = capsys.readouterr()
    assert 'left02.jpg: cannot decode' in captured.err and '-> SKIPPED' in captured.err
    assert 'left04.jpg: 320x240, not the 640x480 of most pairs -> SKIPPED' in captured.err
    assert 'pairs used: 3/3' in captured.out and (tmp_path / 'stereo_left.yaml').exists()


def test_an_odd_sized_first_pair_does_not_set_the_size(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    folder = _board_folder(tmp_path, 4)
    small = cv2.resize(cv2.imread(str(folder / 'left01.jpg')), (320, 240))
    for side in ('left', 'right'):
        cv2.imwrite(str(folder / f'{side}01.jpg'), small)
    assert calibrate_main(['--images', str(folder), '--out', str(tmp_path)]) == 0
    captured = capsys.readouterr()
    assert 'left01.jpg: 320x240, not the 640x480 of most pairs -> SKIPPED' in captured.err
    assert 'pairs used: 3/3' in captured.out


def test_only_unreadable_pairs_or_one_side_missing_exit_1(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    folder = _board_folder(tmp_path, 3)
    for path in folder.glob('*.jpg'):
        path.write_text('not an image')
    assert calibrate_main(['--images', str(folder), '--out', str(tmp_path)]) == 1
    assert 'error: none of the 3 image pairs' in capsys.readouterr().err
    for path in folder.glob('right*'):
        path.unlink()
    assert calibrate_main(['--images', str(folder), '--out', str(tmp_path)]) == 1
    assert "error: 3 images match 'left*' but none match 'right*'" in capsys.readouterr().err


def test_warnings_for_a_suspect_fit(result) -> None:  # type: ignore[no-untyped-def]
    from dataclasses import replace

    from mocap_ros.tools.calibrate import calibration_warnings

    assert calibration_warnings(result) == []
    shifted = replace(result, rms_stereo=8.6)  # what pairs shifted by one gave
    assert 'stereo RMS 8.60 px is high' in calibration_warnings(shifted)[0]
    # A rectified focal length 3x the fit's (0.97x the cameras'), as runaway distortion gave.
    zoom = np.array([[3.0], [3.0], [1.0]])
    rig = result.calibration
    zoomed = replace(result, calibration=replace(rig, left=replace(rig.left, P=rig.left.P * zoom),
                                                 right=replace(rig.right, P=rig.right.P * zoom)))
    assert zoomed.calibration.focal_px == pytest.approx(3.0 * rig.focal_px)
    assert re.search(r'the rectified image is zoomed 2\.(89|90)x', calibration_warnings(zoomed)[0])
