"""Where the package's installed data (config/, msg_defs/) lives."""

from __future__ import annotations

from pathlib import Path

PACKAGE = 'mocap_ros'


def share_dir() -> Path:
    """Return the folder holding ``config/`` and ``msg_defs/``.

    A colcon install has them under ``share/mocap_ros``; a source or editable install keeps
    them beside the ``mocap_ros`` package at the repository root.
    """
    source_root = Path(__file__).resolve().parent.parent
    if (source_root / 'config').is_dir() and (source_root / 'package.xml').is_file():
        return source_root
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE))
    except (ImportError, LookupError, ValueError) as exc:
        raise FileNotFoundError(f'cannot find the {PACKAGE} share directory: {exc}') from exc


def config_path(name: str) -> Path:
    """Return the path of ``config/<name>``."""
    return share_dir() / 'config' / name


def msg_defs_dir() -> Path:
    """Return the folder of the bag-only ``.msg`` definitions."""
    return share_dir() / 'msg_defs'
