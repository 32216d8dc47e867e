r"""mocap_urdf: the pose generator's URDF of the upper body, for a given person's size.

Examples::

    mocap_urdf > upper_body.urdf                  # the 1.70 m model
    mocap_urdf --height 1.82 -o upper_body.urdf   # a person 1.82 m tall
    ros2 run robot_state_publisher robot_state_publisher --ros-args \
        -p robot_description:="$(ros2 run mocap_ros mocap_urdf --scale 1.05)" \
        -r joint_states:=/upper_body/joint_states

The document is the one the pose generator publishes on ``/upper_body/robot_description`` once
``/mocap/model_scale`` says ``--scale`` (height / model height), from the same
``config/body_model.yaml``: root link ``body`` (the hips), the REP 155 arm joints of
``/upper_body/joint_states``, and the hand links. Tools that need the description before the
graph runs (robot_state_publisher's parameter, a robot's retargeting set-up) take it from here.
Exit status 1 with one line for a scale or file that cannot be used.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from mocap_ros.core.body_model import load_body_model
from mocap_ros.core.pose_pipeline import SCALE_RANGE
from mocap_ros.core.urdf import urdf_from_model


def build_parser() -> argparse.ArgumentParser:
    """Command-line options."""
    parser = argparse.ArgumentParser(
        prog='mocap_urdf', description=__doc__.splitlines()[0].split(': ', 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    size = parser.add_mutually_exclusive_group()
    size.add_argument('--scale', type=float, default=1.0,
                      help='model scale, height / model height, as on /mocap/model_scale '
                      f'({SCALE_RANGE[0]}..{SCALE_RANGE[1]}; default 1)')
    size.add_argument('--height', type=float, metavar='METRES',
                      help='the person\'s height in metres (instead of --scale)')
    parser.add_argument('--body-model', type=Path, metavar='YAML',
                        help='body model file (default: the package\'s config/body_model.yaml)')
    parser.add_argument('--name', default='upper_body',
                        help='the <robot name> (default %(default)s)')
    parser.add_argument('-o', '--output', type=Path, help='write here instead of standard output')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Print or write the URDF; 1 with a one-line message for an unusable value or file."""
    args = build_parser().parse_args(argv)
    try:
        model = load_body_model(args.body_model)
        ratio = args.scale if args.height is None else args.height / model.dimensions.height
        if not (math.isfinite(ratio) and SCALE_RANGE[0] <= ratio <= SCALE_RANGE[1]):
            what = f'--scale {args.scale}' if args.height is None else f'--height {args.height}'
            raise ValueError(f'{what} gives a model scale of {ratio:g}, outside the range the '
                             f'pose generator accepts, {SCALE_RANGE[0]}..{SCALE_RANGE[1]}')
        document = urdf_from_model(model, ratio, args.name)
        if args.output is None:
            try:
                sys.stdout.write(document)
                sys.stdout.flush()
            except BrokenPipeError:  # `mocap_urdf | head`: the reader has what it wanted
                # Python would report the pipe again when it flushes stdout at exit.
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        else:
            args.output.write_text(document, encoding='utf-8')
    except (OSError, ValueError) as exc:
        print(f'mocap_urdf: error: {exc}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
