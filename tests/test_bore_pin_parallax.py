"""Without depth nothing but the centres fixes the tilt, and PnP takes a DC bore's centre before its
pin's: a bore fitted on another feature tilts the pose by degrees at a σ of tenths of a pixel. The pin
fitted too is an independent witness: the two centres must part as the pose's parallax parts a rim
and a pin tip of their depths (``no_plane_bore_pin``)."""


from drawing import assert_rule_untrusts_a_gross_pose

FAMILIES = ("default", "chamfer0", "chamfer1", "chamfer2", "tolerance", "housing", "material", "exposure", "dark",
            "processing", "real", "distortion", "video")
"""The families of the set the frame was picked from (``simulate --seed 3037 --frames 208``)."""


def test_a_bore_its_own_pin_contradicts_is_no_trusted_gross_pose_without_depth():
    """Frame 168 (chamfer2, LED): the DC+ bore's contour fit lies 3.5 px off at a σ of 0.34 px and its
    pin's edge fit on the truth; on the bore, PnP's eight centres gave a pose 21° off."""
    from ccs_pose.sim.simulate import frames_alone
    from ccs_viz.commands.eval import _as_if

    frame = _as_if(next(frames_alone(208, 3037, [168], FAMILIES)), False, True)
    assert_rule_untrusts_a_gross_pose(frame, "bore's centre and its pin's", no_plane_bore_pin=0)
