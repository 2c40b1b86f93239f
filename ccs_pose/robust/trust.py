"""Whether a pose may be handed on, or is reported as 'untrusted' with its reasons.

A pose is untrusted when it turns the socket's face away from the camera, its reprojection
error is high, its planar ambiguity is unresolved with few points, its tilt and the face plane's
differ beyond the parameters' degrees and their σ, its rotation is uncertain beyond
``max_rotation_sigma_deg`` (without depth, a nearly frontal view) or, on a frame with depth, its
position beyond ``max_position_sigma_mm`` (a dark face's distance left to pin blobs), it has no
face plane and only four centres (or the depth map missed the face of a crop not clear of its
noise: ``noisy_needs_face_plane``), its distance or tilt disagrees with the depth map (the ring
top's depth included: ``rim_depth``; or the face plane's distance and PnP's differ beyond their
noise and the ring top cannot decide: ``gated_distance_needs_ring``), or it was measured on a
dark crop and misses what such a pose needs (``darkness``), or, with no lower box, the pins' glows
found free of its roll turn it beyond their σ (``roll``).

A pose no face plane checks (no depth, or none on the face) is also held to what its centres'
own noise can promise, each test wrong on a right pose at ``no_plane_false_alarm``: its rotation
σ must keep a gross failure's 5° beyond that quantile, its centres must fit it within their σ
(χ²), and IPPE's mirrored tilt must fit them that many times less likely (``_pnp_alone_doubts``).
"""

from __future__ import annotations

import math
from statistics import NormalDist

import cv2
import numpy as np

from .. import trace as T
from ..darkness import CLEAN_CNR, Darkness, dark_reasons
from ..frame import Frame, valid_depth
from ..geometry import R_from_rvec, rotation_angle_deg, to_pixels
from ..metrics import GROSS_DEG
from ..model import CIRCLES, DIMENSIONS, RIM_EDGE_DEPTH_SIGMA_MM
from ..pose import weighted_lm_fit
from ..rim_depth import trust_reasons as rim_trust_reasons
from . import mirror, pins, roll, shape
from . import sigma as centre_sigma
from .predict import circle_z
from .solve import Solution, median, select_centres
from .state import Look, PlaneFusion

RING_RADIUS_MM = 17.3
"""Radius of the face ring sampled for the depth check: the J1772 ring's top, between its bore and its outside."""
_RING_ROWS = np.array([[RING_RADIUS_MM * math.cos(a), CIRCLES[10].center_mm[1] + RING_RADIUS_MM * math.sin(a), 0.0]
                       for a in np.linspace(0, 2 * math.pi, 24, endpoint=False)]).T
"""Face points for the depth check, socket frame, mm, as rows (x, y, z)."""
PRIOR_RESOLVES_DEG = 3.0
"""The prior picks IPPE's solution when it is this close to one (and twice as far, plus 1°, from the other)."""
MIN_DEPTH_SAMPLES = 4
"""Fewest valid depth samples on the ring for the depth check."""


