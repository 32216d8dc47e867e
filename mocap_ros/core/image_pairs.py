"""Left and right image files of a folder, paired by the part of the name that varies.

``left*.jpg`` and ``right*.jpg`` pair ``left07.jpg`` with ``right07.jpg``, not with the
seventh right file in sorted order: with one file missing on each side, sort order pairs
every later left image with the wrong right one, and a calibration from such pairs is wrong
without any sign of it. The key of a file is what the pattern's wildcards matched, without
the file's extension (so ``left1.png`` also pairs with ``right1.jpg``). Only image files
count, so ``left*`` does not take ``left_intrinsics.yml``.
"""

from __future__ import annotations

import glob
import re
from dataclasses import dataclass
from pathlib import Path

#: Extensions of the image files OpenCV reads (lower case).
IMAGE_EXTENSIONS = frozenset({
    '.bmp', '.dib', '.jpeg', '.jpg', '.jpe', '.jp2', '.png', '.webp', '.pbm', '.pgm', '.ppm',
    '.pxm', '.pnm', '.pfm', '.sr', '.ras', '.tiff', '.tif', '.exr', '.hdr', '.pic',
})

_SHOWN = 5  # unpaired names listed in a message


@dataclass(frozen=True)
class ImageFilePairs:
    """Paired image paths, in the natural order of the left files' names (numbers as numbers).

    Attributes:
        left: left image paths.
        right: the right image path of each left one.
        by_name: True when paired by name; False when no name matched on the other side and
            the two equally long lists were paired in natural order (the caller should say so).

    """

    left: list[str]
    right: list[str]
    by_name: bool


def _wildcard_regex(pattern: str) -> re.Pattern[str]:
    """``pattern`` (a glob) as a regex with one group per wildcard."""
    parts = []
    index = 0
    while index < len(pattern):
        char = pattern[index]
        if char == '*':
            parts.append('(.*)')
        elif char == '?':
            parts.append('(.)')
        elif char == '[' and ']' in pattern[index + 2:]:
            end = pattern.index(']', index + 2)
            body = pattern[index + 1:end]
            if body.startswith('!'):
                body = '^' + body[1:]
            parts.append(f'([{body}])')
            index = end
        else:
            parts.append(re.escape(char))
        index += 1
    return re.compile(''.join(parts) + r'\Z', re.DOTALL)


def natural_key(text: str) -> list[str | tuple[int, int | str]]:
    """Sort key reading runs of digits as numbers: ``frame9`` before ``frame10``.

    Digits after a point are a decimal fraction and compare as written: ``t_12.45`` before
    ``t_12.5`` (a name made of ``time.time()``).
    """
    key: list[str | tuple[int, int | str]] = []
    parts = re.split(r'(\d+)', text)
    for index, part in enumerate(parts):
        if index % 2 == 0:
            key.append(part)
        elif index >= 3 and parts[index - 1] == '.':  # digits '.' digits: a fraction
            key.append((1, part))
        else:
            key.append((0, int(part)))
    return key


def _keys(folder: Path, pattern: str) -> dict[str, str]:
    """Key -> path of the image files matching ``pattern`` in ``folder``, in natural order."""
    regex = _wildcard_regex(pattern)
    keys: dict[str, str] = {}
    # The folder is a path, not a pattern: `run [2]` or `take*1` name one folder.
    for path in sorted(glob.glob(str(Path(glob.escape(str(folder))) / pattern)),
                       key=natural_key):
        if Path(path).suffix.lower() not in IMAGE_EXTENSIONS or not Path(path).is_file():
            continue
        relative = Path(path).relative_to(folder).as_posix()
        found = regex.match(relative)
        wild = ''.join(found.groups()) if found else relative
        suffix = Path(relative).suffix
        key = wild[: -len(suffix)] if suffix and wild.endswith(suffix) else wild
        if key in keys:
            raise ValueError(f'{Path(keys[key]).name} and {Path(path).name} both match '
                             f'{pattern!r} with {key!r}: which one to pair is unclear')
        keys[key] = path
    return keys


def _names(paths: list[str]) -> str:
    shown = ', '.join(Path(p).name for p in paths[:_SHOWN])
    return shown + (f' and {len(paths) - _SHOWN} more' if len(paths) > _SHOWN else '')


def pair_image_files(folder: str | Path, left_pattern: str, right_pattern: str) -> ImageFilePairs:
    """Pair the image files of ``folder`` that match the two globs.

    Raises:
        ValueError: no image matches a pattern, or some images have no partner while others
            do (naming them), or, with no name in common, the two sides differ in number.

    """
    folder = Path(folder)
    left, right = _keys(folder, left_pattern), _keys(folder, right_pattern)
    if not left and not right:
        raise ValueError(f'no images match {left_pattern!r} / {right_pattern!r} in '
                         f'{str(folder)!r}')
    if not left or not right:
        found, missing = (left_pattern, right_pattern) if left else (right_pattern, left_pattern)
        raise ValueError(f'{len(left) or len(right)} images match {found!r} but none match '
                         f'{missing!r} in {str(folder)!r}')
    common = [key for key in left if key in right]
    if not common:
        if len(left) != len(right):
            raise ValueError(f'{len(left)} left images ({left_pattern}) but {len(right)} right '
                             f'ones ({right_pattern}) in {folder}, and no name in common to '
                             'pair them by')
        return ImageFilePairs(list(left.values()), list(right.values()), by_name=False)
    alone_left = [path for key, path in left.items() if key not in right]
    alone_right = [path for key, path in right.items() if key not in left]
    if alone_left or alone_right:
        sides = []
        if alone_left:
            sides.append(f'left images without a right one: {_names(alone_left)}')
        if alone_right:
            sides.append(f'right images without a left one: {_names(alone_right)}')
        raise ValueError(f'{"; ".join(sides)} (in {folder}, paired by the part of the name '
                         f'that {left_pattern!r} and {right_pattern!r} leave open)')
    return ImageFilePairs([left[k] for k in common], [right[k] for k in common], by_name=True)
