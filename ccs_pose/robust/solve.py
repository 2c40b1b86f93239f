"""The pose from the measured centres: IPPE + Levenberg–Marquardt, centres corrected for perspective.

An ellipse's centre is not the image of its circle's centre (``conics``); with a pose, the
offset is known, so each centre is corrected and the pose moved to the corrected centres by
Gauss–Newton steps. A correspondence whose error stands out is dropped (at most two). With
``Params.weigh_centres`` each centre counts by its own σ (``sigma``): a weighted LM in place of
OpenCV's, and the outlier test in each centre's own scatter; with ``Params.outlier_false_alarm`` a
centre standing out is dropped only where its own σ makes its residual improbable.
"""

from __future__ import annotations

from collections.abc import Collection

import cv2
import numpy as np

from .. import trace as T
from ..conics import centre_offsets, homographies_at
from ..geometry import R_from_rvec, rotation_angle_deg
from ..model import CENTRE_SOURCES, CENTRES_MM, DIMENSIONS, RIM_CHAMFER_RANGE_MM
from ..params import Params
from ..pose import gauss_newton, refine_lm, reprojection, solve_ippe, weighted_lm_fit, weighted_lm_fit_depth
from ..stages import timed
from . import sigma as centre_sigma
from .predict import MODEL, PIN_IDS, circle_z
from .state import Look

PIN_TIP_SIGMA_MM = DIMENSIONS["dc_pin_tip_depth"].tolerance_mm
"""How far (σ, mm) the DC pins' tips may lie from ``Params.pin_depth_mm``: the socket model's tolerance."""

CENTRE_SCATTER = {10: 1.5}
"""How much more a circle's centre scatters than a whole rim's: the shroud is measured on a
quarter of its rim (between the sleeves), so its centre is about 1.5 times less certain."""

Solution = tuple[np.ndarray, np.ndarray, list]
"""(rvec, tvec, IPPE's solutions best first, each (rvec, tvec, rms px))."""


