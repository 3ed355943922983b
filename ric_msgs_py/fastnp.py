"""A boolean reduction for the per-step path.

``mask.all()`` on a few booleans goes through numpy's general reduction machinery: about
0.6 µs here, against 0.2 µs for ``np.count_nonzero``, and the control path of each node
makes several per step. Same results, NaN included (a
comparison with NaN is False before it gets here).
"""

from __future__ import annotations

import numpy as np


def all_true(mask: np.ndarray) -> bool:
    """``mask.all()`` of a boolean array."""
    return np.count_nonzero(mask) == mask.size