def judge(look: Look, sol: Solution) -> T.Trace:
    """The look's trace, 'ok' or failed as 'untrusted' with every reason that applies."""
    tr, frame, p = look.tr, look.frame, look.p
    rvec, tvec, sols = sol
    assert tr.pose is not None and look.covariance is not None
    look.judged = True
    reasons = []
    if p.face_towards_camera and _facing_away(tr.pose.R, tvec):
        reasons.append("the pose turns the socket's face away from the camera")
    if tr.pose.reprojection_px > p.max_reprojection_px:
        reasons.append(f"reprojection {tr.pose.reprojection_px:.2f} px > {p.max_reprojection_px:g}")
    ratio = sols[1][2] / max(sols[0][2], 1e-9) if len(sols) > 1 else math.inf
    look.ambiguity_ratio = None if math.isinf(ratio) else round(ratio, 3)
    by_prior = look.ippe_prior_deg
    resolved_by_prior = bool(by_prior) and by_prior[0] < PRIOR_RESOLVES_DEG and by_prior[1] > 2 * by_prior[0] + 1.0
    if tr.n_points < 6 and ratio < p.min_ambiguity_ratio and not resolved_by_prior:
        reasons.append(f"planar ambiguity unresolved with {tr.n_points} centres (ratio {ratio:.2f})")
    plane = look.plane
    if plane is not None and p.max_plane_disagreement_deg > 0:
        # bounded where no lower box placed the DC side: nothing else then holds the centres it lets pass
        limit = _plane_disagreement_limit(plane, p.max_plane_disagreement_deg, p.plane_disagreement_sigmas,
                                          p.plane_gate_bounded and frame.rects.lower is None)
        if plane.disagreement_deg > limit:
            capped = " (PnP's tilt too unsure to widen it further)" if limit < _plane_disagreement_limit(
                plane, p.max_plane_disagreement_deg, p.plane_disagreement_sigmas) else ""
            reasons.append(f"depth plane and PnP tilt differ by {plane.disagreement_deg:.1f}° > {limit:.1f}°{capped}")
    # no depth, no valid depth on the face, or fusion switched off: nothing but PnP fixed the tilt
    no_plane = "" if plane is not None else " with no face plane from the depth to check the tilt"
    if no_plane and tr.n_points < p.min_points_without_depth:
        reasons.append(f"{tr.n_points} centres{no_plane} (needs {p.min_points_without_depth})")
    if look.no_plane is not None and p.noisy_needs_face_plane and _noisy(look.scene.darkness):
        reasons.append(f"crop not clear of its noise (CNR {look.scene.darkness.cnr:.2g} < {CLEAN_CNR:g}) and "
                       f"no face plane: {look.no_plane}")
    elif no_plane and p.noisy_at_rim_scale and _noisy_at_rim_scale(look.scene.darkness):
        reasons.append(f"crop not clear of its noise at the rims' scale (CNR {look.scene.darkness.rim_scale_cnr:.2g} < "
                       f"{CLEAN_CNR:g}: correlated noise, which the centres' σ does not show){no_plane}")
    rot_sigma = float(np.max(np.degrees(np.sqrt(np.diag(look.covariance)[:3]))))  # NaN: PnP's Jacobian singular
    if not no_plane and p.plane_fit_false_alarm > 0:
        reasons += _fit_doubt(look, rvec, tvec, p.plane_fit_false_alarm, at_best=True)
    if no_plane and p.no_plane_false_alarm > 0:
        reasons += [f"{why},{no_plane}" for why in _pnp_alone_doubts(look, rvec, tvec, sols, p.no_plane_false_alarm,
                                                                        rot_sigma)]
    if p.max_rotation_sigma_deg > 0 and not rot_sigma <= p.max_rotation_sigma_deg:
        how = f"by {rot_sigma:.1f}° (1σ) > {p.max_rotation_sigma_deg:g}°" if math.isfinite(rot_sigma) else "unknown"
        reasons.append(f"rotation uncertain {how}{no_plane}")
    # with depth: a distance the depth map could have fixed and did not (without depth the σ of a
    # distance from the circles' sizes alone is wider than its errors: ``eval --no-depth``)
    pos_sigma = float(np.sqrt(np.max(np.diag(look.covariance)[3:])))  # mm, the pose's least certain axis
    if p.max_position_sigma_mm > 0 and frame.depth_mm is not None and not pos_sigma <= p.max_position_sigma_mm:
        how = f"by {pos_sigma:.1f} mm (1σ) > {p.max_position_sigma_mm:g} mm" if math.isfinite(pos_sigma) else "unknown"
        reasons.append(f"position uncertain {how}")
    rim = look.rim_depth
    reasons += dark_reasons(look.scene.darkness, tr.n_points, plane is not None, rot_sigma,
                            rim_mm=rim.mm if rim is not None and not rim.used else None,
                            distance_gap_mm=plane.distance_gap_mm if plane is not None else None,
                            by_blobs=pins.used(look))
    reasons += rim_trust_reasons(rim, float(np.ravel(tvec)[2]))
    dz = _face_depth(frame.depth_mm, rvec, tvec, frame)
    look.depth_disagreement_mm = dz
    if p.max_depth_disagreement_mm > 0 and dz is not None and abs(dz) > p.max_depth_disagreement_mm:
        reasons.append(f"depth map disagrees by {dz:+.0f} mm")
    if p.gated_distance_needs_ring and plane is not None and plane.distance_gated and dz is None:
        reasons.append(f"the face plane's distance differs from the circles' by {plane.distance_gap_mm:+.1f} mm, "
                       f"beyond {p.depth_distance_gate_sigma:g}σ of the two, and the ring top has too little "
                       "depth to tell which is right")
    if p.free_roll_false_alarm > 0 and roll.applies(look):  # the upper box alone: the roll from the pins' glows
        reasons += roll.doubts(look, rvec, tvec, p.free_roll_false_alarm)
    # the rims' free fits (``shape``) cost milliseconds: only for a pose nothing else untrusted
    if no_plane and not reasons and p.no_plane_false_alarm > 0 and p.no_plane_rim_shape:
        reasons += [f"{why},{no_plane}" for why in shape.doubts(look, rvec, tvec, p.no_plane_false_alarm)]
    if reasons:
        return tr.fail(T.UNTRUSTED, "untrusted pose: " + "; ".join(reasons))
    tr.status = "ok"
    return tr


