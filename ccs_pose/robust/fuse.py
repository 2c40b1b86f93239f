"""PnP's pose corrected by the depth map: its face plane, as a measurement through PnP's covariance,
then the distance by the depth at which the rims' edges are seen (``rim_depth``)."""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np

from ..geometry import R_from_rvec, rotation_angle_deg, rvec_from_R
from ..model import CENTRE_SOURCES
from ..params import Params
from ..plane import PlaneUpdate, fit_face_plane, measurement_noise, tangent_basis, tilt_sigma, update_with_plane
from ..pose import pose_covariance, weighted_lm_fit
from ..rim_depth import correct_distance
from . import solve
from .state import Look, PlaneFusion


def with_face_plane(look: Look, rvec: np.ndarray, tvec: np.ndarray,
                    cov: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """PnP's pose updated with the depth map's face plane (``plane.update_with_plane``).

    PnP's covariance is floored at ``pnp_sigma_floor_px`` per centre first, each centre at its own σ
    where PnP weighed them (``Look.pnp_sigma``: a frame of pins and faint rims then leans on the
    plane for its tilt, one of crisp edges on its centres). Returns (rvec, tvec,
    covariance after the update); PnP's own ``cov`` when the face has too little depth (None if
    not given: the caller makes it then, and only then).
    """
    tr, frame, p = look.tr, look.frame, look.p
    look.tilt_gap_sigmas = None
    plane = fit_face_plane(frame.depth_mm, frame.intrinsics, rvec, tvec, cell_px=p.depth_noise_cell_px,
                           flange=bool(p.depth_plane_flange), cell_dof=bool(p.depth_plane_cell_dof),
                           corr_px=p.depth_plane_corr_px, window_px=p.depth_plane_window_px,
                           textureless_bias_mm=p.face_textureless_bias_mm)
    if plane is None:
        look.no_plane = "too few valid depth samples on the face"
        return rvec, tvec, cov
    tr.depth_samples = plane.samples
    if p.pnp_sigma_floor_px > 0:  # PnP as much as its centres' shared errors let it be trusted
        cov = pose_covariance(tr.image_points, tr.object_points, frame.intrinsics, rvec, tvec,
                              sigma_floor_px=p.pnp_sigma_floor_px, sigma_px=look.pnp_sigma)
    elif cov is None:
        cov = pose_covariance(tr.image_points, tr.object_points, frame.intrinsics, rvec, tvec)
    s_dep = math.hypot(plane.sigma_rad, math.radians(p.depth_plane_sigma_floor_deg))
    R = R_from_rvec(rvec)
    doubt = bool(p.depth_plane_distance_from_fit) and p.rim_depth_prior_sigma_mm > 0
    if doubt:
        cov = with_edge_depth_doubt(cov, R, edge_depth_sigma(look))
    if p.mirror_by_plane:  # read only there
        look.tilt_gap_sigmas = tilt_gap_sigmas(R, tvec, cov, plane, p)
    up = update_with_plane(rvec, tvec, cov, plane, math.radians(p.depth_plane_sigma_floor_deg),
                           p.depth_plane_sigma_mm, p.depth_distance_gate_sigma, bool(p.depth_plane_distance_from_fit),
                           bool(p.depth_plane_keeps_roll))
    if doubt and up.distance_used:
        look.plane_edge_depth_mm = edge_depth_moved(up, R, edge_depth_sigma(look))
        _deepen_rims(look, look.plane_edge_depth_mm, 0.0)
    gap_mm = round(up.distance_gap_mm, 3) if math.isfinite(up.distance_gap_mm) else None  # None: no face depth
    look.plane = PlaneFusion(
        normal=plane.normal.round(6).tolist(), points=plane.n_points, flange_points=plane.n_flange,
        rms_mm=round(plane.rms_mm, 3), sigma_deg=round(math.degrees(s_dep), 4),
        pnp_sigma_deg=round(math.degrees(tilt_sigma(R, cov[:3, :3])), 4),
        disagreement_deg=round(up.tilt_gap_deg, 3), distance_gap_mm=gap_mm, distance_used=up.distance_used,
        moved_deg=round(rotation_angle_deg(R, R_from_rvec(up.rvec)), 3),
        moved_mm=round(math.dist(up.tvec.tolist(), np.ravel(tvec).tolist()), 3),
        distance_gated=up.distance_gated)
    return up.rvec, up.tvec, up.covariance


def tilt_gap_sigmas(R: np.ndarray, tvec: np.ndarray, cov: np.ndarray, plane: Any, p: Params) -> float:
    """How far PnP's normal lies from the face plane's, in σ of the two together (the Mahalanobis
    distance of the plane's tilt measurement from PnP's, both 2-D, as the update weighs them)."""
    B = tangent_basis(plane.normal)
    _, dR = cv2.Rodrigues(rvec_from_R(R).reshape(3, 1))
    H = B.T @ dR[:, 2::3].T
    S = H @ cov[:3, :3] @ H.T + measurement_noise(plane, B, np.ravel(tvec), math.radians(p.depth_plane_sigma_floor_deg),
                                                  p.depth_plane_sigma_mm, bool(p.depth_plane_distance_from_fit))[:2, :2]
    gap = B.T @ R[:, 2]
    ok, Sinv = cv2.invert(S)
    return math.sqrt(max(float(gap @ Sinv @ gap), 0.0)) if ok and np.isfinite(Sinv).all() else math.inf


def fused(look: Look, sol: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, tuple]:
    """PnP's solution ``sol`` fused with the face plane (``_fused_once``); with
    ``Params.outliers_at_fused_pose``, a centre whose residual at the fused pose stands out
    (``outlier_at``) is dropped and PnP and the fusion run again, up to ``max_outliers`` in all.

    PnP alone on a wrong centre among right ones tilts by degrees to half-fit it (its tilt is
    weak, 2-3°), so its own outlier test sees the error shared out; once the plane has fixed the
    tilt, the wrong centre's residual stands out again, while its pull is left in the roll, which
    the plane does not see. Returns as ``_fused_once``."""
    out = _fused_once(look, sol)
    p, tr = look.p, look.tr
    while p.outliers_at_fused_pose and look.plane is not None:
        dropped = list(look.dropped_outliers or [])
        cid = outlier_at(look, out[0], out[1]) if len(tr.centre_ids) > 4 and len(dropped) < p.max_outliers else None
        if cid is None:
            break
        index = tr.circles.pop(cid)
        new = solve.again(look, out[3])
        if new is out[3]:  # PnP failed without it: the first fusion stands
            tr.circles[cid] = index
            break
        look.dropped_outliers = dropped + [cid] + list(look.dropped_outliers or [])
        out = _fused_once(look, new)
    return out


def outlier_at(look: Look, rvec: np.ndarray, tvec: np.ndarray) -> int | None:
    """The circle id of the PnP centre whose reprojection error at the pose (rvec, tvec) stands out by
    PnP's own rule (``solve.standing_out_at``); None when none does."""
    tr = look.tr
    cids = [next(c for c in CENTRE_SOURCES[k] if c in tr.circles) for k in tr.centre_ids]
    sigma = look.pnp_sigma if look.pnp_sigma is not None and len(look.pnp_sigma) == len(cids) else None
    j = solve.standing_out_at(tr.image_points, tr.object_points, look.frame.intrinsics, rvec, tvec, cids,
                              sigma, look.p)
    return None if j is None else cids[j]


def _fused_once(look: Look, sol: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, tuple]:
    """PnP's solution ``sol`` (rvec, tvec, IPPE's solutions) fused with the face plane
    (``with_face_plane``); with ``Params.mirror_by_plane``, where PnP's tilt lies beyond
    ``plane_disagreement_sigmas`` of the plane's (the two σ together), IPPE's mirrored solution,
    refined on the same centres, fused instead if its tilt lies within them (not on a dark crop).
    A planar pattern seen
    a few degrees off its axis fits its centres nearly as well tilted either way, and from the wrong
    one the update, which trusts PnP's tilt by PnP's σ, stops degrees short of the face's (a wide
    view: PnP 12.9° off, the plane 1.1°, fused 5.6°). Returns (rvec, tvec, covariance, the PnP
    solution fused: ``sol`` or the mirrored one)."""
    tr, p = look.tr, look.p
    look.mirrored_by_plane = None
    obj = None if tr.object_points is None else tr.object_points.copy()  # the fusion deepens rims in place
    rvec, tvec, cov = with_face_plane(look, sol[0], sol[1])
    gap, d = look.tilt_gap_sigmas, look.scene.darkness
    # not on a dark crop: its pins' blobs and faint rims claim σ their errors exceed (error over σ
    # of PnP's tilt 1.4-2.1 there, about 1 lit), so a gap of 3 of them is no sign of the mirror
    if not (p.mirror_by_plane and gap is not None and gap > p.plane_disagreement_sigmas and obj is not None
            and len(sol[2]) > 1 and not (d is not None and d.dark)):
        return rvec, tvec, cov, sol
    mirror = _mirrored(look, sol, obj)
    if mirror is None:
        return rvec, tvec, cov, sol
    first = (rvec, tvec, cov, look.plane, look.no_plane, tr.depth_samples, tr.object_points,
             look.plane_edge_depth_mm, look.tilt_gap_sigmas)
    tr.object_points = obj.copy()
    rvec, tvec, cov = with_face_plane(look, mirror[0], mirror[1])
    if look.tilt_gap_sigmas is not None and look.tilt_gap_sigmas <= p.plane_disagreement_sigmas:
        look.mirrored_by_plane = [round(gap, 2), round(look.tilt_gap_sigmas, 2)]
        return rvec, tvec, cov, mirror
    (rvec, tvec, cov, look.plane, look.no_plane, tr.depth_samples, tr.object_points,
     look.plane_edge_depth_mm, look.tilt_gap_sigmas) = first
    return rvec, tvec, cov, sol


def _mirrored(look: Look, sol: tuple, obj: np.ndarray) -> tuple | None:
    """IPPE's solution farthest from PnP's pose, refined by the same weighted LM on the same centres
    (object points ``obj``): (rvec, tvec, the solutions with it first); None without weights."""
    rvec, _, sols = sol
    sigma, tr = look.pnp_sigma, look.tr
    if sigma is None or len(sigma) != len(tr.image_points):
        return None
    R0 = R_from_rvec(rvec)
    j = max(range(len(sols)), key=lambda i: rotation_angle_deg(R_from_rvec(sols[i][0]), R0))
    r1, t1, _, _ = weighted_lm_fit(tr.image_points, obj, look.frame.intrinsics, sols[j][0], sols[j][1], sigma)
    return r1, t1, [sols[j]] + [s for i, s in enumerate(sols) if i != j]


def edge_depth_sigma(look: Look) -> float:
    """How well PnP's pose knows the rims' edge depth (mm): the socket model's prior
    (``rim_depth_prior_sigma_mm``), or what PnP made of it where the pins' parallax told it more
    (``Look.rim_fit_sigma_mm``)."""
    return look.p.rim_depth_prior_sigma_mm if look.rim_fit_sigma_mm is None else look.rim_fit_sigma_mm


def with_edge_depth_doubt(cov: np.ndarray, R: np.ndarray, sigma_mm: float) -> np.ndarray:
    """PnP's covariance widened along the socket's axis by the rims' edge depth's own doubt.

    PnP places the plane the rims' measured edges lie in; where that is below the face is not
    known to within ``sigma_mm`` (``rim_depth``), and it moves the pose along the socket's axis
    only. Without it PnP's distance looks surer than it is, and a depth plane credited with its
    own σ would pull the pose along the line of sight instead, moving it sideways too.
    """
    a = R[:, 2]
    out = np.array(cov, np.float64)
    out[3:, 3:] += (sigma_mm**2 * a)[:, None] * a
    return out


def edge_depth_moved(up: PlaneUpdate, R: np.ndarray, sigma_mm: float) -> float:
    """How much deeper (mm) the rims' edges lie for the plane's update ``up`` to have moved PnP's pose
    as it did: the edge depth is the state ``with_edge_depth_doubt`` folded into PnP's covariance P
    along the socket's axis a, and a Kalman update moves it by −σ² aᵀ P⁻¹ Δx (its covariance with the
    pose, −σ² a, over the pose's; ``PlaneUpdate.information``). Edges a millimetre deeper than
    assumed put the socket a millimetre nearer along a."""
    if up.information is None or not np.isfinite(up.information).all():
        return 0.0
    return -float(sigma_mm**2 * (R[:, 2] @ up.information[3:]))


def _deepen_rims(look: Look, mm: float, already_mm: float) -> np.ndarray:
    """Deepen the trace's rims' object points (those at ``rim_depth_mm`` + ``already_mm``) by ``mm``, so
    the reprojection reported is the moved pose's; returns which rows they are."""
    tr, p = look.tr, look.p
    assert tr.object_points is not None
    z0 = p.rim_depth_mm + look.rim_fit_mm + already_mm
    # np.isclose's test written out: it costs ten times more
    rims = np.abs(tr.object_points[:, 2] - z0) <= 1e-8 + 1e-5 * abs(z0)
    tr.object_points[rims, 2] += mm
    return rims


def with_rim_depth(look: Look, rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    """The translation once the rims' edges sit at the depth the ring top's depth shows
    (``rim_depth.correct_distance``); the rims' object points in the trace move with them.

    Kept in ``look.rim_depth`` for the trust check and the notes.
    """
    tr, p = look.tr, look.p
    assert tr.object_points is not None and look.frame.depth_mm is not None
    # the rims' rows: at the rims' depth, as the plane's update left it
    rims = _deepen_rims(look, 0.0, look.plane_edge_depth_mm)
    tvec, look.rim_depth = correct_distance(tr.object_points, look.frame.depth_mm, look.frame.intrinsics,
                                            R_from_rvec(rvec), tvec, rims, p.depth_smoothing_px,
                                            edge_depth_sigma(look) if p.rim_depth_prior_sigma_mm > 0 else 0.0,
                                            p.depth_noise_cell_px if p.rim_depth_boss else 0,
                                            bool(p.rim_depth_by_cells))
    look.rim_depth_tried = True
    return tvec
