"""Each PnP centre's own uncertainty (σ, px per axis), from how it was measured.

In the dark a frame's centres come from sources a hundred times apart in accuracy: a rim
fitted on its sub-pixel edges, a pin's blob moved to its rim by the pose's parallax
(``pins``), a large rim integrated along its predicted ellipse (``faint``), or a contour's
fit. PnP weighing them alike lets the worst drag the pose; weighed by 1/σ² each counts as
much as it knows. The σ is a rough model, calibrated against the truth of the tuning sets'
rendered frames; ``floor`` keeps a perfect-looking fit from claiming more than any centre
is worth (a chamfer lit from one side moves a rim's centre without any residual).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from .. import trace as T
from ..model import CIRCLES, DIMENSIONS
from .state import Look

EDGE_FLOOR_PX = 0.15
"""The least σ of a rim fitted on its edges (what its residuals cannot show: a chamfer lit
from one side, the smoothing's pull on a rounded rim)."""
EDGE_PX_AT_CNR_ONE = 0.45
"""An edge fit's centre σ grows as the crop's contrast-to-noise ratio falls: this over the CNR
(px; on the tuning set's frames edge centres scatter about 0.19 px where CNR ≥ 3, 0.31 px at
CNR 1–3 and 0.78 px under 1, their residuals hardly telling, as the edge image is smoothed
to the noise)."""
MIN_CNR = 0.2
"""The CNR below which an edge fit is not taken to be any worse."""
EDGE_GAIN = 2.0
"""An edge fit's centre σ over rms·√(2/n): neighbouring rays share the smoothing, so n
points hold fewer independent ones."""
CONTOUR_FLOOR_PX = 0.3
"""The least σ of a centre from a contour's fit (pixel-level outline, thresholded)."""
PIN_PX_AT_ONE_SIGMA = 2.0
"""A pin's blob centre scatters by this over its peak's SNR (px per axis)."""
PIN_FLOOR_PX = 0.3
"""The least σ of a pin's blob centre: the pin's tip moved to its rim by the pose's parallax
(its depth's tolerance), a pin not quite concentric in its sleeve."""
FAINT_FLOOR_PX = 0.5
"""The least σ of a faint rim's centre (the DC bores' scattered 0.82 px on the tuning set's
dark frames where their steps claimed 0.58)."""
CHAMFER_MM = {1: DIMENSIONS["rim_chamfer"].mm, 2: DIMENSIONS["rim_chamfer"].mm, 10: DIMENSIONS["rim_chamfer"].mm,
              **{c: DIMENSIONS["sleeve_rim_chamfer"].mm for c in (5, 6, 7, 8, 9)}}
"""The rounded rim's nominal chamfer (mm, ``model.DIMENSIONS``) of each circle whose edge lies on
one; the DC pins (3, 4) have none."""
EDGE_DEPTH_GROUPS: tuple[tuple[tuple[int, ...], float], ...] = (
    ((1, 2, 10), DIMENSIONS["rim_chamfer"].tolerance_mm),
    ((5, 6, 7, 8, 9), DIMENSIONS["sleeve_rim_chamfer"].tolerance_mm),
    ((3, 4), DIMENSIONS["dc_pin_tip_depth"].tolerance_mm))
"""The circles whose edges are seen at one depth the model does not know, and how far (σ, mm) it may
lie from the model's: the large rims' chamfer, the sleeves' chamfer, the DC pins' tips
(``model.DIMENSIONS``' tolerances; one make has one chamfer on all its large rims)."""
SHROUD_SCATTER = 1.2
"""The shroud (10) is measured on a quarter of its rim (between the sleeves): its centre is
about 1.2 times less certain than a whole rim's of the same residuals."""


def of_fit(fit: T.EllipseFit, cid: int, given: tuple[str, float] | None, cnr: float | None = None,
           chamfer: float = 0.0) -> float:
    """σ (px) of one circle's centre: ``given`` (source, σ) when the fit is of that source (a pin's
    blob, a faint rim: their σ is known where they were found), else from the fit's residuals
    and, for an edge fit, the crop's contrast-to-noise ratio ``cnr`` (``darkness``; None: lit),
    and ``chamfer`` times the rim's chamfer in the fit's pixels (``of_chamfer``)."""
    if given is not None and given[0] == fit.source:
        return given[1]
    s = _of_residuals(fit, cid, cnr)
    return math.hypot(s, of_chamfer(fit, cid, chamfer)) if chamfer > 0 else s


def of_chamfer(fit: T.EllipseFit, cid: int, fraction: float) -> float:
    """σ (px) of a rim's centre from where on its chamfer its edge is seen: the strongest gradient
    lies where the light meets the rounded rim, and a light from one side moves it across
    ``fraction`` of the chamfer's width (``CHAMFER_MM``) on one side of the rim more than on the
    other, moving the centre with no residual to show it. In the fit's own pixels (its radius in px
    over the circle's in mm): so it shrinks with distance as the chamfer does, and is the larger
    on the large rims, whose residuals over many points claim the least."""
    if fit.axes is None or cid not in CHAMFER_MM:
        return 0.0
    px_per_mm = 0.5 * (fit.axes[0] + fit.axes[1]) / CIRCLES[cid].radius_mm
    return fraction * CHAMFER_MM[cid] * px_per_mm


def _of_residuals(fit: T.EllipseFit, cid: int, cnr: float | None) -> float:
    """σ (px) of a fit's centre from its residuals, count, the crop's CNR (edges) and its circle."""
    n = max(int(fit.n_points), 6)
    rms = fit.edge_rms if fit.edge_rms is not None and math.isfinite(fit.edge_rms) else 1.0
    fitted = EDGE_GAIN * rms * math.sqrt(2.0 / n)
    if fit.source == "edges":
        dark = EDGE_PX_AT_CNR_ONE / max(cnr, MIN_CNR) if cnr is not None else 0.0
        s = math.sqrt(EDGE_FLOOR_PX ** 2 + fitted ** 2 + dark ** 2)
    else:
        s = math.hypot(CONTOUR_FLOOR_PX, fitted)
    return s * (SHROUD_SCATTER if cid == 10 else 1.0)


def edge_depth_jacobian(obj: np.ndarray, cids: list[int], rvec: np.ndarray, tvec: np.ndarray, K: np.ndarray,
                        dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(2n × g Jacobian of the centres' image points on each ``EDGE_DEPTH_GROUPS`` depth, px a mm;
    the g groups' σ, mm) for the object points ``obj`` (rows, socket mm) of circles ``cids``: a
    step along the socket's axis seen at the pose. Seen tilted, an edge deeper than the model's
    moves its centre along the axis's image; a depth every circle shares moves the distance, but
    the large rims' against the sleeves' moves the DC bores against the sleeves, which PnP takes
    for a tilt: 0.3 px between them tilted a 578 mm pose by 5°."""
    pts = np.asarray(obj, np.float64).reshape(-1, 3)
    both = np.vstack([pts, pts + np.array([0.0, 0.0, 1.0])])
    uv, _ = cv2.projectPoints(both.reshape(-1, 1, 3), np.asarray(rvec, np.float64).reshape(3, 1),
                              np.asarray(tvec, np.float64).reshape(3, 1), K, dist)
    uv = uv.reshape(-1, 2)
    step = (uv[len(pts):] - uv[:len(pts)]).ravel()
    groups = [(ids, tol) for ids, tol in EDGE_DEPTH_GROUPS if any(c in ids for c in cids)]
    J = np.zeros((2 * len(pts), len(groups)))
    for g, (ids, _) in enumerate(groups):
        rows = np.repeat([c in ids for c in cids], 2)
        J[rows, g] = step[rows]
    return J, np.array([tol for _, tol in groups], float)


def of_faint(sigma_px: float) -> float:
    """σ (px) of a faint rim's centre whose step's scatter says ``sigma_px``: floored, as its
    rim's darkest step lies a little off its lit edge."""
    return math.hypot(FAINT_FLOOR_PX, sigma_px)


def of_pin(snr: float) -> float:
    """σ (px) of a pin's blob centre whose peak stands ``snr`` noise σ clear."""
    return math.hypot(PIN_FLOOR_PX, PIN_PX_AT_ONE_SIGMA / max(snr, 1e-3))


def centres(look: Look, cids: list[int]) -> np.ndarray:
    """σ (px) of each of ``cids``' centres, in order."""
    tr = look.tr
    d = look.scene.darkness
    cnr = d.cnr if d is not None and math.isfinite(d.cnr) else None
    k = look.p.centre_sigma_chamfer
    return np.array([of_fit(tr.fits[tr.circles[c]], c, look.centre_sigma.get(c), cnr, k) for c in cids], float)
