"""The robust method: the thesis's candidates, matched by geometry, re-measured, corrected, trusted or not.

Measured on simulated scenes, the thesis's method finds most circles to well under a
pixel, but in most frames at least one circle is assigned to the wrong model point, and
such a wrong correspondence is what makes the gross pose errors. The steps here, each
kept in the trace:

1. crop: the union of the boxes with a margin (one box: extended to where the DC part
   must be), so jittered or single boxes still hold the socket;
   shortcut: measure the circles (step 4) where the tracked pose (live) or the two boxes
   put them (the boxes' similarity tilted to the depth map's face plane); when that gives
   a trusted pose from six or more centres, steps 2–3 are skipped, and the thesis's later
   stage images are computed only if someone reads them;
2. candidates: the thesis's preprocessing, contours and direct fits, gated on the
   geometric edge distance instead of the scale-dependent algebraic residual;
3. matching: the ten circles as one rigid pattern (``match``), not by sub-rectangles;
   with nothing else, the two DC bores alone;
4. measurement: every circle re-measured on sub-pixel gray-level edges around the
   ellipse that the current pose predicts (``edges``) — also circles no contour found —
   each at its depth (the DC pins' tips 5 mm down, measured on the side their cylinders
   do not hide), the J1772 shroud (10) only between the sleeves that crowd its rim;
5. pose: planar PnP by IPPE (both solutions) and Levenberg–Marquardt, then each ellipse
   centre corrected for perspective (``conics``) and the pose moved to the corrected centres
   by two Gauss–Newton steps; covariance from the Jacobian; the
   depth map's face plane (``plane``) then corrects tilt and distance as a measurement
   through that covariance;
6. trust: a pose whose reprojection error is high, whose planar ambiguity is unresolved
   with few points, whose rotation is uncertain by more than ``max_rotation_sigma_deg``
   (without depth, a nearly frontal view), that has no face plane and only four centres, or
   whose distance or tilt disagrees with the depth map is reported as 'untrusted' with its
   reason instead of being returned as a pose. When the search finds fewer centres than a
   shortcut did, the shortcut's centres are reported (still without a pose).
"""

from __future__ import annotations

import math
from collections.abc import Collection

import cv2
import numpy as np

from . import trace as T
from .classify import mean_depth
from .conics import centre_offsets, homographies_at, plane_homography, predict_circles_at, predict_circles_h
from .edges import measure_centres
from .ellipses import FitGates, fit_contours
from .frame import Frame, Rect, Rectangles, valid_depth
from .geometry import R_from_rvec, rotation_angle_deg, rotation_from_euler_deg
from .match import Candidate, distinct_centres, match, plane_map
from .model import CENTRE_SOURCES, CENTRES_MM, CIRCLES, LARGE_RADIUS_MM, LOWER_IDS, SIZE_RATIOS, centre_index_of
from .params import Params
from .pipeline import _timed, crop_and_stages
from .pose import gauss_newton, make_pose, pose_covariance, refine_lm, reprojection, solve_ippe
from .preprocess import CropError, check_rectangles, contours
from .darkness import dark_reasons, edge_image, size_tolerance
from .rim_depth import correct_distance
from .rim_depth import trust_reasons as rim_trust_reasons

_MODEL = {cid: (*c.center_mm, c.radius_mm) for cid, c in CIRCLES.items()}
# Face points for the depth check: the top of the J1772 ring, between its bore and its outside.
_RING = np.array([[17.3 * math.cos(a), -1.76 + 17.3 * math.sin(a), 0.0]
                  for a in np.linspace(0, 2 * math.pi, 24, endpoint=False)])


def robust_crop(rects: Rectangles, width: int, height: int) -> Rect:
    """Union of the boxes plus 6 %; with only the upper box, grown down and sideways to the DC part.

    In the socket frame the J1772 box spans about 31 mm and the DC part reaches 35 mm
    below it and 6.5 mm beyond it on each side (SOCKET.md); one box shows no roll, and
    rolled by 15° the DC part's lower corners swing 13 mm further out: hence the factors.
    """
    check_rectangles(rects, width, height)
    up = rects.upper
    assert up is not None
    boxes = [up] if rects.lower is None else [up, rects.lower]
    if rects.lower is None:
        boxes.append(Rect(up.x1 - 0.6 * up.width, up.y2, up.x2 + 0.6 * up.width, up.y2 + 1.2 * up.height))
    x1, y1 = min(b.x1 for b in boxes), min(b.y1 for b in boxes)
    x2, y2 = max(b.x2 for b in boxes), max(b.y2 for b in boxes)
    mx, my = 0.06 * (x2 - x1), 0.06 * (y2 - y1)
    crop = Rect(max(0, int(x1 - mx)), max(0, int(y1 - my)), min(width, int(math.ceil(x2 + mx))),
                min(height, int(math.ceil(y2 + my))))
    if crop.is_inverted or crop.width < 8 or crop.height < 8:
        raise CropError(f"crop {crop.as_list()} is empty or smaller than 8×8 px")
    return crop


