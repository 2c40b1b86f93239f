"""Every circle re-measured on sub-pixel gray-level edges around the ellipse a prediction gives.

Also circles no contour found; each at its depth (the DC pins' tips below the face, measured
on the side their cylinders do not hide), the J1772 shroud (10) only between the sleeves
that crowd its rim. The looks before PnP (``first_look``) go from a map to a pose's worth of
centres; the look after it (``look_again``) measures with the shape the pose predicts.
"""

from __future__ import annotations

import math

import numpy as np

from .. import trace as T
from ..darkness import THRESHOLD_SIGMAS, Darkness, gradient_noise, rim_scale_noise, size_tolerance
from ..edges import measure_centres
from ..frame import Rect
from ..geometry import R_from_rvec
from ..match import distinct_centres, plane_map
from ..model import CENTRE_SOURCES, CENTRES_MM, CIRCLES, DIMENSIONS, LOWER_IDS
from ..params import Params
from ..pose import reprojection, solve_ippe
from ..stages import timed
from . import predict
from . import sigma as centre_sigma
from .predict import MODEL, Prediction, Predictions
from .solve import Solution, again, select_centres
from .state import Look
from .tilt import plane_pose

NEEDS_POSE = (3, 4, 10)
"""Left out of the boxes' first look, as they need the pose: the pins at their depth and on
their free side, the shroud between its sleeves."""
WIDE_LOOK = (1, 2, 7, 9)
"""Looked for again, farther out, when the boxes' first look found fewer than two centres."""
SLEEVE_CLEARANCE_MM = {"small": 2.8, "medium": 3.3}
"""Rays this close to a sleeve hole's rim are not cast on the shroud's: the sleeve's tube wall
(2 mm around the small holes, 2.5 mm around the medium ones on a CCS1 inlet, merged with the
shroud's wall) and 0.8 mm for its chamfer are there."""
SHROUD, SLEEVES = 10, (5, 6, 7, 8, 9)
SLEEVE_PIN_RADIUS_MM = {"small": 0.8, "medium": 1.4}
"""ASSUMED (no standard sheet consulted): the radius of the pin standing in a sleeve hole, by the
hole's size (the signal pins about 1.6 mm across, the AC and ground pins about 2.8 mm)."""
PIN_EDGE = "pin edge"
"""``EllipseFit.source`` of a sleeve placed by its pin's edge (``_by_pin``)."""
LARGE_RIMS = (1, 2, SHROUD)
"""The rims ``large_rim_max_rms_px`` gates (from a PnP pose)."""
LIT_RIMS = (SHROUD, *SLEEVES)
"""The rims a lit crop's look by their integrated step places when their edges did not
(``rims_by_step``). A sleeve's pin (0.8-1.4 mm against a 2.3-4 mm hole) steps far below the
search's smallest scale (``faint.MAX_SHRINK``); the shroud's sleeves are left out of its rays. Not
the DC bores: their pins' blobs give their centres where the rims fail, and on one real-looking
frame a bore placed so, at 0.875 of its size (a lit inner wall's step, not its rim's), turned the
pose 0.5° further."""
WINDOW, REACH = 0.2, 0.25
"""Search half-width around the predicted rim, and how far the found centre may lie from the
predicted one, both as fractions of the predicted minor semi-axis (the usual look)."""
WIDE_WINDOW, WIDE_REACH = 0.45, 0.5
"""... for the wide look, when the boxes were too far off."""
NARROW_WINDOW = 0.05
"""... for the last look from a PnP pose, which predicts to a fraction of a pixel."""
DARK_NARROW_UNTIL = 7
"""On a dark crop the narrow look is made only for a frame with six centres or fewer: there PnP's
pose is uncertain by degrees (pins' blobs, smoothed edges), no fraction of a pixel, and what it
would replace is a pin's blob or a faint rim placed by its own, surer, rule."""
PIN_SIDE_MIN_PX = 0.5
"""A pin's cylinder hides one side of its rim when its axis runs at least this far across the image."""
SLEEVE_EDGE_INSIDE_MM = (DIMENSIONS["sleeve_hole_radius"].tolerance_mm + DIMENSIONS["sleeve_rim_chamfer"].mm
                         + DIMENSIONS["sleeve_rim_chamfer"].tolerance_mm)
"""The farthest a sleeve hole's edge may be seen inside the radius the frame's other rims scale it
to: its radius tolerance, and its rounded rim at the largest (where on the rounding the light
puts the edge is not known). A fit smaller than that is the pin standing in the hole."""


def _unsolvable(look: Look, found: list[int]) -> bool:
    """Whether PnP's fewest centres admit no pose in front of the camera (IPPE finds none): one of
    them sits off its circle (a neighbour's edge after the boxes' rough guess), and with no centre
    to spare PnP cannot leave it out, so the look goes on as with too few."""
    ks, cids = select_centres({c: look.tr.circles[c] for c in found})
    flat = CENTRES_MM[ks].reshape(-1, 3).copy()
    flat[:, 2] = 0.0
    uv = np.array([look.tr.fits[look.tr.circles[c]].center for c in cids], float).reshape(-1, 2)
    return not solve_ippe(uv, flat, look.frame.intrinsics)


