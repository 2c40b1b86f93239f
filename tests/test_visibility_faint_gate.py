"""The ideal observer's bound, the faint rims' gate set by their search, and the still test of the stack."""

import numpy as np

from ccs_pose.robust.faint import measure_rim, rim_step, search_and_gate, step_noise
from ccs_pose.stack import Stacker
from ccs_pose.visibility import IDEAL_SIGMAS, pnp_visible, summary

from drawing import dim_trace


def _disc(step: float, sigma: float, seed: int, r: float = 30.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:160, :160]
    return (10 + step * (np.hypot(xx - 80, yy - 80) > r) + sigma * rng.standard_normal((160, 160))).astype(np.float32)


def test_the_ideal_step_is_in_units_of_its_noise():
    """On pure noise the step on a fixed ellipse scatters by about 1 σ (at most); a rim of known step
    reads what its rays' count says it should."""
    null = [rim_step(_disc(0.0, 8.0, s), (0, 0), np.array([80.0, 80.0]), (30.0, 30.0), 0.0, 8.0)[0]
            for s in range(60)]
    assert 0.6 < np.std(null) < 1.1 and abs(np.mean(null)) < 0.4
    rays = int(2 * np.pi * 30)
    want = 3.0 / step_noise(8.0, rays)
    got = rim_step(_disc(3.0, 8.0, 1), (0, 0), np.array([80.0, 80.0]), (30.0, 30.0), 0.0, 8.0)[0]
    assert abs(got - want) < 2.0


def test_a_narrower_search_gets_a_lower_gate_and_holds_its_false_alarm_rate():
    wide, g_wide = search_and_gate(30.0, 30.0, None, 0.05)
    narrow, g_narrow = search_and_gate(30.0, 30.0, 0.3, 0.05)
    assert narrow < wide and g_narrow < g_wide
    assert search_and_gate(30.0, 30.0, 0.3, 0.0) == (30.0 * 0.15 + 1.0, 0.0)  # as before the rate existed
    hits = 0
    for s in range(80):
        got = measure_rim(_disc(0.0, 8.0, 100 + s), (0, 0), np.array([80.0, 80.0]), (30.0, 30.0), 0.0, 8.0,
                          g_narrow, None, narrow)
        hits += got is not None
    assert hits <= 8  # 5 % asked for; at most twice that in 80 trials


def test_a_faint_rim_is_found_in_the_narrow_search_under_the_old_gate():
    """A rim of about 4.5 σ: missed at the fixed 5 σ, found by the narrow search's gate, at its centre."""
    img = _disc(1.5, 8.0, 7)
    centre = np.array([80.4, 79.7])  # the pose's prediction, a fraction of a pixel off
    shift, gate = search_and_gate(30.0, 30.0, 0.3, 1e-3)
    assert measure_rim(img, (0, 0), centre, (30.0, 30.0), 0.0, 8.0, 5.0) is None or gate < 5.0
    got = measure_rim(img, (0, 0), centre, (30.0, 30.0), 0.0, 8.0, gate, None, shift)
    assert got is not None and np.hypot(*(got[0] - 80.0)) < 1.0


def test_a_frame_is_all_8_visible_only_when_every_centre_is():
    steps = {1: 1.0, 3: 9.0, 2: 8.0, 5: 4.0, 6: 4.0, 7: 4.0, 8: 4.0, 9: 4.0, 10: 3.5}
    assert all(pnp_visible(steps))  # the DC bore 1 through its pin
    faint_shroud = {**steps, 10: IDEAL_SIGMAS - 0.1}
    assert sum(pnp_visible(faint_shroud)) == 7
    s = summary([steps, faint_shroud])
    assert s["all8"] == 0.5 and s["ge6"] == 1.0 and s["c10"] == 0.5 and s["c1"] == 0.0


