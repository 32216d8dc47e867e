"""One-line messages for bags that cannot be opened, with the repair the user can try.

rosbags raises many unrelated exception types, with messages that name the library's view of
the problem ("File end magic is invalid.") rather than the user's (the recorder was killed and
the MCAP file has no footer). The hints name the tool that repairs each case.
"""

from __future__ import annotations

from pathlib import Path

_HINTS = (
    ('end magic', 'the MCAP file is cut short (a recorder killed before it closed the file?): '
                  '`mcap recover FILE -o REPAIRED.mcap` writes a readable copy'),
    ('file magic', 'not an MCAP file'),
    ('malformed', 'the sqlite3 file is damaged: `sqlite3 FILE .recover | sqlite3 REPAIRED.db3` '
                  'may save its messages'),
    ('not a database', 'the file is not an sqlite3 database'),
    ('index looks damaged', 'a ROS 1 bag cut short: `rosbag reindex FILE` repairs it'),
    ('metadata file', 'give the .mcap or .db3 file itself'),
)


def bag_open_error(path: Path | str, exc: BaseException) -> str:
    """Describe why the bag at ``path`` could not be opened, in one line."""
    text = str(exc).strip()
    first = text.splitlines()[0] if text else type(exc).__name__
    lowered = first.lower()
    hint = next((hint for key, hint in _HINTS if key in lowered), '')
    if 'metadata file' in lowered:
        first = 'no metadata.yaml'
    return f'cannot open bag {str(path)!r}: {first}' + (f'; {hint}' if hint else '')