def first_look(look: Look, H: np.ndarray, from_boxes: bool, look_from: tuple | None) -> None:
    """The looks before PnP, from the map H (the boxes', a match's, the tracked pose's), until
    PnP has enough centres or nothing is left to try.

    from_boxes: H is the boxes' guess: the first look only has to place the pattern, so fewer
    rays will do, and what needs the pose (the pins at their depth, the shroud between its
    sleeves) waits. look_from: a pose to predict from instead of H (the boxes tilted to the
    face plane); from the tracked pose every circle is predicted at its depth.
    """
    tr, p = look.tr, look.p
    first = [c for c in MODEL if c not in NEEDS_POSE] if from_boxes else list(MODEL)
    if look_from is None and look.prior is not None and not from_boxes:
        look_from = (look.prior.R, look.prior.t_mm)
    with timed(tr, "predict"):
        first_pred = (predict.from_map(H) if look_from is None else
                      predict.at_depth(np.asarray(look_from[0]), np.asarray(look_from[1]), look.frame.intrinsics.K, p))
    remeasure(look, first_pred, first, n_rays=p.edge_rays_first_look if from_boxes else p.edge_rays)
    if from_boxes and distinct_centres(look.edge_found()) < 2:
        # the boxes were too far off for the narrow look (their corners jitter by pixels):
        # the large circles again, over twice the distance
        remeasure(look, first_pred, [c for c in WIDE_LOOK if c not in look.edge_found()],
                  window=WIDE_WINDOW, reach=WIDE_REACH)
        found = look.edge_found()
        if len(found) == 1:  # one circle found shows how far the boxes put everything off
            off = look.centres(found)[found[0]] - first_pred[found[0]].centre
            first_pred = {c: v.moved(off) for c, v in first_pred.items()}
            remeasure(look, first_pred, [c for c in first if c not in found], n_rays=p.edge_rays_first_look)
    for _ in range(2):  # too few for PnP: a map fitted to what was found predicts the rest better
        found = look.edge_found()
        if not 2 <= distinct_centres(found) < p.min_points:
            break
        with timed(tr, "predict"):
            pred = predict.from_map(plane_map(look.centres(found)))
        if not remeasure(look, pred, [c for c in MODEL if c not in found]):
            break
    found = look.edge_found()
    n = distinct_centres(found)
    unsolvable = n == p.min_points and bool(p.first_look_unsolvable) and _unsolvable(look, found)
    if n < p.min_points or unsolvable:
        # still too few: the centres and the face plane make a pose to predict from (the DC
        # bores alone when both were found: a J1772 centre after a poor first look may sit
        # on a neighbour's edge, and with PnP's fewest centres unsolvable one of them does)
        dc = [c for c in found if c in LOWER_IDS]
        if distinct_centres(dc) < 2:  # a bore's edges too rough: its contour fit
            dc = [c for c in tr.circles if c in LOWER_IDS]
        use = dc if distinct_centres(dc) == 2 else found
        with timed(tr, "tilt"):
            pose = plane_pose(look.frame, p, look.centres(use))
        with timed(tr, "predict"):
            pred = None if pose is None else predict.at_depth(*pose, look.frame.intrinsics.K, p)
        if pred is not None:
            remeasure(look, pred, [c for c in MODEL if c not in (use if unsolvable else found)],
                      min_contrast=p.edge_min_contrast_last_look)


def look_again(look: Look, sol: Solution, from_boxes: bool) -> Solution:
    """The look from PnP's pose, and the pose solved again when it found more.

    After the boxes' first look: every circle again, with all its rays and the shape the pose
    predicts (the first look's few rays around the boxes' shapes only placed the pattern), and
    what the first look left out (the pins at their depth, the shroud between its sleeves).
    In every case look again, narrowly, for what is still missing, while fewer centres than
    ``Params.narrow_look_until`` are found (on a dark crop ``DARK_NARROW_UNTIL``).
    """
    tr = look.tr
    with timed(tr, "predict"):
        R = R_from_rvec(sol[0])
        pred = predict.at_depth(R, sol[1], look.frame.intrinsics.K, look.p)
        scatter = _pose_scatter(look, sol)
        tips = (R, np.ravel(sol[1])) if look.p.sleeve_by_pin else None
    if from_boxes and remeasure(look, pred, list(MODEL), from_pnp=True, pose_scatter_px=scatter, tips=tips):
        sol = again(look, sol)
    missing = [c for c in MODEL if c not in tr.circles or tr.fits[tr.circles[c]].source != "edges"]
    # the pose predicts to a fraction of a pixel: a narrow search keeps neighbours' edges out
    d = look.scene.darkness
    until = DARK_NARROW_UNTIL if d is not None and d.dark else look.p.narrow_look_until
    if not missing or len(tr.centre_ids) >= until:
        return sol
    found = remeasure(look, pred, missing, window=NARROW_WINDOW, from_pnp=True, pose_scatter_px=scatter, tips=tips)
    faint = _narrow_contrast(look)
    missing = [c for c in missing if c not in tr.circles or tr.fits[tr.circles[c]].source != "edges"]
    if faint is not None and missing:  # what the usual threshold missed: at the noise's, where the pose vouches
        found |= remeasure(look, pred, missing, window=NARROW_WINDOW, from_pnp=True, pose_scatter_px=scatter,
                           min_contrast=faint, tips=tips)
    missing = [c for c in missing if c not in tr.circles or tr.fits[tr.circles[c]].source not in ("edges", PIN_EDGE)]
    p = look.p
    crossing = bool(p.spot_found_again) and look.frame.depth_mm is None
    spot = _spot(look, pred, (R, np.ravel(sol[1]))) if p.spot_exclusion and (missing or crossing) else None
    if spot is None:
        return again(look, sol) if found else sol
    crossed = _through_spot(look, pred, spot[1]) if crossing else []
    for c in crossed:  # the spot's flank may have taken its edge on that side, up to the core's radius
        look.spot_sigma[c] = float(spot[1][2]) / math.sqrt(6.0)
        look.edges[f"{c} spot"] = f"its rim runs through a bright spot: {look.spot_sigma[c]:.2f} px more σ"
    if missing:  # what a bright spot's flank took: again, on the image with its glow taken out
        found |= remeasure(look, pred, missing, from_pnp=True, pose_scatter_px=scatter, tips=tips, spot=spot)
    return again(look, sol) if found or crossed else sol  # solved again: the crossed sleeves weigh less


