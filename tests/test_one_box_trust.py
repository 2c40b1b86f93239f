"""With the detector's upper box alone (`eval --upper-only`) the face plane fixes the tilt and the
roll rests on the circles: a lone DC bore taken for the other one rolls the pose by 35°, and the
sleeves are then measured where that pose puts them. Such a pose is untrusted with its reason: the
centres fit no pose within their σ, or another look read them as a pose 35° away. Frames of
`ccs-viz simulate --seed 2611 --boxes always --distance 250:600 --angles 22` over the 13 families.
And the centres' σ holds what a rim's chamfer lit from one side does to its centre."""

import dataclasses

import numpy as np
import pytest

from ccs_pose import Params, run
from ccs_pose import trace as T
from ccs_pose.frame import Rectangles
from ccs_pose.geometry import rotation_angle_deg
from ccs_pose.robust import sigma

from drawing import PICKED_UNDER_THIS_OPENCV

# (seed, index): (family, lighting, R, t_mm)
_FRAMES = {
    (2611, 127): ("housing", "glare",
                  [[0.9282642393909453, -0.3716905744035378, -0.013100334633810986],
                   [0.35647278032890084, 0.8791082786288708, 0.3163791891556191],
                   [-0.10607854991718584, -0.2983534000908184, 0.9485423500833873]],
                  [10.385283133447047, 11.880444312017548, 560.4709955445422]),
    (2611, 109): ("chamfer0", "daylight",
                  [[0.8967111434125318, -0.4254746859653414, 0.12198531420824335],
                   [0.3418450267472203, 0.8408022716698316, 0.41975411569518023],
                   [-0.28116027985471564, -0.3346981200388563, 0.8994031718169962]],
                  [-36.409219269846346, -82.70356541476477, 478.8305872401594]),
}
BEFORE = {"centre_sigma_chamfer": 0.0, "plane_fit_false_alarm": 0.0, "rival_looks": 0, "plane_gate_bounded": 0,
          "free_roll_false_alarm": 0.0}
PICKED_UNDER = {"rim_depth_mm": 1.7, "rim_depth_fit": 0, "depth_plane_window_px": 0.0}
"""The rims' edge depth the frames were picked under (its default then, fitted to the renderer; now
the socket model's), held fixed in PnP, and the trimmed fit's own face normal: which looks a frame
gets, and what each finds, moves with them."""


def _upper_only(key):
    from ccs_pose.sim import render
    from ccs_pose.sim.variants import draw_variant

    seed, i = key
    family, lighting, R, t = _FRAMES[key]
    variant = draw_variant(family, np.random.default_rng([seed, i, 0xFA]), True)
    frame = render(np.array(R), np.array(t), lighting, [seed, i], name=f"{i:04d}", index=i, variant=variant)
    return dataclasses.replace(frame, rects=Rectangles(frame.rects.upper))


def _gross(tr, frame) -> bool:
    return tr.ok and (rotation_angle_deg(tr.pose.R, frame.truth.R) > 5.0
                      or np.linalg.norm(tr.pose.t_mm - frame.truth.t_mm) > 10.0)


@pytest.mark.parametrize(("key", "rules", "says"), [
    ((2611, 127), ("plane_fit_false_alarm", "rival_looks", "plane_gate_bounded"), None),
    ((2611, 109), ("rival_looks",), "the roll is not known (one DC bore seen, taken for DC-)")])
def test_a_lone_dc_bore_taken_for_the_other_is_untrusted(key, rules, says):
    """2611/127, 560 mm, glare: the DC+ bore and its pin read as DC-, the sleeves fitted 5-8 px from
    their rims, a pose 34° off in roll that the face plane cannot see; its six centres' best fit
    has a χ² of 40 on 6 dof. 2611/109, 479 mm: the same swap 32° off fits within σ, but the look
    before it (the upper box turned the other way) read seven centres as the right pose, as the
    face plane allows. Both were trusted before, and are without the rules that now untrust them
    (127's by any of three, the bounded plane gate one: its frame then reports another look, untrusted
    for its own reasons)."""
    frame = _upper_only(key)
    # the look from the other reading came after; a sleeve placed by its pin's glow (on by default
    # since) too: these frames show what the rules do without it
    as_written = {**PICKED_UNDER, "dc_swap_look": 0, "sleeve_by_pin": 0}
    old = run(frame, Params(**BEFORE, **as_written))
    assert _gross(old, frame) or not PICKED_UNDER_THIS_OPENCV, old.reason
    without = run(frame, Params(**as_written).replace(**{rule: BEFORE[rule] for rule in rules}))
    assert _gross(without, frame) or not PICKED_UNDER_THIS_OPENCV, without.reason
    tr = run(frame, Params(**as_written))
    assert not _gross(tr, frame)
    if _gross(old, frame):
        assert not tr.ok and tr.failure == T.UNTRUSTED, tr.status
        assert says is None or says in tr.reason, tr.reason


@pytest.mark.parametrize("key", [(2611, 127), (2611, 109)])
def test_a_lone_dc_bore_taken_for_the_other_is_not_trusted_under_the_defaults(key):
    frame = _upper_only(key)
    assert not _gross(run(frame, Params()), frame)


