"""Whether a pose no face plane checks predicts the shape its large rims show in the image.

A pose fixed by its centres alone can fit them to a fraction of a pixel and still be tens of
degrees off: rims misread alike (a DC pin's ring found above the pin, every centre 2 px the same
way) move the centres as the wrong tilt would. The centres say nothing of a rim's shape, yet the
shape is the tilt's own record: a circle of the face seen at θ from its axis is an ellipse of axis
ratio ≈ cos θ, its minor axis along the tilt. The edge fits of ``measure`` take the shape from the
pose (only centre and scale are fitted), so they cannot tell; here each large rim's edge points are
found again along rays cast from a circle, with a window as wide as the shapes a face seen up to
``MAX_VIEW_DEG`` can take, the ellipse fitted to them freely (centre, scale and shape), and its
shape compared with the one the pose predicts, in their two σ together (the fit's from its
residuals, the prediction's from the pose's covariance), at the false-alarm rate of a right pose.

What it cannot tell: IPPE's mirrored pose, the planar ambiguity's other tilt, turns the face as far
from the line of sight the other way and so predicts nearly the same ellipses (a mirror 53° off can
predict the shroud's shape within 0.02 of the truth's); the mirror tests in
``trust._pnp_alone_doubts`` and ``mirror`` (without DC pins no bore confirms) are for that one. Nor
a roll about the face's axis, which leaves every shape as it is.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from ..edges import WINDOW_BASE_PX, edge_offsets, ray_planes
from ..model import CIRCLES, RIM_CHAMFER_RANGE_MM, circle_points_mm
from .sigma import EDGE_GAIN
from .state import Look

SHAPE_RIMS = (10, 1, 2)
"""The rims whose shape is tested: the J1772 shroud and the DC bores, the largest in the image
(a rim's shape σ falls with its size; the sleeves' few pixels hold little of it)."""
MAX_VIEW_DEG = 60.0
"""The widest view of the face the rays' window covers (axis ratio cos 60° = 0.5)."""
MIN_RADIUS_PX = 8.0
"""A rim smaller than this (geometric-mean radius) is not tested: too few pixels for its shape."""
MIN_POINTS = 12
"""Fewest edge points kept for a rim's free fit (five unknowns, and the trimming's own margin)."""
N_RAYS = 96
"""Rays round each rim: twice ``measure``'s 48, so the shroud's free arcs between the sleeves hold
enough points for five unknowns (their σ counts the rays' closer spacing: ``_ellipse_fit``)."""
N_SAMPLES = 25
"""Samples along each ray of the wide first pass (its window is some 0.4 radius either side)."""
FINE_WINDOW = 0.1
"""The narrow passes search ±(1.5 px + this × minor axis) round the last pass's free fit."""
FINE_PASSES = 3
SETTLED_PX = 0.25
"""The narrow passes go on until the fit's centre moves less than this (a fit still moving has
edges of more than one contour in its window)."""
UNUSED_RIMS = (1, 2)
"""The rims looked for from the pose's prediction when PnP did not use them: the DC bores, clear of
other rims (the shroud's free arcs, between its sleeves, are too short for a search this wide)."""
TRIM_SIGMAS = 3.0
"""Edge points farther than this many robust σ from the free fit are dropped (a neighbour's edge)."""


def doubts(look: Look, rvec: np.ndarray, tvec: np.ndarray, alpha: float) -> list[str]:
    """Why the large rims' image shapes contradict the pose: their free fits' shapes and the
    pose's predicted ones differ beyond the 1 − alpha quantile of χ² (2 per rim PnP used, 4 per DC
    bore it did not: ``_rim_test``)."""
    tests = [t for cid in SHAPE_RIMS if (t := _rim_test(look, cid, rvec, tvec)) is not None]
    if not tests:
        return []
    from .trust import chi2_quantile  # (trust imports this module)
    chi = sum(t[1] for t in tests)
    limit = chi2_quantile(1.0 - alpha, sum(t[4] for t in tests))
    if chi <= limit:
        return []
    what = ", ".join(f"{cid}: axis ratio {r_fit:.2f} seen vs {r_pred:.2f}" for cid, _, r_fit, r_pred, _ in tests)
    return [f"the rims' shapes contradict the pose ({what}; χ² {chi:.0f} > {limit:.0f})"]


