"""PnP's outlier rule asks each weighed centre's own σ (``Params.outlier_false_alarm``): a centre that
stands out against the others' small errors but lies within its own claimed scatter is kept; one
far beyond its σ is still dropped."""

import numpy as np
import pytest

from ccs_pose import Params
from ccs_pose.params import BEFORE_THEY_EXISTED
from ccs_pose.pose import reprojection, weighted_lm_fit
from ccs_pose.robust.solve import _beyond_own_sigma, _leverage, _object_points, _weighed_outlier, select_centres
from ccs_pose.sim.simulate import frames_alone

from drawing import INTR, PICKED_UNDER_THIS_OPENCV, assert_more_centres_on_truth

SIGMA = np.array([0.77, 0.74, 1.29, 1.29, 1.83, 0.31, 0.31, 1.91])
"""Eight centres' σ (px) as PnP weighed them on a dark frame (tune13 0002): the DC bores, the
sleeves and pins, and last the shroud found by its integrated step."""
CIDS = [1, 2, 5, 6, 7, 8, 9, 10]


def _fit(rng, offset: np.ndarray, noise: np.ndarray = SIGMA, sigma: np.ndarray = SIGMA):
    """The weighted residuals (in ``sigma``) and Jacobian PnP's weighted LM leaves of the eight centres
    of a socket 300 mm away, tilted 10°, measured with ``noise`` (σ px) plus ``offset`` (n, 2 px)."""
    ks, cids = select_centres(CIDS)
    obj = _object_points(ks, cids, Params())
    rvec, tvec = np.radians([10.0, -6.0, 3.0]), np.array([5.0, -3.0, 300.0])
    uv = reprojection(obj, rvec, tvec, INTR) + rng.normal(size=(8, 2)) * noise[:, None] + offset
    _, _, res, jac = weighted_lm_fit(uv, obj, INTR, rvec, tvec, sigma)
    return res, jac


def test_a_right_centre_is_called_beyond_its_sigma_at_about_the_stated_rate():
    rng = np.random.default_rng(3701)
    hits = [_beyond_own_sigma(res, _leverage(jac), 0.05) for res, jac in
            (_fit(rng, np.zeros((8, 2))) for _ in range(3000))]
    assert 0.03 < np.mean(hits) < 0.08


def test_a_faint_rim_within_its_sigma_is_kept_and_a_centre_far_beyond_its_sigma_dropped():
    """As on that frame, the other centres err a tenth of their σ, the shroud 1.9 px (its σ 1.9): the
    old rule dropped it for standing out against them; it is no outlier by its own σ. A sleeve fitted
    6.1 px off, 4.7 times its σ, is dropped as before."""
    rng = np.random.default_rng(3703)
    within = np.zeros((8, 2))
    within[7] = (1.9, 0.0)
    quiet = np.where(np.arange(8) < 7, 0.1 * SIGMA, 0.0)
    kept = dropped_before = 0
    for _ in range(50):
        res, jac = _fit(rng, within, quiet)
        kept += _weighed_outlier(res, jac, SIGMA, CIDS, Params()) is None
        dropped_before += _weighed_outlier(res, jac, SIGMA, CIDS, Params(outlier_false_alarm=0.0)) == 7
    assert kept == 50 and dropped_before >= 40, (kept, dropped_before)
    wrong = np.zeros((8, 2))
    wrong[2] = (5.0, 3.5)
    assert all(_weighed_outlier(*_fit(rng, wrong, quiet), SIGMA, CIDS, Params()) == 2 for _ in range(20))


def test_dark_frames_keep_a_centre_within_its_sigma():
    """Frames 51 (dark, glare: the shroud 1.9 px off at σ 1.9 px), 84 and 109 (dark, LED and daylight:
    the sleeve 8) of ``simulate --frames 208 --seed 3705 --family dark --family processing+dark
    --family material+dark``: the old rule dropped the centre for standing out against the pins'
    and bores' tenths of a pixel; kept, it lies on its true centre and no pose turns further."""
    frames = frames_alone(208, 3705, (51, 84, 109), ("dark", "processing+dark", "material+dark"))
    assert_more_centres_on_truth(frames, Params(), Params(outlier_false_alarm=0.0), new_pose_within_deg=1.0,
                                 more=PICKED_UNDER_THIS_OPENCV)


def test_the_rate_is_validated_and_off_for_recordings_made_before_it():
    with pytest.raises(ValueError, match="outlier_false_alarm must be in"):
        Params(outlier_false_alarm=0.5)
    assert BEFORE_THEY_EXISTED["outlier_false_alarm"] == 0.0
