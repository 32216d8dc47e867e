r"""mocap_disparity: the disparity node's matching on one stereo pair of image files.

Examples::

    mocap_disparity left.png right.png --truth disp.png --out out/pair
    mocap_disparity im0.png im1.png --truth disp0.pfm --param max_match_width=0 \
        --num-disparities 256
    mocap_disparity left.png right.png --calibration left.yaml right.yaml --json scores.json

The pair is rectified with the camera_info YAML files of ``--calibration``; without them it is
taken as already rectified and searched over ``--num-disparities`` (at matching size: images
wider than ``max_match_width`` are matched at 1/2 or 1/4 of their size, as in the node).
Parameters come from ``config/disparity.yaml``, each ``--param NAME=VALUE`` overriding one;
with ``--calibration`` the node's depth range applies, ``min_depth_m`` to ``max_depth_m``
(``--param max_depth_m=0`` scores a deep scene without the far limit).
With ``--truth`` (a PNG or PFM of true disparities; 0 or infinite = unknown; ``--truth-scale``
px per file unit, e.g. 1/256 for KITTI) it prints Middlebury's bad-pixel rates, the density,
and the 2 px rate on the more and the less confident half of the pixels. ``--out PREFIX``
writes ``PREFIX_disparity.pfm`` (px, infinite where invalid), ``PREFIX_disparity.png``
(colour) and ``PREFIX_confidence.png``. Exit status 1 with one line for a file or option
that cannot be used.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from mocap_ros.core.camera_info import StereoCalibration, ideal_stereo, load_stereo_calibration
from mocap_ros.core.disparity import (
    DisparityParams,
    DisparityProcessor,
    DisparityResult,
    sparse_match_warning,
)
from mocap_ros.core.disparity_scores import DisparityScores, score_disparity, truth_from_image
from mocap_ros.ros.params import load_defaults
from mocap_ros.tools.json_text import json_text

#: Focal length and baseline of the rig assumed for an uncalibrated (rectified) pair: they
#: only convert disparities to depths, which this tool does not report.
_ASSUMED_FOCAL_PX = 500.0
_ASSUMED_BASELINE_M = 0.1

#: Settings in metres, which only a calibrated pair gives a meaning.
_DEPTH_PARAMS = ('min_depth_m', 'max_depth_m')


def build_parser() -> argparse.ArgumentParser:
    """Command-line options."""
    parser = argparse.ArgumentParser(
        prog='mocap_disparity', description=__doc__.splitlines()[0].split(': ', 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('left', type=Path, help='left image file')
    parser.add_argument('right', type=Path, help='right image file')
    parser.add_argument('--calibration', nargs=2, type=Path, metavar=('LEFT_YAML', 'RIGHT_YAML'),
                        help='camera_info YAML of each camera, scaled to the pair if taken at '
                        'another resolution of the same aspect (default: a rectified pair)')
    parser.add_argument('--num-disparities', type=int,
                        help='disparity range at matching size without --calibration '
                        '(multiple of 16; default: the config\'s num_disparities)')
    parser.add_argument('--param', action='append', default=[], metavar='NAME=VALUE',
                        help='a disparity parameter (config/disparity.yaml), repeatable')
    parser.add_argument('--truth', type=Path, help='true disparities (PNG or PFM)')
    parser.add_argument('--truth-scale', type=float, default=1.0,
                        help='px per unit of the truth file (default 1)')
    parser.add_argument('--out', metavar='PREFIX',
                        help='write the maps as PREFIX_disparity.pfm and so on (into PREFIX '
                        'when it is a folder or ends with /)')
    parser.add_argument('--json', type=Path, metavar='PATH', help='write the figures here')
    return parser


def _read_image(path: Path, flags: int = cv2.IMREAD_COLOR) -> np.ndarray:
    if not path.is_file():  # before OpenCV, which would also warn on stderr
        raise ValueError(f'image {path} not found')
    image = cv2.imread(str(path), flags)
    if image is None:
        raise ValueError(f'cannot read the image {path}')
    return image


def disparity_params(overrides: Sequence[str], calibrated: bool,
                     num_disparities: int | None) -> DisparityParams:
    """The config's parameters with ``NAME=VALUE`` overrides (values read as YAML).

    Raises:
        ValueError: an unknown name, a malformed override or a rejected value.

    """
    values = dict(load_defaults('disparity'))
    defaults = {f.name: f.default for f in fields(DisparityParams)}
    if not calibrated:
        values['min_depth_m'] = 0.0  # no metric rig: the range is num_disparities
        if num_disparities is not None:
            values['num_disparities'] = num_disparities
    for item in overrides:
        name, sep, text = item.partition('=')
        if not sep or name not in defaults:
            raise ValueError(f'--param {item!r}: expected NAME=VALUE with NAME one of '
                             f'{", ".join(sorted(defaults))}')
        if not calibrated and name in _DEPTH_PARAMS:
            raise ValueError(f'--param {name} needs --calibration: without it the pair has no '
                             'metric rig, and --num-disparities sets the range')
        values[name] = _param_value(text, defaults[name])
    params = DisparityParams.from_mapping(values)
    try:
        params.validate()
    except (TypeError, ValueError) as exc:
        raise ValueError(f'disparity parameters: {exc}') from exc
    return params


def _param_value(text: str, default: object) -> object:
    """``text`` as YAML, read the way the setting's type needs.

    A string setting takes the text itself (YAML reads ``off`` or ``no`` as false), and a
    number setting also takes what YAML 1.1 leaves a string, such as ``1e3``.
    """
    if isinstance(default, str):
        return text
    value = yaml.safe_load(text)
    if isinstance(value, str) and isinstance(default, float):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def _calibration(args: argparse.Namespace, width: int, height: int) -> StereoCalibration:
    if args.calibration is None:
        return ideal_stereo(width, height, _ASSUMED_FOCAL_PX, _ASSUMED_BASELINE_M)
    calibration = load_stereo_calibration(*args.calibration)
    if calibration.size == (width, height):
        return calibration
    # As the stereo driver does with frames of another size than the calibration's.
    calibrated = f'{calibration.size[0]}x{calibration.size[1]}'
    try:
        scaled = calibration.scaled(width, height)
    except ValueError:
        raise ValueError(f'the calibration is for {calibrated} images, the pair is '
                         f'{width}x{height}: another aspect ratio') from None
    print(f'mocap_disparity: warning: the pair is {width}x{height}: the calibration of '
          f'{calibrated} is scaled to it; right only if the cameras were calibrated at another '
          'resolution of the same field of view', file=sys.stderr)
    return scaled


def write_maps(out: str, result: DisparityResult) -> list[Path]:
    """Write the disparity (PFM, px, inf where invalid; PNG in colour) and the confidence.

    ``out`` is the files' prefix (``PREFIX_disparity.pfm``), or their folder if it is one or
    ends with a slash.
    """
    prefix = Path(out)
    into_folder = out.endswith(('/', os.sep)) or prefix.is_dir()
    (prefix if into_folder else prefix.parent).mkdir(parents=True, exist_ok=True)
    disparity = np.where(result.valid, result.disparity, np.inf).astype(np.float32)
    shown = np.zeros(disparity.shape, np.uint8)
    if result.valid.any():
        span = max(result.max_disparity - result.min_disparity, 1e-6)
        scaled = (result.disparity - result.min_disparity) / span * 255.0
        shown = np.clip(scaled, 0, 255).astype(np.uint8)
    colour = cv2.applyColorMap(shown, cv2.COLORMAP_JET)
    colour[~result.valid] = 0
    kinds = ('disparity.pfm', 'disparity.png', 'confidence.png')
    if into_folder:
        paths = [prefix / kind for kind in kinds]
    else:
        paths = [prefix.with_name(f'{prefix.name}_{kind}') for kind in kinds]
    images = (disparity, colour, np.round(result.confidence * 255.0).astype(np.uint8))
    for path, image in zip(paths, images, strict=True):
        if not cv2.imwrite(str(path), image):
            raise ValueError(f'cannot write {path}')
    return paths


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Match the pair; return the figures (JSON-able)."""
    left, right = _read_image(args.left), _read_image(args.right)
    if left.shape != right.shape:
        raise ValueError(f'the images differ in size: {left.shape[1]}x{left.shape[0]} and '
                         f'{right.shape[1]}x{right.shape[0]}')
    height, width = left.shape[:2]
    params = disparity_params(args.param, args.calibration is not None, args.num_disparities)
    processor = DisparityProcessor(_calibration(args, width, height), params)
    try:
        result = processor.process(left, right)
        started = time.perf_counter()  # the second run: maps and buffers are warm
        processor.process(left, right)
        elapsed_ms = (time.perf_counter() - started) * 1e3
        figures: dict[str, Any] = {
            'size': [width, height], 'matched_at': f'1/{processor.downsample}',
            'downsample': processor.downsample,
            'disparities': processor.num_disparities,
            'max_disparity_px': result.max_disparity,
            'min_disparity': processor.min_disparity, 'ms_per_pair': round(elapsed_ms, 2),
            'valid_fraction': float(result.valid.mean()),
            'matched_fraction': result.matched_fraction,
        }
    finally:
        processor.close()
    if not result.valid.any():
        highest = processor.min_disparity + processor.num_disparities - 1
        raise ValueError(f'no pixel was matched over disparities {processor.min_disparity}..'
                         f'{highest}{_matching_size(processor.downsample)}: are the images left '
                         'and right in that order, rectified, and of a textured scene?')
    if args.truth is not None:
        values = _read_image(args.truth, cv2.IMREAD_UNCHANGED)
        truth, known = truth_from_image(values, args.truth_scale)
        if truth.shape != result.disparity.shape:
            raise ValueError(f'the truth is {truth.shape[1]}x{truth.shape[0]}, the pair '
                             f'{width}x{height}')
        if known.any() and float(truth[known].max()) >= width:
            raise ValueError(f'the truth holds disparities up to {truth[known].max():.0f} px '
                             f'in {width} px wide images: give the px per file unit with '
                             '--truth-scale (e.g. 0.00390625 for KITTI\'s 1/256)')
        scores: DisparityScores = score_disparity(result.disparity, result.valid, truth, known,
                                                  result.confidence)
        figures['truth'] = scores.as_dict()
        beyond = known & (truth > result.max_disparity + 0.5)
        figures['truth_beyond_range'] = float(beyond.sum() / max(int(known.sum()), 1))
    if args.out is not None:
        figures['written'] = [str(p) for p in write_maps(args.out, result)]
    return figures


