"""mocap_disparity on image files against their true disparities (Middlebury Aloe, synthetic)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from test_disparity import ALOE, textured_pair

from mocap_ros.config_paths import config_path
from mocap_ros.core.disparity_scores import score_disparity, truth_from_image
from mocap_ros.tools.disparity_tool import main


@pytest.fixture(scope='module')
def aloe_files(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Aloe at 1/4 size as files; the truth keeps the full-size values (scale 1/4)."""
    folder = tmp_path_factory.mktemp('aloe')
    left = cv2.imread(str(ALOE / 'aloeL.jpg'))
    size = (left.shape[1] // 4, left.shape[0] // 4)
    for name, source, interpolation in (('left.png', 'aloeL.jpg', cv2.INTER_AREA),
                                        ('right.png', 'aloeR.jpg', cv2.INTER_AREA),
                                        ('truth.png', 'aloeGT.png', cv2.INTER_NEAREST)):
        image = cv2.imread(str(ALOE / source), cv2.IMREAD_UNCHANGED)
        cv2.imwrite(str(folder / name), cv2.resize(image, size, interpolation=interpolation))
    return folder


def test_aloe_figures_match_the_matcher_and_the_maps_are_written(
        aloe_files: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'maps' / 'aloe'
    status = main([str(aloe_files / 'left.png'), str(aloe_files / 'right.png'),
                   '--truth', str(aloe_files / 'truth.png'), '--truth-scale', '0.25',
                   '--out', str(out), '--json', str(tmp_path / 'aloe.json')])
    printed = capsys.readouterr().out
    assert status == 0, printed
    figures = json.loads((tmp_path / 'aloe.json').read_text())
    scores = figures['truth']
    # The bounds of test_disparity's Aloe test (3.4 % bad at 58 % density measured).
    assert scores['bad_rates']['2px'] < 0.05 and scores['density'] > 0.50
    assert scores['bad_rates']['1px'] >= scores['bad_rates']['2px']
    # The confidence orders the errors: the more confident half has far fewer.
    assert scores['bad_2px_confident_half'] < 0.5 * scores['bad_2px_other_half']
    assert 'density' in printed and 'more confident half' in printed
    disparity = cv2.imread(str(out.with_name('aloe_disparity.pfm')), cv2.IMREAD_UNCHANGED)
    truth, known = truth_from_image(
        cv2.imread(str(aloe_files / 'truth.png'), cv2.IMREAD_UNCHANGED), 0.25)
    # The written map scores as the run did (infinite = invalid).
    rescored = score_disparity(np.nan_to_num(disparity, posinf=0.0), np.isfinite(disparity),
                               truth, known)
    assert rescored.bad_rates[2.0] == pytest.approx(scores['bad_rates']['2px'])
    assert rescored.density == pytest.approx(scores['density'])
    for kind in ('disparity.png', 'confidence.png'):
        assert cv2.imread(str(out.with_name(f'aloe_{kind}'))).shape[:2] == disparity.shape


def test_a_swapped_pair_is_said_to_be_sparse(
        aloe_files: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([str(aloe_files / 'left.png'), str(aloe_files / 'right.png')]) == 0
    assert 'warning' not in capsys.readouterr().err
    assert main([str(aloe_files / 'right.png'), str(aloe_files / 'left.png')]) == 0
    err = capsys.readouterr().err
    assert err.startswith('warning: only ') and 'left and right images swapped' in err


def test_notes_say_when_the_range_or_the_matching_size_limit_the_score(
        aloe_files: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pair = [str(aloe_files / 'left.png'), str(aloe_files / 'right.png')]
    truth = ['--truth', str(aloe_files / 'truth.png'), '--truth-scale', '0.25']
    assert main([*pair, *truth]) == 0
    assert 'note:' not in capsys.readouterr().err  # 320 wide, within 64 disparities
    assert main([*pair, *truth, '--num-disparities', '16']) == 0
    assert 'of the true disparities lie beyond the searched range (up to 15 px)' in \
        capsys.readouterr().err
    for name in ('left', 'right', 'truth'):  # twice the size: matched at 1/2
        image = cv2.imread(str(aloe_files / f'{name}.png'), cv2.IMREAD_UNCHANGED)
        cv2.imwrite(str(tmp_path / f'{name}.png'), cv2.resize(
            image, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST))
    assert main([str(tmp_path / 'left.png'), str(tmp_path / 'right.png'),
                 '--truth', str(tmp_path / 'truth.png'), '--truth-scale', '0.5']) == 0
    assert 'note: matched at 1/2 size' in capsys.readouterr().err


def test_a_calibrated_pair_with_known_disparities(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """The synthetic box at 30 px behind a wall at 12 px, with the package's own rig files
    (320x240, rectified): the box scores almost no bad pixel."""
    left, right, truth = textured_pair()
    for name, image in (('l.png', left), ('r.png', right)):
        cv2.imwrite(str(tmp_path / name), image)
    cv2.imwrite(str(tmp_path / 'truth.pfm'), truth)
    status = main([str(tmp_path / 'l.png'), str(tmp_path / 'r.png'), '--calibration',
                   str(config_path('stereo_left.yaml')), str(config_path('stereo_right.yaml')),
                   '--truth', str(tmp_path / 'truth.pfm'), '--json', str(tmp_path / 's.json')])
    assert status == 0, capsys.readouterr()
    scores = json.loads((tmp_path / 's.json').read_text())['truth']
    assert scores['bad_rates']['1px'] < 0.02 and scores['density'] > 0.6


@pytest.mark.parametrize('extra, message', [
    (['--param', 'block_size=8'], 'block_size 8 must be odd'),
    (['--param', 'no_such=1'], "--param 'no_such=1': expected NAME=VALUE"),
    (['--truth', 'missing.png'], 'missing.png not found'),
    (['--truth', 'wrong_size.png'], 'the truth is 8x8'),
    (['--truth', 'colour.png'], 'ground truth must be one channel'),
    (['--truth', 'truth.png', '--truth-scale', '0'], 'truth scale must be a positive'),
    (['--truth', 'truth.png', '--truth-scale', 'inf'], 'positive finite number, got inf'),
    # A KITTI-style truth (px x 256) read without its scale.
    (['--truth', 'truth256.png'], 'give the px per file unit with --truth-scale'),
    # Settings OpenCV takes as integers, and YAML values of the wrong kind.
    (['--param', 'block_size=9.0'], 'block_size must be an integer, got 9.0'),
    (['--param', 'num_disparities=abc'], "num_disparities must be an integer, got 'abc'"),
    (['--param', 'speckle_window_size='], 'speckle_window_size must be an integer, got None'),
    (['--param', 'confidence_texture=high'], 'confidence_texture must be a finite number'),
    (['--param', 'min_depth_m=2'], '--param min_depth_m needs --calibration'),
    # Too wide a range for a 160 px image, and a swapped pair.
    (['--param', 'num_disparities=256'], 'leave no column to match: disparities 0..255'),
    (['--swapped'], 'no pixel was matched over disparities 0..63'),
])
def test_unusable_files_and_options_are_one_line(tmp_path: Path, extra: list[str],
                                                 message: str,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    left, right, truth = textured_pair(160, 120)
    cv2.imwrite(str(tmp_path / 'l.png'), left)
    cv2.imwrite(str(tmp_path / 'r.png'), right)
    cv2.imwrite(str(tmp_path / 'truth.png'), truth.astype(np.uint8))
    cv2.imwrite(str(tmp_path / 'wrong_size.png'), np.zeros((8, 8), np.uint8))
    cv2.imwrite(str(tmp_path / 'colour.png'), np.zeros((120, 160, 3), np.uint8))
    cv2.imwrite(str(tmp_path / 'truth256.png'), truth.astype(np.uint16) * 256)
    pair = [str(tmp_path / 'l.png'), str(tmp_path / 'r.png')]
    if extra == ['--swapped']:
        pair, extra = pair[::-1], []
    resolved = [str(config_path(a)) if a.endswith('.yaml') else
                str(tmp_path / a) if a.endswith('.png') else a for a in extra]
    assert main([*pair, *resolved]) == 1
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err


def test_a_calibration_of_another_resolution_is_scaled_as_the_driver_does(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The package's 320x240 rig on a 160x120 pair: scaled, with a warning; a pair of another
    aspect ratio is refused."""
    calibration = ['--calibration', str(config_path('stereo_left.yaml')),
                   str(config_path('stereo_right.yaml'))]
    for size, status in (((160, 120), 0), ((160, 100), 1)):
        left, right, _ = textured_pair(*size)
        cv2.imwrite(str(tmp_path / 'l.png'), left)
        cv2.imwrite(str(tmp_path / 'r.png'), right)
        assert main([str(tmp_path / 'l.png'), str(tmp_path / 'r.png'), *calibration,
                     '--json', str(tmp_path / 's.json')]) == status
        err = capsys.readouterr().err
        if status == 0:
            assert 'the calibration of 320x240 is scaled to it' in err, err
            assert json.loads((tmp_path / 's.json').read_text())['size'] == [160, 120]
        else:
            assert ('the calibration is for 320x240 images, the pair is 160x100: another aspect '
                    'ratio') in err, err


def test_scores_of_a_small_map_by_hand() -> None:
    truth, known = truth_from_image(np.array([[10, 20, 0], [30, 40, 50]], np.uint16), 0.5)
    np.testing.assert_array_equal(truth, [[5, 10, 0], [15, 20, 25]])
    disparity = np.array([[5.5, 13.0, 7.0], [16.5, 0.0, 25.0]], np.float32)
    valid = np.array([[True, True, True], [True, False, True]])
    confidence = np.array([[0.9, 0.1, 0.5], [0.2, 0.0, 0.8]], np.float32)
    scores = score_disparity(disparity, valid, truth, known, confidence)
    # Scored: 5.5 (0.5 off), 13 (3), 16.5 (1.5), 25 (0); unknown and invalid pixels are not.
    assert (scores.known, scores.scored, scores.density) == (5, 4, 0.8)
    assert scores.bad_rates == {1.0: 0.5, 2.0: 0.25}
    assert scores.mean_abs_error_px == pytest.approx(5.0 / 4)
    assert scores.rms_error_px == pytest.approx(np.sqrt((0.25 + 9 + 2.25) / 4))
    # Most confident: 0.9 (0.5 off) and 0.8 (0); the others 0.2 (1.5) and 0.1 (3).
    assert (scores.bad_2px_confident_half, scores.bad_2px_other_half) == (0.0, 0.5)
    with pytest.raises(ValueError, match='no known pixel'):
        score_disparity(disparity, valid, truth, np.zeros_like(known))
    with pytest.raises(ValueError, match='differ in size'):
        score_disparity(disparity[:1], valid, truth, known)


def test_strings_are_read_as_text_and_numbers_in_any_yaml_form(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``lr_check=none`` and ``confidence_texture=1e1`` (a string to YAML 1.1) are taken."""
    from mocap_ros.tools.disparity_tool import disparity_params

    params = disparity_params(['lr_check=none', 'confidence_texture=1e1', 'prefilter_type=xsobel'],
                              calibrated=False, num_disparities=None)
    assert (params.lr_check, params.confidence_texture) == ('none', 10.0)
    with pytest.raises(ValueError, match="lr_check 'off' is not one of"):
        disparity_params(['lr_check=off'], calibrated=False, num_disparities=None)


def test_maps_go_into_a_folder_given_as_out(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    left, right, _ = textured_pair(160, 120)
    cv2.imwrite(str(tmp_path / 'l.png'), left)
    cv2.imwrite(str(tmp_path / 'r.png'), right)
    (tmp_path / 'maps').mkdir()
    assert main([str(tmp_path / 'l.png'), str(tmp_path / 'r.png'), '--out',
                 str(tmp_path / 'maps'), '--json', str(tmp_path / 'f.json')]) == 0
    assert sorted(p.name for p in (tmp_path / 'maps').iterdir()) == [
        'confidence.png', 'disparity.pfm', 'disparity.png']
    # A folder not there yet, named with a trailing slash, is made.
    assert main([str(tmp_path / 'l.png'), str(tmp_path / 'r.png'), '--out',
                 f'{tmp_path / "new"}/']) == 0
    assert (tmp_path / 'new' / 'disparity.pfm').is_file()
    # Strict JSON: no NaN even where a figure is undefined.
    json.loads((tmp_path / 'f.json').read_text(), parse_constant=pytest.fail)