def _rim_test(look: Look, cid: int, rvec: np.ndarray, tvec: np.ndarray
              ) -> tuple[int, float, float, float, int] | None:
    """(cid, χ² of the gap, fitted and predicted axis ratio, its degrees of freedom), or None: not
    measurable.

    A rim PnP used is tested on its shape alone (its centre is in PnP's χ² already); a DC bore it
    did not use (no edge where the pose put it) is looked for from the pose's prediction, and its
    centre is tested too: what the pose did not fit is the evidence it has not yet met."""
    tr = look.tr
    if tr.crop is None or look.covariance is None:
        return None
    pred, cov_pred = _predicted(look, cid, rvec, tvec)
    idx = tr.circles.get(cid)
    if idx is not None:
        fit = tr.fits[idx]
        if fit.center is None or fit.axes is None:
            return None
        c0, r0, used = np.asarray(fit.center, float), math.sqrt(fit.axes[0] * fit.axes[1]), [3, 4]
    elif cid in UNUSED_RIMS:
        c0, r0, used = pred[:2], float(pred[2]), [0, 1, 3, 4]
    else:
        return None
    if r0 < MIN_RADIUS_PX:
        return None
    image = look.scene.edge_image(tr)
    origin = (int(tr.crop.x1), int(tr.crop.y1))
    free = _free_fit(image, origin, c0, r0, _sleeve_discs(look, cid, rvec, tvec, r0))
    if free is None:
        return None
    x, cov = free
    px_per_mm = float(x[2]) / CIRCLES[cid].radius_mm
    floor = np.array([1.0, 1.0, 0.0, 1.0, 1.0]) * _chamfer_sigma(cid, look.p.no_plane_sigma_chamfer)
    floor[:2] *= 0.5 * px_per_mm * CIRCLES[cid].radius_mm  # the centre's: fraction·chamfer in px
    cov = cov + np.diag(floor**2)
    gap = (x - pred)[used]
    try:
        chi = float(gap @ np.linalg.solve((cov + cov_pred)[np.ix_(used, used)], gap))
    except np.linalg.LinAlgError:
        return None
    return cid, chi, _ratio(x[3:5]), _ratio(pred[3:5]), len(used)


def _chamfer_sigma(cid: int, fraction: float) -> float:
    """σ of each shape component from where on its rounded rim the edge is seen (``sigma.of_chamfer``'s
    model: anywhere across ``fraction`` of the rounding's radius, differently round the rim, as the
    light meets it). A radial offset δ·cos 2φ round a rim of radius r moves the shape by 2δ/r: so
    2·fraction·rounding/radius, whatever the distance. The rounding is taken at the widest real
    makes have (``model.RIM_CHAMFER_RANGE_MM``), not the nominal: a rim's shape is what this test
    reads, and a wide rounding lit from one side bends it (chamfer2's DC bores under glare)."""
    if cid not in SHAPE_RIMS:
        return 0.0
    return 2.0 * fraction * RIM_CHAMFER_RANGE_MM[1] / CIRCLES[cid].radius_mm


def _sleeve_discs(look: Look, cid: int, rvec: np.ndarray, tvec: np.ndarray, r0: float) -> np.ndarray | None:
    """(k, 3) discs (u, v, r px) round the sleeves the shroud's rays must not start in (as
    ``measure`` excludes them: a sleeve's tube wall and clearance); None for a DC bore."""
    from .measure import SLEEVE_CLEARANCE_MM, SLEEVES
    if cid != 10:
        return None
    px_per_mm = r0 / CIRCLES[10].radius_mm
    obj = np.array([(*CIRCLES[c].center_mm, 0.0) for c in SLEEVES])
    uv = _project(look, obj, rvec, tvec)
    radii = [(CIRCLES[c].radius_mm + SLEEVE_CLEARANCE_MM[CIRCLES[c].size]) * px_per_mm for c in SLEEVES]
    return np.column_stack([uv, radii])


