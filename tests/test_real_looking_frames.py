"""Real-looking frames (28R's own set, seed 2801): a bright spot in the J1772 ring on a sleeve's rim
(a reflection on the rim's rounding) takes that rim's edge, so it is looked for there too, everywhere
in the ring but within a sleeve pin's glow (``measure._pin_glows``); the circles a tilted PnP
pose missed are looked for again from the pose the face plane corrected; and a lit shroud its edges
could not place is placed by its integrated step (29A's own set, seed 2901); without depth, a sleeve a
spot crosses weighs no more than the spot leaves it, and a pose that shows the face from behind is
not trusted."""

import dataclasses

from ccs_pose import Params
from ccs_pose.sim.simulate import frames_alone

from drawing import PICKED_UNDER_THIS_OPENCV, assert_more_centres_on_truth

FAMILIES = ("real", "chamfer0+real", "real+processing", "video")
"""``ccs-viz simulate --frames 208 --seed 2801 --boxes always`` with these families (28R's own set)."""


def test_a_spot_on_a_sleeves_rim_is_taken_out_and_the_sleeve_found_on_its_true_centre():
    """Frames 1 (a spot on sleeve 9's rim) and 137 (one over sleeve 8's), and two where the spot lies
    elsewhere: more centres than when a spot within a whole hole's radius of a sleeve is never looked
    for, each new one within 3 px of its true centre; no pose lost or turned 0.3° further."""
    assert_more_centres_on_truth(frames_alone(208, 2801, (1, 137, 9, 83), FAMILIES), Params(),
                                 Params(spot_clear_of_pins=0), new_pose_within_deg=1.0,
                                 more=PICKED_UNDER_THIS_OPENCV)


def test_a_dc_bore_the_tilted_pnp_pose_missed_is_found_from_the_fused_pose_on_its_true_centre():
    """Frame 5 (chamfer0+real, daylight): PnP on seven centres predicts the DC- bore 7 px off; from
    the face plane's pose it is found, within 3 px of its true centre, and no pose is lost or turned
    0.3° further (frames 1 and 9: all 8 either way)."""
    # as the frames were picked under: the boxes' tilt sampled again, and a step-found shroud's σ from
    # its step alone (under OpenCV 4.10 ``faint_arc_sigma`` leaves frame 5 untrusted either way, with
    # a DC pin 12 px off in the untrusted trace: no pose, but no look from the fused pose to test)
    as_picked = Params(tilt_fits=3, faint_arc_sigma=0)
    assert_more_centres_on_truth(frames_alone(208, 2801, (5, 1, 9), FAMILIES), as_picked,
                                 as_picked.replace(look_from_fused=0), new_pose_within_deg=1.0,
                                 more=PICKED_UNDER_THIS_OPENCV)


def test_a_lit_shroud_its_edges_could_not_place_is_found_by_its_integrated_step_on_its_true_centre():
    """Frames 35 and 147 (real, glare) of ``ccs-viz simulate --frames 208 --seed 2901 --boxes always
    --family real`` (29A's own set): the shroud's dozen edge points, pulled off by the sleeves'
    wells, are dropped as an outlier; its step summed along the pose's ellipse places it within
    3 px of its true centre (``measure.rims_by_step``), and no pose is lost or turned 0.3° further
    (frame 2: all 8 either way)."""
    assert_more_centres_on_truth(frames_alone(208, 2901, (35, 147, 2), ("real",)), Params(),
                                 Params(lit_rims_by_step=0), new_pose_within_deg=1.0, more=PICKED_UNDER_THIS_OPENCV)


FAMILIES13 = ("default", "chamfer0", "chamfer1", "chamfer2", "tolerance", "housing", "material", "exposure", "dark",
              "processing", "real", "distortion", "video")
"""``ccs-viz simulate --frames 416 --seed S --boxes always`` with these families (28T's set, seed 223;
the lead's diagnosis set, seed 143)."""


def _without_depth(seed: int, i: int):
    """Frame ``i`` of a 416-frame set over ``FAMILIES13``, as a camera without depth gives it."""
    return dataclasses.replace(next(frames_alone(416, seed, [i], FAMILIES13)), depth_mm=None)


def _no_gross_trusted_and_once_there_was(frame, before: Params) -> None:
    """No pose 5° or more off is handed on as trusted; under the OpenCV the frame was picked with, one
    was with ``before``."""
    from ccs_pose import run
    from ccs_pose.geometry import rotation_angle_deg

    new = run(frame, Params())
    assert not (new.ok and rotation_angle_deg(new.pose.R, frame.truth.R) > 5.0)
    if PICKED_UNDER_THIS_OPENCV:
        old = run(frame, before)
        assert old.ok and rotation_angle_deg(old.pose.R, frame.truth.R) > 5.0


def test_a_sleeve_whose_rim_runs_through_a_bright_spot_does_not_carry_a_pose_without_depth():
    """28T's frame 196 (real, LED, no depth): a spot on sleeve 9's rim took its edge, the fit pixels off
    at a 0.15 px σ, and with no face plane the pose followed it 8° off, trusted. With the spot's core
    in that sleeve's σ, no such pose is handed on."""
    _no_gross_trusted_and_once_there_was(_without_depth(223, 196), Params(spot_found_again=0))


def test_a_pose_that_shows_the_socket_from_behind_is_not_trusted():
    """The lead's frame 168 (chamfer2, LED, no depth): five centres fit a pose 144° off, its face turned
    away from the camera, within their σ; it is untrusted for that alone (and for its rims' shapes:
    ``no_plane_rim_shape``)."""
    _no_gross_trusted_and_once_there_was(_without_depth(143, 168), Params(face_towards_camera=0,
                                                                          no_plane_rim_shape=0))