def box_hypothesis(rects: Rectangles) -> np.ndarray:
    """Socket plane → image similarity from the detector's boxes alone.

    The upper box is centred on the J1772 shroud (circle 10, centre y = −1.76 mm), the
    lower on the middle of the DC bores (y = 39.79 mm): two points give scale and roll.
    With only the upper box, its size gives the scale (the shroud is 31.4 mm across) and
    the roll is taken as zero. Good to a few pixels: enough for the edge search.
    """
    up = rects.upper
    assert up is not None
    cu = np.array(up.center)
    top, bottom = np.array([0.0, CIRCLES[10].center_mm[1]]), np.array([0.0, CIRCLES[1].center_mm[1]])
    if rects.lower is not None:
        v = np.array(rects.lower.center) - cu
        s = float(np.hypot(*v)) / float(bottom[1] - top[1])
        roll = math.atan2(v[1], v[0]) - math.pi / 2
    else:
        s = 0.5 * (up.width + up.height) / (2 * CIRCLES[10].radius_mm)
        roll = 0.0
    c, si = s * math.cos(roll), s * math.sin(roll)
    M = np.array([[c, -si, 0.0], [si, c, 0.0], [0.0, 0.0, 1.0]])
    M[:2, 2] = cu - M[:2, :2] @ top
    return M


def _gate_candidates(fits: list[T.EllipseFit], p: Params, large_px: float | None) -> list[T.EllipseFit]:
    """Replace the thesis's residual gate by the geometric edge distance; drop impossible sizes."""
    lo = 0.7 * SIZE_RATIOS["small"] * large_px if large_px else 1.5
    hi = 1.35 * SIZE_RATIOS["xlarge"] * large_px if large_px else math.inf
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


def _face_depth(depth: np.ndarray | None, rvec: np.ndarray, tvec: np.ndarray, frame: Frame) -> float | None:
    """Median difference (measured − predicted) of the depth on the J1772 ring's top, mm."""
    if depth is None:
        return None
    intr = frame.intrinsics
    X = _RING @ R_from_rvec(rvec).T + tvec
    if intr.distorted:
        uv, _ = cv2.projectPoints(_RING.reshape(-1, 1, 3), rvec.reshape(3, 1), tvec.reshape(3, 1), intr.K,
                                  intr.dist_array)
        u, v = uv[:, 0, 0], uv[:, 0, 1]
    else:  # rectified: the pinhole alone
        u, v = X[:, 0] / X[:, 2] * intr.fx + intr.cx, X[:, 1] / X[:, 2] * intr.fy + intr.cy
    u, v = np.round(u).astype(int), np.round(v).astype(int)
    h, w = depth.shape
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    if not inside.any():
        return None
    z = depth[v[inside], u[inside]]
    ok = valid_depth(z)
    d = z[ok] - X[inside, 2][ok]
    return _median(d) if len(d) >= 4 else None