def _through_spot(look: Look, pred: Predictions, disc: np.ndarray) -> list[int]:
    """The sleeves with an edge fit whose predicted rim passes through the spot's core ``disc`` (u, v,
    r px; ``_spot``): nearer the disc's centre than its radius at some point of the rim (the rim's
    distance from it taken between its semi-axes). Only the sleeves: the poses a spot was seen to turn
    wrong were a sleeve's, and the shroud's fit rests on several times a sleeve's rays."""
    tr = look.tr
    out = []
    for c, i in tr.circles.items():
        if c not in SLEEVES or c not in pred or tr.fits[i].source != "edges":
            continue
        (cu, cv), axes, _ = pred[c].ellipse
        d = math.hypot(disc[0] - cu, disc[1] - cv)
        if min(axes) - disc[2] < d < max(axes) + disc[2]:
            out.append(c)
    return out


def rims_by_step(look: Look, sol: Solution) -> Solution:
    """On a lit crop, a large rim (``LIT_RIMS``) whose PnP centre no fit gives after every look from
    PnP's pose (the edges', the pins' blobs), found as a dark crop's are (``faint``): by its step
    integrated along the ellipse the pose predicts, searched within the predicted centre's σ, at
    ``Params.faint_false_alarm``; the pose solved again when one is found (``Params.lit_rims_by_step``).

    On black plastic under soft focus the J1772 shroud's rim is a step of a few gray levels a few
    pixels wide, and the sleeves leave it about a quarter of its rays: a dozen edge points on
    three short arcs, which the sleeves' dark wells and a spot's glow pull by pixels, so PnP drops
    the fit as an outlier; a small sleeve's rim, blurred into its pin's glow, leaves too few edges
    over the threshold, or a fit its pose's scatter does not vouch for. Summed along the whole
    rim the step stands clear all the same (the ideal observer reads it so), and a search over
    the centre and the scale places it where the step is largest. Only on a crop clear of its noise
    (``darkness.CLEAN_CNR``, as ``_soft_not_noisy``): there a rim its edges missed is soft, not
    noisy, and the largest step along it is its own; on a dim crop (2-6 σ, smoothed) the search over
    centre and scale finds the noise's steps too (a dim H.264 frame's shroud so placed turned two
    other circles wrong), and a dark or smoothed crop has ``faint.after_pose``. With
    ``Params.dim_rims_by_step`` a dim crop too, its step held to the noise at the rims' scale
    (``darkness.rim_scale_noise``: an encoder's or a denoiser's blotches, which the per-pixel
    estimate does not see and the bands average as they do the rim). Only on a frame
    with depth: without it no face plane checks the pose a wrongly placed rim moves (on held41
    without depth, measured only, one such pose was trusted 5° and more off)."""
    d, tr, p = look.scene.darkness, look.tr, look.p
    dim = bool(p.dim_rims_by_step) and d is not None and not d.clear
    if not p.lit_rims_by_step or d is None or not (d.clear or dim) or d.dark or d.floored or not p.faint_rims \
            or look.frame.depth_mm is None:
        return sol
    missing = [c for src in CENTRE_SOURCES if not any(s in tr.circles for s in src) for c in src if c in LIT_RIMS]
    if not missing:
        return sol
    from . import faint  # it imports this module

    with timed(tr, "faint"):
        pred = predict.at_depth(R_from_rvec(sol[0]), sol[1], look.frame.intrinsics.K, p)
        cids = [c for c in missing if c in pred]
        spread = faint._centre_sigmas(look, sol, cids) if p.faint_false_alarm > 0 else {}
        added = False
        noise = max(d.noise_sigma, rim_scale_noise(look.scene.gray()) if dim else 0.0, 0.05)
        for cid in cids:
            added |= faint._place(look, pred, cid, noise, sol, spread.get(cid))
    return again(look, sol) if added else sol


def look_from_fused(look: Look, rvec: np.ndarray, tvec: np.ndarray) -> bool:
    """The circles still missing looked for from the pose the face plane corrected
    (``Params.look_from_fused``); True if any was found. PnP's pose on centres that leave the
    socket's far side out (a DC bore missed: the J1772 part alone spans a third of the face) is
    tilted by degrees its scatter does not show, and predicts that side pixels off; the face plane
    fixes the tilt. The usual window and gates, PnP's scatter not vouching (it is no longer that
    pose's); only the circles of a PnP centre no fit gives (a contour's, a blob's fit stands; a DC
    pin whose bore was found would add no centre). Not on a dark crop (its own rules)."""
    d = look.scene.darkness
    tr = look.tr
    if d is not None and d.dark:
        return False
    missing = [c for src in CENTRE_SOURCES if not any(s in tr.circles for s in src) for c in src]
    if not missing:
        return False
    with timed(tr, "predict"):
        pred = predict.at_depth(R_from_rvec(rvec), tvec, look.frame.intrinsics.K, look.p)
    return remeasure(look, pred, missing, from_pnp=True)


