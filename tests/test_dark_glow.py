"""On a dark, smoothed crop what a bore or a sleeve shows is often its pin's glow, not its rim: the
sleeves' fits shrink to about 0.7 of their rims, and a DC bore's fit at 0.7 of its rim is the lit pin
inside it, its centre pixels off where the light falls. Such a fit must be weighed as the lit pin's,
told by its size at the depth map's scale (``dark_bore_glow``, ``dark_sleeve_glow``)."""

import math
from types import SimpleNamespace

from ccs_pose import trace as T
from ccs_pose.darkness import Darkness
from ccs_pose.model import CIRCLES, LARGE_RADIUS_MM
from ccs_pose.params import Params
from ccs_pose.robust import sigma

from drawing import PICKED_UNDER_THIS_OPENCV, trusted_gross

PX_PER_MM = 1.64  # a socket about 427 mm away at f = 700 px
SMOOTHING_PX = 3.0
SHRUNK = 0.7  # what the sleeves' and a glow's fits measure of their rims on such a crop


def _fit(radius_mm: float) -> T.EllipseFit:
    r = radius_mm * PX_PER_MM
    return T.EllipseFit(-1, 40, (600.0, 300.0), (r, r), 0.0, None, None, None, 0.2, "edges")


def _look(fits: dict[int, T.EllipseFit], dark: bool = True, depth: bool = True, **params) -> SimpleNamespace:
    cnr = 0.5 if dark else 8.0
    tr = SimpleNamespace(fits=list(fits.values()), circles={c: i for i, c in enumerate(fits)})
    scene = SimpleNamespace(darkness=Darkness(5.0, 5.0 * cnr, cnr, SMOOTHING_PX, 1.0),
                            large_px=LARGE_RADIUS_MM * PX_PER_MM if depth else None)
    return SimpleNamespace(tr=tr, p=Params(**params), centre_sigma={}, spot_sigma={}, scene=scene)


def _sigmas(fits: dict[int, T.EllipseFit], **kw) -> dict[int, float]:
    cids = list(fits)
    return dict(zip(cids, sigma.centres(_look(fits, **kw), cids)))


def test_a_dark_bore_fitted_on_its_pins_glow_is_held_to_the_lit_ring_though_the_sleeves_shrink_alike():
    fits = {**{c: _fit(SHRUNK * CIRCLES[c].radius_mm) for c in (5, 6, 7, 8, 9)},
            1: _fit(SHRUNK * CIRCLES[1].radius_mm),  # the DC- pin's glow
            2: _fit(0.95 * CIRCLES[2].radius_mm)}  # the DC+ bore's own rim
    on = _sigmas(fits, dark_sleeve_glow=0)
    old = _sigmas(fits, dark_sleeve_glow=0, dark_bore_glow=0)
    assert math.isclose(on[1], math.hypot(old[1], sigma.of_lit_ring(fits[1])))
    assert on[1] > 3 * old[1]  # at the sleeves' scale the glow passed for the bore's rim
    assert on[2] == old[2]
    assert _sigmas(fits, dark=False, dark_sleeve_glow=0)[1] < old[1] + 1e-12  # a lit crop: as it was


def test_a_dark_sleeve_fitted_on_its_pins_glow_holds_the_pin_lit_from_one_side():
    fits = {7: _fit(SHRUNK * CIRCLES[7].radius_mm), 9: _fit(CIRCLES[9].radius_mm),
            5: _fit(SHRUNK * CIRCLES[5].radius_mm), 8: _fit(CIRCLES[8].radius_mm)}
    on, off = _sigmas(fits), _sigmas(fits, dark_sleeve_glow=0)
    for c in (7, 5):
        pin = sigma.sleeve_pin_mm(c) * PX_PER_MM
        assert math.isclose(on[c], math.hypot(off[c], sigma.of_sleeve_glow(pin)))
        assert on[c] > off[c]
    for c in (9, 8):  # a rim's size: its own edge
        assert on[c] == off[c]
    assert _sigmas(fits, depth=False) == _sigmas(fits, depth=False, dark_sleeve_glow=0)  # no scale to tell
    assert _sigmas(fits, dark=False) == _sigmas(fits, dark=False, dark_sleeve_glow=0)


def test_a_dark_real_frame_whose_ac_sleeves_are_their_pins_glow_is_no_trusted_gross_pose_upper_box_only():
    """29A's real2901 frame 202 (real, dark), the detector's upper box only: the AC sleeves 7 and 9
    fitted on their pins' glows 2.8-4.5 px off at a σ of 0.74 px rolled a trusted pose by 6°."""
    from ccs_pose import run
    from ccs_pose.sim.simulate import frames_alone
    from ccs_viz.commands.eval import _as_if

    frame = _as_if(next(frames_alone(208, 2901, [202], ("real",))), True, False)
    tr = run(frame, Params())
    assert not trusted_gross(tr, frame)
    alone = run(frame, Params(dark_sleeve_glow=0))  # the pins' glows' roll (``robust.roll``) untrusts it too
    assert not trusted_gross(alone, frame)
    rivals = run(frame, Params(dark_sleeve_glow=0, free_roll_false_alarm=0.0))  # the box's other turns (no DC bore)
    assert not trusted_gross(rivals, frame)
    if PICKED_UNDER_THIS_OPENCV:
        old = run(frame, Params(dark_sleeve_glow=0, free_roll_false_alarm=0.0, upper_box_rivals=0))
        assert trusted_gross(old, frame)