def _matching_size(factor: int) -> str:
    return f' at 1/{factor} size' if factor > 1 else ''


def report(figures: dict[str, Any]) -> None:
    """Print the figures as a few lines."""
    width, height = figures['size']
    print(f'{width}x{height}, matched at {figures["matched_at"]} size over '
          f'{figures["disparities"]} disparities from {figures["min_disparity"]}: '
          f'{figures["ms_per_pair"]:.1f} ms per pair, '
          f'{100 * figures["valid_fraction"]:.1f} % of the pixels valid')
    scores = figures.get('truth')
    if scores:
        rates = ', '.join(f'{100 * v:.2f} % > {k}' for k, v in scores['bad_rates'].items())
        print(f'against the truth ({scores["known"]} known pixels): density '
              f'{100 * scores["density"]:.1f} %, bad {rates}, mean error '
              f'{scores["mean_abs_error_px"]:.2f} px, rms {scores["rms_error_px"]:.2f} px')
        if scores['bad_2px_confident_half'] is not None:
            confident, other = scores['bad_2px_confident_half'], scores['bad_2px_other_half']
            print(f'bad > 2px on the more confident half {100 * confident:.2f} %, on the other '
                  f'half {100 * other:.2f} %')
    for path in figures.get('written', []):
        print(f'wrote {path}')
    sparse = sparse_match_warning(figures['matched_fraction'])
    if sparse is not None:
        print(f'warning: {sparse}', file=sys.stderr)
    beyond = figures.get('truth_beyond_range', 0.0)
    if beyond > 0.001:
        print(f'note: {100 * beyond:.1f} % of the true disparities lie beyond the searched '
              f'range (up to {figures["max_disparity_px"]:g} px); a larger --num-disparities '
              'finds them', file=sys.stderr)
    if figures['downsample'] > 1 and scores:
        print(f'note: matched at {figures["matched_at"]} size, as the node matches images '
              'this wide (max_match_width); --param max_match_width=0 matches at full size, '
              'for a score at full resolution', file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the tool; a file or option that cannot be used prints one line and returns 1."""
    args = build_parser().parse_args(argv)
    try:
        figures = run(args)
        if args.json is not None:
            args.json.write_text(json_text(figures), encoding='utf-8')
    except (ValueError, OSError) as exc:
        print(f'mocap_disparity: error: {exc}', file=sys.stderr)
        return 1
    report(figures)
    if args.json is not None:
        print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