def rival(look: Look, earlier: list[Look]) -> T.Trace:
    """The look's trusted trace, untrusted when an earlier look at the frame read its circles as a
    pose more than ``metrics.GROSS_DEG`` away on at least as many centres, with a face plane whose
    tilt agreed with that pose (``_plane_disagreement_limit``): both then sit on the plane, so they
    differ in roll, which the plane does not see. With one DC bore, which of the two it is sets
    the roll by 35°, and each reading's sleeves are found where it puts them: the frame holds two
    readings and no evidence to choose."""
    tr, p = look.tr, look.p
    if not (p.rival_looks and tr.ok and tr.pose is not None and look.plane is not None):
        return tr
    for other in earlier:
        o = other.tr
        if o.pose is None or o.n_points < tr.n_points or other.plane is None or p.max_plane_disagreement_deg <= 0:
            continue
        # unbounded (``plane_gate_bounded`` is the judge's): a rival the plane may allow is doubt enough
        limit = _plane_disagreement_limit(other.plane, p.max_plane_disagreement_deg, p.plane_disagreement_sigmas)
        apart = rotation_angle_deg(np.asarray(o.pose.R, float), np.asarray(tr.pose.R, float))
        if other.plane.disagreement_deg <= limit and apart > GROSS_DEG:
            return tr.fail(T.UNTRUSTED, f"untrusted pose: another look read the circles as a pose {apart:.0f}° away "
                                        f"on {o.n_points} centres, as the face plane allows: the roll is not known "
                                        f"({_dc_seen(tr)})")
    return tr


DC_SIDES = {1: ("DC-", (1, 3)), 2: ("DC+", (2, 4))}
"""Each DC bore by its outer circle's id: its name and the circles (bore, pin) that place it."""


def dc_seen(tr: T.Trace) -> list[int]:
    """The DC bores (1, 2) the trace's pose rests on, by their bore's or their pin's circle."""
    return [bore for bore, (_, ids) in DC_SIDES.items() if any(c in tr.circles for c in ids)]


def _dc_seen(tr: T.Trace) -> str:
    """Which DC bores the trace's pose rests on, for the rival's reason."""
    sides = [DC_SIDES[bore][0] for bore in dc_seen(tr)]
    if len(sides) == 1:
        return f"one DC bore seen, taken for {sides[0]}"
    return "no DC bore seen" if not sides else "both DC bores seen"


MIRROR_SIGMAS = 3.0
"""A mirrored pose within this many of the pose's own rotation σ is the same pose, not a rival."""


def _facing_away(R: np.ndarray, tvec: np.ndarray) -> bool:
    """Whether the socket's axis into its face (R's third column) points back at the camera: the
    face then looks away from it, and no camera sees the circles on it (``Params.face_towards_camera``)."""
    return float(R[:, 2] @ np.ravel(tvec)) <= 0.0