def median(v: np.ndarray) -> float:
    """np.median of a short 1-D array, without its general-purpose overhead (called per PnP round)."""
    s = np.sort(v)
    n = len(s)
    return float(0.5 * (s[(n - 1) // 2] + s[n // 2]))


def select_centres(measured: Collection[int]) -> tuple[list[int], list[int]]:
    """Per PnP centre, the circle among ``measured`` (ids) that provides it (rims before the concentric pins)."""
    ks, cids = [], []
    for k, sources in enumerate(CENTRE_SOURCES):
        for cid in sources:
            if cid in measured:
                ks.append(k)
                cids.append(cid)
                break
    return ks, cids


def solve(look: Look, rounds: int = 2) -> Solution | None:
    """IPPE + LM on the measured centres, corrected for perspective, with up to two outliers dropped.

    Sets the trace's correspondences (an outlier leaves ``tr.circles``); None when the trace
    failed (too few centres, no IPPE solution). rounds: solve, correct the centres, solve
    again (1: no correction, a pose only to predict from). Timed as 'pnp'.
    """
    with timed(look.tr, "pnp"):
        return _solve(look, rounds)


def again(look: Look, sol: Solution) -> Solution:
    """PnP again on what has been found since ``sol`` was solved. When that fails (too few distinct
    centres, IPPE on what its outliers left), ``sol`` stands, and with ``Params.failed_solve_restores``
    the trace and the look keep the centres, σ and status ``sol`` was solved on, not the failed
    attempt's: the fusion, the covariance and trust read them beside ``sol``."""
    if not look.p.failed_solve_restores:
        return solve(look) or sol
    tr = look.tr
    kept = ((tr.centre_ids, tr.object_points, tr.image_points, tr.status, tr.failure, tr.reason),
            (look.pnp_sigma, look.dropped_outliers, look.centre_correction_px, look.centre_sigma_px,
             look.ippe_prior_deg, look.rim_fit_mm, look.rim_fit_sigma_mm, look.pin_fit_mm))
    new = solve(look)
    if new is not None:
        return new
    (tr.centre_ids, tr.object_points, tr.image_points, tr.status, tr.failure, tr.reason), \
        (look.pnp_sigma, look.dropped_outliers, look.centre_correction_px, look.centre_sigma_px,
         look.ippe_prior_deg, look.rim_fit_mm, look.rim_fit_sigma_mm, look.pin_fit_mm) = kept
    return sol


def _solve(look: Look, rounds: int) -> Solution | None:
    tr, frame, p, prior = look.tr, look.frame, look.p, look.prior
    intr = frame.intrinsics
    look.rim_fit_mm, look.rim_fit_sigma_mm, look.pin_fit_mm = 0.0, None, 0.0
    ks, cids = select_centres(tr.circles)
    tr.centre_ids = ks
    tr.object_points = _object_points(ks, cids, p)
    # (``look.centres``' values, built as one array: the same numbers)
    tr.image_points = np.array([tr.fits[tr.circles[c]].center for c in cids]).reshape(-1, 2)
    # a pose only to predict from (one round) weighs its centres alike unless told otherwise: weighed, it
    # fits the shroud's less certain centre less closely, and the shroud's edges looked for again
    # round that prediction are then missed more often than the pose gains by it
    weigh = p.weigh_centres and (rounds > 1 or p.weigh_prediction_centres)
    look.pnp_sigma = centre_sigma.centres(look, cids) if weigh else None
    if len(ks) < p.min_points:
        tr.fail(T.TOO_FEW_CENTRES, f"{len(ks)} distinct centres found, PnP needs {p.min_points}")
        return None
    obj, raw_uv = tr.object_points, tr.image_points
    flat = obj.copy()
    flat[:, 2] = 0.0  # IPPE needs the plane; LM then uses the effective depths
    uv = raw_uv.copy()
    sols: list = []
    dropped: list[int] = []
    max_rounds, rounds = (rounds if p.correct_centres else 1), 0
    nudged = False  # the pose is LM's on these points, and only the corrections moved them since
    while rounds < max_rounds:
        if rounds == 0:  # IPPE once: the corrections then move the centres by a fraction of a pixel
            sols = solve_ippe(uv, flat, intr)
            if not sols:
                tr.fail(T.PNP_FAILED, f"IPPE failed on {len(ks)} centres")
                return None
            if prior is not None and len(sols) > 1 and len(ks) < 6:
                sols.sort(key=lambda s: rotation_angle_deg(R_from_rvec(s[0]), prior.R))
                look.ippe_prior_deg = [round(rotation_angle_deg(R_from_rvec(s[0]), prior.R), 3) for s in sols]
            rvec, tvec = sols[0][0], sols[0][1]
        sigma = look.pnp_sigma
        groups = _depth_groups(cids, p) if sigma is not None and frame.depth_mm is not None else None
        fitted = None if groups is None else weighted_lm_fit_depth(uv, obj, intr, rvec, tvec, sigma, groups,
                                                                   _depth_priors(p))
        if fitted is not None and _socket_depths(fitted[2], p):
            rvec, tvec, depth, depth_sigma, res, jac = fitted
            look.rim_fit_mm, look.rim_fit_sigma_mm = float(depth[0]), float(depth_sigma[0])
            look.pin_fit_mm = float(depth[1])
            worst = _weighed_outlier(res, jac, sigma, cids, p)
        elif sigma is not None:
            look.rim_fit_mm, look.rim_fit_sigma_mm, look.pin_fit_mm = 0.0, None, 0.0
            rvec, tvec, res, jac = weighted_lm_fit(uv, obj, intr, rvec, tvec, sigma)
            worst = _weighed_outlier(res, jac, sigma, cids, p)
        elif p.weigh_centres:  # weighing, but not this pose: alike, by the same LM (cheaper than OpenCV's here)
            rvec, tvec, res, _ = weighted_lm_fit(uv, obj, intr, rvec, tvec, np.ones(len(ks)))
            worst = _standing_out(_scattered(res.reshape(-1, 2), cids), p)
        else:
            rvec, tvec = (gauss_newton if nudged else refine_lm)(uv, obj, intr, rvec, tvec)
            worst = _outlier(uv, obj, intr, rvec, tvec, cids, p)
        if worst is not None and len(ks) > 4 and len(dropped) < p.max_outliers:
            dropped.append(cids[worst])
            keep = [j for j in range(len(ks)) if j != worst]
            ks, cids = [ks[j] for j in keep], [cids[j] for j in keep]
            obj, flat, raw_uv, uv = obj[keep], flat[keep], raw_uv[keep], uv[keep]
            if look.pnp_sigma is not None:
                look.pnp_sigma = look.pnp_sigma[keep]
            nudged = False
            continue
        rounds += 1
        if rounds < max_rounds:  # the points of the last round are the ones the pose was solved on
            uv = raw_uv + perspective_offsets(rvec, tvec, intr.K, cids, p)
            nudged = True
    for cid in dropped:
        tr.circles.pop(cid, None)
    look.dropped_outliers = dropped
    correction = (uv - raw_uv).round(4).tolist()
    look.centre_correction_px = {str(c): correction[j] for j, c in enumerate(cids)}
    if look.pnp_sigma is not None:
        look.centre_sigma_px = {str(c): round(float(v), 3) for c, v in zip(cids, look.pnp_sigma)}
    groups = _depth_groups(cids, p)
    if look.rim_fit_sigma_mm is not None and groups is not None:  # the rims and the pins where the fit put them
        obj = obj.copy()
        obj[groups == 0, 2] += look.rim_fit_mm
        obj[groups == 1, 2] += look.pin_fit_mm
    tr.centre_ids, tr.image_points, tr.object_points = ks, uv, obj
    return rvec, tvec, sols


def _depth_groups(cids: list[int], p: Params) -> np.ndarray | None:
    """Per centre, whose depth PnP fits with its prior (``Params.rim_depth_fit``): 0 the rims', 1 a DC
    pin's tip. Only where both are there: the pin's parallax against the rims tells their depths
    apart; among rims alone the depth is the distance's, and the prior would leave it where it
    is. None when it is not fitted. (``_solve`` fits them only on a frame with depth, whose face
    plane checks the tilt: without it a far socket's parallax is weak, and the depths freed let
    its tilt slide towards the mirrored pose, whose covariance claimed less than it erred.)"""
    if not (p.rim_depth_fit and p.rim_depth_prior_sigma_mm > 0):
        return None
    groups = np.array([1 if c in PIN_IDS else 0 for c in cids])
    return groups if 0 < groups.sum() < len(groups) else None


def _socket_depths(depth: np.ndarray, p: Params) -> bool:
    """Whether the depths PnP fitted (the rims', the pins' tips, mm below ``rim_depth_mm`` and
    ``pin_depth_mm``) are a socket's: a rim's edge within ``model.RIM_CHAMFER_RANGE_MM`` (no rounding
    puts it above the face or below its foot), a pin's tip within its tolerance. Beyond them the
    centres are not these circles (a pin or a bore taken for another), and freeing the depths would
    only make such a reading fit: the depths are then held where the model puts them."""
    lo, hi = RIM_CHAMFER_RANGE_MM
    return lo <= p.rim_depth_mm + float(depth[0]) <= hi and abs(float(depth[1])) <= PIN_TIP_SIGMA_MM


def _depth_priors(p: Params) -> np.ndarray:
    """σ (mm) of the rims' edge depth about ``rim_depth_mm`` and of the DC pins' tips about
    ``pin_depth_mm``: the socket model's tolerances (``model.DIMENSIONS``)."""
    return np.array([p.rim_depth_prior_sigma_mm, PIN_TIP_SIGMA_MM])


def _outlier(uv: np.ndarray, obj: np.ndarray, intr, rvec, tvec, cids: list[int], p: Params) -> int | None:
    """Index of a correspondence whose reprojection error stands out (``outlier_factor`` times the
    median and ``outlier_min_px``), each error measured in its circle's own scatter (``CENTRE_SCATTER``)."""
    return _standing_out(_scattered(reprojection(obj, rvec, tvec, intr) - uv, cids), p)


def standing_out_at(uv: np.ndarray, obj: np.ndarray, intr, rvec, tvec, cids: list[int], sigma: np.ndarray | None,
                    p: Params) -> int | None:
    """Index of the centre whose reprojection error at the pose (rvec, tvec) stands out by PnP's rule
    (``_standing_out``), each error in its circle's own scatter (``CENTRE_SCATTER``) or, among
    weighed centres, in its σ over the median centre's where that is larger (as
    ``_weighed_outlier``); a pose not PnP's own (the face plane's fusion), so no leverage to make up."""
    scatter = np.array([CENTRE_SCATTER.get(c, 1.0) for c in cids])
    if sigma is not None:
        scatter = np.maximum(scatter, sigma / median(sigma))
    d = reprojection(obj, rvec, tvec, intr) - uv
    return _standing_out(np.hypot(d[:, 0], d[:, 1]) / scatter, p)


def _scattered(d: np.ndarray, cids: list[int]) -> np.ndarray:
    """Each reprojection error ((n, 2) px) in its circle's own scatter (``CENTRE_SCATTER``)."""
    return np.hypot(d[:, 0], d[:, 1]) / np.array([CENTRE_SCATTER.get(c, 1.0) for c in cids])


def _weighed_outlier(res: np.ndarray, jac: np.ndarray, sigma: np.ndarray, cids: list[int], p: Params) -> int | None:
    """``_outlier`` among centres PnP weighed by their σ, from the weighted residuals and Jacobian
    at its pose: each error in its own σ over the median centre's where that is larger than its
    ``CENTRE_SCATTER`` (a pin's blob or a faint rim in the dark is not dropped for scattering as
    much as it was said to; none is held stricter than without weights), and made up for the
    pull its weight gave it. A weighted fit bends towards the centres it trusts most and leaves
    the others their whole error: each residual is divided by √(1 − h), h its share of the fit
    (the weighted hat matrix's diagonal, per centre), so a lightly weighted centre is not dropped
    for standing out only because the fit did not follow it.

    ``outlier_leverage_alike``: rather, the residual a fit weighing the centres alike would have
    left it, the one the rule's factor and floor were chosen on: its deletion residual r / (1 − h)
    times (1 − h₁), h₁ its share of that fit. Divided by √(1 − h) alone, a lightly weighted rim (the
    shroud, measured on a quarter of its rim) was held stricter than without weights, and a
    daylit one a pixel off was dropped that the unweighted rule kept."""
    scatter = np.maximum(np.array([CENTRE_SCATTER.get(c, 1.0) for c in cids]), sigma / median(sigma))
    d = res.reshape(-1, 2) * sigma[:, None]
    h = _leverage(jac)
    if p.outlier_leverage_alike:
        give = _clip(1.0 - _leverage(jac * np.repeat(sigma, 2)[:, None]), 0.1, 1.0) / _clip(1.0 - h, 0.1, 1.0)
        err = np.hypot(d[:, 0], d[:, 1]) / scatter * give
    else:
        err = np.hypot(d[:, 0], d[:, 1]) / scatter / np.sqrt(_clip(1.0 - h, 0.1, 1.0))
    if p.outlier_false_alarm > 0:  # stands out against the others' median, and is beyond its own σ
        return _standing_out(err, p, _beyond_own_sigma(res, h, p.outlier_false_alarm))
    return _standing_out(err, p)


def _beyond_own_sigma(res: np.ndarray, h: np.ndarray, false_alarm: float) -> np.ndarray:
    """Per centre, whether its residual is improbable under its own σ: ``res`` the fit's residuals
    (2n, each in its centre's σ), ``h`` each centre's share of that fit. A right centre's residual
    is that σ's noise less what the fit absorbed of it, so over √(1 − h) its squared length is
    χ² with 2 degrees of freedom, beyond −2 ln(rate) only at that rate. A centre the others'
    small errors make stand out but that lies within its own scatter is no outlier: dropping it
    throws away a circle the pose agrees with."""
    t2 = (res.reshape(-1, 2) ** 2).sum(axis=1) / _clip(1.0 - h, 1e-6, 1.0)
    return t2 > -2.0 * np.log(false_alarm)


def _leverage(jac: np.ndarray) -> np.ndarray:
    """Each centre's share of the fit (the hat matrix's diagonal over its two rows, averaged) for the
    Jacobian ``jac`` (2n × 6); 0 where JᵀJ is singular. (OpenCV's Cholesky inverse of the 6×6: numpy's
    costs many times more at this size.)"""
    ok, inv = cv2.invert(jac.T @ jac, flags=cv2.DECOMP_CHOLESKY)
    if not ok:
        return np.zeros(len(jac) // 2)
    rows = ((jac @ inv) * jac).sum(axis=1)
    return (rows[0::2] + rows[1::2]) / 2  # the mean of each centre's two rows (what ``mean(axis=1)`` sums and divides)


def _clip(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``np.clip`` of an array by two floats (the same values, NaN kept), without its wrapper's cost."""
    return np.minimum(np.maximum(x, lo), hi)


def _standing_out(err: np.ndarray, p: Params, eligible: np.ndarray | None = None) -> int | None:
    """Index of the largest error beyond ``outlier_factor`` times the median of all and
    ``outlier_min_px``, among the ``eligible`` centres only (None: all)."""
    limit = max(p.outlier_factor * median(err), p.outlier_min_px)
    if eligible is not None:
        err = np.where(eligible, err, 0.0)
    j = int(np.argmax(err))
    return j if err[j] > limit else None


def _object_points(ks: list[int], cids: list[int], p: Params) -> np.ndarray:
    obj = CENTRES_MM[ks].copy().reshape(-1, 3)
    obj[:, 2] = [circle_z(c, p) for c in cids]
    return obj


def perspective_offsets(rvec: np.ndarray, tvec: np.ndarray, K: np.ndarray, cids: list[int],
                        p: Params) -> np.ndarray:
    """Projected circle centre minus projected ellipse centre, per circle (px), each at its effective
    depth (0 for a circle the pose images to no ellipse)."""
    H = homographies_at(R_from_rvec(rvec), tvec, K, [circle_z(c, p) for c in cids])
    off = centre_offsets(H, {c: MODEL[c] for c in cids}).reshape(-1, 2)
    return np.where(np.isfinite(off), off, 0.0)
