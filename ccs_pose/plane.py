"""The socket face as a plane in the depth map, to pin down the tilt that PnP cannot.

A planar target 50 mm across seen from 350 mm shows its tilt only through perspective
(the far side a few per cent smaller): a tenth of a pixel of centre noise is already
a degree of pitch or yaw, worst when the camera looks straight on, as a robot does on
its final approach. The depth map measures the same tilt to first order: 5° across
the face is 5 mm of depth. Sampling the depth only where the model has face (the top
of the J1772 ring and the DC boss around the bores, both in the plane z = 0), at the
pixels the current pose predicts, keeps the bores, pins and background out of the fit.
The housing flange round the inlet is parallel to the face and reaches twice as far to
the sides (the face's samples span 50 mm across but 70 mm up and down, so the yaw was its
weak axis); it is sampled as well, for the yaw. Its distance behind the face is fitted,
not assumed, so only its direction counts.

The plane then corrects PnP's pose as a measurement with its own covariance
(``update_with_plane``): stereo errors are correlated over a matcher's window and more, so
the plane is credited with one independent sample per cell (``Params.depth_noise_cell_px``),
and it tilts more freely about the face's long axis than about its short one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

from .frame import Intrinsics, depth_at, valid_depth
from .geometry import to_pixels
from .model import CIRCLES
from .plane_bound import LevelPlane, stationary_gls_normal


def _annulus(cx: float, cy: float, r0: float, r1: float, n: int) -> np.ndarray:
    rr = np.sqrt(np.linspace(r0**2, r1**2, 3))
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.array([[cx + r * math.cos(t), cy + r * math.sin(t), 0.0] for r in rr for t in a])


SHROUD_XY, DC_XY = CIRCLES[10].center_mm, (CIRCLES[1].center_mm, CIRCLES[2].center_mm)
"""Centres of the J1772 shroud and of the two DC bores, socket frame, mm (``model``)."""
RING_FACE_MM, BOSS_FACE_MM = (16.8, 18.5), (10.4, 12.0)
"""Radii between which the face is sampled: the top of the J1772 ring round the shroud, and the
DC boss round each bore (clear of the rims and of the ring's outer edge)."""
RING_HULL_MM, BOSS_HULL_MM = 25.0, 15.7
"""Radii of the inlet body standing on the flange: round the shroud, and round each bore."""

FACE_POINTS_MM = np.vstack([_annulus(*SHROUD_XY, *RING_FACE_MM, 48),
                            *(_annulus(*xy, *BOSS_FACE_MM, 32) for xy in DC_XY)])
"""Points of the socket frame on the face (z = 0) away from every bore's rim."""

FLANGE_Z_MM = 8.0
"""The housing flange the inlet is screwed to: parallel to the face, this far behind it."""


def _flange_points(step: float = 2.5, margin: float = 4.0, clear: float = 5.0) -> np.ndarray:
    """Grid points on the flange (the rounded rectangle 84 × 112 mm around the inlet), ``margin``
    inside its edge and ``clear`` outside a hull round the inlet body that stands on it (the
    shroud ring taken 6 mm wider, the DC boss 3 mm: the modelled inlet's web is 3 mm wider than
    both), and away from its screws."""
    ring = [(SHROUD_XY[0] + RING_HULL_MM * math.cos(a), SHROUD_XY[1] + RING_HULL_MM * math.sin(a))
            for a in np.linspace(0, 2 * np.pi, 48)]
    boss = [(x + BOSS_HULL_MM * math.cos(a), y + BOSS_HULL_MM * math.sin(a)) for x, y in DC_XY
            for a in np.linspace(0, 2 * np.pi, 24)]
    body = cv2.convexHull(np.array(ring + boss, np.float32))
    keep = []
    for x in np.arange(-42.0 + margin, 42.0 - margin + 1e-9, step):
        for y in np.arange(17.0 - 56.0 + margin, 17.0 + 56.0 - margin + 1e-9, step):
            cx, cy = min(max(x, -32.0), 32.0), min(max(y, -29.0), 63.0)  # rounded corners (10 mm)
            if math.hypot(x - cx, y - cy) > 10.0 - margin:
                continue
            if cv2.pointPolygonTest(body, (float(x), float(y)), True) > -clear:
                continue
            if min(math.hypot(x - sx, y - sy) for sx in (-35.0, 35.0) for sy in (-32.0, 66.0)) < 6.0:
                continue
            keep.append((x, y, FLANGE_Z_MM))
    return np.array(keep)


FLANGE_POINTS_MM = _flange_points()
"""Points on the flange, at ``FLANGE_Z_MM``: twice as far out to the sides as the face's (RMS 29 mm
against 14), where a turn about the vertical axis (the yaw) shows most in the depth."""
_SAMPLES_MM = np.vstack([FACE_POINTS_MM, FLANGE_POINTS_MM])
"""Face points, then flange points."""
_SAMPLES_T, _FACE_T = np.ascontiguousarray(_SAMPLES_MM.T), np.ascontiguousarray(FACE_POINTS_MM.T)
"""The same as rows (x, y, z)."""
_GROUP_OF = np.repeat(np.arange(4), [48 * 3, 32 * 3, 32 * 3, len(FLANGE_POINTS_MM)])
"""Each of ``_SAMPLES_MM``' points' group: 0 the J1772 ring's top, 1 the DC- boss, 2 the DC+ boss, 3 the flange."""


@dataclass(frozen=True)
class FacePlane:
    normal: np.ndarray
    """Unit normal in the camera frame, pointing away from the camera (like the socket's z axis)."""
    offset_mm: float
    """n · X = offset for points X on the face; NaN when only the flange had depth (its
    offset from the face is a model's guess, so it gives the tilt alone)."""
    sigma_rad: float
    """Standard deviation of the normal's direction about its worse-determined axis."""
    n_points: int
    rms_mm: float
    normal_cov: np.ndarray
    """3×3 covariance (rad², camera frame, rank 2) of the normal's direction: the tilt about
    the face's long axis is worse determined than about its short one."""
    n_flange: int = 0
    """How many of the points were on the flange."""
    samples: np.ndarray | None = None
    """(N, 4) int32 of every depth sample: pixel u, v; level (0 face, 1 flange); 1 if the fit kept it."""
    offset_sigma_mm: float = math.nan
    """σ of the face's offset where its samples are centred (``face_centroid_mm``), from the face
    samples' own residuals and how many independent cells they fill; NaN without face samples."""
    face_centroid_mm: np.ndarray | None = None
    """Camera-frame centroid (mm) of the face samples the fit kept: the offset is measured there,
    so a tilt error of the normal moves the distance at the socket's origin by the lever between."""


def fit_face_plane(depth_mm: np.ndarray, intr: Intrinsics, rvec: np.ndarray, tvec: np.ndarray,
                   min_points: int = 30, cell_px: int = 1, flange: bool = True,
                   cell_dof: bool = False, corr_px: float = 0.0, window_px: float = 0.0,
                   textureless_bias_mm: float = 0.0) -> FacePlane | None:
    """Least-squares plane through the depth at the face points, trimmed twice at 2.5 σ. None if too few.

    ``cell_px``: the depth's errors are taken as correlated over cells this wide, which
    widens the normal's σ by √(points per occupied cell).
    ``flange``: also sample the housing flange. It is parallel to the face but its distance
    behind it differs between inlets, so each of the two has its own offset and they share
    only the normal.
    ``cell_dof``: the residuals' variance is taken over the independent cells' degrees of
    freedom, not the points': a plane through a few cells' worth of correlated samples (a dark
    face keeps the depth of a patch or two) passes near all of them, and its residuals alone
    would claim it exact.
    ``corr_px`` > 0: the normal is then the generalised least-squares plane's in inverse depth
    through the kept samples, the depth's errors correlated over that length (``gls_normal``);
    its covariance and the offsets stay the trimmed fit's.
    ``window_px`` > 0 (and no ``corr_px``): the normal is the plane's in inverse depth through the
    kept samples' means in cells that wide, each cell counted by what its mean knows
    (``cell_normal``); its covariance and the offsets stay the trimmed fit's.
    ``textureless_bias_mm`` > 0: on a face whose own samples mostly have no depth
    (``TEXTURED_SHARE``), each face group's kept samples share a bias of this σ, and the normal's
    covariance holds what those biases tilt it by (``group_bias_cov``).
    """
    found = _fit(depth_mm, intr, rvec, tvec, min_points, cell_px, flange)
    if found is None:
        return None
    fit, px, n_face, inflate, X, face_share, groups = found
    n, V, sigma, keep, offset = fit.normal, fit.axes, fit.sigma, fit.keep, fit.offsets[0]
    # Normal direction σ: residual σ over the points' spread along the narrower in-plane axis
    # (√eigenvalue = √N · RMS spread), for independent points. Stereo depth is correlated over
    # the matcher's window, so only one point per window-sized cell counts as independent.
    # The normal tilts towards in-plane axis k with variance σ² / eigenvalue_k.
    n_kept = int(np.count_nonzero(keep))
    if cell_dof:
        # the fit's unknowns: the normal's two angles and an offset per level that has points
        cells, unknowns = n_kept / inflate, 2 + sum(math.isfinite(o) for o in fit.offsets)
        if cells <= unknowns + 1:
            return None  # as many cells as unknowns: the residuals say nothing of the noise
        sigma *= math.sqrt(cells / (cells - unknowns))
    lam = np.maximum(fit.eigenvalues[1:], 1e-18)
    sigma_n = float(sigma * math.sqrt(inflate / lam[0]))
    cov = sigma**2 * inflate * (V[:, 1:] / lam) @ V[:, 1:].T
    if textureless_bias_mm > 0 and face_share < TEXTURED_SHARE:
        cov = cov + group_bias_cov(X, n_face, fit, groups, textureless_bias_mm)
        sigma_n = math.sqrt(max(float(np.linalg.eigvalsh(cov)[-1]), sigma_n**2))
    N = len(keep)
    face_keep = keep[:n_face]
    kept = X[:, :n_face][:, face_keep]  # the face samples the fit kept: the offset's (and its σ's) points
    centroid = None
    if corr_px > 0:
        gls = gls_normal(px, X[2], n_face, keep, intr, n, fit.offsets, corr_px)
        if gls is not None:  # its normal; the covariance stays the trimmed fit's (see gls_normal)
            n = gls
    elif window_px > 0:
        by_cells = cell_normal(px.compress(keep, axis=1), X[2].compress(keep), kept.shape[1], intr, n,
                               fit.offsets, window_px)
        if by_cells is not None:  # the face's offset for it: through the kept face samples, as the trimmed fit's
            centroid = _mean_rows(kept)
            n, offset = by_cells, float(by_cells @ centroid)
    samples = np.empty((N, 4), np.int32)
    samples[:, :2] = px.T
    samples[:n_face, 2], samples[n_face:, 2] = 0, 1
    samples[:, 3] = keep
    off_sigma, centroid = _offset_sigma(kept, px[:, :n_face], face_keep, n, offset,
                                        cell_px, depth_mm.shape[1], 3 if cell_dof else 0, centroid)
    return FacePlane(n, offset, sigma_n, n_kept, sigma, cov, int(np.count_nonzero(keep[n_face:])), samples,
                     off_sigma, centroid)


TEXTURED_SHARE = 0.5
"""A stereo camera gives depth where its matching window holds texture: on a face with texture of
its own (lit, or its grain above the noise) most of the face's samples have depth; where fewer
than this share do, the face has none of its own, and what depth is left on it came from
something else in its windows (``group_bias_cov``)."""
TEXTURELESS_BIAS_MM = 5.0 / math.sqrt(12.0)
"""σ (mm) of a textureless face's depth beside a lit pin: the matching window's disparity is the
lit feature's, so its depth lies anywhere between the face's and the DC pins' tips 5 mm below it
(``model.DIMENSIONS['dc_pin_tip_depth']``), uniformly: 5 / √12."""


def group_bias_cov(X: np.ndarray, n_face: int, fit: _PlaneFit, groups: np.ndarray, bias_mm: float) -> np.ndarray:
    """3×3 covariance (rad², camera frame) of the normal from a bias each face group's kept samples
    share (σ ``bias_mm`` each, independent between groups): the ring's top, each DC boss. On a face
    with no texture of its own, a group's samples all take their depth from the lit pin or bore
    wall in their windows, so they err together and do not average down; one bias shared by every
    group moves the face's offset only, but the groups' differences tilt it, by the plane's
    least-squares response to a shift of one group's samples (its design: an offset per level, a
    slope along each in-plane axis). ``groups``: each sample's group (0–2 face, 3 flange)."""
    V, keep = fit.axes, fit.keep
    c = X[:, keep]
    c = c - c.mean(axis=1, keepdims=True)
    g = groups[keep]
    A = np.zeros((c.shape[1], 4))
    A[:, 0], A[:, 1] = g < 3, g == 3
    A[:, 2], A[:, 3] = V[:, 1] @ c, V[:, 2] @ c
    if not A[:, 1].any():
        A = A[:, [0, 2, 3]]
    H = np.linalg.pinv(A)[-2:]  # the two slopes' response to each sample's residual
    nz = abs(float(fit.normal[2]))  # a depth error δ moves a sample by δ·n_z along the normal
    S = np.stack([H[:, g == k].sum(axis=1) for k in range(3)], axis=1) * (bias_mm * nz)
    return V[:, 1:] @ (S @ S.T) @ V[:, 1:].T


DEPTH_OWN_SHARE = 0.3
"""A depth pixel's own error (the matcher's sub-pixel interpolation, its quantisation) as a share
of the σ it shares with its cell: small, as a matching window's errors are mostly common to it."""


def gls_normal(px: np.ndarray, z: np.ndarray, n_face: int, keep: np.ndarray, intr: Intrinsics, normal: np.ndarray,
               offsets: list[float], corr_px: float) -> np.ndarray | None:
    """The unit normal of the generalised least-squares plane through the kept samples
    (``plane_bound.stationary_gls_normal``, in bins ``corr_px`` wide): fitted in inverse depth,
    where a stereo camera's noise is the same at every distance and a plane stays a plane, the
    errors correlated as a matcher's are, over ``corr_px`` wherever its windows fall. Started
    from the trimmed fit (normal, offsets by level); None if singular.

    Its covariance is not used: the trimmed fit's, counted over ``depth_noise_cell_px`` cells, is
    the one the fusion with PnP was weighed with."""
    level = np.zeros(len(keep), np.int64)
    level[n_face:] = 1
    off = np.array([o if math.isfinite(o) else 1.0 for o in offsets])
    try:
        n = stationary_gls_normal(px[:, keep], z[keep], level[keep], intr, LevelPlane.from_normal(normal, off),
                                  corr_px, DEPTH_OWN_SHARE, max(int(corr_px), 1))
    except np.linalg.LinAlgError:
        return None
    return n if np.isfinite(n).all() else None


def cell_normal(px: np.ndarray, z: np.ndarray, n_face: int, intr: Intrinsics, normal: np.ndarray,
                offsets: list[float], window_px: float, iterations: int = 2) -> np.ndarray | None:
    """The unit normal of the planes (the face's, the flange's: the first ``n_face`` samples are the
    face's) through the samples' inverse depths averaged in cells ``window_px`` wide, Gauss–Newton
    from the trimmed fit's ``normal`` and ``offsets``; None if singular.

    A stereo camera's error is a disparity error: the same at every distance in inverse depth (the
    trimmed fit in millimetres weighs the far side of a tilted face as much as the near, whose
    depth is (Z_far/Z_near)² surer), and shared within a matcher's window. A cell's mean keeps its
    window's shared error and 1/m of its pixels' own (``DEPTH_OWN_SHARE`` of it), so it counts by
    1/(1 + s²/m), s that share: a cell half in a hole or on the face's edge counts about as a full
    one, where the trimmed fit counted it by its pixels. What is left correlated between neighbouring
    cells is stationary, and a plane's design varies slowly across them: the weighted fit on the
    cells' means is then nearly the generalised least-squares one (``plane_bound``'s bound), with
    no matrix larger than the unknowns' (two angles, an offset per level), for a few counts.
    """
    if len(z) < 8:
        return None
    up, vp = (px[0] - intr.cx) / intr.fx, (px[1] - intr.cy) / intr.fy
    y = 1.0 / np.asarray(z, np.float64)
    scale = float(y.sum()) / len(y)  # y.mean(): the same sum over the same count, without its wrapper
    c = int(max(window_px, 1.0))
    cu, cv = px[0] // c, px[1] // c  # (the pixels are integers already: no copy first)
    u0 = cu.min()
    key = ((cv - cv.min()) * (int(cu.max() - u0) + 1) + (cu - u0)) * 2
    key[n_face:] += 1  # the flange's cells apart from the face's
    m = np.bincount(key)
    cells = np.flatnonzero(m)  # a dense count over the samples' box, not a sort
    m = m[cells]
    bu, bv, by = (np.bincount(key, weights=x)[cells] / m for x in (up, vp, y / scale))
    blev = cells % 2
    wt = 1.0 / (1.0 + DEPTH_OWN_SHARE**2 / m)
    n_flange = int(np.count_nonzero(blev))
    present = [j for j, cells_j in ((0, len(blev) - n_flange), (1, n_flange)) if math.isfinite(offsets[j]) and cells_j]
    if 0 not in present:
        return None
    if len(present) == 1:  # no flange: its cells (none) and its column left out
        bu, bv, by, blev, wt = bu[blev == 0], bv[blev == 0], by[blev == 0], blev[blev == 0], wt[blev == 0]
    start = LevelPlane.from_normal(normal, np.array([o if math.isfinite(o) else 1.0 for o in offsets]))
    alpha, beta = start.alpha, start.beta
    w = np.asarray(start.w, np.float64)[:len(present)] / scale
    rows = np.arange(len(blev))
    A = np.zeros((len(blev), 2 + len(present)))
    for _ in range(iterations):
        # y = w_l (α u' + β v' + 1): its derivatives by α, β and the cell's level's w
        g, wl = alpha * bu + beta * bv + 1.0, w[blev]
        A[:, 0], A[:, 1], A[rows, 2 + blev] = wl * bu, wl * bv, g
        r = by - wl * g
        Aw = A * wt[:, None]
        ok, step = cv2.solve(Aw.T @ A, (Aw.T @ r)[:, None], flags=cv2.DECOMP_CHOLESKY)
        if not ok:
            return None
        step = step.ravel()
        alpha, beta, w = alpha + step[0], beta + step[1], w + step[2:]
    n = np.array([alpha, beta, 1.0])
    n /= math.sqrt(float(n @ n))
    return n if np.isfinite(n).all() else None


def _offset_sigma(Xk: np.ndarray, px: np.ndarray, keep: np.ndarray, n: np.ndarray, offset: float, cell_px: int,
                  width: int, unknowns: int = 0, centroid: np.ndarray | None = None) -> tuple[float, np.ndarray | None]:
    """(σ mm of the face's offset at its kept samples' centroid, that centroid) from the face
    samples the fit kept, Xk (3, M), and all the face samples' pixels and which the fit kept: their
    residual σ over the root of the independent cells they fill (correlated depth counts once per
    cell, as for the normal). ``unknowns`` > 0: the residuals' variance over the cells' degrees of
    freedom (``cell_dof``); NaN when they leave none. ``centroid``: Xk's, when already made."""
    m = Xk.shape[1]
    if m < 3 or not math.isfinite(offset):
        return math.nan, None
    res = n @ Xk - offset
    cells = _independent(px.compress(keep, axis=1), cell_px, width)
    if unknowns and cells <= unknowns + 1:
        return math.nan, None
    centroid = _mean_rows(Xk) if centroid is None else centroid
    if not unknowns:
        return math.sqrt(float(res @ res) / (m - 1) / max(cells, 1)), centroid
    return math.sqrt(float(res @ res) / m / (cells - unknowns)), centroid


def _mean_rows(X: np.ndarray) -> np.ndarray:
    """``X.mean(axis=1)``: the same sums over the same count (what ``mean`` computes), without its
    wrapper's cost."""
    return X.sum(axis=1) / X.shape[1]


def aim_face_plane(depth_mm: np.ndarray, intr: Intrinsics, rvec: np.ndarray, tvec: np.ndarray,
                   flange: bool = True, min_points: int = 30) -> tuple[np.ndarray, float] | None:
    """(normal, offset mm) of the face plane as ``fit_face_plane`` finds it, without its
    uncertainty and samples: for aiming a look at the circles from a rough pose. None if too few
    samples."""
    found = _fit(depth_mm, intr, rvec, tvec, min_points, 1, flange)
    return None if found is None else (found[0].normal, found[0].offsets[0])


def _fit(depth_mm: np.ndarray, intr: Intrinsics, rvec: np.ndarray, tvec: np.ndarray, min_points: int,
         cell_px: int, flange: bool) -> tuple[_PlaneFit, np.ndarray, int, float, np.ndarray, float, np.ndarray] | None:
    """The trimmed plane (the face's alone when the flange does not agree with it), with its
    samples' pixels, how many of them are on the face, the correlation's inflation, the
    samples' camera-frame points, the share of the face's samples in the image that had depth
    and each sample's group (``_GROUP_OF``)."""
    px, X, n_face, face_share, groups = _face_samples(depth_mm, intr, rvec, tvec, flange)
    N = X.shape[1]
    if N < min_points:
        return None
    width = depth_mm.shape[1]
    fit = _trimmed_plane(X, n_face, min_points)
    inflate = np.count_nonzero(fit.keep) / _independent_kept(px, fit.keep, cell_px, width)
    if flange and not _flange_agrees(fit, N - n_face, inflate):
        if n_face < min_points:  # not there, not flat or not parallel: the face alone
            return None
        alone = _trimmed_plane(X[:, :n_face], n_face, min_points)
        keep = np.zeros(N, bool)
        keep[:n_face] = alone.keep
        fit = alone._replace(keep=keep)
        inflate = np.count_nonzero(keep) / _independent_kept(px, keep, cell_px, width)
    return fit, px, n_face, inflate, X, face_share, groups


FLANGE_MIN_KEPT = 0.7
"""Share of its samples the fit must keep for the flange to count (a flat flange keeps nearly
all); fewer means it is not there or not flat."""
FLANGE_GATE_CHI2 = 13.8
"""χ² (2 degrees of freedom, 99.9 %) above which the face, fitted alone, is tilted against the
joint plane by more than its noise: the flange is then not parallel to it (a car's own panel,
a bracket) and the face alone decides. It cannot see a flange off by less than the face's
own σ (about 1° at 400 mm)."""


def _flange_agrees(fit: _PlaneFit, n_flange: int, inflate: float) -> bool:
    """Whether the flange kept enough samples and the face's own samples show no tilt against
    the joint plane: a plane fitted to their residuals, in the joint plane's axes, tilts within
    its noise. From the face's scatter alone (a 3×3), so it costs microseconds. n_flange: the
    flange's samples, the last ones of the fit's."""
    m = fit.n_face
    if not n_flange or m < 30:
        return True  # nothing to judge it by
    if np.count_nonzero(fit.keep[len(fit.keep) - n_flange:]) < FLANGE_MIN_KEPT * n_flange:
        return False
    # residual r = z·n, in-plane coordinates z·e1, z·e2, for z the face points about their centroid:
    # their moments are the face's scatter in the joint plane's axes (normal, e1, e2)
    (nn, n1, n2), (_, a11, a12), (_, _, a22) = (fit.axes.T @ fit.face_scatter @ fit.axes).tolist()
    det = a11 * a22 - a12 * a12
    if det <= 1e-12 * max(a11 * a22, 1e-300):  # the face's samples on a line: nothing to judge by
        return True
    t1, t2 = (a22 * n1 - a12 * n2) / det, (a11 * n2 - a12 * n1) / det  # its tilt against the joint plane (rad)
    # its residual variance, widened for correlated depth as the joint fit's is (``inflate``)
    s2 = max(nn - (t1 * n1 + t2 * n2), 0.0) / (m - 3) * inflate
    return s2 <= 0 or (t1 * (a11 * t1 + a12 * t2) + t2 * (a12 * t1 + a22 * t2)) / s2 <= FLANGE_GATE_CHI2


def _face_samples(depth_mm: np.ndarray, intr: Intrinsics, rvec: np.ndarray, tvec: np.ndarray,
                  flange: bool = True) -> tuple[np.ndarray, np.ndarray, int, float, np.ndarray]:
    """(pixels (2, N): u, v; camera-frame points (3, N) mm; how many of them, the first ones, are on
    the face; the share of the face's samples in the image that have depth; each one's group,
    ``_GROUP_OF``) of the valid depth where the pose puts the face points (and the flange's, after them).

    Rows, not points: each step is then one long vector operation (the same arithmetic per point),
    each on a row and a scalar (numpy's fast path: broadcasting u and v as one (2, N) array against
    a column costs more than the two rows apart). As unsigned integers a negative pixel lies past
    the image's far edge, so one comparison a coordinate tests both of its edges.
    """
    u, v, _ = to_pixels(_SAMPLES_T if flange else _FACE_T, rvec, tvec, intr)
    pu, pv = np.rint(u, out=u).astype(np.intp), np.rint(v, out=v).astype(np.intp)  # (u, v: to_pixels' own)
    img_h, img_w = depth_mm.shape
    on = np.flatnonzero((pu.view(np.uintp) < img_w) & (pv.view(np.uintp) < img_h))  # on the image, by index
    pu, pv = pu.take(on), pv.take(on)
    z = depth_at(depth_mm, pv, pu).astype(np.float64)
    good = np.flatnonzero(valid_depth(z))
    n_on = int(np.searchsorted(on, len(FACE_POINTS_MM)))  # ``on`` ascends: how many face points are on it
    n_face = int(np.searchsorted(good, n_on))
    groups = _GROUP_OF.take(on.take(good))
    pu, pv, z = pu.take(good), pv.take(good), z.take(good)
    X = np.empty((3, len(z)))
    X[0] = (pu - intr.cx) * (z / intr.fx)
    X[1] = (pv - intr.cy) * (z / intr.fy)
    X[2] = z
    return np.stack([pu, pv]), X, n_face, n_face / n_on if n_on else 0.0, groups


_UPPER = np.triu_indices(3)
"""The six distinct entries of a symmetric 3×3 (row, column): the order of a fit's products."""


class _PlaneFit(NamedTuple):
    normal: np.ndarray
    offsets: list[float]
    """By level (face, flange); NaN for a level without points."""
    eigenvalues: np.ndarray
    """Of the scatter about the levels' centroids, ascending."""
    axes: np.ndarray
    """Its eigenvectors as columns: ± the normal (not turned towards the camera), then the in-plane axes."""
    sigma: float
    """Residual σ (mm)."""
    keep: np.ndarray
    face_scatter: np.ndarray
    """3×3 scatter of the kept face points about their centroid."""
    n_face: int


def _trimmed_plane(X: np.ndarray, n_face: int, min_points: int) -> _PlaneFit:
    """Parallel planes through the face's points (the first ``n_face`` of X, (3, N)) and the
    flange's (the rest), one normal and an offset each, refitted up to three times on the points
    within 2.5 σ (at least 0.5 mm)."""
    N = X.shape[1]
    ref = X[:, N // 2].copy()  # centred on any of the points, the sums lose nothing to the 200–600 mm distance
    # one row per quantity a fit sums, one column per point: its coordinates, their products and
    # a one; a level's sums over any subset of its points are then one matrix–vector product
    F = np.empty((10, N))
    Xt = F[0:3]  # the centred points, written where the sums read them (no copy)
    np.subtract(X, ref[:, None], out=Xt)
    # the products in _UPPER's order (xx xy xz, yy yz, zz), each a row times rows, not gathered
    np.multiply(Xt[0], Xt, out=F[3:6])
    np.multiply(Xt[1], Xt[1:], out=F[6:8])
    np.multiply(Xt[2], Xt[2], out=F[8])
    F[9] = 1.0
    keep = np.ones(N, bool)
    s = np.empty((2, 10))  # by level: face, flange
    for _ in range(3):
        kf = keep.astype(np.float64)
        np.matmul(F[:, :n_face], kf[:n_face], out=s[0])
        np.matmul(F[:, n_face:], kf[n_face:], out=s[1])
        m = s[:, 9]
        cl, C = _level_scatters(s.tolist())
        _, vals, vecs = cv2.eigen(C[0] + C[1])  # descending, as rows: the smallest axis is the normal
        n = vecs[2]
        off = cl @ n
        res = n @ Xt
        res[:n_face] -= off[0]
        res[n_face:] -= off[1]
        rk = res.compress(keep)  # (res[keep]'s values, without the boolean index's cost)
        sigma = math.sqrt(float(rk @ rk) / len(rk))
        new = np.abs(res) < max(2.5 * sigma, 0.5)
        n_new = int(np.count_nonzero(new))
        if n_new < min_points or (n_new == len(rk) and not (new ^ keep).any()):
            break
        keep = new
    if n[2] < 0:
        n = -n
    offsets = [float(n @ (cl[j] + ref)) if m[j] > 0 else math.nan for j in (0, 1)]
    return _PlaneFit(n, offsets, vals.ravel()[::-1], vecs[::-1].T, sigma, keep, C[0], int(m[0]))


def _level_scatters(sums: list[list[float]]) -> tuple[np.ndarray, np.ndarray]:
    """(each level's centroid (2, 3), its scatter about it (2, 3, 3)) from a fit's sums by level
    (``_trimmed_plane``'s rows: coordinates, products in ``_UPPER``'s order, count). Twenty numbers
    in Python floats: the same IEEE operations, element by element, as broadcasting them would be
    (the same bits), without its per-call cost, on each of every fit's rounds."""
    out_c, out_s = [], []
    for x, y, z, xx, xy, xz, yy, yz, zz, m in sums:
        m = max(m, 1.0)
        cx, cy, cz = x / m, y / m, z / m
        out_c.append([cx, cy, cz])
        out_s.append([[xx - x * cx, xy - x * cy, xz - x * cz], [xy - y * cx, yy - y * cy, yz - y * cz],
                      [xz - z * cx, yz - z * cy, zz - z * cz]])
    return np.array(out_c), np.array(out_s)


def _independent_kept(px: np.ndarray, keep: np.ndarray, cell: int, width: int) -> int:
    """``_independent`` of the pixels ``keep`` selects; with cells of one pixel, just how many
    (without gathering them)."""
    return int(np.count_nonzero(keep)) if cell <= 1 else _independent(px.compress(keep, axis=1), cell, width)


def _independent(px: np.ndarray, cell: int, width: int) -> int:
    """How many cell × cell blocks the pixels ((2, N): u, v, of an image ``width`` wide) fall in:
    the independent samples among them.

    The kept samples' pixels are picked with ``compress``, not ``px[:, keep]``: numpy's boolean
    index beside a slice costs several times more, and gives the same values (laid out
    otherwise, which only element by element arithmetic like this may ignore: a product or a sum
    over the points is taken on ``X[:, keep]``'s own layout, as it always was)."""
    if cell <= 1:
        return px.shape[1]
    idx = (px[1] // cell) * (width // cell + 1) + px[0] // cell
    seen = np.zeros(int(idx.max()) + 1, bool)
    seen[idx] = True
    return int(np.count_nonzero(seen))


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of two 3-vectors: np.cross's formula without its general-purpose overhead (called per frame)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def align_normal(R: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """The rotation closest to R whose z axis is ``normal``: R rotated by the smallest angle."""
    z = R[:, 2]
    v = cross3(z, normal)
    s, c = math.sqrt(float(v @ v)), float(z @ normal)
    if s < 1e-12:
        return R
    return cv2.Rodrigues(v * (math.atan2(s, c) / s))[0] @ R  # about z × normal, by the angle between them


def tilt_sigma(R: np.ndarray, rot_cov: np.ndarray) -> float:
    """σ (rad) of a pose's normal direction from the 3×3 covariance of its rotation vector."""
    n = R[:, 2]
    # trace(P C P) / 2 with P = I − nnᵀ the projection off the normal: (trace C − nᵀCn) / 2 for a unit n
    return math.sqrt(max((float(np.trace(rot_cov)) - float(n @ rot_cov @ n)) / 2.0, 0.0))


def measurement_noise(plane: FacePlane, B: np.ndarray, t: np.ndarray, sigma_floor_rad: float,
                      sigma_distance_mm: float, from_fit: bool) -> np.ndarray:
    """3×3 covariance of the plane's measurement (tilt along the tangent axes B, distance).

    The offset is measured where the face's samples are centred (c), the distance wanted at the
    socket's origin t: an error δn of the normal moves it by δn·(c − t), some 20 mm of lever, so
    the distance's variance gains the normal's along it and shares its covariance with the tilt.
    """
    # the normal's covariance is plane.normal_cov + floor² (I − n nᵀ); B ⟂ n, so the floor's part is
    # floor² I on the tangent axes (written out: building the 3×3 costs more than the rest)
    f2, C = sigma_floor_rad**2, plane.normal_cov
    Rm = np.empty((3, 3))
    Rm[:2, :2] = B.T @ (C @ B)
    Rm[0, 0] += f2
    Rm[1, 1] += f2
    if from_fit and math.isfinite(plane.offset_sigma_mm) and plane.face_centroid_mm is not None:
        lever = plane.face_centroid_mm - t
        Cl = C @ lever
        Rm[:2, 2] = Rm[2, :2] = B.T @ Cl + f2 * (B.T @ lever)
        along = float(plane.normal @ lever)
        Rm[2, 2] = plane.offset_sigma_mm**2 + float(lever @ Cl) + f2 * (float(lever @ lever) - along * along)
    else:
        Rm[:2, 2] = Rm[2, :2] = 0.0
        Rm[2, 2] = sigma_distance_mm**2
    return Rm


@dataclass(frozen=True)
class PlaneUpdate:
    rvec: np.ndarray
    tvec: np.ndarray
    covariance: np.ndarray
    """6×6 covariance of (rvec, t_mm) after the update."""
    tilt_gap_deg: float
    """Angle between PnP's normal and the plane's before the update."""
    distance_gap_mm: float
    """The plane's offset minus PnP's, along the plane's normal, before the update."""
    distance_used: bool
    """False when the distances disagreed beyond their noise and only the tilt was fused."""
    information: np.ndarray | None = None
    """P⁻¹ (x − x₀) = Hᵀ S⁻¹ r of the last step: the move in PnP's covariance's inverse metric,
    which a state folded into that covariance (``fuse.edge_depth_moved``) is moved by."""
    distance_gated: bool = False
    """The distance was left out by the gate: it and PnP's differ by more than ``gate_sigma`` of
    their combined σ (one of the two is wrong)."""


def tangent_basis(n: np.ndarray) -> np.ndarray:
    """(3, 2) orthonormal in-plane axes e1, e2 = n × e1 of the plane with unit normal n."""
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = a - n * float(n @ a)
    e1 /= math.sqrt(float(e1 @ e1))
    B = np.empty((3, 2))
    B[:, 0], B[:, 1] = e1, cross3(n, e1)
    return B


def update_with_plane(rvec: np.ndarray, tvec: np.ndarray, cov: np.ndarray, plane: FacePlane, sigma_floor_rad: float,
                      sigma_distance_mm: float, gate_sigma: float = 3.0,
                      distance_from_fit: bool = False, keep_roll: bool = False) -> PlaneUpdate:
    """PnP's pose corrected by the face plane as a measurement (an iterated Kalman update).

    The plane measures two things of the pose: the direction of its z axis (2 degrees of
    freedom) and the distance of its origin along that axis. PnP's tilt and distance errors
    are correlated (a slightly tilted pattern a little nearer looks nearly the same), so
    the update goes through PnP's full covariance: correcting the tilt also corrects the
    distance and the sideways position that went wrong with it, which fusing the normal
    alone and re-fitting the translation does not. A distance farther from PnP's than
    ``gate_sigma`` times their combined σ (glare, a bore in the samples) is left out and
    only the tilt is used. ``sigma_distance_mm`` 0: the tilt only. ``sigma_floor_rad`` is
    added (in quadrature) to the plane's own σ of the normal, for what the fit cannot see
    (a face that is not quite flat, depth that is biased near edges).

    ``distance_from_fit``: the distance's σ is the frame's own (``measurement_noise``: the face
    samples' residuals, and the normal's error times the lever from where they are centred to
    the socket's origin, correlated with the tilt's), ``sigma_distance_mm`` only when the fit
    has none. Depth noise grows with the square of the distance, so one σ fits no frame.

    ``keep_roll``: the turn about the socket's axis stays PnP's. The plane does not see it; the
    update would move it only through PnP's covariance, whose coupling of roll to tilt holds for
    independent centre errors, not for what moves them all alike (the rims' edge depth, light
    from one side), and in the dark that moved the roll more wrong than right.
    """
    B = tangent_basis(plane.normal)
    Bt = B.T

    def h_and_jacobian(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(normal's tangent components, distance along the plane's normal) and its 3×6 Jacobian."""
        R, dR = cv2.Rodrigues(x[:3].reshape(3, 1))  # dR: (3, 9), d(R row-major)/d(rvec)
        H = np.zeros((3, 6))
        H[:2, :3] = Bt @ dR[:, 2::3].T  # R[:, 2] is entries 2, 5, 8
        H[2, 3:] = plane.normal
        h = np.empty(3)
        h[:2], h[2] = Bt @ R[:, 2], plane.normal @ x[3:]
        return h, H

    z = np.array([0.0, 0.0, plane.offset_mm])
    x0 = np.concatenate([np.ravel(rvec), np.ravel(tvec)]).astype(np.float64)
    P = np.asarray(cov, np.float64)
    if not np.isfinite(P).all():  # PnP could not say (a singular Jacobian): a vague prior, the plane decides
        P = np.diag([1.0] * 3 + [1e4] * 3)
    h0, H0 = h_and_jacobian(x0)
    r0 = z - h0
    Rm = measurement_noise(plane, B, x0[3:], sigma_floor_rad, sigma_distance_mm, distance_from_fit)
    if distance_from_fit and not math.isfinite(plane.offset_sigma_mm):
        sigma_distance_mm = 0.0  # no face samples: the flange's offset is no distance
    use = 2  # the measurement's first rows used: the tilt, and the distance if it passes the gate
    gated = False
    if sigma_distance_mm > 0:
        gated = not abs(r0[2]) <= gate_sigma * math.sqrt(float(H0[2] @ P @ H0[2]) + Rm[2, 2])
        use = 2 if gated else 3
    Rm = Rm[:use, :use]
    x, hx, Hx = x0, h0, H0
    for step in range(3):  # iterated: relinearised at the estimate (the tilt can move by degrees)
        H = Hx[:use]
        r = (z - hx)[:use] - H @ (x0 - x)
        Sinv = cv2.invert(H @ P @ H.T + Rm)[1]  # 2×2 or 3×3: OpenCV inverts these in closed form
        K = P @ H.T @ Sinv
        x_new = x0 + K @ r
        done = float(np.abs(x_new - x).max()) < 1e-9
        x = x_new
        if done or step == 2:  # (after the last step no linearisation is read)
            break
        hx, Hx = h_and_jacobian(x)
    P_new = (np.eye(6) - K @ H) @ P
    if keep_roll:  # the fused normal, reached from PnP's rotation by the least turn: PnP's roll
        R0, R1 = cv2.Rodrigues(x0[:3].reshape(3, 1))[0], cv2.Rodrigues(x[:3].reshape(3, 1))[0]
        x = np.concatenate([cv2.Rodrigues(align_normal(R0, R1[:, 2]))[0].ravel(), x[3:]])
    tilt = math.degrees(math.asin(min(1.0, math.hypot(h0[0], h0[1]))))  # PnP's normal off the plane's
    info = H.T @ (Sinv @ r)
    return PlaneUpdate(x[:3], x[3:], 0.5 * (P_new + P_new.T), tilt, float(r0[2]), use == 3, info, gated)
