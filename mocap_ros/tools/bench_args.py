"""Argument types of the ``mocap_bench`` subcommands: a bad value is one line and exit 2."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def number_in(low: float, high: float, integer: bool = False,
              low_open: bool = False) -> Callable[[str], float]:
    """A type accepting a finite number in ``[low, high]`` (``(low, high]`` if ``low_open``)."""

    def parse(text: str) -> float:
        try:
            value = int(text) if integer else float(text)
        except ValueError as exc:
            kind = 'an integer' if integer else 'a number'
            raise argparse.ArgumentTypeError(f'{text!r} is not {kind}') from exc
        below = value <= low if low_open else value < low
        if not math.isfinite(value) or below or value > high:
            bracket = '(' if low_open else '['
            raise argparse.ArgumentTypeError(
                f'{text} is not in {bracket}{_shown(low)}, {_shown(high)}]')
        return value

    return parse


def _shown(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else f'{value:g}'


def count(high: int) -> Callable[[str], int]:
    """A type accepting an integer from 1 to ``high``."""
    parse = number_in(1, high, integer=True)
    return lambda text: int(parse(text))


def gesture(text: str) -> str:
    """A built-in gesture of the synthetic scene."""
    from mocap_ros.core.synth.gestures import gesture_names

    if text not in gesture_names():
        raise argparse.ArgumentTypeError(f'no gesture {text!r} (one of '
                                         f'{", ".join(gesture_names())})')
    return text