def _spot(look: Look, pred: Predictions, pose: tuple[np.ndarray, np.ndarray] | None = None
          ) -> tuple[np.ndarray, np.ndarray] | None:
    """A bright spot inside the J1772 ring (a reflection, an indicator lamp) taken out of the edge
    image: (the image less the spot's glow, its core as a disc u, v, r px, full image), or None.

    The spot is the brightest point of the edge image within the shroud's predicted ellipse, away
    from every hole (its pin's glow) by the hole's radius and a blur's width, standing over the face
    (the crop's median) by more than twice the rims' contrast (``Darkness.contrast`` times the
    image's gain: brighter than anything a face and its holes show). Its glow is smooth: a Gaussian
    of its peak's height over the face and of the width at which it falls to half (the median over
    eight directions) is taken out; within that width of its peak, where what is left is the
    model's error more than any rim, no ray is cast. Not on a dark crop (its own rules).

    With ``Params.spot_clear_of_pins`` and PnP's pose (R, t), a sleeve keeps the spot away only
    from its pin's glow (``_pin_glows``), not from its whole hole: a reflection on a sleeve's rim
    is the one that takes that rim's edge, and the hole's dark gap round the pin is no glow."""
    d = look.scene.darkness
    tr = look.tr
    if d is None or d.dark or SHROUD not in pred or tr.crop is None:
        return None
    img = look.scene.edge_image(tr)
    x0, y0 = int(tr.crop.x1), int(tr.crop.y1)
    h, w = img.shape
    step = d.contrast * d.gain
    face = float(np.median(img))
    (cu, cv), (a, b), ang = pred[SHROUD].ellipse
    r0 = int(math.ceil(a))
    u1, u2 = max(0, int(cu) - x0 - r0), min(w, int(cu) - x0 + r0 + 1)
    v1, v2 = max(0, int(cv) - y0 - r0), min(h, int(cv) - y0 + r0 + 1)
    if u2 - u1 < 3 or v2 - v1 < 3 or step <= 0:
        return None
    vv, uu = np.mgrid[v1:v2, u1:u2]
    uu, vv = uu + x0 - cu, vv + y0 - cv
    t = math.radians(ang)
    inside = ((uu * math.cos(t) + vv * math.sin(t)) / a) ** 2 + ((-uu * math.sin(t) + vv * math.cos(t)) / b) ** 2 < 1
    blur = 2.0 * max(d.smoothing_px, 1.0)
    glows = _pin_glows(look, pred, pose, blur) if pose is not None and look.p.spot_clear_of_pins else {}
    for c in (*SLEEVES, 1, 2, 3, 4):
        if c in glows:
            pu, pv = glows[c][:2] - (cu, cv)
            inside &= (uu - pu) ** 2 + (vv - pv) ** 2 > glows[c][2] ** 2
        elif c in pred:
            pu, pv = pred[c].centre - (cu, cv)
            inside &= (uu - pu) ** 2 + (vv - pv) ** 2 > (max(pred[c].axes) + blur) ** 2
    if not inside.any():
        return None
    win = np.where(inside, img[v1:v2, u1:u2], -np.inf)
    kv, ku = divmod(int(np.argmax(win)), win.shape[1])
    height = float(win[kv, ku]) - face
    if height < 2.0 * step:
        return None
    su, sv = ku + u1, kv + v1
    half = _fall_radius(img, su, sv, face + 0.5 * height, 2 * r0)
    if half <= 0:
        return None
    sigma = half / math.sqrt(2.0 * math.log(2.0))
    r = int(math.ceil(4.0 * sigma))  # past four σ the glow adds under a thousandth of its height
    gu1, gu2, gv1, gv2 = max(0, su - r), min(w, su + r + 1), max(0, sv - r), min(h, sv + r + 1)
    yy, xx = np.mgrid[gv1:gv2, gu1:gu2]
    out = img.copy()
    out[gv1:gv2, gu1:gu2] -= (height * np.exp(-((xx - su) ** 2 + (yy - sv) ** 2) / (2.0 * sigma * sigma))
                              ).astype(np.float32)
    return out, np.array([su + x0, sv + y0, half], float)


def _pin_glows(look: Look, pred: Predictions, pose: tuple[np.ndarray, np.ndarray], blur: float
               ) -> dict[int, np.ndarray]:
    """Sleeve id → the disc (u, v, r px, full image) its pin's glow may reach: round the pin tip's
    image at the pose (``Params.sleeve_pin_depth_mm`` below the face), the pin's radius
    (``SLEEVE_PIN_RADIUS_MM`` at the hole's image scale) widened by how far the tip's image moves over
    its depth's tolerance (``_parallax``) and by a blur's width."""
    R, t = pose
    K = look.frame.intrinsics.K
    depth_tol = DIMENSIONS["sleeve_pin_tip_depth"].tolerance_mm
    out = {}
    for c in SLEEVES:
        if c not in pred:
            continue
        X = R @ np.array([*CIRCLES[c].center_mm, look.p.sleeve_pin_depth_mm]) + t
        if X[2] <= 0:
            continue
        u, v = K[0, 0] * X[0] / X[2] + K[0, 2], K[1, 1] * X[1] / X[2] + K[1, 2]
        px_per_mm = max(pred[c].axes) / CIRCLES[c].radius_mm
        r = SLEEVE_PIN_RADIUS_MM[CIRCLES[c].size] * px_per_mm + depth_tol * _parallax(look, c, pose) + blur
        out[c] = np.array([u, v, r])
    return out


