"""Order statistics as NumPy defines them, without its general-purpose overhead.

``np.median`` partitions at one more index than the median needs (the last, to see a NaN) and
wraps the two middle values in ``np.mean``: on the ten thousand samples of a depth test that is
five times the partition's own cost. ``median`` returns the same float, bit for bit, for a 1-D
array without NaN.
"""

from __future__ import annotations

import numpy as np


def median(x: np.ndarray) -> float:
    """``float(np.median(x))`` of a 1-D array without NaN (the middle value, or the two middle ones'
    sum halved, as ``np.mean`` of two values gives it); NaN for an empty one, as NumPy's."""
    n = len(x)
    if n == 0:
        return float("nan")
    k = n // 2
    if n % 2:
        return float(np.partition(x, k)[k])
    part = np.partition(x, (k - 1, k))
    return float((part[k - 1] + part[k]) / 2.0)
