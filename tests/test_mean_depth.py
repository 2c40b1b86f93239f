"""The crop's mean depth (``classify.mean_depth``): every invalid kind of depth left out."""

import numpy as np

from ccs_pose.classify import mean_depth
from ccs_pose.frame import Rect


def test_the_mean_depth_leaves_out_nan_zero_negative_and_both_infinities():
    d = np.full((20, 30), 400.0, np.float32)
    d[5, 5:10] = 500.0
    truth = float(d[2:18, 3:27].mean())
    for bad in (np.nan, 0.0, -3.0, np.inf, -np.inf):
        e = d.copy()
        e[10:12, 10:15] = bad  # inside the crop
        kept = e[2:18, 3:27]
        kept = kept[np.isfinite(kept) & (kept > 0)]
        assert mean_depth(e, Rect(3, 2, 27, 18)) == float(kept.mean())
        assert abs(mean_depth(e, Rect(3, 2, 27, 18)) - truth) < 2.0
    e = d.copy()
    e[2:18, 3:27] = np.inf
    assert mean_depth(e, Rect(3, 2, 27, 18)) is None  # no valid depth at all
    e[2:18, 3:27] = np.nan
    assert mean_depth(e, Rect(3, 2, 27, 18)) is None
    assert mean_depth(None, Rect(3, 2, 27, 18)) is None
