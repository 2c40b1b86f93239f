"""PnP's pose corrected by the depth map: its face plane, as a measurement through PnP's covariance,
then the distance by the depth at which the rims' edges are seen (``rim_depth``)."""

from __future__ import annotations

import math

import numpy as np

from ..geometry import R_from_rvec, rotation_angle_deg
from ..plane import PlaneUpdate, fit_face_plane, tilt_sigma, update_with_plane
from ..pose import pose_covariance
from ..rim_depth import correct_distance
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