def _pnp_alone_doubts(look: Look, rvec: np.ndarray, tvec: np.ndarray, sols: list, alpha: float,
                      rot_sigma_deg: float) -> list[str]:
    """Why a pose nothing but its centres fixed is doubtful, each test wrong on a right pose at
    the rate ``alpha`` by the centres' own σ (``sigma``; none when PnP did not weigh them):

    * the pose's own rotation σ, at the two-sided ``alpha`` quantile, reaches the rotation error
      of a gross failure (``metrics.GROSS_DEG``: a plug's tilt no compliance takes up);
    * the centres fit the pose worse than their σ allow (χ² beyond its 1 − alpha quantile): a
      centre on the wrong feature, or rims misread alike, moves the pose by more than its σ says;
    * IPPE's other solution, refined on the same centres, fits them not 1/alpha times less likely
      (their σ scaled up where the residuals show more) and lies beyond ``MIRROR_SIGMAS`` of the
      pose's rotation σ: the mirrored tilt cannot be ruled out.
    """
    sigma = look.pnp_sigma
    uv, obj, intr = look.tr.image_points, look.tr.object_points, look.frame.intrinsics
    if sigma is None or len(sigma) != len(uv):
        return []
    chi0 = _chi2(uv, obj, intr, rvec, tvec, sigma)
    out = _fit_doubt(look, rvec, tvec, alpha, chi0=chi0)
    if look.p.no_plane_bore_pin:
        out += _bore_pin_doubts(look, rvec, tvec, alpha)
    if look.p.no_plane_edge_depth:
        rot_sigma_deg = max(rot_sigma_deg, _rotation_sigma_with_edge_depth(look, rvec, tvec))
    z = NormalDist().inv_cdf(1.0 - alpha / 2.0)
    if z * rot_sigma_deg > GROSS_DEG:
        out.append(f"rotation uncertain by {rot_sigma_deg:.1f}° (1σ): {z:.1f}σ of it pass the {GROSS_DEG:g}° "
                   "of a gross failure")
    if look.p.no_plane_pin_mirror:
        out += mirror.pin_doubts(look, rvec, tvec, sols, alpha, MIRROR_SIGMAS * rot_sigma_deg)
    dof = max(2 * len(uv) - 6, 1)
    if len(sols) < 2:
        return out
    r_alt, _, res, _ = weighted_lm_fit(uv, obj, intr, sols[1][0], sols[1][1], sigma)
    apart = rotation_angle_deg(R_from_rvec(r_alt), R_from_rvec(rvec))
    if not apart > MIRROR_SIGMAS * rot_sigma_deg:
        return out
    gap = (float(res @ res) - chi0) / max(1.0, chi0 / dof)  # the centres' σ as their residuals show them
    if gap < 2.0 * math.log(1.0 / alpha):
        out.append(f"planar ambiguity: the mirrored pose, {apart:.0f}° away, fits the centres only "
                   f"{math.exp(min(max(gap, 0.0), 700.0) / 2):.3g} times less likely (needs {1 / alpha:g})")
    return out


def _bore_pin_doubts(look: Look, rvec: np.ndarray, tvec: np.ndarray, alpha: float) -> list[str]:
    """Each DC bore the pose rests on whose pin (3, 4) was fitted too, when the bore's centre and the
    pin's lie apart otherwise than the pose puts them: the pin's tip stands ``Params.pin_depth_mm``
    deep, the rim's edge ``rim_depth_mm``, and seen off the socket's axis the two centres part by that
    depth's parallax. Their σ: the bore's as PnP weighed it, the pin's from its fit (``sigma.of_fit``),
    and the image shift of each depth's tolerance (``model.DIMENSIONS``: the pin tip's, the rim edge's),
    per axis; a gap whose χ² (2 dof) passes the 1 − alpha quantile is a fit on another feature, which
    PnP, preferring the bore (``model.CENTRE_SOURCES``), followed with nothing else to check it."""
    tr, p, intr = look.tr, look.p, look.frame.intrinsics
    _, cids = select_centres(tr.circles)
    d = look.scene.darkness
    cnr = d.cnr if d is not None and math.isfinite(d.cnr) else None
    out = []
    if look.pnp_sigma is None or len(look.pnp_sigma) != len(cids):
        return []
    for name, (b, pin) in DC_SIDES.values():
        if b not in cids or pin not in tr.circles:
            continue
        fb, fp = tr.fits[tr.circles[b]], tr.fits[tr.circles[pin]]
        x, y = CIRCLES[b].center_mm
        zb, zp = circle_z(b, p), circle_z(pin, p)
        obj = np.array([[x, y, zb], [x, y, zp], [x, y, zb + RIM_EDGE_DEPTH_SIGMA_MM],
                        [x, y, zp + DIMENSIONS["dc_pin_tip_depth"].tolerance_mm]], np.float64)
        uv, _ = cv2.projectPoints(obj.reshape(-1, 1, 3), np.ravel(rvec).astype(np.float64),
                                  np.ravel(tvec).astype(np.float64), intr.K, intr.dist_array)
        uv = uv.reshape(-1, 2)
        gap = (np.asarray(fb.center, float) - np.asarray(fp.center, float)) - (uv[0] - uv[1])
        s_pin = centre_sigma.of_fit(fp, pin, look.centre_sigma.get(pin), cnr, p.centre_sigma_chamfer)
        var = (float(look.pnp_sigma[cids.index(b)]) ** 2 + s_pin ** 2 + float(np.sum((uv[2] - uv[0]) ** 2))
               + float(np.sum((uv[3] - uv[1]) ** 2)))
        chi = float(gap @ gap) / var
        if chi > chi2_quantile(1.0 - alpha, 2):
            out.append(f"the {name} bore's centre and its pin's lie {math.hypot(*gap):.1f} px from where the pose "
                       f"parts them ({math.sqrt(chi):.1f}σ)")
    return out


