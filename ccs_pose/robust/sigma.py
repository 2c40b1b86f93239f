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
from ..model import CIRCLES, DIMENSIONS, LARGE_RADIUS_MM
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
GAIN_TAG = "edges: correlation gain"
"""``Look.centre_sigma``'s source for an edge fit's ``edge_gain`` (not a σ: ``centres`` reads it)."""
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


def edge_gain(points: np.ndarray, center: tuple[float, float], axes: tuple[float, float], angle_deg: float) -> float:
    """How many times less sure an edge fit's centre is than its n points would make it if their
    errors were independent: √((1 + ρ) / (1 − ρ)), ρ the correlation of neighbouring points'
    distances to the fitted ellipse (the points run round the rim in order). A soft edge, a
    camera's denoising and its codec's blocks move the edge alike over several pixels of rim, so
    neighbouring points err together, and n such points hold n (1 − ρ) / (1 + ρ) independent
    ones (an AR(1) sequence's). At least ``EDGE_GAIN`` (the rays' shared smoothing on a clean
    edge); ρ at most 0.9 (a rim of so few independent points has its σ from the residuals alone)."""
    pts = np.asarray(points, float).reshape(-1, 2)
    if len(pts) < 8 or min(axes) <= 0:
        return EDGE_GAIN
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)
    xy = (pts - np.asarray(center, float)) @ np.array([[c / axes[0], -s / axes[1]], [s / axes[0], c / axes[1]]])
    norm = np.sqrt((xy * xy).sum(axis=1))  # 1 on the ellipse
    res = norm - norm.mean()  # along the ray, in the rim's radii: the correlation is the same as in px
    den = float(res @ res)
    if den <= 0:
        return EDGE_GAIN
    rho = min(max(float(res[1:] @ res[:-1]) / den, 0.0), 0.9)
    return max(EDGE_GAIN, math.sqrt((1.0 + rho) / (1.0 - rho)))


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


def _of_residuals(fit: T.EllipseFit, cid: int, cnr: float | None, gain: float = EDGE_GAIN) -> float:
    """σ (px) of a fit's centre from its residuals, count, the crop's CNR (edges) and its circle;
    ``gain``: the residuals' σ of the centre over rms·√(2/n) (``EDGE_GAIN``, or ``edge_gain``'s)."""
    n = max(int(fit.n_points), 6)
    rms = fit.edge_rms if fit.edge_rms is not None and math.isfinite(fit.edge_rms) else 1.0
    fitted = gain * rms * math.sqrt(2.0 / n)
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


def of_pin_edge(fitted_px: float, parallax_px_per_mm: float, tip_depth_mm: float) -> float:
    """σ (px) of a sleeve's centre from its pin's glow (``measure._by_pin``) whose fit's residuals say
    ``fitted_px``: the pin not quite concentric in its sleeve (``PIN_FLOOR_PX``), and the glow's
    centre anywhere along the pin's image from the face to its tip ``tip_depth_mm`` below it (the
    tip and the lit side of the pin below it, blurred together), with its depth's tolerance
    (``model.DIMENSIONS``): that span over √3 (spread evenly from the face's end), seen through the
    pose's parallax (px per mm)."""
    span = tip_depth_mm + DIMENSIONS["sleeve_pin_tip_depth"].tolerance_mm
    depth = span / math.sqrt(3.0) * parallax_px_per_mm
    return math.sqrt(PIN_FLOOR_PX ** 2 + fitted_px ** 2 + depth ** 2)


def centres(look: Look, cids: list[int]) -> np.ndarray:
    """σ (px) of each of ``cids``' centres, in order. With ``centre_sigma_correlated``, every
    centre's σ times its frame's gain (``frame_gain``)."""
    tr = look.tr
    d = look.scene.darkness
    cnr = d.cnr if d is not None and math.isfinite(d.cnr) else None
    k = look.p.centre_sigma_chamfer
    fits = [tr.fits[tr.circles[c]] for c in cids]
    g = frame_gain(look, cids) if look.p.centre_sigma_correlated else 1.0
    out = np.array([of_fit(f, c, look.centre_sigma.get(c), cnr, k) for f, c in zip(fits, cids)], float)
    for j, c in enumerate(cids):
        if c in look.spot_sigma and fits[j].source == "edges":  # a spot's flank on its rim (``measure``)
            out[j] = math.hypot(out[j], look.spot_sigma[c])
    if d is None or not (d.dark or d.floored):
        return g * out
    by_depth = look.scene.large_px / LARGE_RADIUS_MM if look.scene.large_px else None  # px a mm
    glow = GLOW_BLURS * max(d.smoothing_px, 1.0)
    if look.p.dark_dc_ring_sigma:
        scale, reach = _px_per_mm(fits, cids), 0.0
        if look.p.dark_bore_glow:
            scale, reach = by_depth or scale, glow
        for j, (f, c) in enumerate(zip(fits, cids)):
            if f.source == "edges" and _lit_pin_ring(f, c, scale, reach):
                out[j] = math.hypot(out[j], of_lit_ring(f))
    if look.p.dark_sleeve_glow and by_depth:
        scale = by_depth
        for j, (f, c) in enumerate(zip(fits, cids)):
            if f.source == "edges" and c in SLEEVES and f.axes is not None:
                r_pin = sleeve_pin_mm(c) * scale
                if 0.5 * (f.axes[0] + f.axes[1]) < 0.5 * (CIRCLES[c].radius_mm * scale + r_pin + glow):
                    out[j] = math.hypot(out[j], of_sleeve_glow(r_pin))
    return g * out


