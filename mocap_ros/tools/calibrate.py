r"""mocap_calibrate: stereo calibration from chessboard pairs, written as camera_info YAML files.

Examples::

    mocap_calibrate --images test/data/opencv_chessboard --left-pattern 'left*.jpg' \\
        --right-pattern 'right*.jpg' --board 9x6 --square 0.025 --out config/
    mocap_calibrate --camera 0 --right-camera 1 --pairs 15 --out my_rig/

Live capture keeps a pair when the board is seen in both images, at most one pair per
``--interval`` seconds (move the board between them). The output folder receives
``stereo_left.yaml`` and ``stereo_right.yaml`` (with rectification R and P), ready for the
stereo_driver's ``left_camera_info_url`` / ``right_camera_info_url``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mocap_ros.core.camera_info import save_camera_info
from mocap_ros.core.stereo_calibration import (
    Board,
    Image,
    StereoCalibrationResult,
    calibrate_stereo,
    find_corners,
)
from mocap_ros.core.stereo_sources import (
    CameraSource,
    FrameError,
    ImageFolderSource,
    SourceError,
)


def parse_board(text: str) -> tuple[int, int]:
    """Parse ``COLSxROWS`` (inner corners)."""
    try:
        columns, rows = (int(v) for v in text.lower().split('x'))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f'board must be COLSxROWS, e.g. 9x6, not {text!r}') \
            from exc
    if columns < 2 or rows < 2:
        raise argparse.ArgumentTypeError('a board needs at least 2x2 inner corners')
    return columns, rows


def build_parser() -> argparse.ArgumentParser:
    """Command-line options."""
    parser = argparse.ArgumentParser(
        prog='mocap_calibrate', description='Stereo calibration from chessboard pairs.')
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument('--images', type=Path, help='folder of left/right image pairs')
    source.add_argument('--camera', help='left (or side-by-side) camera device, e.g. 0')
    parser.add_argument('--right-camera', default='',
                        help='right camera device (empty: --camera is side by side)')
    parser.add_argument('--left-pattern', default='left*', help='glob of left images')
    parser.add_argument('--right-pattern', default='right*', help='glob of right images')
    parser.add_argument('--width', type=int, default=640, help='live capture width')
    parser.add_argument('--height', type=int, default=480, help='live capture height')
    parser.add_argument('--pairs', type=int, default=15, help='live: pairs to collect')
    parser.add_argument('--interval', type=float, default=1.0,
                        help='live: minimum seconds between kept pairs')
    parser.add_argument('--timeout', type=float, default=300.0,
                        help='live: give up after this many seconds')
    parser.add_argument('--board', type=parse_board, default=(9, 6),
                        help='inner corners COLSxROWS (default 9x6)')
    parser.add_argument('--square', type=float, default=0.025,
                        help='square size, metres (default 0.025)')
    parser.add_argument('--estimate-intrinsics', action='store_true',
                        help='refine intrinsics in the stereo fit instead of fixing them')
    parser.add_argument('--out', type=Path, default=Path('.'),
                        help='folder for stereo_left.yaml and stereo_right.yaml')
    parser.add_argument('--left-name', default='stereo_left', help='left camera_name')
    parser.add_argument('--right-name', default='stereo_right', help='right camera_name')
    return parser


def folder_pairs(args: argparse.Namespace) -> list[tuple[str, Image, Image]]:
    """Every pair of the image folder."""
    source = ImageFolderSource(args.images, args.left_pattern, args.right_pattern, rate_hz=1.0)
    if not source.paired_by_name:
        print(f'warning: no left and right image names in common ({args.left_pattern} / '
              f'{args.right_pattern}): pairing the files in order', file=sys.stderr)
    read = []
    for name in source.pair_names:
        try:
            frame = source.read()
        except FrameError as exc:  # one bad file costs its pair, not the calibration
            print(f'{name}: {exc} -> SKIPPED', file=sys.stderr)
            continue
        if frame is None:
            break
        read.append((name, frame.left, frame.right))
    pairs = []
    if read:
        # The size of most pairs is the camera's; another is a stray file.
        sizes = Counter(left.shape[:2] for _, left, _ in read)
        size = max(sizes, key=lambda s: (sizes[s], s))
        for name, left, right in read:
            if left.shape[:2] != size:
                print(f'{name}: {left.shape[1]}x{left.shape[0]}, not the {size[1]}x{size[0]} '
                      'of most pairs -> SKIPPED', file=sys.stderr)
                continue
            pairs.append((name, left, right))
    if not pairs:
        raise ValueError(f'none of the {len(source.pair_names)} image pairs in {args.images} '
                         'could be used (see above)')
    return pairs


def live_pairs(args: argparse.Namespace, board: Board) -> list[tuple[str, Image, Image]]:
    """Collect pairs with the board in view from a live source."""
    source = CameraSource(args.camera, args.right_camera, args.width, args.height, fps=30.0)
    pairs: list[tuple[str, Image, Image]] = []
    deadline = time.monotonic() + args.timeout
    last_kept = -np.inf
    try:
        while len(pairs) < args.pairs and time.monotonic() < deadline:
            try:
                frame = source.read()
            except FrameError:
                continue
            if frame is None:
                break
            if time.monotonic() - last_kept < args.interval:
                continue
            if find_corners(frame.left, board) is None or find_corners(frame.right, board) is None:
                continue
            last_kept = time.monotonic()
            pairs.append((f'live{len(pairs):02d}', frame.left.copy(), frame.right.copy()))
            print(f'kept pair {len(pairs)}/{args.pairs}')
    finally:
        source.close()
    return pairs


def report(result: StereoCalibrationResult) -> None:
    """Print detections and the fit's figures."""
    for detection in result.detections:
        state = 'ok' if detection.usable else 'SKIPPED'
        print(f'{detection.name}: left {"found" if detection.left_found else "not found"}, '
              f'right {"found" if detection.right_found else "not found"} -> {state}')
    print(f'pairs used: {result.pairs_used}/{len(result.detections)}')
    print(f'RMS left {result.rms_left:.3f} px, right {result.rms_right:.3f} px, '
          f'stereo {result.rms_stereo:.3f} px')
    t = result.translation_m
    print(f'baseline {result.baseline_m:.4f} m (T = [{t[0]:.4f}, {t[1]:.4f}, {t[2]:.4f}] m), '
          f'rectified f = {result.calibration.focal_px:.1f} px')
    for warning in calibration_warnings(result):
        print(f'warning: {warning}', file=sys.stderr)


