"""The JSON the tools write: strict JSON, with a figure that is undefined (NaN) as null.

Python's ``json`` writes NaN and infinities as the bare words ``NaN`` and ``Infinity``, which
are not JSON: strict parsers (``jq``, JavaScript, most other languages) refuse the file.
"""

from __future__ import annotations

import json
import math
from typing import Any


def _strict(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {key: _strict(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_strict(item) for item in value]
    return value


def json_text(data: Any, indent: int | None = 2) -> str:
    """``data`` as JSON text ending in a newline, NaN and infinities as null."""
    return json.dumps(_strict(data), indent=indent, allow_nan=False) + '\n'
