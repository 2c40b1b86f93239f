"""The contour search: the thesis's contours and direct fits, gated by geometry, matched as one pattern.

Candidates are gated on the geometric edge distance instead of the thesis's scale-dependent
algebraic residual, and on the sizes the depth allows; the ten circles are matched as one
rigid pattern (``match``), not by sub-rectangles; with nothing else, the two DC bores alone.
"""

from __future__ import annotations

import math

import numpy as np

from .. import trace as T
from ..conics import plane_homography
from ..ellipses import FitGates, fit_contours
from ..match import Candidate, Match, match
from ..model import CENTRE_SOURCES, SIZE_RATIOS
from ..params import Params
from ..preprocess import contours
from ..stages import timed
from .boxes import box_hypothesis
from .state import Look

MAX_FIT_AXIS_RATIO = 0.99
"""The fits' own axis-ratio gate, left open: ``gate`` judges the ratio on ``candidate_axis_ratio``."""
SMALLEST_RADIUS_FACTOR, LARGEST_RADIUS_FACTOR = 0.7, 1.35
"""A candidate's radius may lie this far below the smallest circle's and above the largest's."""
MIN_RADIUS_PX_NO_DEPTH = 1.5
"""Smallest candidate radius when the depth gives no scale, px."""


def search(look: Look) -> np.ndarray | None:
    """Contours, fits and the pattern match; the plane map to measure from (None: the trace failed).

    Without a match, the circles are predicted from the tracked pose (unless it had a look of its
    own already, ``Params.prior_own_look``) or the detector's boxes (when edges are measured at all).
    """
    tr, frame, p, prior, large_px = look.tr, look.frame, look.p, look.prior, look.scene.large_px
    with timed(tr, "contours"):
        tr.contours = contours(tr.images["canny"], tr.crop)
    with timed(tr, "fit"):
        raw = fit_contours(tr.contours, FitGates(p.candidate_min_points, math.inf, MAX_FIT_AXIS_RATIO))
        tr.fits = gate(raw, p, large_px)
    cands = [Candidate(i, np.array(f.center), f.mean_radius) for i, f in enumerate(tr.fits) if f.accepted]
    if not cands and not p.refine_edges:
        tr.fail(T.NO_ELLIPSES, f"no candidate ellipse among {len(tr.fits)} contours")
        return None
    with timed(tr, "classify"):
        m = _match(cands, p, large_px)
        if m is not None:
            look.match = {"circles": dict(m.circles), "hypotheses": m.hypotheses, "score": round(m.score, 3)}
            tr.circles = dict(m.circles)
            return m.H
        if prior is not None and p.refine_edges and not (p.prior_own_look and p.track_skip_candidates):
            look.match = "none: circles predicted from the tracked pose"
            return plane_homography(prior.R, prior.t_mm, frame.intrinsics.K)
        if p.refine_edges:
            look.match = f"none among {len(cands)} candidates: circles predicted from the detector's boxes"
            return box_hypothesis(frame.rects)
        tr.fail(T.TOO_FEW_CENTRES, f"no consistent pattern of 3+ circles among {len(cands)} candidates")
        return None


def _match(cands: list[Candidate], p: Params, large_px: float | None) -> Match | None:
    """The ten circles' pattern among the candidates; failing that (when edges are measured), the DC bores."""
    m = match(cands, large_px, tol=p.match_tol)
    if m is None and p.refine_edges:
        # both DC bores (their pins concentric) place the socket far better than the boxes do,
        # even when nothing of the J1772 part survived the contours (steep views, glare)
        # (seeded by the bores or their pins only: two junk candidates that happen to fit
        # another pair would otherwise outscore the bores)
        pair = match(cands, large_px, tol=p.match_tol, min_distinct=2, anchors=((1, 2), (3, 4)),
                     size_tol=p.pair_size_tol)
        if pair is not None and all(pair.circles.keys() & set(src) for src in CENTRE_SOURCES[:2]):
            m = pair
    return m


def gate(fits: list[T.EllipseFit], p: Params, large_px: float | None) -> list[T.EllipseFit]:
    """Replace the thesis's residual gate by the geometric edge distance; drop impossible sizes."""
    lo = SMALLEST_RADIUS_FACTOR * SIZE_RATIOS["small"] * large_px if large_px else MIN_RADIUS_PX_NO_DEPTH
    hi = LARGEST_RADIUS_FACTOR * SIZE_RATIOS["xlarge"] * large_px if large_px else math.inf
    out = []
    for f in fits:
        reason = f.reason
        if f.center is not None and f.axes is not None and (reason is None or reason.startswith(("residual", "axis"))):
            ratio = f.axes[0] / max(f.axes[1], 1e-9)
            if f.edge_rms is not None and f.edge_rms > p.candidate_max_edge_rms:
                reason = f"edge distance {f.edge_rms:.2f} px > {p.candidate_max_edge_rms:g}"
            elif ratio >= p.candidate_axis_ratio:
                reason = f"axis ratio {ratio:.2f} >= {p.candidate_axis_ratio:g}"
            elif not lo <= f.mean_radius <= hi:
                reason = f"radius {f.mean_radius:.1f} px outside {lo:.1f}..{hi:.1f} for this depth"
            else:
                reason = None
        out.append(f if reason == f.reason else T.EllipseFit(
            f.contour, f.n_points, f.center, f.axes, f.angle_deg, f.residual, f.conic, reason, f.edge_rms))
    return out
