"""``stats.median`` is ``np.median``, bit for bit, on the arrays it is given (1-D, no NaN)."""

from __future__ import annotations

import math

import numpy as np

from ccs_pose.stats import median


def test_median_is_numpys_bit_for_bit_on_odd_even_tied_and_tiny_arrays():
    rng = np.random.default_rng(34)
    cases = [rng.normal(0, 1, n) for n in (1, 2, 3, 10, 11, 10_682, 10_683)]
    cases += [np.round(rng.normal(0, 1, 1000), 1), np.array([-0.0, 0.0]), np.float32(rng.normal(0, 1, 64))]
    for x in cases:
        assert median(x) == float(np.median(x)), len(x)
        assert median(x.copy()) == median(x)  # the input is left as it was
    x = rng.normal(0, 1, 101)
    before = x.copy()
    median(x)
    assert np.array_equal(x, before)
    assert math.isnan(median(np.array([])))