def _free_fit(image: np.ndarray, origin: tuple[int, int], c0: np.ndarray, r0: float,
              discs: np.ndarray | None) -> tuple[np.ndarray, np.ndarray] | None:
    """The rim's free fit (cx, cy, scale, e1, e2) to its edge points and its 5×5 covariance: rays
    from the circle of radius r0 with a window covering every ellipse of that size up to
    ``MAX_VIEW_DEG``, then again from each fit with a narrow window until its centre settles
    (``SETTLED_PX``, at most ``FINE_PASSES``); None: too few points, or never settled."""
    k = math.sqrt(math.cos(math.radians(MAX_VIEW_DEG)))
    wide = WINDOW_BASE_PX + r0 * (1.0 / k - 1.0)
    x = _fit_rays(image, origin, c0, (r0, r0), 0.0, wide, N_SAMPLES, discs)
    for _ in range(FINE_PASSES):
        if x is None:
            return None
        (c, axes, ang), params, _ = x
        x = _fit_rays(image, origin, c, axes, ang, WINDOW_BASE_PX + FINE_WINDOW * min(axes), 13, discs)
        if x is not None and float(np.hypot(*(x[1][:2] - params[:2]))) < SETTLED_PX:
            return x[1], x[2]
    return None


def _fit_rays(image: np.ndarray, origin: tuple[int, int], c: np.ndarray, axes: tuple[float, float], ang: float,
              half_window: float, n_samples: int, discs: np.ndarray | None):
    """Edge points along rays from an ellipse, fitted freely: ((centre, semi-axes, angle), shape,
    its covariance), or None."""
    P, N, _ = ray_planes(np.asarray(c, float)[None], np.asarray(axes, float)[None], np.array([float(ang)]), N_RAYS)
    s, ok = edge_offsets(image, origin, P, N, np.array([half_window]), np.array([1.0]), n_samples, 3.0)
    ok = ok[0]
    if discs is not None and len(discs):
        ok &= ~_crosses(P[:, 0], N[:, 0], half_window, discs)
    pts = (P[:, 0] + s[0] * N[:, 0]).T[ok]
    if len(pts) < MIN_POINTS:
        return None
    return _trimmed_ellipse(pts)


def _crosses(P: np.ndarray, N: np.ndarray, half_window: float, discs: np.ndarray) -> np.ndarray:
    """(rays,) which rays start inside a disc (P, N as (2, rays)), as ``edges.measure_centres``
    excludes them: a sleeve's edge caught at a free arc's end is trimmed as any stray edge."""
    dx, dy = P[0][:, None] - discs[:, 0], P[1][:, None] - discs[:, 1]
    return (dx * dx + dy * dy < discs[:, 2] ** 2).any(axis=1)


def _trimmed_ellipse(pts: np.ndarray):
    """``_ellipse_fit`` of the points, again without those beyond ``TRIM_SIGMAS`` robust σ."""
    x = _ellipse_fit(pts)
    if x is None:
        return None
    res = _residuals(x[0], pts)
    spread = 1.4826 * float(np.median(np.abs(res - np.median(res))))
    keep = np.abs(res) <= TRIM_SIGMAS * max(spread, 0.05)
    if keep.sum() < MIN_POINTS:
        return None
    if not keep.all():
        x = _ellipse_fit(pts[keep], x[0])
        if x is None:
            return None
    params, cov = x
    return _as_ellipse(params), params, cov


def _shape_matrix(e1: float, e2: float) -> np.ndarray:
    """The determinant-one quadratic form of the shape (e1, e2): (0, 0) a circle, |e| the
    ellipticity (a² − b²)/(a² + b²), its direction twice the minor axis's angle."""
    return np.array([[1.0 + e1, e2], [e2, 1.0 - e1]]) / math.sqrt(max(1.0 - e1 * e1 - e2 * e2, 1e-12))