#: Largest chessboard square taken, metres (a printed board's squares are centimetres).
_LARGEST_SQUARE_M = 1.0
#: Stereo reprojection RMS above which the fit is suspect, px (a good one is well below 1).
_SUSPECT_RMS_PX = 1.0
#: Rectified focal length over the cameras' beyond which the rectification zooms suspiciously.
_SUSPECT_ZOOM = 1.5


def calibration_warnings(result: StereoCalibrationResult) -> list[str]:
    """What in a finished fit suggests bad pairs or a poorly constrained lens model."""
    warnings = []
    if result.rms_stereo > _SUSPECT_RMS_PX:
        warnings.append(f'stereo RMS {result.rms_stereo:.2f} px is high: are the left and right '
                        'images of each pair taken at the same moment, and paired right?')
    camera_f = float(np.mean([result.calibration.left.K[0, 0], result.calibration.right.K[0, 0]]))
    zoom = result.calibration.focal_px / camera_f
    if not 1.0 / _SUSPECT_ZOOM <= zoom <= _SUSPECT_ZOOM:
        warnings.append(f'the rectified image is zoomed {zoom:.2f}x against the cameras (f '
                        f'{result.calibration.focal_px:.0f} against {camera_f:.0f} px): the '
                        'distortion is poorly constrained; use views whose board reaches the '
                        'image corners')
    return warnings


def main(argv: Sequence[str] | None = None) -> int:
    """Run the tool; user mistakes print one line and return 1."""
    args = build_parser().parse_args(argv)
    board = Board(args.board[0], args.board[1], args.square)
    try:
        if not (math.isfinite(args.square) and 0 < args.square <= _LARGEST_SQUARE_M):
            raise ValueError(f'--square must be a size in metres, above 0 and at most '
                             f'{_LARGEST_SQUARE_M:g}, got {args.square:g}')
        pairs = folder_pairs(args) if args.images is not None else live_pairs(args, board)
        result = calibrate_stereo(pairs, board, fix_intrinsics=not args.estimate_intrinsics,
                                  names=(args.left_name, args.right_name))
        report(result)
        left_path = args.out / f'{args.left_name}.yaml'
        right_path = args.out / f'{args.right_name}.yaml'
        save_camera_info(result.calibration.left, left_path)
        save_camera_info(result.calibration.right, right_path)
    except (ValueError, SourceError, OSError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    print(f'wrote {left_path} and {right_path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
