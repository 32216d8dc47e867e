"""Where the package's installed data (config/, the msg_defs/ README) lives."""

from __future__ import annotations

import sys
from pathlib import Path

PACKAGE = 'mocap_ros'


def share_dir() -> Path:
    """Return the folder holding ``config/`` and ``msg_defs/``.

    A colcon install has them under ``share/mocap_ros`` (found through the ament index); a
    source or editable install keeps them beside the ``mocap_ros`` package at the repository
    root; a plain ``pip install`` puts them under ``<prefix>/share/mocap_ros``, which no
    ament index names unless ``AMENT_PREFIX_PATH`` is set.
    """
    source_root = Path(__file__).resolve().parent.parent
    if (source_root / 'config').is_dir() and (source_root / 'package.xml').is_file():
        return source_root
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE))
    except (ImportError, LookupError, ValueError, OSError) as exc:
        installed = Path(sys.prefix) / 'share' / PACKAGE
        if (installed / 'config').is_dir():
            return installed
        raise FileNotFoundError(f'cannot find the {PACKAGE} share directory: {exc}') from exc


def config_path(name: str) -> Path:
    """Return the path of ``config/<name>``."""
    return share_dir() / 'config' / name


def resolve_url(url: str, default_name: str) -> Path:
    """Resolve a camera_info URL as camera_info_manager does, for local files.

    Args:
        url: empty (the package's ``config/<default_name>``), a path, ``file:///abs/path``,
            or ``package://<package>/<path inside its share directory>``.
        default_name: the file of ``config/`` an empty URL stands for.

    Raises:
        ValueError: another scheme, or a package that is not installed.

    """
    if not url:
        return config_path(default_name)
    if url.startswith('file://'):
        return Path(url.removeprefix('file://'))
    if url.startswith('package://'):
        package, _, inside = url.removeprefix('package://').partition('/')
        if not package or not inside:
            raise ValueError(f'{url!r} is not package://<package>/<path>')
        if package == PACKAGE:
            return share_dir() / inside
        try:
            from ament_index_python.packages import get_package_share_directory

            return Path(get_package_share_directory(package)) / inside
        except (ImportError, LookupError, ValueError, OSError) as exc:
            raise ValueError(f'{url}: package {package!r} not found ({exc})') from exc
    if '://' in url:
        raise ValueError(f'{url!r}: only paths, file:// and package:// URLs are read')
    return Path(url)