def test_a_still_dark_socket_keeps_its_stack_and_a_move_ends_it():
    """Centres scattering 0.7 px (a dark frame's): judged circle by circle against the first frame the
    stack keeps restarting; against the run's mean, by the circles' common motion and their noise, it
    fills; a 3 px move of the socket still ends it."""
    rng = np.random.default_rng(3)
    truth = {c: np.array([100.0 + 10 * c, 200.0 - 7 * c]) for c in range(3, 10)}
    lengths = {}
    for by_mean in (False, True):
        s, longest = Stacker(8, 1.0, by_mean), 0
        for seq in range(40):
            s.before(seq)
            st = s.after(dim_trace({c: v + rng.normal(0, 0.7, 2) for c, v in truth.items()}, 0.7), seq)
            longest = max(longest, len(st) if st else 0)
        lengths[by_mean] = longest
        if by_mean:
            s.before(40)
            moved = s.after(dim_trace({c: v + (3.0, 0.0) + rng.normal(0, 0.7, 2) for c, v in truth.items()}, 0.7), 40)
            assert moved is not None and len(moved) == 1  # started again where the socket now stands
    assert lengths[True] == 7 and lengths[False] < 7


def test_a_restored_stack_judges_stillness_as_the_one_it_was_recorded_from():
    """The mean centres and their count travel in ``state``: a stacker restored from it takes or
    refuses the next frame as the original does."""
    rng = np.random.default_rng(5)
    truth = {c: np.array([100.0 + 10 * c, 200.0 - 7 * c]) for c in range(3, 10)}
    s = Stacker(8, 1.0, True)
    for seq in range(5):
        s.before(seq)
        s.after(dim_trace({c: v + rng.normal(0, 0.7, 2) for c, v in truth.items()}, 0.7), seq)
    state = s.state(5)
    assert state is not None and state["count"] == 5
    grays = {m[0]: np.zeros((m[4], m[3]), np.uint8) for m in state["members"]}
    r = Stacker(8, 1.0, True)
    assert r.restore(state, 5, grays) and r.state(5) == state
    for shift in (0.6, 1.4):
        nxt = dim_trace({c: v + (shift, 0.0) for c, v in truth.items()}, 0.7)
        a, b = (x.after(nxt, 5) for x in (s, r))
        assert len(a) == len(b)
        s.restore(state, 5, grays), r.restore(state, 5, grays)


def test_the_still_test_allows_the_shift_its_centres_noise_gives_and_no_more():
    """Centres of σ 1.5 px (a dark frame alone) against a two-frame mean: over seven circles their
    noise gives the common shift up to about 2 px 19 times in 20, so 1.8 px is still and 4 px a
    move; without their σ, 1.8 px is a move (``still_px`` alone)."""
    truth = {c: np.array([100.0 + 10 * c, 200.0 - 7 * c]) for c in range(3, 10)}
    for shift, sigma, still in ((1.8, 1.5, True), (4.0, 1.5, False), (1.8, None, False)):
        s = Stacker(8, 1.0, True)
        for seq in range(2):
            s.before(seq)
            s.after(dim_trace(truth), seq)
        nxt = dim_trace({c: v + (shift, 0.0) for c, v in truth.items()}, sigma)
        assert (len(s.after(nxt, 2)) == 3) is still, (shift, sigma)


def test_an_approach_ends_the_stack_though_the_circles_centroid_stays():
    """Coming closer spreads the circles apart about their centroid: no common shift, yet a move."""
    truth = {c: np.array([100.0 + 10 * c, 200.0 - 7 * (c % 3) * c]) for c in range(3, 10)}
    mid = np.mean(list(truth.values()), axis=0)
    s = Stacker(8, 1.0, True)
    for seq in range(2):
        s.before(seq)
        s.after(dim_trace(truth), seq)
    closer = {c: mid + 1.06 * (v - mid) for c, v in truth.items()}
    assert max(np.hypot(*(closer[c] - truth[c])) for c in truth) > 2.0
    assert np.hypot(*np.median([closer[c] - truth[c] for c in truth], axis=0)) < 1.0
    assert len(s.after(dim_trace(closer), 2)) == 1  # started again