def _residuals(params: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Each point's distance from the ellipse (cx, cy, scale, e1, e2) in its own scaled metric
    (px for a circle, to first order a radial distance)."""
    d = pts - params[:2]
    A = _shape_matrix(params[3], params[4])
    q = np.einsum("ni,ij,nj->n", d, A, d)
    return np.sqrt(np.maximum(q, 0.0)) - params[2]


def _ellipse_fit(pts: np.ndarray, start: np.ndarray | None = None):
    """Gauss-Newton of ``_residuals`` over (cx, cy, scale, e1, e2): (params, covariance from the
    residuals' scatter, scaled by ``sigma.EDGE_GAIN`` for the rays' shared smoothing at 48 rays and
    by √(``N_RAYS``/48) for these rays' closer spacing), or None."""
    x = np.array([*pts.mean(axis=0), float(np.mean(np.hypot(*(pts - pts.mean(axis=0)).T))), 0.0, 0.0]) \
        if start is None else np.array(start, float)
    for _ in range(12):
        r, J = _residuals_jacobian(x, pts)
        try:
            step = np.linalg.lstsq(J, -r, rcond=None)[0]
        except np.linalg.LinAlgError:
            return None
        x = x + step
        if float(x[3:5] @ x[3:5]) >= 0.98:
            return None
        if float(np.max(np.abs(step))) < 1e-7:
            break
    r = _residuals(x, pts)
    dof = max(len(pts) - 5, 1)
    s2 = float(r @ r) / dof
    try:
        cov = EDGE_GAIN**2 * (N_RAYS / 48) * s2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return None
    return x, cov


def _residuals_jacobian(x: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``_residuals`` and their (n, 5) derivatives by (cx, cy, scale, e1, e2), analytic: with
    k = 1/√(1 − |e|²) and m = dᵀ[[1+e1, e2], [e2, 1−e1]]d, the form is q = k·m and the residual √q − s."""
    d = pts - x[:2]
    e1, e2 = float(x[3]), float(x[4])
    k = 1.0 / math.sqrt(max(1.0 - e1 * e1 - e2 * e2, 1e-12))
    dx, dy = d[:, 0], d[:, 1]
    Ad = np.column_stack([(1.0 + e1) * dx + e2 * dy, e2 * dx + (1.0 - e1) * dy])
    m = dx * Ad[:, 0] + dy * Ad[:, 1]
    root = np.sqrt(np.maximum(k * m, 1e-24))
    J = np.empty((len(pts), 5))
    J[:, :2] = -(k * Ad) / root[:, None]
    J[:, 2] = -1.0
    k3m = k**3 * m
    J[:, 3] = (k * (dx * dx - dy * dy) + k3m * e1) / (2.0 * root)
    J[:, 4] = (k * 2.0 * dx * dy + k3m * e2) / (2.0 * root)
    return root - x[2], J


def _as_ellipse(params: np.ndarray) -> tuple[np.ndarray, tuple[float, float], float]:
    """(centre, semi-axes, angle deg of the first axis) of the fit's parameters, for ``ray_planes``."""
    A = _shape_matrix(params[3], params[4])
    w, V = np.linalg.eigh(A)  # ascending: the first the major axis
    a, b = params[2] / math.sqrt(w[0]), params[2] / math.sqrt(w[1])
    return params[:2].copy(), (float(a), float(b)), float(np.degrees(math.atan2(V[1, 0], V[0, 0])))


def _ratio(e: np.ndarray) -> float:
    """The minor over the major axis of the shape (e1, e2)."""
    m = min(float(np.hypot(*e)), 0.999)
    return math.sqrt((1.0 - m) / (1.0 + m))


def _predicted(look: Look, cid: int, rvec: np.ndarray, tvec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ellipse (cx, cy, scale, e1, e2) the pose gives the rim's image, and its 5×5 covariance
    from the pose's (rvec, t_mm) covariance, by central differences."""
    obj = circle_points_mm(cid, 48)
    base = np.concatenate([np.ravel(rvec), np.ravel(tvec)]).astype(np.float64)

    def ellipse(x: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
        uv = _project(look, obj, x[:3], x[3:])
        fit = _ellipse_fit(uv, start)
        return np.array([*uv.mean(axis=0), 0.0, 0.0, 0.0]) if fit is None else fit[0]

    x0 = ellipse(base)
    J = np.empty((5, 6))
    for j in range(6):
        h = np.zeros(6)
        h[j] = 1e-4 if j < 3 else 1e-2
        J[:, j] = (ellipse(base + h, x0) - ellipse(base - h, x0)) / (2 * h[j])  # (a step away: from x0)
    return x0, J @ np.asarray(look.covariance, float) @ J.T


def _project(look: Look, obj: np.ndarray, rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    intr = look.frame.intrinsics
    uv, _ = cv2.projectPoints(np.asarray(obj, np.float64).reshape(-1, 1, 3), np.ravel(rvec).astype(np.float64),
                              np.ravel(tvec).astype(np.float64), intr.K, intr.dist_array)
    return uv.reshape(-1, 2)
