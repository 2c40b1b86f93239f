"""Without depth, IPPE's two readings of the face (its tilt and the mirrored tilt) are told apart by
perspective, weakly at a distance, and by the DC pins' parallax, their tips lying deeper than the
face. A pin whose bore was not found has nothing to check its fit, so the face's other centres must
rule out the mirror too (``no_plane_pin_mirror``)."""

from ccs_pose.geometry import rotation_angle_deg
from ccs_pose.params import Params

from drawing import PICKED_UNDER_THIS_OPENCV, assert_rule_untrusts_a_gross_pose, trusted_gross

FAMILIES = ("video", "processing", "real", "default")
"""The families of the set the frame was picked from (``simulate --seed 3411 --frames 312``)."""


def _frame(i: int):
    from ccs_pose.sim.simulate import frames_alone
    from ccs_viz.commands.eval import _as_if

    return _as_if(next(frames_alone(312, 3411, [i], FAMILIES)), False, True)


def test_a_pose_whose_tilt_rests_on_unconfirmed_dc_pins_is_no_trusted_gross_pose_without_depth():
    """Frame 155 (real, glare): neither DC bore found, both pins on the truth within a pixel, the
    sleeves 1.5-3.4 px off on soft edges; the eight centres fit a pose 5.8° off within their σ, and
    the six face centres alone fit its mirror, 52° away, nearly as well."""
    assert_rule_untrusts_a_gross_pose(_frame(155), "without the DC pins 3 and 4", no_plane_pin_mirror=0)


def test_a_dc_pin_without_its_bore_keeps_a_pose_its_face_decides():
    """Frame 60 (default, LED): the DC- bore not found, its pin placing the centre; the other seven
    centres' perspective rules out the mirror by themselves, and the pose (0.9° off) is trusted."""
    from ccs_pose import run

    frame = _frame(60)
    tr = run(frame, Params())
    assert not trusted_gross(tr, frame)
    if PICKED_UNDER_THIS_OPENCV:
        assert 3 in tr.circles and 1 not in tr.circles
        assert tr.ok and rotation_angle_deg(tr.pose.R, frame.truth.R) < 1.0
