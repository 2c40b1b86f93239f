"""The shroud found by its integrated step on the arcs its sleeves leave holds in its centre's σ what
those arcs make of it (``faint.arc_sigma``), so PnP keeps it at its weight rather than dropping it."""
import math

import numpy as np

from ccs_pose.model import CIRCLES
from ccs_pose.params import Params
from ccs_pose.robust.faint import EDGE_ON_RIM_MM, arc_sigma, find_rim
from ccs_pose.sim.simulate import frames_alone

from drawing import PICKED_UNDER_THIS_OPENCV, assert_more_centres_on_truth

RIM = ((80.0, 80.0), (30.0, 30.0), 0.0)
UPPER_HALF = np.array([[80.0, 110.0, 32.0]])
"""A disc that keeps every ray of the rim's lower half from being cast: its arcs on one side."""


def _disc(step: float, sigma: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:160, :160]
    outside = np.hypot(xx - 80.0, yy - 80.0) > 30.0
    return (10 + step * outside + sigma * rng.standard_normal((160, 160))).astype(np.float32)


def _worst_axis_rms(exclude: np.ndarray | None) -> float:
    offs = [f[0] - 80.0 for s in range(30)
            if (f := find_rim(_disc(3.2, 8.0, s), (0, 0), RIM, 8.0, 2.0, Params(), exclude)) is not None]
    assert len(offs) >= 20
    return float(np.sqrt((np.array(offs) ** 2).mean(axis=0)).max())


def test_a_full_rim_keeps_the_step_scatter_and_a_one_sided_one_claims_as_much_more_as_it_scatters():
    """All round the factor on the step's scatter is 1 and the rounding's σ that of 16 sectors; on one
    half of the rim both grow, and the factor tracks how much more noise moves the found centre there
    (worst axis, noise alone, 30 seeds: within 1.5x either way of the measured ratio)."""
    full, half = (arc_sigma(_disc(2.5, 8.0, 0), (0, 0), RIM, ex) for ex in (None, UPPER_HALF))
    width = EDGE_ON_RIM_MM * 30.0 / CIRCLES[10].radius_mm
    assert abs(full[0] - 1.0) < 0.05
    assert abs(full[1] - width / math.sqrt(12.0) / math.sqrt(8.0)) < 0.1 * full[1]
    assert half[0] > 1.3 and half[1] > full[1] and half[1] <= width
    ratio = _worst_axis_rms(UPPER_HALF) / _worst_axis_rms(None)
    assert ratio / 1.5 < half[0] < ratio * 1.5, (ratio, half[0])


def test_dark_and_glare_frames_keep_their_shroud_on_its_true_centre_and_turn_no_pose():
    """Frames of the tuning set (seed 13: dark 2 and 38, glare 91) whose shroud the integrated step
    found 1.3-2.1 px off its true centre at a σ of 0.9-1.3 px, and PnP dropped: with the arcs' σ it is
    kept, within 3 px of its true centre (eval's tolerance); no pose is lost or turned 0.3° further."""
    families = ("default", "chamfer1", "housing", "material", "exposure", "dark")
    frames = list(frames_alone(192, 13, (2, 38, 91), families))
    assert_more_centres_on_truth(frames, Params(), Params(faint_arc_sigma=0), more=PICKED_UNDER_THIS_OPENCV)
