"""A rim whose edge points scatter past the RMS limit is kept where PnP's pose says its centre is."""

import math

from ccs_pose import Params
from ccs_pose.robust import measure

from drawing import assert_more_centres_on_truth, lit_family_frames


class _Fit:
    def __init__(self, rms_px: float, n: int):
        self.rms_px, self.points = rms_px, [None] * n


def test_a_rough_fit_counts_only_within_the_poses_and_its_own_scatter_at_the_false_alarm_rate():
    k = math.sqrt(-2.0 * math.log(0.01))  # χ² with 2 dof exceeded with probability 1 %
    fit = _Fit(0.9, 72)  # the centre's σ per axis: 0.9 / 6 = 0.15 px
    sigma = math.hypot(0.2, 0.15)
    assert measure._where_the_pose_says(0.99 * k * sigma, fit, 0.2, 0.01)
    assert not measure._where_the_pose_says(1.01 * k * sigma, fit, 0.2, 0.01)
    assert not measure._where_the_pose_says(0.0, fit, 0.0, 0.01), "no pose scatter: the RMS limit alone"
    assert not measure._where_the_pose_says(0.0, fit, 0.2, 0.0), "rate 0: the RMS limit alone"


def test_rough_rims_on_their_predicted_centres_give_more_centres_each_on_its_true_centre():
    """Lit real-looking frames (soft, denoised edges): keeping a fit over its RMS limit that lies
    where the pose predicts it finds more centres than the RMS limits alone, each new one within
    3 px of its true centre (eval's tolerance); no pose is lost or turned 0.3° further off."""
    as_written = {"dark_rim_statistics": 0, "dark_floor_by_cnr": 0,  # the crops' darkness read as then
                  "lit_rims_by_step": 0}  # and no rim placed by its step, which finds these centres too
    frames = lit_family_frames(12, 2613, "real", tilt_deg=12.0, near_mm=220.0)
    assert_more_centres_on_truth(frames, Params(**as_written), Params(edge_rms_pose_false_alarm=0.0, **as_written),
                                 new_pose_within_deg=1.0)
