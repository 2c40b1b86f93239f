"""A faint rim the pose's window misses (its claimed σ runs short) is found by the second search over
the fixed window, at its true centre, without noise alone passing more often than the rate allows."""
import numpy as np

from ccs_pose.params import Params
from ccs_pose.robust.faint import find_rim


def _disc(step: float, sigma: float, seed: int, centre=(80.0, 80.0), r: float = 30.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:160, :160]
    inside = np.hypot(xx - centre[0], yy - centre[1]) > r
    return (10 + step * inside + sigma * rng.standard_normal((160, 160))).astype(np.float32)


def test_a_rim_outside_the_poses_window_is_found_by_the_wide_search():
    """A rim of about 7 σ, 3 px from where a pose of claimed σ 0.5 px puts it: the window (±1.5 px)
    has no peak of its own; the fixed window finds it within 1.5 px of its centre (its 5-7 σ step
    scatters a centre by about a pixel: ``faint.CENTRE_PX_AT_ONE_SIGMA``)."""
    predicted = ((83.0, 80.0), (30.0, 30.0), 0.0)
    found = {}
    for widen in (0, 1):
        p = Params(faint_widen=widen)
        found[widen] = [find_rim(_disc(3.5, 8.0, s), (0, 0), predicted, 8.0, 0.5, p) for s in range(6)]
    assert all(f is None for f in found[0])
    assert all(f is not None and np.hypot(*(f[0] - 80.0)) < 1.5 for f in found[1])


def test_noise_alone_passes_the_two_searches_no_more_often_than_the_rate():
    p = Params(faint_false_alarm=0.05)
    hits = sum(find_rim(_disc(0.0, 8.0, 200 + s), (0, 0), ((80.0, 80.0), (30.0, 30.0), 0.0), 8.0, 0.5, p) is not None
               for s in range(80))
    assert hits <= 8  # 5 % asked for; at most twice that in 80 trials