def _fall_radius(img: np.ndarray, u: int, v: int, level: float, cap: int) -> float:
    """How far from (u, v) (crop px) the image first falls below ``level``: the median over eight
    directions of those that fall within ``cap`` px and on the crop (one that runs into a pin's glow
    instead is not counted); 0 when none does."""
    h, w = img.shape
    radii = []
    for a in np.arange(8) * (math.pi / 4):
        du, dv = math.cos(a), math.sin(a)
        for r in range(1, cap):
            x, y = int(round(u + r * du)), int(round(v + r * dv))
            if not (0 <= x < w and 0 <= y < h):
                break
            if img[y, x] < level:  # between the last step above the level and this one, linearly
                above = img[int(round(v + (r - 1) * dv)), int(round(u + (r - 1) * du))]
                radii.append(r - 1 + float((above - level) / max(above - img[y, x], 1e-6)))
                break
    return float(np.median(radii)) if radii else 0.0


def _narrow_contrast(look: Look) -> float | None:
    """The edge threshold of a second narrow look from PnP's pose on a crop that is not dark, for
    what the usual one (``edge_min_contrast``) missed: ``darkness.THRESHOLD_SIGMAS`` times the
    crop's gradient noise, when that is lower. The usual threshold stands far above the noise of a clean crop (3 gray
    levels a pixel against a few hundredths), to keep a wide search off faint structure; a
    search a pixel or two wide round a rim the pose predicts needs only to clear the noise (a
    shroud's rim under glare, a sleeve's on black plastic, show 1-3 levels a pixel); a fit on
    such edges counts only where the pose vouches for it (``_where_the_pose_says``). None: the
    usual threshold only (dark crops have their own rules; ``narrow_look_noise_threshold`` 0)."""
    d = look.scene.darkness
    if not look.p.narrow_look_noise_threshold or d is None or d.dark:
        return None
    faint = THRESHOLD_SIGMAS * gradient_noise(d)
    return faint if faint < look.p.edge_min_contrast else None


def _pose_scatter(look: Look, sol: Solution) -> float:
    """σ (px, per image axis) of PnP's centres about the pose they were solved for, unbiased for
    the pose's six parameters (0 when too few to say): how far that pose's prediction of any
    circle's centre can be off, whatever makes it so (noise, a rim's edge depth, the lens)."""
    tr = look.tr
    n = len(tr.image_points)
    if n < 4 or look.p.edge_rms_pose_false_alarm <= 0:
        return 0.0
    d = reprojection(tr.object_points, sol[0], sol[1], look.frame.intrinsics) - tr.image_points
    return float(math.sqrt(float((d * d).sum()) / (2 * n - 6)))


def remeasure(look: Look, pred: Predictions, ids: list[int], window: float = WINDOW, n_rays: int | None = None,
              reach: float = REACH, min_contrast: float | None = None, from_pnp: bool = False,
              pose_scatter_px: float = 0.0, tips: tuple[np.ndarray, np.ndarray] | None = None,
              spot: tuple[np.ndarray, np.ndarray] | None = None) -> bool:
    """Measure circles on sub-pixel gray edges around their predicted ellipses; True if any was added.

    n_rays, min_contrast: the parameters' ``edge_rays``, ``edge_min_contrast`` unless given.
    from_pnp: pred is a PnP pose's, close enough for the shroud's own gates (``_gates``): from
    a rougher guess, a shroud on few rays may sit on a sleeve's edge and drag the pose.
    A circle found replaces its earlier edge measurement, or is added to ``tr.fits`` and
    ``tr.circles``; what each edge measurement saw goes to ``look.edges``. pose_scatter_px: the
    σ of PnP's centres about pred's pose (``_pose_scatter``): a fit over its RMS limit is kept
    where that pose says its centre is (``_where_the_pose_says``). tips: that pose (R, t), for a
    sleeve seen only by its pin (``_by_pin``; None: not looked for). spot: a bright spot's
    image less its glow and its core's disc (u, v, r px; ``_spot``): measured on that image,
    with no ray cast from the disc.
    """
    look.scene.edge_image(look.tr)  # made on the first call (its darkness estimate timed on its own)
    with timed(look.tr, "edges"):
        return _remeasure(look, pred, ids, window, n_rays, reach, min_contrast, from_pnp, pose_scatter_px, tips,
                          spot)