def _rotation_sigma_with_edge_depth(look: Look, rvec: np.ndarray, tvec: np.ndarray) -> float:
    """The pose's rotation σ (deg, its least certain axis) from its centres' σ and the edge depths
    of its circles' groups (``sigma.edge_depth_jacobian``) as unknowns of the fit with their
    tolerances as priors, marginalised; scaled up where the residuals scatter more than their σ.
    Without a face plane PnP's covariance is its residuals' alone: eight centres fitting to 0.08 px
    at 578 mm claimed 1.1° for a tilt 5.5° off, moved by the rims' depth against the sleeves'.
    The centres' σ here is trust's own where that is more (``no_plane_correlated_sigma``,
    ``no_plane_sigma_chamfer``: ``sigma.correlated``): what moves a rim's centre with no residual
    to show it (its chamfer lit from one side, its edge points erring together round a soft rim)
    tilts such a pose as much; PnP weighed the centres by its own σ, so the pose is as it was."""
    tr, intr = look.tr, look.frame.intrinsics
    _, cids = select_centres(tr.circles)
    sigma = look.pnp_sigma
    if sigma is None or len(cids) != len(tr.image_points) or len(cids) != len(sigma):
        return 0.0
    if look.p.no_plane_correlated_sigma or look.p.no_plane_sigma_chamfer > 0:
        sigma = np.maximum(sigma, centre_sigma.correlated(look, cids, look.p.no_plane_sigma_chamfer))
    obj = tr.object_points.reshape(-1, 1, 3).astype(np.float64)
    proj, J = cv2.projectPoints(obj, np.ravel(rvec).astype(np.float64), np.ravel(tvec).astype(np.float64),
                                intr.K, intr.dist_array)
    Jz, tol = centre_sigma.edge_depth_jacobian(tr.object_points, cids, rvec, tvec, intr.K, intr.dist_array)
    w = np.repeat(1.0 / np.asarray(sigma, float), 2)[:, None]
    A = np.hstack([J[:, :6], Jz]) * w
    info = A.T @ A
    info[6:, 6:] += np.diag(1.0 / tol**2)
    res = (tr.image_points - proj.reshape(-1, 2)).ravel() * w.ravel()
    s2 = max(float(res @ res) / max(len(res) - 6, 1), 1.0)
    try:
        cov = s2 * np.linalg.inv(info)[:3, :3]
    except np.linalg.LinAlgError:
        return math.inf
    return float(np.max(np.degrees(np.sqrt(np.abs(np.diag(cov))))))


def _fit_doubt(look: Look, rvec: np.ndarray, tvec: np.ndarray, alpha: float, at_best: bool = False,
               chi0: float | None = None) -> list[str]:
    """The centres fit the pose worse than their σ allow: their χ² beyond its 1 − alpha quantile
    (2 per centre less the pose's 6): a centre on the wrong feature, or rims misread alike.

    at_best: the χ² of the pose that fits the centres best (weighted LM from this one), not of this
    one: a pose the face plane moved fits them worse by what the plane knew, which the plane's own
    test (``_plane_disagreement_limit``) judges; this asks only whether any pose fits them.
    chi0: this pose's χ² when the caller has it already (not with ``at_best``)."""
    sigma = look.pnp_sigma
    uv, obj, intr = look.tr.image_points, look.tr.object_points, look.frame.intrinsics
    if sigma is None or len(sigma) != len(uv):
        return []
    if at_best:
        res = weighted_lm_fit(uv, obj, intr, rvec, tvec, sigma)[2]
        chi0 = float(res @ res)
    elif chi0 is None:
        chi0 = _chi2(uv, obj, intr, rvec, tvec, sigma)
    dof = max(2 * len(uv) - 6, 1)
    limit = chi2_quantile(1.0 - alpha, dof)
    if chi0 > limit:
        what = "any pose" if at_best else "the pose"
        return [f"the {len(uv)} centres fit {what} beyond their σ (χ² {chi0:.0f} > {limit:.0f}, {dof} dof)"]
    return []


