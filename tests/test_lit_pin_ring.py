"""On a dark crop a DC pin's ring is its bright crescent, lit from one side: its fitted centre
may lie up to the ring's radius towards the light, and PnP must weigh it so."""

import math
from types import SimpleNamespace

from ccs_pose import trace as T
from ccs_pose.darkness import Darkness
from ccs_pose.model import CIRCLES
from ccs_pose.params import Params
from ccs_pose.robust import sigma

PX_PER_MM = 1.8


def _fit(cid: int, radius_mm: float, source: str = "edges") -> T.EllipseFit:
    r = radius_mm * PX_PER_MM
    return T.EllipseFit(-1, 40, (600.0, 300.0), (r, r), 0.0, None, None, None, 0.2, source)


def _look(fits: dict[int, T.EllipseFit], dark: bool, **params) -> SimpleNamespace:
    cnr = 0.3 if dark else 8.0
    tr = SimpleNamespace(fits=list(fits.values()), circles={c: i for i, c in enumerate(fits)})
    return SimpleNamespace(tr=tr, p=Params(**params), centre_sigma={}, spot_sigma={},
                           scene=SimpleNamespace(darkness=Darkness(5.0, 5.0 * cnr, cnr, 3.0, 1.0), large_px=None))


SLEEVES = {c: CIRCLES[c].radius_mm for c in (5, 6, 7, 8, 9)}


def test_a_dark_dc_pin_ring_is_held_to_its_light_and_a_bore_sized_rim_is_not():
    fits = {**{c: _fit(c, r) for c, r in SLEEVES.items()},
            3: _fit(3, 4.0),  # the DC- pin's crescent
            2: _fit(2, 4.5),  # the DC+ pin's crescent taken for its bore
            1: _fit(1, CIRCLES[1].radius_mm)}  # a DC bore's own rim
    cids = list(fits)
    on, off = (sigma.centres(_look(fits, True, dark_dc_ring_sigma=k), cids) for k in (1, 0))
    by = dict(zip(cids, zip(on, off)))
    for c in (3, 2):
        ring = sigma.LIT_RING_SHIFT * fits[c].axes[0] / math.sqrt(6.0)
        assert math.isclose(by[c][0], math.hypot(by[c][1], ring))
        assert by[c][0] > 1.3 * by[c][1]
    for c in (1, *SLEEVES):
        assert by[c][0] == by[c][1]


def test_a_lit_crop_keeps_its_dc_pins_sigma():
    fits = {**{c: _fit(c, r) for c, r in SLEEVES.items()}, 3: _fit(3, 4.0)}
    cids = list(fits)
    on, off = (sigma.centres(_look(fits, False, dark_dc_ring_sigma=k), cids) for k in (1, 0))
    assert list(on) == list(off)