def _remeasure(look: Look, pred: Predictions, ids: list[int], window: float, n_rays: int | None, reach: float,
               min_contrast: float | None, from_pnp: bool, pose_scatter_px: float,
               tips: tuple[np.ndarray, np.ndarray] | None = None,
               spot: tuple[np.ndarray, np.ndarray] | None = None) -> bool:
    tr, p = look.tr, look.p
    crop = tr.crop
    assert crop is not None and look.edges is not None
    ids = [c for c in ids if c in pred and _inside(pred[c], crop)]
    guesses = []
    for cid in ids:
        c, ax, ang = pred[cid].ellipse
        if cid in tr.circles and tr.fits[tr.circles[cid]].source == "contour":
            c = np.array(tr.fits[tr.circles[cid]].center)  # the matched contour's centre is the closer guess
        guesses.append((c, ax, ang))
    size_tol = size_tolerance(look.scene.darkness, p.edge_max_size_change)
    dark = look.scene.darkness is not None and look.scene.darkness.dark
    retry = (size_tol, pose_scatter_px) if from_pnp and p.edge_both_polarities and not dark else None
    image = look.scene.edge_image(tr) if spot is None else spot[0]
    found = _measure(image, (int(crop.x1), int(crop.y1)), ids, guesses, pred, p, window,
                     n_rays or p.edge_rays, p.edge_min_contrast if min_contrast is None else min_contrast, from_pnp,
                     retry, None if spot is None else spot[1])
    added = False
    soft = from_pnp and p.edge_rms_relative > 0 and _soft_not_noisy(look.scene.darkness)
    # edges under the usual threshold, from PnP's pose (``_narrow_contrast``): only where the pose vouches
    faint = from_pnp and min_contrast is not None and min_contrast < p.edge_min_contrast
    typical_rms = _typical_rms(found) if soft else 0.0
    scale = _typical_size(look.edges, ids, found, pred) if p.sleeve_pin_check and not dark else 0.0
    for cid, mres in zip(ids, found):
        pc, pax, _ = pred[cid].ellipse
        if mres is None:
            look.edges[str(cid)] = "no edge"
            continue
        off = math.hypot(mres.center[0] - pc[0], mres.center[1] - pc[1])
        size = (mres.axes[0] + mres.axes[1]) / (pax[0] + pax[1])
        min_support, max_rms = _gates(cid, p, from_pnp, dark)
        max_rms = max(max_rms, p.edge_rms_relative * typical_rms)
        pin = scale > 0 and _is_pin(cid, size, scale)
        rough_ok = not dark and _where_the_pose_says(off, mres, pose_scatter_px, p.edge_rms_pose_false_alarm)
        ok = (off < reach * pax[1] + 1.0 and abs(size - 1) < size_tol and (mres.rms_px < max_rms or rough_ok)
              and mres.support >= min_support and not pin and (rough_ok or not faint))
        look.edges[str(cid)] = {"support": round(mres.support, 3), "rms_px": round(mres.rms_px, 3),
                                "offset_px": round(off, 3), "size_ratio": round(size, 3), "used": bool(ok)}
        if pin:
            look.edges[str(cid)]["pin"] = True
        source = "edges"
        if not ok and tips is not None and cid in SLEEVES and not dark and mres.support >= min_support \
                and (cid not in tr.circles or tr.fits[tr.circles[cid]].source != "edges") \
                and _by_pin(look, cid, mres, pred[cid], size, size_tol, _parallax(look, cid, tips), pose_scatter_px):
            source, ok = PIN_EDGE, True
            look.edges[str(cid)].update(used=True, by_pin=True)
        if not ok:
            continue
        fit = T.EllipseFit(-1, len(mres.points), tuple(mres.center), tuple(mres.axes), mres.angle_deg,
                           None, None, None, mres.rms_px, source)
        if source == "edges" and from_pnp and _gain_wanted(look):
            _correlated_sigma(look, cid, mres)
        if cid in tr.circles and tr.fits[tr.circles[cid]].source in ("edges", PIN_EDGE):
            tr.fits[tr.circles[cid]] = fit  # a better measurement of the same circle replaces the first
        else:
            tr.fits.append(fit)
            tr.circles[cid] = len(tr.fits) - 1
        added = True
    return added


def _gain_wanted(look: Look) -> bool:
    """Whether an edge fit's correlation gain is measured (in the looks whose fits PnP keeps): for
    every centre's σ (``centre_sigma_correlated``), or for trust's rotation σ of a pose no face
    plane checks (``no_plane_correlated_sigma``), on a frame without depth: with depth, a pose with
    no face plane is rare and mostly untrusted by the rules that ask for one (none of 89 such poses
    on three runs with depth was trusted), and is held to the rims' chamfers still (``no_plane_sigma_chamfer``);
    measuring every lit frame's gains for it would cost every frame time."""
    p = look.p
    return bool(p.centre_sigma_correlated or (p.no_plane_correlated_sigma and look.frame.depth_mm is None))


def _correlated_sigma(look: Look, cid: int, mres) -> None:
    """The edge fit's gain over independent points (``sigma.edge_gain``), kept for its frame's
    centre σ (``sigma.centres``)."""
    gain = centre_sigma.edge_gain(mres.points, mres.center, mres.axes, mres.angle_deg)
    look.centre_sigma[cid] = (centre_sigma.GAIN_TAG, gain)


def _parallax(look: Look, cid: int, pose: tuple[np.ndarray, np.ndarray]) -> float:
    """How far (px) circle ``cid``'s centre's image moves per mm of depth below the face at the pose
    (R, t): the pinhole's derivative along the socket's axis (the lens's distortion is no matter
    for a σ)."""
    R, t = pose
    K = look.frame.intrinsics.K
    X = R[:, :2] @ np.asarray(CIRCLES[cid].center_mm, float) + t
    d = R[:, 2]
    du = K[0, 0] * (d[0] * X[2] - X[0] * d[2]) / (X[2] * X[2])
    dv = K[1, 1] * (d[1] * X[2] - X[1] * d[2]) / (X[2] * X[2])
    return float(math.hypot(du, dv))


