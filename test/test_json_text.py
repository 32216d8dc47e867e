"""The tools' JSON: strict, with undefined figures as null."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mocap_ros.tools.json_text import json_text


def test_nan_and_infinities_become_null_at_any_depth() -> None:
    data = {'median': float('nan'), 'rows': [1.5, float('inf'), (np.float64(-np.inf), 2)],
            'nested': {'ok': 3, 'bad': np.float64('nan')}, 'name': 'NaN'}
    text = json_text(data)
    assert text.endswith('\n')
    assert json.loads(text, parse_constant=pytest.fail) == {
        'median': None, 'rows': [1.5, None, [None, 2]], 'nested': {'ok': 3, 'bad': None},
        'name': 'NaN'}
    assert '\n' not in json_text(data, indent=None).rstrip('\n')
