"""A sleeve's pin is not taken for its hole, so the last narrow look may run until all eight centres are found."""

from ccs_pose import Params
from ccs_pose.model import CIRCLES, DIMENSIONS
from ccs_pose.robust import measure

from drawing import assert_more_centres_on_truth, lit_family_frames


def test_a_fit_smaller_than_its_hole_by_more_than_the_holes_edge_can_sit_inside_is_the_pin():
    inside = DIMENSIONS["sleeve_hole_radius"].tolerance_mm + DIMENSIONS["sleeve_rim_chamfer"].mm \
        + DIMENSIONS["sleeve_rim_chamfer"].tolerance_mm
    for cid in (5, 7):
        limit = 1.0 - inside / CIRCLES[cid].radius_mm
        assert measure._is_pin(cid, 0.97 * (limit - 0.01), 0.97)
        assert not measure._is_pin(cid, 0.97 * (limit + 0.01), 0.97)
    assert not measure._is_pin(1, 0.5, 1.0) and not measure._is_pin(10, 0.5, 1.0), "only a sleeve holds a pin"


def test_looking_until_all_eight_finds_more_centres_each_on_its_true_centre_and_turns_no_pose():
    """Lit real-looking frames: the narrow look from PnP's pose until all eight are found keeps
    more centres than the look for frames of six or fewer, each new one within 3 px of its true
    centre (eval's tolerance); no pose is lost or turned 0.3° further from the truth."""
    # the rims' edge depth then (now the socket model's 1.0 mm), and the trimmed fit's own face normal
    # (its cell-mean normal turns one frame's 8-centre pose 0.06° further, past the 0.3° margin)
    as_written = {"rim_depth_mm": 1.7, "depth_plane_window_px": 0.0}
    assert_more_centres_on_truth(lit_family_frames(14, 1943, "real", tilt_deg=12.0, near_mm=220.0),
                                 Params(**as_written), Params(narrow_look_until=7, **as_written),
                                 new_pose_within_deg=1.0)


def test_a_sleeve_whose_pin_took_the_edge_vote_is_measured_past_its_pin_on_its_true_centre():
    """Lit processed frames: a sleeve's fit too small for its hole (its bright pin's edge took the
    polarity vote) is measured again with each polarity forced; more centres are found than when
    that fit is only rejected, each new one within 3 px of its true centre, and no pose is lost
    or turned 0.3° further from the truth. (Compared with a sleeve seen by its pin's glow left
    unused, ``sleeve_by_pin`` 0, as when it was written: that rule now finds some of these too.)"""
    assert_more_centres_on_truth(lit_family_frames(12, 2622, "processing", tilt_deg=12.0, near_mm=220.0),
                                 Params(sleeve_by_pin=0), Params(sleeve_by_pin=0, edge_both_polarities=0))
