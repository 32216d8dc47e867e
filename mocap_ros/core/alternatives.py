"""Alternative elbow positions on the elbow circle (paper section 3.3, equation 1).

When a pose is invalid the elbow is rotated about the shoulder-hand axis by these angles,
exponentially denser near the current elbow so that the chosen alternative moves it least.
"""

from __future__ import annotations

import numpy as np

from mocap_ros.core.body_model import FloatArray

DEFAULT_ALTERNATIVES = 20


def alternative_angles(count: int = DEFAULT_ALTERNATIVES) -> FloatArray:
    """Return the ``count`` rotations of equation (1), nearest first.

    ``n = count / 2``; ``theta_2i = pi / 100 ** ((n - i) / n)``, ``theta_2i+1 = -theta_2i``
    for ``i = 0 .. n-1``. The smallest pair is ``+-pi/100``; the largest stays below ``pi``
    (``pi / 100 ** (1/n)``), so the opposite side of the circle is never reached exactly.

    Args:
        count: the number ``N`` of alternatives, a positive even number.

    Returns:
        ``(count,)`` angles in radians ordered ``+t0, -t0, +t1, -t1, ...`` with ``t0 < t1 < ...``.

    Raises:
        ValueError: ``count`` is not a positive even integer.

    """
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)):
        raise ValueError(f'number of alternatives must be an integer, got {count!r}')
    if count <= 0 or count % 2:
        raise ValueError(f'number of alternatives must be positive and even, got {count}')
    n = count // 2
    i = np.arange(n, dtype=np.float64)
    positive = np.pi / 100.0 ** ((n - i) / n)
    out = np.empty(count, dtype=np.float64)
    out[0::2] = positive
    out[1::2] = -positive
    return out