def test_the_other_reading_of_a_lone_dc_bore_is_looked_at_and_reported_when_it_reads_more():
    """2611/109 under the socket model's rim depth: no shortcut's look reads the right roll, so
    only the look from the swapped reading (``dc_swap_look``) shows it, and it finds all 8."""
    frame = _upper_only((2611, 109))
    without = run(frame, Params(dc_swap_look=0))
    assert _gross(without, frame) or not PICKED_UNDER_THIS_OPENCV, without.reason
    tr = run(frame, Params())
    assert not _gross(tr, frame)
    if PICKED_UNDER_THIS_OPENCV:
        assert tr.ok, tr.reason
        assert tr.n_points == 8 and "taken for the other" in tr.notes["match"]


def _fit(radius_px: float, rms: float = 0.1, n: int = 96) -> T.EllipseFit:
    return T.EllipseFit(-1, n, (100.0, 100.0), (radius_px, radius_px), 0.0, None, None, None, rms, "edges")


def test_a_large_rims_sigma_holds_its_chamfer_and_shrinks_with_distance():
    """A DC bore (9.5 mm) 25 px across its radius on 96 crisp points claims 0.16 px from its
    residuals; a light from one side moving its 0.6 mm chamfer's edge by a quarter adds
    0.25 × 0.6 mm × 2.6 px/mm = 0.39 px. Twice as far it is half that; a DC pin has no chamfer."""
    near, far = _fit(25.0), _fit(12.5)
    assert sigma.of_fit(near, 1, None, chamfer=0.0) < 0.17
    assert sigma.of_chamfer(near, 1, 0.25) == pytest.approx(0.25 * 0.6 * 25.0 / 9.5)
    assert sigma.of_chamfer(far, 1, 0.25) == pytest.approx(sigma.of_chamfer(near, 1, 0.25) / 2)
    assert sigma.of_fit(near, 1, None, chamfer=0.25) > 0.4
    assert sigma.of_chamfer(near, 3, 0.25) == 0.0


_FAR = ("chamfer0", "led",
        [[0.9276288642989992, -0.3702481473550446, 0.04920365331463074],
         [0.37254876128616105, 0.9077825369840975, -0.19271296274735333],
         [0.0266854001936678, 0.19709686686214206, 0.9800207724786403]],
        [92.12897897817766, -98.28805989998524, 578.0154956996212])


def test_a_far_pose_with_no_depth_is_held_to_its_rims_edge_depths():
    """2611/316 with its depth dropped, 578 mm, tilted 11°: eight centres 0.1-0.3 px from their
    truth fit the pose to 0.08 px, which claimed a rotation σ of 1.1°; the DC bores against the
    sleeves (their chamfers' depths) tilted it 5.5°. Counting each circle's edge depth, its σ
    is 4°, and 3.3σ reach past a gross failure's 5°."""
    from ccs_pose.sim import render
    from ccs_pose.sim.variants import draw_variant

    family, lighting, R, t = _FAR
    variant = draw_variant(family, np.random.default_rng([2611, 316, 0xFA]), True)
    frame = render(np.array(R), np.array(t), lighting, [2611, 316], name="0316", index=316, variant=variant)
    frame = dataclasses.replace(frame, depth_mm=None)
    old = run(frame, Params(no_plane_edge_depth=0))
    assert _gross(old, frame) or not PICKED_UNDER_THIS_OPENCV, old.reason
    tr = run(frame, Params())
    assert not _gross(tr, frame)
    if _gross(old, frame):
        assert tr.failure == T.UNTRUSTED and "of a gross failure" in tr.reason, tr.reason


def test_the_edge_depths_move_each_group_of_circles_along_the_axis_image():
    """Face-on, a step along the socket's axis moves a point towards the image centre only by the
    perspective; tilted by θ at Z, by about f/Z · sin θ px a mm (1.4 × 0.34 px at 500 mm, 20°),
    and only the points of its own group (the large rims, the sleeves, the DC pins)."""
    import cv2

    from ccs_pose.geometry import rotation_from_euler_deg

    K = np.array([[700.0, 0, 640], [0, 700.0, 360], [0, 0, 1]])
    obj = np.array([[-12.67, 39.79, 1.7], [-10.5, 4.63, 1.7], [-12.67, 39.79, 5.0]])
    rvec = cv2.Rodrigues(rotation_from_euler_deg(20.0, 0.0, 0.0))[0]
    t = np.array([0.0, 0.0, 500.0])
    J, tol = sigma.edge_depth_jacobian(obj, [1, 5, 3], rvec, t, K, np.zeros(5))
    assert J.shape == (6, 3) and list(tol) == [0.6, 0.3, 1.0]
    step = np.hypot(J[0::2], J[1::2])  # px a mm, per point and group
    assert step[0, 0] == pytest.approx(700 / 500 * np.sin(np.radians(20)), rel=0.2)
    assert step[0, 1] == step[0, 2] == step[1, 0] == step[2, 0] == 0.0 and step[1, 1] > 0 and step[2, 2] > 0
    J0, _ = sigma.edge_depth_jacobian(obj, [1, 5, 3], np.zeros(3), t, K, np.zeros(5))
    # face-on only the perspective: f · r / Z² px a mm, 0.11 px for the DC bore 42 mm off the axis
    assert np.hypot(J0[0::2], J0[1::2])[0, 0] == pytest.approx(700 * np.hypot(12.67, 39.79) / 500**2, rel=0.05)
