"""Dark frames: the large rims (DC bores 1, 2), whose per-pixel step is a fraction of the noise, found
by averaging along the ellipses the pins' pose predicts; lit frames measured exactly as before."""

from __future__ import annotations

import numpy as np

from ccs_pose import Params, run
from ccs_pose.geometry import rotation_from_euler_deg
from ccs_pose.robust.faint import measure_rim
from ccs_pose.sim import render
from ccs_pose.sim.trajectory import AIM_MM
from ccs_pose.sim.variants import draw_variant


def test_a_dark_frame_gets_its_dc_bores_by_integration_along_them_and_not_without():
    rng = np.random.default_rng([19, 0])
    R = rotation_from_euler_deg(*rng.uniform(-8, 8, 3))
    t = np.array([0.0, 0.0, rng.uniform(220, 300)]) - R @ AIM_MM
    frame = render(R, t, "dark", [19, 0], variant=draw_variant("dark", np.random.default_rng([19, 0, 0xFA]), True))
    assert frame.truth is not None and frame.truth.extra["rim_cnr"] < 1
    without, tr = run(frame, Params(faint_rims=0)), run(frame, Params())
    truth = frame.truth.extra["ellipse_centres_px"]
    assert not {1, 2} & set(without.circles)
    for cid in (1, 2):
        assert cid in tr.circles, cid
        assert np.hypot(*(np.array(tr.fits[tr.circles[cid]].center) - truth[str(cid)])) < 1.5, cid


def test_a_rim_in_pure_noise_stays_missing_and_a_faint_one_is_found():
    rng = np.random.default_rng(5)
    yy, xx = np.mgrid[0:120, 0:120].astype(float)
    r = np.hypot(xx - 61.3, yy - 58.6)
    noise = rng.normal(0, 8, r.shape)
    faint = 10 + 3.0 * (r > 30) + noise  # a step of 0.375 σ per pixel
    got = measure_rim(faint.astype(np.float32), (0, 0), np.array([60.0, 60.0]), (30.0, 30.0), 0.0, 8.0, 5.0)
    assert got is not None and np.hypot(*(got[0] - (61.3, 58.6))) < 0.7
    assert measure_rim((10 + noise).astype(np.float32), (0, 0), np.array([60.0, 60.0]), (30.0, 30.0), 0.0,
                       8.0, 5.0) is None


def test_a_lit_frame_is_measured_as_before():
    R = rotation_from_euler_deg(-3.0, 5.0, -2.0)
    frame = render(R, np.array([0.0, 0.0, 300.0]) - R @ AIM_MM, "daylight", 4)
    a, b = run(frame, Params()).to_result(), run(frame, Params(faint_rims=0)).to_result()
    a.pop("timings_ms"), b.pop("timings_ms")
    assert a == b