DC_PINS, DC_BORES = (3, 4), (1, 2)
LIT_RING_SHIFT = 1.0
"""How far (a fraction of its radius) a ring lit from one side may have its fitted centre moved
towards the light: its bright crescent's outer edge is the pin's rim on the lit side, its inner
edge the shadow's terminator, anywhere across the pin from that rim (grazing light) to the far one."""


def of_lit_ring(fit: T.EllipseFit) -> float:
    """σ (px, per axis) of a lit pin ring's centre from the light falling on it from one side: moved
    by up to ``LIT_RING_SHIFT`` of its radius r, uniformly in size, in a direction the fit does not
    know: per axis √(E[shift²] / 2) = shift·r / √6."""
    assert fit.axes is not None
    return LIT_RING_SHIFT * 0.5 * (fit.axes[0] + fit.axes[1]) / math.sqrt(6.0)


SLEEVES = (5, 6, 7, 8, 9)


def of_sleeve_glow(pin_radius_px: float) -> float:
    """σ (px, per axis) of a sleeve's centre fitted on its pin's glow: the pin lit from one side, the
    glow's centre anywhere up to the pin's radius towards the light (as ``of_lit_ring``'s)."""
    return LIT_RING_SHIFT * pin_radius_px / math.sqrt(6.0)


def sleeve_pin_mm(cid: int) -> float:
    """The radius (mm) of the pin standing in sleeve ``cid`` (``measure.SLEEVE_PIN_RADIUS_MM``)."""
    from .measure import SLEEVE_PIN_RADIUS_MM  # measure imports this module

    return SLEEVE_PIN_RADIUS_MM[CIRCLES[cid].size]


def _px_per_mm(fits: list[T.EllipseFit], cids: list[int]) -> float | None:
    """The frame's scale (px a mm) from its sleeves' and shroud's fits (median): what a DC bore's fit
    is compared with; None without one."""
    s = [0.5 * (f.axes[0] + f.axes[1]) / CIRCLES[c].radius_mm for f, c in zip(fits, cids)
         if c not in DC_PINS + DC_BORES and f.axes is not None]
    return float(np.median(s)) if s else None


GLOW_BLURS = 2.0
"""How far (in the crop's smoothing σ) a lit pin's glow reaches beyond the pin's rim: the blur's
width, as ``measure`` clears a pin's glow from the shroud's spot search."""


def _lit_pin_ring(fit: T.EllipseFit, cid: int, px_per_mm: float | None, glow_px: float = 0.0) -> bool:
    """Whether an edge fit on a dark crop is a DC pin's lit ring: a pin's (3, 4), or a DC bore's whose
    radius is nearer its pin's than its own (the pin's crescent taken for the bore's dark rim), the
    pin's radius widened by ``glow_px`` (its glow's reach in the blurred crop, px)."""
    if fit.axes is None or cid not in DC_PINS + DC_BORES:
        return False
    if cid in DC_PINS:
        return True
    if px_per_mm is None:
        return False
    r_px = 0.5 * (fit.axes[0] + fit.axes[1])
    return r_px < 0.5 * ((CIRCLES[cid].radius_mm + CIRCLES[cid + 2].radius_mm) * px_per_mm + glow_px)


def correlated(look: Look, cids: list[int], chamfer: float = 0.0) -> np.ndarray:
    """σ (px) of each of ``cids``' centres as ``centres`` gives it, with each edge fit's residual term
    from its own points' correlation (``edge_gain``, where measured) instead of ``EDGE_GAIN``: n
    points round a soft rim that err together hold n (1 − ρ) / (1 + ρ) independent ones. Only the
    residuals' term grows, not the floor that stands for what they cannot show: a clean rim fits
    its points to a few hundredths of a pixel, so its σ stays its floor's, while a soft, denoised
    or compressed one, whose residuals are tenths and correlated over many points, claims what
    they hold. ``chamfer``: each edge fit's σ also holds that fraction of its rim's chamfer
    (``of_chamfer``), where it is more than ``centre_sigma_chamfer``'s. For trust's tests, not PnP's
    weights (``trust._rotation_sigma_with_edge_depth``)."""
    tr = look.tr
    d = look.scene.darkness
    cnr = d.cnr if d is not None and math.isfinite(d.cnr) else None
    k = max(look.p.centre_sigma_chamfer, chamfer)
    out = centres(look, cids)
    for j, c in enumerate(cids):
        fit, known = tr.fits[tr.circles[c]], look.centre_sigma.get(c)
        if fit.source != "edges":
            continue
        gain = max(EDGE_GAIN, known[1]) if known is not None and known[0] == GAIN_TAG else EDGE_GAIN
        s = _of_residuals(fit, c, cnr, gain)
        out[j] = max(out[j], math.hypot(s, of_chamfer(fit, c, k)) if k > 0 else s)
    return out


def frame_gain(look: Look, cids: list[int]) -> float:
    """How many times less sure this frame's edge centres are than ``EDGE_GAIN`` makes them: the
    median over its edge fits of ``edge_gain`` over ``EDGE_GAIN`` (1 when none was kept). One
    factor for every centre of the frame: what correlates neighbouring edge points (the focus, the
    camera's denoising, its codec) is the frame's and blurs its pins' blobs and contours alike, and
    a factor they all share leaves PnP's weights, so its pose, as they were; the σ it gives
    trust's tests is the honest one."""
    tr = look.tr
    gains = [look.centre_sigma[c][1] for c in cids if tr.fits[tr.circles[c]].source == "edges"
             and look.centre_sigma.get(c, ("", 0.0))[0] == GAIN_TAG]
    return float(np.median(gains)) / EDGE_GAIN if gains else 1.0
