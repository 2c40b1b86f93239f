"""A faint rim the still run has found is searched at the scale the run found it at: fewer hypotheses,
a lower gate at the same false-alarm rate, and the stack carries (and restores) what the run found."""

from __future__ import annotations

import numpy as np
import pytest

from ccs_pose import Params
from ccs_pose import trace as T
from ccs_pose.frame import Rect
from ccs_pose.robust.faint import MAX_GROWTH, MAX_SHRINK, measure_rim, search_and_gate, size_range
from ccs_pose.stack import make_stacker


def _disc(step: float, sigma: float, seed: int, r: float = 60.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:200, :200]
    return (10 + step * (np.hypot(xx - 100, yy - 100) > r) + sigma * rng.standard_normal((200, 200))).astype(np.float32)


def test_the_run_s_scale_narrows_the_search_and_lowers_the_gate():
    lo, hi = size_range(59.0, 0.8, 60.0)  # the run found the rim 1 px inside its prediction, σ 0.8 px
    assert -MAX_SHRINK <= lo < -1 / 60 < hi <= MAX_GROWTH and hi - lo < 0.5 * (MAX_SHRINK + MAX_GROWTH)
    _, wide = search_and_gate(60.0, 60.0, 1.0, 1e-3)
    _, narrow = search_and_gate(60.0, 60.0, 1.0, 1e-3, (lo, hi))
    assert narrow < wide - 0.1
    assert size_range(90.0, 0.8, 60.0) == pytest.approx((-MAX_SHRINK, MAX_GROWTH)), "out of range: the fixed range"


def test_the_narrow_scale_holds_its_false_alarm_rate_and_finds_the_rim():
    sizes = size_range(60.0, 0.8, 60.0)
    shift, gate = search_and_gate(60.0, 60.0, 0.5, 0.05, sizes)
    hits = sum(measure_rim(_disc(0.0, 8.0, 300 + s), (0, 0), np.array([100.0, 100.0]), (60.0, 60.0), 0.0, 8.0,
                           gate, None, shift, sizes) is not None for s in range(60))
    assert hits <= 6  # 5 % asked for; at most twice that in 60 trials
    got = measure_rim(_disc(2.0, 4.0, 5), (0, 0), np.array([100.3, 99.8]), (60.0, 60.0), 0.0, 4.0, gate, None,
                      shift, sizes)
    assert got is not None and np.hypot(*(got[0] - 100.0)) < 1.0 and abs(got[1] - 1.0) < 0.03


def _look(major: float) -> T.Trace:
    tr = T.Trace(frame="f", params=Params(), crop=Rect(5, 5, 105, 105))
    tr.images = {"gray": np.zeros((100, 100), np.uint8)}
    for cid, (u, v) in ((5, (30.0, 30.0)), (6, (60.0, 30.0)), (7, (45.0, 60.0))):
        tr.fits.append(T.EllipseFit(-1, 0, (u, v), (3.0, 3.0), 0.0, None, None, None, None, "edges"))
        tr.circles[cid] = len(tr.fits) - 1
    tr.fits.append(T.EllipseFit(-1, 0, (45.0, 45.0), (major, major - 2), 0.0, None, None, None, None, "faint"))
    tr.circles[10] = len(tr.fits) - 1
    tr.notes = {"centre_sigma_px": {"5": 0.3, "6": 0.3, "7": 0.3, "10": 0.6}}
    return tr


def test_the_stack_carries_the_run_s_faint_rims_and_a_clip_restores_them():
    p = Params(stack_frames=8)
    live = make_stacker(p)
    for seq, major in enumerate((40.0, 41.0, 42.0)):
        live.before(seq)
        stack = live.after(_look(major), seq)
    assert stack is not None and len(stack.rims) == 1
    assert stack.rims[0][0] == 10 and stack.rims[0][1:] == pytest.approx((41.0, 0.6, 3))
    state = live.state(3)
    again = make_stacker(p)
    assert again.restore(state, 3, {m[0]: np.zeros((m[4], m[3]), np.uint8) for m in state["members"]})
    assert again.before(3).rims == live.before(3).rims
    assert make_stacker(Params(stack_frames=8, faint_scale_from_run=0)).track_rims is False