def _by_pin(look: Look, cid: int, mres, pred: Prediction, size: float, size_tol: float,
            parallax: float, scatter_px: float) -> bool:
    """Whether a sleeve's fit is its pin's glow, centred where the pose puts the sleeve: smaller than
    the size gate lets a hole be (``size_tol``), its centre off the prediction by no more than the
    pose's and the fit's scatter and the glow's depth (``sigma.of_pin_edge``) allow at the false-alarm
    rate (as ``_where_the_pose_says``). On black plastic under soft focus a sleeve's pin (bright
    metal) outshines its hole's rim (the face 10-30 levels over the hole), and the blur spreads the
    pin's glow over the narrow dark gap between them: the only edge left round the sleeve is the
    glow's, round the pin that stands concentric in the hole. Its centre is kept as measured, its σ
    holding where along the pin, from the face down to its tip, the glow is centred."""
    if size >= 1.0 - size_tol or scatter_px <= 0 or len(mres.points) < 6:
        return False
    fitted = centre_sigma.EDGE_GAIN * mres.rms_px * math.sqrt(2.0 / len(mres.points))
    sigma = centre_sigma.of_pin_edge(fitted, parallax, look.p.sleeve_pin_depth_mm)
    off = math.hypot(mres.center[0] - pred.centre[0], mres.center[1] - pred.centre[1])
    if off * off > -2.0 * math.log(look.p.edge_rms_pose_false_alarm) * (scatter_px ** 2 + sigma ** 2):
        return False
    look.centre_sigma[cid] = (PIN_EDGE, sigma)
    return True


def _measure(gray: np.ndarray, origin: tuple[int, int], ids: list[int], guesses: list, pred: Predictions,
             p: Params, window: float, n_rays: int, min_contrast: float, from_pnp: bool,
             retry: tuple[float, float] | None, spot: np.ndarray | None = None) -> list:
    """``measure_centres`` for the circles; the shroud's (10) only on the arcs between the sleeves;
    a circle's again with each edge polarity forced (``_other_polarity``) when it has no fit or one
    whose size is off by the size gate or more. retry: (the size gate, the PnP pose's scatter,
    ``_pose_scatter``), or None: not (before a PnP pose, on a dark crop).

    Sleeves 5–9 stand inside the shroud bore within about a millimetre of its rim (sleeve 8
    crosses it), so on most of the shroud's rays the nearest edge is a sleeve's: those rays
    are not cast. The free arcs keep about a quarter of them, enough for the centre.
    """
    exclude: list[np.ndarray | None] = [None] * len(ids)
    if SHROUD in ids:
        major, minor = pred[SHROUD].axes
        px_per_mm = (major + minor) / 2 / CIRCLES[SHROUD].radius_mm
        exclude[ids.index(SHROUD)] = np.array([
            [*pred[c].centre, max(pred[c].axes) + SLEEVE_CLEARANCE_MM[CIRCLES[c].size] * px_per_mm]
            for c in SLEEVES if c in pred])
    if spot is not None:
        exclude = [np.vstack([e, spot[None]]) if e is not None else spot[None] for e in exclude]
    hidden: list[np.ndarray | None] = [None] * len(ids)
    for j, cid in enumerate(ids):
        d = pred[cid].axis_px
        length = 0.0 if d is None else float(np.hypot(*d))
        if length > PIN_SIDE_MIN_PX:  # the pin's side shows: keep the rim's far side
            hidden[j] = d / length
    # each circle's own support is gated in _remeasure: here the lowest any of them may have
    min_support = min(_gates(c, p, from_pnp, False)[0] for c in ids) if ids else p.min_edge_support
    found = measure_centres(gray, origin, guesses, min_contrast=min_contrast, min_support=min_support,
                            window=window, exclude=exclude, hidden_side=hidden, n_rays=n_rays)
    again = [] if retry is None else [j for j, cid in enumerate(ids) if found[j] is None
                                      or abs(_size_ratio(found[j], pred[cid]) - 1.0) >= retry[0]]
    if again and retry is not None:
        found = _other_polarity(gray, origin, ids, guesses, pred, found, again, dict(
            min_contrast=min_contrast, min_support=min_support, window=window, n_rays=n_rays, exclude=exclude,
            hidden_side=hidden), retry, p.edge_rms_pose_false_alarm)
    return found


def _size_ratio(mres, pred: Prediction) -> float:
    return (mres.axes[0] + mres.axes[1]) / (pred.axes[0] + pred.axes[1])


def _other_polarity(gray: np.ndarray, origin: tuple[int, int], ids: list[int], guesses: list, pred: Predictions,
                    found: list, again: list[int], kw: dict, retry: tuple[float, float], false_alarm: float) -> list:
    """The circles with no edge fit, or one whose size is not their rim's, measured again with each
    edge polarity forced. Each ray's edge sign is voted near the prediction, and a stronger edge
    of the other sign there wins the vote: a sleeve's concentric pin (a bright metal tip against
    the dark gap), a glare spot's rim, a lit chamfer. The rim's own edge, of the other sign, is
    then never looked at. With each sign forced, a fit whose size passes the gate and whose centre
    lies where the pose says (``_where_the_pose_says``, at the false-alarm rate: the vote is
    overruled only where the pose vouches for the fit), the one with more support, replaces the
    voted one (which else stays, to be rejected); every other gate is still to pass.
    retry: (the size gate, the pose's scatter px)."""
    found = list(found)
    size_tol, scatter = retry
    sub = [guesses[j] for j in again]
    # both signs in one batch (each ellipse's measurement is its own, whatever else is measured with it)
    exclude, hidden = [kw["exclude"][j] for j in again], [kw["hidden_side"][j] for j in again]
    both = measure_centres(gray, origin, sub + sub, polarity=np.repeat((1.0, -1.0), len(sub)),
                           **dict(kw, exclude=exclude + exclude, hidden_side=hidden + hidden))
    tries = [both[:len(sub)], both[len(sub):]]
    for k, j in enumerate(again):
        c = pred[ids[j]].centre
        fits = [t[k] for t in tries if t[k] is not None and abs(_size_ratio(t[k], pred[ids[j]]) - 1.0) < size_tol
                and _where_the_pose_says(math.hypot(t[k].center[0] - c[0], t[k].center[1] - c[1]), t[k], scatter,
                                         false_alarm)]
        if fits:
            found[j] = max(fits, key=lambda m: m.support)
    return found