def _median(v: np.ndarray) -> float:
    """np.median of a short 1-D array, without its general-purpose overhead (called per PnP round)."""
    s = np.sort(v)
    n = len(s)
    return float(0.5 * (s[(n - 1) // 2] + s[n // 2]))


def _select_centres(measured: Collection[int]) -> tuple[list[int], list[int]]:
    """Per PnP centre, the circle among ``measured`` (ids) that provides it (rims before the concentric pins)."""
    ks, cids = [], []
    for k, sources in enumerate(CENTRE_SOURCES):
        for cid in sources:
            if cid in measured:
                ks.append(k)
                cids.append(cid)
                break
    return ks, cids


ONE_BOX_ROLLS_DEG = (6.0, -6.0, 12.0, -12.0)
"""Rolls tried, in turn, when the upper box alone (roll taken as 0) found too little: the first
look finds the circles within about 3° of roll, and a socket is seldom rolled beyond 15°."""


def run_robust(frame: Frame, p: Params, prior: tuple | None = None) -> T.Trace:
    tr = T.Trace(frame=frame.name, params=p)
    intr = frame.intrinsics
    if prior is not None:
        tr.notes["prior"] = {"R": np.asarray(prior[0]).tolist(), "t_mm": np.asarray(prior[1]).tolist()}
    if not crop_and_stages(tr, frame, p, robust_crop, lazy=True):
        return tr
    tr.z_mean_mm = mean_depth(frame.depth_mm, tr.crop)
    large_px = LARGE_RADIUS_MM * intr.f_mean / tr.z_mean_mm if tr.z_mean_mm else None
    if large_px is not None:
        tr.expected_radius_px = {k: r * large_px for k, r in SIZE_RATIOS.items()}
    # Shortcuts before the contour search: measure the circles where the tracked pose (live) or
    # the detector's two boxes predict them; keep the result when it is good enough, else search.
    shortcuts = []
    if prior is not None and p.refine_edges and p.track_skip_candidates:
        shortcuts.append(("the tracked pose", plane_homography(np.asarray(prior[0]), np.asarray(prior[1]), intr.K),
                          lambda t: t.ok or t.failure == T.UNTRUSTED, False))
    # the boxes: both, or the upper one alone when the depth map can give the tilt (its roll is then 0)
    if p.refine_edges and p.boxes_first and (frame.rects.lower is not None or frame.depth_mm is not None):
        M = box_hypothesis(frame.rects)
        shortcuts.append(("the detector's boxes", M, lambda t: t.ok and t.n_points >= 6, True))
        if frame.rects.lower is None:  # one box shows no roll: look again, turned about the shroud's centre
            for roll in ONE_BOX_ROLLS_DEG:
                shortcuts.append((f"the upper box, turned {roll:+g}°", M @ rotation_from_euler_deg(0.0, 0.0, roll),
                                  lambda t: t.ok and t.n_points >= 6, True))
    tried: T.Trace | None = None  # a shortcut that found centres but no pose good enough
    for what, H0, good, refresh in shortcuts:
        look_from = None
        if refresh and frame.depth_mm is not None:
            look_from = tilted_box_pose(frame, H0, flange=bool(p.depth_plane_flange))
        with _timed(tr, "pnp"):
            out = _measure_and_solve(tr, frame, p, H0, prior, refresh_all=refresh, look_from=look_from)
        out.notes.pop("blur", None)
        if good(out):
            out.notes["match"] = f"skipped: circles predicted from {what}"
            return out
        if tried is None or out.n_points > tried.n_points:
            out.notes["match"] = f"shortcut: circles predicted from {what}"
            tried = out
        tr = T.Trace(frame=frame.name, params=p, crop=tr.crop, images=tr.images, z_mean_mm=tr.z_mean_mm,
                     expected_radius_px=tr.expected_radius_px, timings_ms=dict(out.timings_ms),
                     notes={**{k: v for k, v in tr.notes.items() if k == "prior"},
                            "shortcut_tried": f"{what}: {out.reason or out.status}"})
    with _timed(tr, "contours"):
        tr.contours = contours(tr.images["canny"], tr.crop)
    with _timed(tr, "fit"):
        raw = fit_contours(tr.contours, FitGates(p.candidate_min_points, math.inf, 0.99))
        tr.fits = _gate_candidates(raw, p, large_px)
    cands = [Candidate(i, np.array(f.center), f.mean_radius) for i, f in enumerate(tr.fits) if f.accepted]
    if not cands and not p.refine_edges:
        return tr.fail(T.NO_ELLIPSES, f"no candidate ellipse among {len(tr.fits)} contours")
    with _timed(tr, "classify"):
        m = match(cands, large_px, tol=p.match_tol)
        if m is None and p.refine_edges:
            # both DC bores (their pins concentric) place the socket far better than the boxes do,
            # even when nothing of the J1772 part survived the contours (steep views, glare)
            # (seeded by the bores or their pins only: two junk candidates that happen to fit
            # another pair would otherwise outscore the bores)
            pair = match(cands, large_px, tol=p.match_tol, min_distinct=2, anchors=((1, 2), (3, 4)),
                         size_tol=PAIR_SIZE_TOL)
            if pair is not None and all(pair.circles.keys() & set(src) for src in CENTRE_SOURCES[:2]):
                m = pair
        if m is not None:
            tr.notes["match"] = {"circles": dict(m.circles), "hypotheses": m.hypotheses, "score": round(m.score, 3)}
            tr.circles = dict(m.circles)
            H = m.H
        elif prior is not None and p.refine_edges:
            tr.notes["match"] = "none: circles predicted from the tracked pose"
            H = plane_homography(np.asarray(prior[0]), np.asarray(prior[1]), intr.K)
        elif p.refine_edges:
            tr.notes["match"] = f"none among {len(cands)} candidates: circles predicted from the detector's boxes"
            H = box_hypothesis(frame.rects)
        else:
            return tr.fail(T.TOO_FEW_CENTRES, f"no consistent pattern of 3+ circles among {len(cands)} candidates")
    with _timed(tr, "pnp"):
        out = _measure_and_solve(tr, frame, p, H, prior)
    tr.notes.pop("blur", None)
    if not out.ok and tried is not None and tried.n_points > out.n_points:
        # the search found less than the shortcut did: report the shortcut's centres, and its
        # failure (no pose is returned either way), rather than fewer
        tried.notes["search_tried"] = f"{out.reason or out.status} ({out.n_points} centres)"
        tried.timings_ms = dict(out.timings_ms)
        return tried
    return out


def tilted_box_pose(frame: Frame, M: np.ndarray, roll_to_boxes: bool = True,
                    flange: bool = True) -> tuple[np.ndarray, np.ndarray] | None:
    """The boxes' similarity as a pose, tilted to the depth map's face plane.

    The boxes give where the socket is, how large and how rolled, but they cannot show a tilt;
    seen 15° off in two axes, a frontal guess puts the J1772 circles 3–5 px off, too far for
    their edges. The face plane, sampled where the frontal guess puts the face, gives the tilt.
    None when the plane cannot be fitted.
    """
    from .plane import aim_face_plane, align_normal

    intr = frame.intrinsics
    s = float(np.hypot(M[0, 0], M[1, 0]))  # px per mm
    roll = math.atan2(M[1, 0], M[0, 0])
    z = intr.f_mean / max(s, 1e-9)
    u0 = M[:2, 2]  # the socket frame's origin in the image
    ray = np.array([(u0[0] - intr.cx) / intr.fx, (u0[1] - intr.cy) / intr.fy, 1.0])
    R, t = np.array([[math.cos(roll), -math.sin(roll), 0.0], [math.sin(roll), math.cos(roll), 0.0],
                     [0.0, 0.0, 1.0]]), ray * z
    for _ in range(3):  # a steep face seen as frontal puts samples in the bores: sample again where it is
        rv, _ = cv2.Rodrigues(R)
        plane = aim_face_plane(frame.depth_mm, intr, rv.ravel(), t, flange=flange)
        if plane is None or plane[0] @ ray <= 1e-3 or not math.isfinite(plane[1]):
            return None
        normal, offset = plane
        tilt = math.degrees(math.acos(min(max(float(R[:, 2] @ normal), -1.0), 1.0)))
        R, t = align_normal(R, normal), ray * (offset / float(normal @ ray))
        if tilt < TILT_SETTLED_DEG:
            break
    if roll_to_boxes and frame.rects.lower is not None:
        R = _roll_to_boxes(R, t, intr.K, frame.rects)
    return R, t


def plane_pose(frame: Frame, p: Params, centres: dict[int, np.ndarray]) -> tuple[np.ndarray, np.ndarray] | None:
    """A pose from two or more distinct circle centres and the depth map's face plane, for when PnP has too few.

    Centres alone give position, scale and roll in the image but no tilt, so the circles
    far from them (the DC bores seen from the J1772 part, 40 mm away, or the other way
    round) are predicted several pixels off on a steep face and their edges are missed.
    The face plane gives the tilt; each centre's ray meets the plane (a pin's at its depth
    below it), and the points' layout in the plane gives the roll and the position; a centre
    that does not fit that layout (``PLANE_POSE_TOL_MM``) is left out.
    centres: measured image centres by circle id, at least two distinct centres. None when
    there is no depth, no plane, or no two centres that agree.
    """
    from .plane import tangent_basis

    if frame.depth_mm is None:
        return None
    ks, cids = _select_centres(centres)
    if len(cids) < 2:
        return None
    ks = np.asarray(ks)
    look = tilted_box_pose(frame, plane_map({c: centres[c] for c in cids}), roll_to_boxes=False,
                           flange=bool(p.depth_plane_flange))
    if look is None:
        return None
    R0, t0 = look
    n = R0[:, 2]
    Kinv = np.linalg.inv(frame.intrinsics.K)
    X = []
    for cid in cids:  # where each circle's centre line meets the face plane z = 0
        ray = Kinv @ np.array([*centres[cid], 1.0])
        dz = _circle_z(cid, p)
        X.append(ray * ((n @ t0 + dz) / float(n @ ray)) - dz * n)
    X = np.array(X)
    m = CENTRES_MM[ks][:, :2]
    e1, e2 = tangent_basis(n).T  # any in-plane axes will do: the roll is found against them
    q_all = np.column_stack([X @ e1, X @ e2])
    keep = np.ones(len(X), bool)
    while True:
        # the depth gives the scale, so the points must lie as the model's do, to a couple of
        # millimetres: a centre taken from a neighbour's edge often does not, and is dropped
        # while two remain (two that disagree give no pose)
        q, mk = q_all[keep] - q_all[keep].mean(0), m[keep] - m[keep].mean(0)
        th = math.atan2(float(np.sum(mk[:, 0] * q[:, 1] - mk[:, 1] * q[:, 0])), float(np.sum(mk * q)))
        c, s = math.cos(th), math.sin(th)
        res = np.full(len(X), np.inf)
        res[keep] = np.hypot(c * mk[:, 0] - s * mk[:, 1] - q[:, 0], s * mk[:, 0] + c * mk[:, 1] - q[:, 1])
        worst = int(np.argmax(np.where(keep, res, -1.0)))
        if res[worst] <= PLANE_POSE_TOL_MM:
            break
        if keep.sum() <= 2:
            return None
        keep[worst] = False
    if not keep.all():  # the plane was sampled where the dropped centre helped to put the face
        kept = {int(k) for k, ok in zip(ks, keep) if ok}  # PnP centres (a bore and its pin are one)
        return plane_pose(frame, p, {c: v for c, v in centres.items() if centre_index_of(c) in kept})
    R = np.column_stack([c * e1 + s * e2, -s * e1 + c * e2, n])
    return R, X[keep].mean(0) - R @ np.array([*m[keep].mean(0), 0.0])


def _roll_to_boxes(R: np.ndarray, t: np.ndarray, K: np.ndarray, rects: Rectangles) -> np.ndarray:
    """Turn R about the face normal until the shroud → DC line projects along the boxes' centres.

    The boxes' similarity takes its roll from that line in the image; on a face tilted 15°
    in two axes, perspective turns the line by several degrees, so the roll is matched in
    the tilted plane instead (twice: the projection is not linear in the angle).
    """
    want = np.subtract(rects.lower.center, rects.upper.center)  # type: ignore[union-attr]
    ends = np.array([[0.0, CIRCLES[10].center_mm[1], 0.0], [0.0, CIRCLES[1].center_mm[1], 0.0]])

    def miss(Rr: np.ndarray) -> float:  # image angle from the projected line to the boxes' line
        uv = (K @ (ends @ Rr.T + t).T).T
        have = uv[1, :2] / uv[1, 2] - uv[0, :2] / uv[0, 2]
        return math.remainder(math.atan2(want[1], want[0]) - math.atan2(have[1], have[0]), math.tau)

    n = R[:, 2]
    for _ in range(2):
        a = miss(R)
        R = min((R_from_rvec(s * a * n) @ R for s in (1.0, -1.0)), key=lambda Rr: abs(miss(Rr)))
    return R


PLANE_POSE_TOL_MM = 2.0
"""How far a centre met on the face plane may lie from where the others put it (half a pixel
of centre noise is 0.3 mm at 450 mm; a centre taken from a neighbour's edge is often 3 mm off)."""
PAIR_SIZE_TOL = 0.45
"""The DC-pair fallback's size tolerance: a pin's contour often runs round its bright halo."""
TILT_SETTLED_DEG = 3.0
"""The face plane is sampled again from the tilted pose while the tilt still moves more than this."""


def _measure_and_solve(tr: T.Trace, frame: Frame, p: Params, H: np.ndarray, prior: tuple | None = None,
                       refresh_all: bool = False, look_from: tuple | None = None) -> T.Trace:
    intr = frame.intrinsics
    measured: dict[int, tuple[np.ndarray, float]] = {}  # id → (ellipse centre, radius px)
    for cid, i in tr.circles.items():
        measured[cid] = (np.array(tr.fits[i].center), tr.fits[i].mean_radius)
    tr.notes["edges"] = {}
    if p.refine_edges:
        # the first look from the boxes only has to place the pattern: fewer rays will do, and
        # what needs the pose (the pins at their depth, the shroud between its sleeves) waits
        first = [c for c in _MODEL if c not in NEEDS_POSE] if refresh_all else list(_MODEL)
        # from the tracked pose, every circle at its depth (pins, shroud) as in the second pass
        if look_from is None and prior is not None and not refresh_all:
            look_from = prior
        first_pred = (predict_circles_h(H, _MODEL) if look_from is None else
                      _predict_at_depth(np.asarray(look_from[0]), np.asarray(look_from[1]), intr.K, p))
        _remeasure(tr, p, first_pred, measured, first, n_rays=FIRST_LOOK_RAYS if refresh_all else N_RAYS)
        if refresh_all and distinct_centres(_edge_found(tr)) < 2:
            # the boxes were too far off for the narrow look (their corners jitter by pixels):
            # the large circles again, over twice the distance
            _remeasure(tr, p, first_pred, measured, [c for c in WIDE_LOOK if c not in _edge_found(tr)],
                       window=0.45, reach=0.5)
            found = _edge_found(tr)
            if len(found) == 1:  # one circle found shows how far the boxes put everything off
                off = measured[found[0]][0] - first_pred[found[0]]["ellipse"][0]
                first_pred = {c: {**v, "ellipse": (v["ellipse"][0] + off, *v["ellipse"][1:])}
                              for c, v in first_pred.items()}
                _remeasure(tr, p, first_pred, measured, [c for c in first if c not in found],
                           n_rays=FIRST_LOOK_RAYS)
        for _ in range(2):  # too few for PnP: a map fitted to what was found predicts the rest better
            found = _edge_found(tr)
            if not 2 <= distinct_centres(found) < p.min_points:
                break
            H = plane_map({c: measured[c][0] for c in found})
            if not _remeasure(tr, p, predict_circles_h(H, _MODEL), measured, [c for c in _MODEL if c not in found]):
                break
        found = _edge_found(tr)
        if distinct_centres(found) < p.min_points:
            # still too few: the centres and the face plane make a pose to predict from (the DC
            # bores alone when both were found: a J1772 centre after a poor first look may sit
            # on a neighbour's edge)
            dc = [c for c in found if c in LOWER_IDS]
            if distinct_centres(dc) < 2:  # a bore's edges too rough: its contour fit
                dc = [c for c in tr.circles if c in LOWER_IDS]
            use = dc if distinct_centres(dc) == 2 else found
            look = plane_pose(frame, p, {c: measured[c][0] for c in use})
            if look is not None:
                _remeasure(tr, p, _predict_at_depth(*look, intr.K, p), measured, [c for c in _MODEL if c not in found],
                           min_contrast=LAST_LOOK_CONTRAST)
    # a pose only to predict from, when what needs the pose is measured again below: one round will do
    sol = _solve(tr, frame, p, measured, prior, rounds=1 if p.refine_edges and refresh_all else 2)
    if p.refine_edges and sol is not None:
        # Second pass, from the pose. After the boxes' first look: every circle again, with all
        # its rays and the shape the pose predicts (the first look's few rays around the boxes'
        # shapes only placed the pattern), and what the first look left out (the pins at their
        # depth, the shroud between its sleeves). In every case look again, narrowly, for what
        # is still missing.
        pred = _predict_at_depth(R_from_rvec(sol[0]), sol[1], intr.K, p)
        if refresh_all and _remeasure(tr, p, pred, measured, list(_MODEL)):
            sol = _solve(tr, frame, p, measured, prior) or sol
        missing = [c for c in _MODEL if c not in tr.circles or tr.fits[tr.circles[c]].source != "edges"]
        if missing and len(tr.centre_ids) < 7:
            # the pose predicts to a fraction of a pixel: a narrow search keeps neighbours' edges out
            if _remeasure(tr, p, pred, measured, missing, window=0.05):
                sol = _solve(tr, frame, p, measured, prior) or sol
    if sol is None:
        return tr
    rvec, tvec, sols = sol
    cov = pose_covariance(tr.image_points, tr.object_points, intr, rvec, tvec)
    if p.fuse_depth_plane and frame.depth_mm is not None:
        rvec, tvec, cov = _fuse_plane(tr, frame, p, rvec, tvec, cov)
    if p.rim_depth_from_depth and frame.depth_mm is not None:  # the rims' edge depth, measured (rim_depth.py)
        tvec = correct_distance(tr.notes, tr.object_points, frame.depth_mm, intr, R_from_rvec(rvec), tvec,
                                np.isclose(tr.object_points[:, 2], p.rim_depth_mm), p.depth_smoothing_px)
    tr.pose, tr.reprojected = make_pose(rvec, tvec, tr.image_points, tr.object_points, intr, cov)
    tr.notes["ippe"] = [{"rvec": s[0].tolist(), "t_mm": s[1].tolist(), "rms_px": s[2]} for s in sols]
    tr.notes["sigma"] = {"t_mm": np.sqrt(np.diag(cov)[3:]).tolist(),
                         "rot_deg": np.degrees(np.sqrt(np.diag(cov)[:3])).tolist()}
    return _trust(tr, frame, p, sols, rvec, tvec)


def _solve(tr: T.Trace, frame: Frame, p: Params, measured: dict[int, tuple[np.ndarray, float]],
           prior: tuple | None = None, rounds: int = 2):
    """IPPE + LM on the measured centres, corrected for perspective, with up to two outliers dropped.

    Sets the trace's correspondences; returns (rvec, tvec, IPPE solutions) or None (trace failed).
    """
    intr = frame.intrinsics
    ks, cids = _select_centres(measured)
    tr.centre_ids = ks
    tr.object_points = _object_points(ks, cids, p)
    tr.image_points = np.array([measured[c][0] for c in cids]).reshape(-1, 2)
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
                sols.sort(key=lambda s: rotation_angle_deg(R_from_rvec(s[0]), np.asarray(prior[0])))
                tr.notes["ippe_prior_deg"] = [round(rotation_angle_deg(R_from_rvec(s[0]), np.asarray(prior[0])), 3)
                                              for s in sols]
            rvec, tvec = sols[0][0], sols[0][1]
        rvec, tvec = (gauss_newton if nudged else refine_lm)(uv, obj, intr, rvec, tvec)
        worst = _outlier(uv, obj, intr, rvec, tvec, cids)
        if worst is not None and len(ks) > 4 and len(dropped) < 2:
            dropped.append(cids[worst])
            keep = [j for j in range(len(ks)) if j != worst]
            ks, cids = [ks[j] for j in keep], [cids[j] for j in keep]
            obj, flat, raw_uv, uv = obj[keep], flat[keep], raw_uv[keep], uv[keep]
            nudged = False
            continue
        rounds += 1
        if rounds < max_rounds:  # the points of the last round are the ones the pose was solved on
            uv = raw_uv + _perspective_offsets(rvec, tvec, intr.K, cids, p)
            nudged = True
    for cid in dropped:
        tr.circles.pop(cid, None)
        measured.pop(cid, None)
    tr.notes["dropped_outliers"] = dropped
    correction = (uv - raw_uv).round(4).tolist()  # rounded at once: one numpy call, not one per centre
    tr.notes["centre_correction_px"] = {str(c): correction[j] for j, c in enumerate(cids)}
    tr.centre_ids, tr.image_points, tr.object_points = ks, uv, obj
    return rvec, tvec, sols


DISTANCE_GATE_SIGMA = 3.0
"""The face plane's distance is fused only within this many σ of PnP's."""


def _fuse_plane(tr: T.Trace, frame: Frame, p: Params, rvec, tvec, cov):
    """PnP's pose updated with the depth map's face plane (``plane.update_with_plane``).

    Returns (rvec, tvec, covariance after the update).
    """
    from .plane import fit_face_plane, tilt_sigma, update_with_plane

    plane = fit_face_plane(frame.depth_mm, frame.intrinsics, rvec, tvec, cell_px=p.depth_noise_cell_px,
                           flange=bool(p.depth_plane_flange))
    if plane is None:
        tr.notes["plane"] = "too few valid depth samples on the face"
        return rvec, tvec, cov
    tr.depth_samples = plane.samples
    s_dep = math.hypot(plane.sigma_rad, math.radians(p.depth_plane_sigma_floor_deg))
    R = R_from_rvec(rvec)
    up = update_with_plane(rvec, tvec, cov, plane, math.radians(p.depth_plane_sigma_floor_deg),
                           p.depth_plane_sigma_mm, DISTANCE_GATE_SIGMA)
    gap_mm = round(up.distance_gap_mm, 3) if math.isfinite(up.distance_gap_mm) else None  # None: no face depth
    tr.notes["plane"] = {"normal": plane.normal.round(6).tolist(), "points": plane.n_points,
                         "flange_points": plane.n_flange,
                         "rms_mm": round(plane.rms_mm, 3), "sigma_deg": round(math.degrees(s_dep), 4),
                         "pnp_sigma_deg": round(math.degrees(tilt_sigma(R, cov[:3, :3])), 4),
                         "disagreement_deg": round(up.tilt_gap_deg, 3),
                         "distance_gap_mm": gap_mm, "distance_used": up.distance_used,
                         "moved_deg": round(rotation_angle_deg(R, R_from_rvec(up.rvec)), 3),
                         "moved_mm": round(math.dist(up.tvec.tolist(), np.ravel(tvec).tolist()), 3)}
    return up.rvec, up.tvec, up.covariance


def _edge_found(tr: T.Trace) -> list[int]:
    return [c for c, i in tr.circles.items() if tr.fits[i].source == "edges"]


def _outlier(uv: np.ndarray, obj: np.ndarray, intr, rvec, tvec, cids: list[int]) -> int | None:
    """Index of a correspondence whose reprojection error stands out (> 4× the median and > 0.75 px),
    each error measured in its circle's own scatter (``CENTRE_SCATTER``)."""
    d = reprojection(obj, rvec, tvec, intr) - uv
    err = np.hypot(d[:, 0], d[:, 1]) / np.array([CENTRE_SCATTER.get(c, 1.0) for c in cids])
    j = int(np.argmax(err))
    return j if err[j] > max(4.0 * _median(err), 0.75) else None


CENTRE_SCATTER = {10: 1.5}
"""How much more a circle's centre scatters than a whole rim's: the shroud is measured on a
quarter of its rim (between the sleeves), so its centre is about 1.5 times less certain."""


EDGE_CONTRAST = 3.0
"""Smallest gradient (gray levels per px) that counts as a rim's edge."""
LAST_LOOK_CONTRAST = 2.0
"""... in the last look, from the face plane's pose, when too few centres were found otherwise:
the pose predicts the rims to a pixel or so, and the frame has nothing left to lose (dark
sleeve holes in a dark face under glare, seen from 400 mm, stay under the usual threshold)."""


def _remeasure(tr: T.Trace, p: Params, pred: dict, measured: dict, ids: list[int], window: float = 0.2,
               n_rays: int | None = None, reach: float = 0.25, min_contrast: float = EDGE_CONTRAST) -> bool:
    """Measure circles on sub-pixel gray edges around their predicted ellipses; True if any was added."""
    crop = tr.crop
    assert crop is not None
    if "blur" not in tr.notes:  # the smoothed gray is shared by both passes, not kept in the trace
        tr.notes["blur"] = edge_image(tr.images["gray"], tr.notes) if p.dark_adapt else \
            cv2.GaussianBlur(tr.images["gray"].astype(np.float32), (0, 0), 1.0)  # darkness.py
    gray = tr.notes["blur"]
    ids = [c for c in ids if c in pred and _inside(pred[c]["ellipse"], crop)]
    guesses = []
    for cid in ids:
        c, ax, ang = pred[cid]["ellipse"]
        if cid in tr.circles and tr.fits[tr.circles[cid]].source == "contour":
            c = np.array(tr.fits[tr.circles[cid]].center)  # the matched contour's centre is the closer guess
        guesses.append((c, ax, ang))
    found = _measure(gray, (int(crop.x1), int(crop.y1)), ids, guesses, pred, p, window, n_rays or N_RAYS, min_contrast)
    added = False
    for cid, mres in zip(ids, found):
        pc, pax, _ = pred[cid]["ellipse"]
        if mres is None:
            tr.notes["edges"][str(cid)] = "no edge"
            continue
        off = math.hypot(mres.center[0] - pc[0], mres.center[1] - pc[1])
        size = (mres.axes[0] + mres.axes[1]) / (pax[0] + pax[1])
        ok = off < reach * pax[1] + 1.0 and abs(size - 1) < size_tolerance(tr.notes) and mres.rms_px < 0.6
        tr.notes["edges"][str(cid)] = {"support": round(mres.support, 3), "rms_px": round(mres.rms_px, 3),
                                       "offset_px": round(off, 3), "size_ratio": round(size, 3), "used": bool(ok)}
        if not ok:
            continue
        fit = T.EllipseFit(-1, len(mres.points), tuple(mres.center), tuple(mres.axes), mres.angle_deg,
                           None, None, None, mres.rms_px, "edges")
        if cid in tr.circles and tr.fits[tr.circles[cid]].source == "edges":
            tr.fits[tr.circles[cid]] = fit  # a better measurement of the same circle replaces the first
        else:
            tr.fits.append(fit)
            tr.circles[cid] = len(tr.fits) - 1
        measured[cid] = (np.array(mres.center), 0.5 * (mres.axes[0] + mres.axes[1]))
        added = True
    return added


N_RAYS = 96
"""Rays per circle: the shroud keeps about a quarter of them between the sleeves."""
NEEDS_POSE = (3, 4, 10)
"""Left out of the boxes' first look, as they need the pose: the pins at their depth and on
their free side, the shroud between its sleeves."""
WIDE_LOOK = (1, 2, 7, 9)
"""Looked for again, farther out, when the boxes' first look found fewer than two centres."""
FIRST_LOOK_RAYS = 16
"""Rays per circle for the first look from the detector's boxes (every circle is measured again
from the pose it gives)."""
SLEEVE_CLEARANCE_MM = {"small": 2.8, "medium": 3.3}
"""Rays this close to a sleeve hole's rim are not cast on the shroud's: the sleeve's tube wall
(2 mm around the small holes, 2.5 mm around the medium ones on a CCS1 inlet, merged with the
shroud's wall) and 0.8 mm for its chamfer are there."""


def _predict_at_depth(R: np.ndarray, t: np.ndarray, K: np.ndarray, p: Params) -> dict:
    """Each circle's image ellipse with the pose, at its effective depth (rims, pin tips), and for
    the pins the image direction in which their cylinders run (``axis_px``)."""
    pred = predict_circles_at(R, t, K, {c: (*_MODEL[c], _circle_z(c, p)) for c in _MODEL})
    pins = [cid for cid in (3, 4) if cid in pred]
    if pins:  # each pin's tip and foot, projected together
        ends = np.array([(*CIRCLES[cid].center_mm, z) for cid in pins for z in (_circle_z(cid, p), PIN_BASE_MM)])
        uv = (ends @ R.T + np.ravel(t)) @ K.T
        uv = uv[:, :2] / uv[:, 2:]
        for j, cid in enumerate(pins):
            pred[cid]["axis_px"] = uv[2 * j + 1] - uv[2 * j]
    return pred


PIN_BASE_MM = 20.0
"""Depth of the DC bores' floor, where the pins stand (a CCS1 inlet's bores are about 20 mm deep)."""


def _measure(gray: np.ndarray, origin: tuple[int, int], ids: list[int], guesses: list, pred: dict, p: Params,
             window: float, n_rays: int = N_RAYS, min_contrast: float = EDGE_CONTRAST) -> list:
    """``measure_centres`` for the circles; the shroud's (10) only on the arcs between the sleeves.

    Sleeves 5–9 stand inside the shroud bore within about a millimetre of its rim (sleeve 8
    crosses it), so on most of the shroud's rays the nearest edge is a sleeve's: those rays
    are not cast. The free arcs keep about a quarter of them, enough for the centre.
    """
    exclude: list[np.ndarray | None] = [None] * len(ids)
    if 10 in ids:
        major, minor = pred[10]["ellipse"][1]
        px_per_mm = (major + minor) / 2 / CIRCLES[10].radius_mm  # np.mean's own sum and division
        exclude[ids.index(10)] = np.array([
            [*pred[c]["ellipse"][0], max(pred[c]["ellipse"][1]) + SLEEVE_CLEARANCE_MM[CIRCLES[c].size] * px_per_mm]
            for c in (5, 6, 7, 8, 9) if c in pred])
    hidden: list[np.ndarray | None] = [None] * len(ids)
    for j, cid in enumerate(ids):
        d = pred[cid].get("axis_px")
        if d is not None and float(np.hypot(*d)) > 0.5:  # the pin's side shows: keep the rim's far side
            hidden[j] = d / float(np.hypot(*d))
    return measure_centres(gray, origin, guesses, min_contrast=min_contrast, min_support=p.min_edge_support,
                           window=window, exclude=exclude, hidden_side=hidden, n_rays=n_rays)


def _inside(ellipse, crop: Rect) -> bool:
    c, ax, _ = ellipse
    return crop.x1 + ax[0] < c[0] < crop.x2 - ax[0] and crop.y1 + ax[0] < c[1] < crop.y2 - ax[0]


def _circle_z(cid: int, p: Params) -> float:
    """Effective depth below the face at which a circle's measured edge behaves (see Params)."""
    return p.pin_depth_mm if cid in (3, 4) else p.rim_depth_mm


def _object_points(ks: list[int], cids: list[int], p: Params) -> np.ndarray:
    obj = CENTRES_MM[ks].copy().reshape(-1, 3)
    obj[:, 2] = [_circle_z(c, p) for c in cids]
    return obj


def _perspective_offsets(rvec: np.ndarray, tvec: np.ndarray, K: np.ndarray, cids: list[int],
                         p: Params) -> np.ndarray:
    """Projected circle centre minus projected ellipse centre, per circle (px), each at its effective
    depth (0 for a circle the pose images to no ellipse)."""
    H = homographies_at(R_from_rvec(rvec), tvec, K, [_circle_z(c, p) for c in cids])
    off = centre_offsets(H, {c: _MODEL[c] for c in cids}).reshape(-1, 2)
    return np.where(np.isfinite(off), off, 0.0)


def _trust(tr: T.Trace, frame: Frame, p: Params, sols, rvec, tvec) -> T.Trace:
    assert tr.pose is not None
    reasons = []
    if tr.pose.reprojection_px > p.max_reprojection_px:
        reasons.append(f"reprojection {tr.pose.reprojection_px:.2f} px > {p.max_reprojection_px:g}")
    ratio = sols[1][2] / max(sols[0][2], 1e-9) if len(sols) > 1 else math.inf
    tr.notes["ambiguity_ratio"] = None if math.isinf(ratio) else round(ratio, 3)
    by_prior = tr.notes.get("ippe_prior_deg")
    resolved_by_prior = bool(by_prior) and by_prior[0] < 3.0 and by_prior[1] > 2 * by_prior[0] + 1.0
    if tr.n_points < 6 and ratio < p.min_ambiguity_ratio and not resolved_by_prior:
        reasons.append(f"planar ambiguity unresolved with {tr.n_points} centres (ratio {ratio:.2f})")
    plane = tr.notes.get("plane")
    if isinstance(plane, dict) and p.max_plane_disagreement_deg > 0 and \
            plane["disagreement_deg"] > p.max_plane_disagreement_deg:
        reasons.append(f"depth plane and PnP tilt differ by {plane['disagreement_deg']:.1f}°")
    # no depth, no valid depth on the face, or fusion switched off: nothing but PnP fixed the tilt
    no_plane = "" if isinstance(plane, dict) else " with no face plane from the depth to check the tilt"
    if no_plane and tr.n_points < p.min_points_without_depth:
        reasons.append(f"{tr.n_points} centres{no_plane} (needs {p.min_points_without_depth})")
    rot_sigma = float(np.max(tr.notes["sigma"]["rot_deg"]))  # NaN when PnP's Jacobian was singular
    if p.max_rotation_sigma_deg > 0 and not rot_sigma <= p.max_rotation_sigma_deg:
        how = f"by {rot_sigma:.1f}° (1σ) > {p.max_rotation_sigma_deg:g}°" if math.isfinite(rot_sigma) else "unknown"
        reasons.append(f"rotation uncertain {how}{no_plane}")
    reasons += dark_reasons(tr.notes, tr.n_points, not no_plane, rot_sigma)  # darkness.py
    reasons += rim_trust_reasons(tr.notes, float(np.ravel(tvec)[2]))  # rim_depth.py
    dz = _face_depth(frame.depth_mm, rvec, tvec, frame)
    tr.notes["depth_disagreement_mm"] = dz
    if p.max_depth_disagreement_mm > 0 and dz is not None and abs(dz) > p.max_depth_disagreement_mm:
        reasons.append(f"depth map disagrees by {dz:+.0f} mm")
    if reasons:
        return tr.fail(T.UNTRUSTED, "untrusted pose: " + "; ".join(reasons))
    tr.status = "ok"
    return tr
