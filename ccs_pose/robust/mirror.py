"""Whether IPPE's mirror is ruled out by more than DC pins that no bore confirms.

A planar pattern seen from one side has two poses that image it alike: the true tilt and its
mirror, the face turned as far from the line of sight the other way (IPPE's two solutions). The
face's own centres tell them apart only by perspective, weakly at a distance; a DC pin's tip,
standing ``Params.pin_depth_mm`` below the face, tells them apart by its parallax, which points
opposite ways under the two. That is strong evidence when the pin is where its fit says, and
none when the fit followed a prediction: PnP on the face's centres alone can take the mirror, the
pins are then looked for where the mirror's parallax puts them, and their rings are fitted there
on the bore's shadow above the pins (8-10 px off at a σ of 0.3 px), which confirms the mirror
(53° off) with every centre fitting. Where the pin's bore was found, its rim checks the pin
(``trust._bore_pin_doubts``); where it was not, nothing does.

So a pose no face plane checks, with a PnP centre placed by a DC pin whose bore was not found,
must rule out the mirror on its other centres too: the pose and the mirror, each refitted to them
alone, must differ in likelihood by ``1 / no_plane_false_alarm``, as ``trust._pnp_alone_doubts``
asks of all the centres. The pins then only sharpen a decision the face has already made.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import R_from_rvec, rotation_angle_deg
from ..pose import weighted_lm_fit
from .predict import PIN_IDS
from .solve import select_centres
from .state import Look

MIN_OTHERS = 4
"""Fewest other centres on which the mirror can be ruled out: six unknowns need at least two
residuals more (a pose resting on fewer has only the pins to set its tilt's sign)."""


def pin_doubts(look: Look, rvec: np.ndarray, tvec: np.ndarray, sols: list, alpha: float, apart_min_deg: float
               ) -> list[str]:
    """Why IPPE's mirror is not ruled out without the DC pins no bore confirms: refitted to the
    other centres (their σ, scaled up where their residuals show more), the pose and its mirror
    fit them not ``1 / alpha`` times apart in likelihood, while lying more than ``apart_min_deg``
    apart (closer, they are one pose). Nothing when no pin places a centre, or IPPE gave one pose."""
    tr, sigma = look.tr, look.pnp_sigma
    _, cids = select_centres(tr.circles)
    pins = [c for c in cids if c in PIN_IDS]
    if not pins or len(sols) < 2 or sigma is None or len(sigma) != len(cids) or len(tr.image_points) != len(cids):
        return []
    one = len(pins) == 1
    what = (f"the DC pin{'' if one else 's'} {' and '.join(map(str, pins))} (no bore found to confirm "
            f"{'it' if one else 'them'})")
    keep = [j for j, c in enumerate(cids) if c not in PIN_IDS]
    if len(keep) < MIN_OTHERS:
        return [f"planar ambiguity: only {what} set the tilt's sign, with {len(keep)} other centres"]
    uv, obj, s = tr.image_points[keep], tr.object_points[keep], np.asarray(sigma, float)[keep]
    intr = look.frame.intrinsics
    R = R_from_rvec(rvec)
    alt = max(sols[:2], key=lambda sol: rotation_angle_deg(R_from_rvec(sol[0]), R))
    r0, _, res0, _ = weighted_lm_fit(uv, obj, intr, rvec, tvec, s)
    r1, _, res1, _ = weighted_lm_fit(uv, obj, intr, alt[0], alt[1], s)
    apart = rotation_angle_deg(R_from_rvec(r1), R_from_rvec(r0))
    if not apart > apart_min_deg:
        return []
    chi0, dof = float(res0 @ res0), max(2 * len(keep) - 6, 1)
    gap = (float(res1 @ res1) - chi0) / max(1.0, chi0 / dof)
    if gap >= 2.0 * math.log(1.0 / alpha):
        return []
    return [f"planar ambiguity: without {what}, the mirrored pose, {apart:.0f}° away, fits the other "
            f"{len(keep)} centres only {math.exp(min(max(gap, 0.0), 700.0) / 2):.3g} times less likely "
            f"(needs {1 / alpha:g})"]