def _where_the_pose_says(off: float, mres, scatter_px: float, false_alarm: float) -> bool:
    """Whether a fit's centre lies where PnP's pose predicts it, within what the pose's own
    scatter (``_pose_scatter``) and the fit's (its RMS over √(N/2) per axis, N edge points)
    allow at the false-alarm rate: the squared offset over their summed variances is χ² with
    two degrees of freedom, exceeded with probability exp(−x/2). Such a fit is kept whatever its
    RMS: a rough rim (soft, denoised, compressed edges scatter a small sleeve's points most) on
    its predicted centre is the rim; a neighbour's edge or a reflection taken for it moves the
    centre off the prediction. A fit whose own σ exceeds the pose's is not kept so: the wider its
    scatter, the more a wrong edge passes the test (a shroud's few rays grazing the sleeves'
    walls). 0 scatter (no pose, too few centres) or rate: the RMS limit alone.
    Not on a dark crop (``_remeasure``): there PnP's pose, on pins' blobs and smoothed edges, is
    off by degrees while its centres' scatter claims tenths of a pixel."""
    if scatter_px <= 0 or false_alarm <= 0 or len(mres.points) < 6:
        return False
    own = 2.0 * mres.rms_px ** 2 / len(mres.points)
    if own > scatter_px ** 2:  # places its centre less surely than the pose does: the test says little
        return False
    return off * off <= -2.0 * math.log(false_alarm) * (scatter_px ** 2 + own)


def _soft_not_noisy(d: Darkness | None) -> bool:
    """Whether every rim's scatter can be put down to soft edges: the crop stands clear of its
    noise (``darkness.CLEAN_CNR``), so noise does not explain it. A noisy crop scatters every rim
    alike too, but there a fit twice the others' scatter is as likely a wrong edge as a soft one."""
    return d is None or d.clear


def _gates(cid: int, p: Params, from_pnp: bool, dark: bool) -> tuple[float, float]:
    """(least support, largest RMS px) a circle's edge measurement must meet: from a PnP pose the
    shroud's own support (``shroud_min_support``), the sleeves' on a crop that is not dark
    (``sleeve_min_support``) and the large rims' RMS (``large_rim_max_rms_px``; 0 = as every
    circle's), else every circle's. (The lowest any may have: ``dark`` False.)"""
    if from_pnp and cid in SLEEVES and not dark:
        return p.sleeve_min_support or p.min_edge_support, p.edge_max_rms_px
    if not from_pnp or cid not in LARGE_RIMS:
        return p.min_edge_support, p.edge_max_rms_px
    support = (p.shroud_min_support or p.min_edge_support) if cid == SHROUD else p.min_edge_support
    return support, p.large_rim_max_rms_px or p.edge_max_rms_px


def _typical_rms(found: list) -> float:
    """The median RMS edge distance of the circles measured together (0 when fewer than three):
    how far this frame's edges scatter (soft edges, a camera's denoising and compression make
    every rim's edge points scatter alike)."""
    rms = [m.rms_px for m in found if m is not None]
    return _median_of(rms) if len(rms) >= 3 else 0.0


def _typical_size(edges: dict, ids: list[int], found: list, pred: Predictions) -> float:
    """The median size ratio (measured / predicted) of the circles other than the sleeves found so
    far on this look, or 1 when fewer than three: the scale the frame's rims are seen at (a rim's
    edge sits a little inside or outside its nominal radius, alike on every rim of a frame)."""
    sizes = {int(c): e["size_ratio"] for c, e in edges.items() if isinstance(e, dict) and e.get("used")}
    for cid, m in zip(ids, found):
        if m is not None:
            pax = pred[cid].axes
            sizes[cid] = (m.axes[0] + m.axes[1]) / (pax[0] + pax[1])
    rims = [v for c, v in sizes.items() if c not in SLEEVES]
    return _median_of(rims) if len(rims) >= 3 else 1.0


def _median_of(values: list[float]) -> float:
    """``np.median`` of a few Python floats (the middle one, or the mean of the middle two: the same
    value; only a zero's sign could differ, and the RMS and size ratios here are positive), without
    its per-call overhead, which costs many times the sort (called per look)."""
    if any(v != v for v in values):  # a NaN: numpy's answer (NaN)
        return float(np.median(values))
    s = sorted(values)
    k = len(s) // 2
    return s[k] if len(s) % 2 else (s[k - 1] + s[k]) / 2.0


def _is_pin(cid: int, size: float, scale: float) -> bool:
    """Whether a sleeve's fit of this size ratio is its pin, not its hole: smaller than the hole at
    the frame's scale by more than the hole's edge can sit inside it (``SLEEVE_EDGE_INSIDE_MM``).
    The pin stands concentric in its hole, so its edge passes every other gate, often with a
    smaller RMS than the hole's own (which would make PnP trust it most)."""
    if cid not in SLEEVES:
        return False
    return size < scale * (1.0 - SLEEVE_EDGE_INSIDE_MM / CIRCLES[cid].radius_mm)


def _inside(pred: Prediction, crop: Rect) -> bool:
    (u, v), a = pred.centre.tolist(), pred.axes[0]  # Python floats: the same comparisons, without numpy scalars
    return crop.x1 + a < u < crop.x2 - a and crop.y1 + a < v < crop.y2 - a
