"""A dark DC bore's integrated step averages bands of face and hole as wide as the bore's clear face allows
(``Params.faint_bore_band_mm``): the same rim stands more noise σ clear, and noise alone still passes
the search's gate no more often than the rate it states."""

import numpy as np

from ccs_pose.params import Params
from ccs_pose.robust.faint import BAND_PX, BORE_GAP_MM, band_for, find_rim, rim_step
from ccs_pose.robust.measure import SHROUD


def _bore(step: float, sigma: float, seed: int, r: float = 30.0, ramp: float = 3.0) -> np.ndarray:
    """A bore of radius r px, ``step`` gray levels darker than the face, its rounded rim a ramp of
    ``ramp`` px, under white noise of σ ``sigma``."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:160, :160]
    d = np.hypot(xx - 80, yy - 80) - r
    return (10 + step * np.clip(d / ramp + 0.5, 0.0, 1.0) + sigma * rng.standard_normal((160, 160))).astype(np.float32)


def test_the_band_follows_the_bores_scale_and_leaves_the_shroud_as_it_was():
    assert abs(band_for(1, (30.0, 28.0), 1.6) - 1.6 * 29.0 / 9.5) < 1e-9  # about 4.9 px a side at this scale
    assert band_for(2, (10.0, 9.0), 1.6) == BAND_PX  # far off: never narrower than before
    assert band_for(SHROUD, (50.0, 48.0), 1.6) == BAND_PX  # its rays run between the sleeves' holes
    assert band_for(1, (30.0, 28.0), 0.0) == BAND_PX  # as before it existed
    assert 1.6 <= BORE_GAP_MM / 2


def test_a_dark_bore_stands_more_sigma_clear_in_the_wider_bands():
    """On a 30 px bore 1.5 gray levels darker under σ 8 (a rim the fixed bands read at about 3 σ), the
    bands the bore's scale allows read it a fifth or more higher, on every seed."""
    wide = band_for(1, (30.0, 30.0), Params().faint_bore_band_mm)
    gains = []
    for s in range(8):
        img = _bore(1.5, 8.0, s)
        old = rim_step(img, (0, 0), np.array([80.0, 80.0]), (30.0, 30.0), 0.0, 8.0, exact_noise=True)[0]
        new = rim_step(img, (0, 0), np.array([80.0, 80.0]), (30.0, 30.0), 0.0, 8.0, exact_noise=True,
                       band_px=wide)[0]
        gains.append(new - old)
    assert np.mean(gains) > 0.6 and sum(g > 0 for g in gains) >= 6


def test_noise_alone_passes_the_wider_bands_gate_no_more_often_than_the_narrow_ones():
    """The wider bands read fewer independent cells, so their gate is lower; on noise alone the search
    passes it about as often as the fixed bands' search passes theirs (a 5 % rate asked, 120 trials)."""
    p = Params(faint_false_alarm=0.05)
    predicted = ((80.0, 80.0), (30.0, 30.0), 0.0)
    wide = band_for(1, (30.0, 30.0), p.faint_bore_band_mm)
    hits = {b: sum(find_rim(_bore(0.0, 8.0, 500 + s), (0, 0), predicted, 8.0, 0.5, p, band_px=b) is not None
                   for s in range(120)) for b in (BAND_PX, wide)}
    assert hits[wide] <= max(12, 2 * hits[BAND_PX])


def test_a_bore_the_fixed_bands_miss_is_found_in_the_wider_ones_at_its_centre():
    """A bore of about 4 σ in the fixed bands: found on more seeds in the wider ones, near its centre."""
    p = Params()
    predicted = ((80.4, 79.7), (30.0, 30.0), 0.0)
    wide = band_for(1, (30.0, 30.0), p.faint_bore_band_mm)
    found = {b: [find_rim(_bore(1.6, 8.0, 40 + s), (0, 0), predicted, 8.0, 0.5, p, band_px=b) for s in range(8)]
             for b in (BAND_PX, wide)}
    n_old, n_new = (sum(f is not None for f in found[b]) for b in (BAND_PX, wide))
    assert n_new > n_old
    errors = [np.hypot(*(f[0] - 80.0)) for f in found[wide] if f is not None]
    assert max(errors) < 2.5 and np.mean(errors) < 1.2  # a 5-6 σ step places a centre to about a pixel


def test_a_bore_found_in_the_wide_bands_claims_the_narrow_bands_step_for_its_centre():
    """The wide bands' peak places the edge by about a band's width over the step's σ, so a find's
    centre σ is read from the fixed bands' step where it is placed again (``CENTRE_PX_AT_ONE_SIGMA`` was
    measured there), never from the wide bands' higher one; its centre scatters about as the fixed
    bands' finds do."""
    p = Params()
    predicted = ((80.4, 79.7), (30.0, 30.0), 0.0)
    wide = band_for(1, (30.0, 30.0), p.faint_bore_band_mm)
    finds = {b: [find_rim(_bore(3.0, 8.0, 900 + s), (0, 0), predicted, 8.0, 0.5, p, band_px=b) for s in range(30)]
             for b in (BAND_PX, wide)}
    narrow_at, wide_at = [], []
    for s, f in enumerate(finds[wide]):
        if f is None:
            continue
        img, at = _bore(3.0, 8.0, 900 + s), (30.0 * f[1], 30.0 * f[1])
        narrow_at.append(rim_step(img, (0, 0), f[0], at, 0.0, 8.0, exact_noise=True)[0])
        wide_at.append(rim_step(img, (0, 0), f[0], at, 0.0, 8.0, exact_noise=True, band_px=wide)[0])
        assert abs(f[2] - narrow_at[-1]) < 0.5  # the narrow bands' step where it was placed
    assert np.mean(wide_at) > np.mean(narrow_at) + 0.5  # not the wide ones', which stand higher
    rms = {b: float(np.sqrt(np.mean([np.sum((f[0] - 80.0) ** 2) for f in fs if f is not None])))
           for b, fs in finds.items()}
    assert sum(f is not None for f in finds[wide]) >= sum(f is not None for f in finds[BAND_PX])
    assert rms[wide] <= 1.3 * rms[BAND_PX] + 0.1
