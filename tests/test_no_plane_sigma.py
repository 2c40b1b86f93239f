"""Without depth (`eval --no-depth`) nothing but the centres fixes the tilt, and trust holds the
pose to the rotation σ they can promise (``trust._pnp_alone_doubts``). The σ PnP weighs them by
knows a rim only by its residuals, and a lit chamfer or a soft edge moves a rim's centre with no
residual to show it: trust's σ counts each rim's chamfer lit from one side and its edge points'
correlation round the rim (``sigma.correlated``), PnP's weights and poses as they were. A frame of
`ccs-viz simulate --seed 211 --boxes always` over the 13 families."""

import dataclasses

import numpy as np

from ccs_pose import Params, run
from ccs_pose import trace as T
from ccs_pose.geometry import rotation_angle_deg
from ccs_pose.robust import sigma

from drawing import PICKED_UNDER_THIS_OPENCV

_GLARE_411 = ("distortion", "glare",
              [[0.9772116134631661, -0.10391681850482203, 0.18509121358009278],
               [0.07461718214064277, 0.9844906847593863, 0.1587777306532149],
               [-0.198720252219309, -0.14134845755730974, 0.9698097106670275]],
              [40.802664319516055, 43.460399930432956, 399.99483954009537])
BEFORE = {"no_plane_correlated_sigma": 0, "no_plane_sigma_chamfer": 0.0}


def _no_depth(seed, i, case):
    from ccs_pose.sim import render
    from ccs_pose.sim.variants import draw_variant

    family, lighting, R, t = case
    variant = draw_variant(family, np.random.default_rng([seed, i, 0xFA]), True)
    frame = render(np.array(R), np.array(t), lighting, [seed, i], name=f"{i:04d}", index=i, variant=variant)
    return dataclasses.replace(frame, depth_mm=None)


def _rotation_deg(tr, frame) -> float:
    return rotation_angle_deg(tr.pose.R, frame.truth.R)


def test_a_lit_pose_its_rims_chamfers_tilted_is_untrusted_without_depth():
    """211/411, 400 mm, glare, a lens's distortion rectified: eight rims fitted to 0.16 px each, PnP's
    σ and their edge depths claimed 1.3° for a tilt 6.2° off. Each rim's centre also holding a
    quarter of its chamfer's width (a light from one side), the σ is 1.8°, and 3.3σ of it reach past
    a gross failure's 5°: untrusted with that reason, where it was trusted before."""
    frame = _no_depth(211, 411, _GLARE_411)
    old = run(frame, Params(**BEFORE))
    assert (old.ok and _rotation_deg(old, frame) > 5.0) or not PICKED_UNDER_THIS_OPENCV
    tr = run(frame, Params())
    assert not (tr.ok and _rotation_deg(tr, frame) > 5.0)
    if old.ok and _rotation_deg(old, frame) > 5.0:
        assert tr.failure == T.UNTRUSTED and "of a gross failure" in tr.reason, tr.reason


def test_only_the_residuals_term_grows_with_the_points_correlation():
    """A clean rim fitted to 0.03 px keeps its floor's σ whatever its points' correlation; a soft one
    at 0.4 px claims √((1 + ρ)/(1 − ρ)) times its residuals' term, not EDGE_GAIN's."""
    clean = T.EllipseFit(-1, 96, (0.0, 0.0), (20.0, 20.0), 0.0, None, None, None, 0.03, "edges")
    soft = dataclasses.replace(clean, edge_rms=0.4)
    for fit in (clean, soft):
        assert sigma._of_residuals(fit, 1, None, 4.0) >= sigma._of_residuals(fit, 1, None)
    assert sigma._of_residuals(clean, 1, None, 4.0) < 1.05 * sigma._of_residuals(clean, 1, None)
    assert sigma._of_residuals(soft, 1, None, 4.0) > 1.4 * sigma._of_residuals(soft, 1, None)
