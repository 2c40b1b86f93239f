"""What the narrow look from PnP's pose misses at the usual edge threshold is looked for at the noise's."""

from ccs_pose import Params
from ccs_pose.darkness import THRESHOLD_SIGMAS, Darkness, gradient_noise

from drawing import assert_more_centres_on_truth, lit_family_frames


def test_the_gradient_noise_follows_the_crops_noise_its_smoothing_and_its_gain():
    clean = Darkness(noise_sigma=2.0, contrast=60.0, cnr=30.0, smoothing_px=1.0, gain=1.0)
    assert abs(THRESHOLD_SIGMAS * gradient_noise(clean) - 1.97) < 0.01  # well under the usual 3 levels a px
    assert gradient_noise(Darkness(2.0, 60.0, 30.0, 1.0, 3.0)) == 3.0 * gradient_noise(clean)
    assert gradient_noise(Darkness(2.0, 60.0, 30.0, 2.0, 1.0)) == gradient_noise(clean) / 4.0
    assert gradient_noise(Darkness(0.1, 60.0, 30.0, 1.0, 1.0)) == gradient_noise(Darkness(1.0, 60.0, 30.0, 1.0, 1.0)), \
        "a camera's denoising reads less noise than its image keeps: the floor"


def test_faint_rims_the_pose_vouches_for_give_more_centres_each_on_its_true_centre():
    """Lit real-looking frames (low contrast behind soft edges, a glare spot): the narrow look's
    second pass at the crop's noise threshold finds more centres than the usual threshold alone,
    each new one within 3 px of its true centre; no pose is lost or turned 0.3° further off."""
    # the rims' edge depth the frames were picked under (fitted to the renderer), and no rim placed by
    # its integrated step (``measure.rims_by_step``, which finds some of these circles too)
    picked = Params(rim_depth_mm=1.7, lit_rims_by_step=0)
    assert_more_centres_on_truth(lit_family_frames(12, 2631, "real", tilt_deg=12.0, near_mm=220.0), picked,
                                 picked.replace(narrow_look_noise_threshold=0))
