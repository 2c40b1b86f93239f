"""Soft edges keep their rims; a dark pose whose PnP tilt is uncertain is judged against that uncertainty."""

import numpy as np

from ccs_pose import Params, run
from ccs_pose.geometry import rotation_angle_deg
from ccs_pose.robust.state import PlaneFusion
from ccs_pose.robust.trust import _plane_disagreement_limit

from drawing import assert_new_circles_on_truth, lit_family_frames


def test_soft_edged_rims_are_kept_where_the_pose_puts_them_and_land_on_their_true_centres():
    """On real-looking frames every rim's edge points scatter more than a clean render's: judged
    against the frame's own scatter, more circles are kept than with the fixed RMS limit alone,
    each one kept only now within 3 px of its true centre (eval's tolerance), and no pose is lost
    or turned by more than a degree from the one the fixed limit gave (a new pose within 1° of
    the truth). Against the truth the poses are 0.2-1.4° off either way (rotation RMS on the
    real family is about 0.5°): what the rule must not do is move them."""
    # the lit edge measurement and the crops' darkness as this rule was written under: later rules
    # (a rough fit kept where the pose puts it, forced polarities, ...) find some of these circles too
    as_written = {"edge_rms_pose_false_alarm": 0.0, "edge_both_polarities": 0, "narrow_look_noise_threshold": 0,
                  "dark_rim_statistics": 0, "dark_floor_by_cnr": 0, "lit_rims_by_step": 0}
    before = Params(edge_rms_relative=0.0, **as_written)
    found = {"now": 0, "before": 0}
    for frame in lit_family_frames(12, 1921, "real", tilt_deg=10.0, near_mm=250.0):
        tr, old = run(frame, Params(**as_written)), run(frame, before)
        assert tr.ok or not old.ok, (frame.name, tr.reason)
        if tr.ok:
            ref = old.pose.R if old.ok else frame.truth.R
            assert rotation_angle_deg(tr.pose.R, ref) < 1.0, frame.name
        assert_new_circles_on_truth(tr, old, frame)
        found["now"] += len(tr.circles)
        found["before"] += len(old.circles)
    assert found["now"] > found["before"], found


def _plane(disagreement_deg: float, pnp_sigma_deg: float, sigma_deg: float) -> PlaneFusion:
    return PlaneFusion(normal=[0.0, 0.0, 1.0], points=80, flange_points=40, rms_mm=0.6, sigma_deg=sigma_deg,
                       pnp_sigma_deg=pnp_sigma_deg, disagreement_deg=disagreement_deg, distance_gap_mm=0.0,
                       distance_used=True, moved_deg=0.0, moved_mm=0.0)


def test_the_tilt_check_widens_with_pnps_own_uncertainty_and_never_narrows_below_the_degrees():
    """A well-fixed PnP tilt (σ 0.5°) is held to the 6° of the parameters; one uncertain by 4°
    (pin blobs in the dark) to 3 σ of the two tilts together, 12°; with 0 σ, the degrees alone."""
    assert _plane_disagreement_limit(_plane(5.0, 0.5, 0.3), 6.0, 3.0) == 6.0
    assert abs(_plane_disagreement_limit(_plane(8.0, 4.0, 0.8), 6.0, 3.0) - 3.0 * np.hypot(4.0, 0.8)) < 1e-9
    assert _plane_disagreement_limit(_plane(8.0, 4.0, 0.8), 6.0, 0.0) == 6.0


def test_the_relative_edge_limit_is_for_soft_edges_not_for_noise():
    """A crop a little above the dark limit but still noisy (CNR 2.4: a denoised night frame) scatters
    every rim alike from noise, not blur: there a fit twice the others' scatter is as likely a wrong
    edge, and once turned a 416 mm night frame's pose 70° with four wrong circles. Only a crop clear
    of its noise gets the relative limit; a clean, low-contrast photograph of black plastic does."""
    from ccs_pose.darkness import Darkness
    from ccs_pose.robust.measure import _soft_not_noisy

    assert not _soft_not_noisy(Darkness(noise_sigma=1.35, contrast=3.3, cnr=2.44, smoothing_px=1.57, gain=5.5))
    assert not _soft_not_noisy(Darkness(noise_sigma=3.0, contrast=4.0, cnr=1.3, smoothing_px=3.0, gain=9.0))
    assert _soft_not_noisy(Darkness(noise_sigma=1.0, contrast=18.0, cnr=18.0, smoothing_px=1.0, gain=1.4))
    assert _soft_not_noisy(None)