def chi2_quantile(q: float, dof: int) -> float:
    """The χ² distribution's q quantile (Wilson–Hilferty: within a few % from 2 dof up)."""
    z = NormalDist().inv_cdf(q)
    h = 2.0 / (9.0 * dof)
    return dof * (1.0 - h + z * math.sqrt(h)) ** 3


def _chi2(uv: np.ndarray, obj: np.ndarray, intr, rvec: np.ndarray, tvec: np.ndarray, sigma: np.ndarray) -> float:
    """Σ of the squared reprojection residuals in units of each centre's σ."""
    proj, _ = cv2.projectPoints(obj.reshape(-1, 1, 3).astype(np.float64), np.ravel(rvec).astype(np.float64),
                                np.ravel(tvec).astype(np.float64), intr.K, intr.dist_array)
    r = (np.asarray(uv, float).reshape(-1, 2) - proj.reshape(-1, 2)) / np.asarray(sigma, float)[:, None]
    return float(np.sum(r * r))


def _noisy(d: Darkness | None) -> bool:
    """A crop not dark yet not clear of its noise (``darkness.CLEAN_CNR``): a dark one is held to
    the dark rules (``dark_reasons``), which already ask for the face plane."""
    return d is not None and not d.dark and not d.clear


def _noisy_at_rim_scale(d: Darkness | None) -> bool:
    """A crop clear of its per-pixel noise that is not so at the rims' scale (``Darkness.rim_scale_cnr``):
    its noise is correlated over the rims' width, so its edges' points err together and the
    centres' σ, from their scatter, under-claims; nothing the σ-based tests of a pose without a
    face plane ask can then vouch for it (a crop dim pixel to pixel, of white noise, they judge)."""
    return d is not None and d.clear and not d.clear_at_rim_scale


def _plane_disagreement_limit(plane: PlaneFusion, degrees: float, sigmas: float, bounded: int = 0) -> float:
    """The most the face plane's tilt and PnP's may differ, degrees: ``degrees``, or ``sigmas`` σ of
    the two tilts together when that is wider (a test of the fusion's innovation: where PnP's
    tilt is itself uncertain by degrees, a gap of a few is what its noise makes).

    bounded (``Params.plane_gate_bounded``, on a frame without a lower box): the widening stops at
    ``degrees`` plus ``sigmas`` of the plane's own σ. Past that, what widens the gate is PnP's σ
    alone, and a gate that opens as fast as PnP grows unsure vouches for nothing: any PnP tilt then
    passes, and centres misread together pass with it (a dark crop's DC pins fitted a roll off,
    which tilts PnP to half-fit them), the plane then turning the tilt back and keeping the roll
    they pulled. With a lower box the detector placed the DC side, which holds the roll."""
    limit = max(degrees, sigmas * math.hypot(plane.pnp_sigma_deg, plane.sigma_deg))
    return min(limit, degrees + sigmas * plane.sigma_deg) if bounded else limit


def _face_depth(depth: np.ndarray | None, rvec: np.ndarray, tvec: np.ndarray, frame: Frame) -> float | None:
    """Median difference (measured − predicted) of the depth on the J1772 ring's top, mm."""
    if depth is None:
        return None
    u, v, z_pred = to_pixels(_RING_ROWS, rvec, tvec, frame.intrinsics)
    u, v = np.round(u).astype(int), np.round(v).astype(int)
    h, w = depth.shape
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    if not inside.any():
        return None
    z = depth[v[inside], u[inside]]
    ok = valid_depth(z)
    d = z[ok] - z_pred[inside][ok]
    return median(d) if len(d) >= MIN_DEPTH_SAMPLES else None
