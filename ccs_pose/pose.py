"""Socket pose from the classified circle centres (thesis §4.6, Listing A.5).

Correspondences: circle centres → the eight PnP centres of ``model.CENTRES_MM``
(DC bores from the outer rim, else the concentric pin). The thesis's solver is
OpenCV's iterative (Levenberg–Marquardt) PnP started from a translation guessed from
the detector's box and the depth map, with zero rotation.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from .frame import Intrinsics, Rectangles
from .geometry import R_from_rvec, robot_from_pose
from .model import CENTRE_SOURCES, CENTRES_MM
from .trace import EllipseFit, Pose


def correspondences(circles: dict[int, int], fits: list[EllipseFit]) -> tuple[list[int], np.ndarray, np.ndarray]:
    """(centre indices, (N, 2) image points, (N, 3) object points) from classified circles."""
    ids, uv = [], []
    for k, sources in enumerate(CENTRE_SOURCES):
        for cid in sources:
            if cid in circles:
                ids.append(k)
                uv.append(fits[circles[cid]].center)
                break
    return ids, np.asarray(uv, dtype=np.float64).reshape(-1, 2), CENTRES_MM[ids].reshape(-1, 3)


def initial_translation(rects: Rectangles, z_mm: float, intr: Intrinsics) -> np.ndarray:
    """The detector's estimate of the socket centre: the upper box centre back-projected at the mean depth.

    The upper box is centred on the J1772 part, whose centre is the socket origin's
    neighbourhood (circle 10 at y = -1.76 mm).
    """
    assert rects.upper is not None
    u, v = rects.upper.center
    return np.array([(u - intr.cx) / intr.fx * z_mm, (v - intr.cy) / intr.fy * z_mm, z_mm])


def solve_iterative(image_pts: np.ndarray, object_pts: np.ndarray, intr: Intrinsics,
                    t0: np.ndarray | None) -> tuple[np.ndarray, np.ndarray] | None:
    """cv2.solvePnP(SOLVEPNP_ITERATIVE), from (0, t0) when a guess is given.

    None when it fails — including the cases OpenCV reports as success although nothing
    was solved: non-finite input, object points that do not span a plane (it then hands
    back the initial guess), or a socket behind the camera.
    """
    if not (np.all(np.isfinite(image_pts)) and np.all(np.isfinite(object_pts))) or len(image_pts) < 4:
        return None
    spread = object_pts - object_pts.mean(axis=0)
    if np.linalg.matrix_rank(spread, tol=1e-6) < 2:
        return None
    K, dist = intr.K, intr.dist_array
    obj, img = object_pts.reshape(-1, 1, 3).astype(np.float64), image_pts.reshape(-1, 1, 2).astype(np.float64)
    try:
        if t0 is None:
            ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
        else:
            rvec, tvec = np.zeros((3, 1)), np.asarray(t0, dtype=np.float64).reshape(3, 1).copy()
            ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, rvec, tvec, True, flags=cv2.SOLVEPNP_ITERATIVE)
    except cv2.error:
        return None
    if not ok or not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))) or tvec[2, 0] <= 0:
        return None
    return rvec.ravel(), tvec.ravel()


def reprojection(object_pts: np.ndarray, rvec: np.ndarray, tvec: np.ndarray, intr: Intrinsics) -> np.ndarray:
    pts, _ = cv2.projectPoints(object_pts.reshape(-1, 1, 3), rvec.reshape(3, 1), tvec.reshape(3, 1),
                               intr.K, intr.dist_array)
    return pts.reshape(-1, 2)


def make_pose(rvec: np.ndarray, tvec: np.ndarray, image_pts: np.ndarray, object_pts: np.ndarray,
              intr: Intrinsics, covariance: np.ndarray | None = None) -> tuple[Pose, np.ndarray]:
    """Pose with its robot-frame form and RMS reprojection error; also the reprojected points."""
    proj = reprojection(object_pts, rvec, tvec, intr)
    # √(mean of the squared distances): the same sums and division as np.mean's, without its wrappers
    rms = math.sqrt(float(((proj - image_pts) ** 2).sum(axis=1).sum()) / len(proj)) if len(proj) else 0.0
    R = R_from_rvec(rvec)
    return Pose(R=R, t_mm=np.asarray(tvec, dtype=np.float64), reprojection_px=rms,
                robot=robot_from_pose(R, tvec), covariance=covariance), proj


# --------------------------------------------------------------------------- robust method
def solve_ippe(image_pts: np.ndarray, object_pts: np.ndarray,
               intr: Intrinsics) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Both IPPE solutions of the planar PnP (Collins & Bartoli 2014), best first: (rvec, t_mm, RMS px)."""
    if len(image_pts) < 4 or not np.all(np.isfinite(image_pts)):
        return []
    try:
        n, rvecs, tvecs, errs = cv2.solvePnPGeneric(object_pts.reshape(-1, 1, 3).astype(np.float64),
                                                    image_pts.reshape(-1, 1, 2).astype(np.float64),
                                                    intr.K, intr.dist_array, flags=cv2.SOLVEPNP_IPPE)
    except cv2.error:
        return []
    sols = [(np.asarray(r).ravel(), np.asarray(t).ravel(), float(np.ravel(e)[0]))
            for r, t, e in zip(rvecs, tvecs, np.asarray(errs).reshape(-1)) if np.ravel(t)[2] > 0]
    return sorted(sols, key=lambda s: s[2])


def refine_lm(image_pts: np.ndarray, object_pts: np.ndarray, intr: Intrinsics, rvec: np.ndarray,
              tvec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg–Marquardt refinement of the reprojection error from a given pose."""
    r, t = rvec.reshape(3, 1).copy(), np.asarray(tvec, float).reshape(3, 1).copy()
    r, t = cv2.solvePnPRefineLM(object_pts.reshape(-1, 1, 3).astype(np.float64),
                                image_pts.reshape(-1, 1, 2).astype(np.float64), intr.K, intr.dist_array, r, t)
    return r.ravel(), t.ravel()


def gauss_newton(image_pts: np.ndarray, object_pts: np.ndarray, intr: Intrinsics, rvec: np.ndarray,
                 tvec: np.ndarray, steps: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Newton steps of the reprojection error from (rvec, tvec), without LM's damping.

    For a pose LM converged to, after the image points moved by a fraction of a pixel (the
    perspective corrections): two steps land about where LM would, at under half its cost
    (two, because one leaves a gap along the flat valley of weak 5-centre poses). A step
    that moves the pose beyond ``GN_MAX_MOVE`` is not trusted to be small, and LM is run instead.
    """
    obj = object_pts.reshape(-1, 1, 3)
    x0 = np.concatenate([np.ravel(rvec), np.ravel(tvec)]).astype(np.float64)
    x = x0
    for _ in range(steps):
        p, J = cv2.projectPoints(obj, x[:3], x[3:], intr.K, intr.dist_array)
        J = J[:, :6]
        try:
            x = x + np.linalg.solve(J.T @ J, J.T @ (image_pts - p.reshape(-1, 2)).ravel())
        except np.linalg.LinAlgError:
            return refine_lm(image_pts, object_pts, intr, rvec, tvec)
    d = x - x0
    if not (math.degrees(math.sqrt(float(d[:3] @ d[:3]))) <= GN_MAX_MOVE[0] and
            math.sqrt(float(d[3:] @ d[3:])) <= GN_MAX_MOVE[1]):
        return refine_lm(image_pts, object_pts, intr, rvec, tvec)
    return x[:3], x[3:]


GN_MAX_MOVE = (2.0, 2.0)
"""(°, mm): how far ``gauss_newton`` may move a pose before LM's damping is called for."""


def pose_covariance(image_pts: np.ndarray, object_pts: np.ndarray, intr: Intrinsics, rvec: np.ndarray,
                    tvec: np.ndarray, sigma_floor_px: float = 0.05,
                    sigma_px: np.ndarray | None = None) -> np.ndarray:
    """6×6 covariance of (rvec rad, t mm) from the reprojection Jacobian: σ² (JᵀJ)⁻¹.

    σ² is the residual variance (2N − 6 degrees of freedom), floored so that a perfect
    fit on few points does not claim zero uncertainty. With each centre's own σ
    (``sigma_px``, floored at ``sigma_floor_px``): (Jᵀ W J)⁻¹, W = 1/σ², scaled up by the
    weighted residuals' χ²/dof where they scatter more than their σ claim.
    """
    proj, J = cv2.projectPoints(object_pts.reshape(-1, 1, 3), rvec.reshape(3, 1), np.reshape(tvec, (3, 1)),
                                intr.K, intr.dist_array)
    J = J[:, :6]
    res = (proj.reshape(-1, 2) - image_pts).ravel()
    dof = max(len(res) - 6, 1)
    if sigma_px is not None:
        w = np.repeat(1.0 / np.maximum(np.asarray(sigma_px, float), sigma_floor_px), 2)
        J, res = J * w[:, None], res * w
        s2 = max(float(res @ res) / dof, 1.0)
    else:
        s2 = max(float(res @ res) / dof, sigma_floor_px**2)
    try:
        return s2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return np.full((6, 6), np.inf)


def weighted_lm(image_pts: np.ndarray, object_pts: np.ndarray, intr: Intrinsics, rvec: np.ndarray,
                tvec: np.ndarray, sigma_px: np.ndarray, iterations: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg–Marquardt on the reprojection residuals divided by each point's σ (px): (rvec, tvec)."""
    return weighted_lm_fit(image_pts, object_pts, intr, rvec, tvec, sigma_px, iterations)[:2]


def weighted_lm_fit(image_pts: np.ndarray, object_pts: np.ndarray, intr: Intrinsics, rvec: np.ndarray,
                    tvec: np.ndarray, sigma_px: np.ndarray, iterations: int = 8
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Levenberg–Marquardt on the reprojection residuals divided by each point's σ (px): (rvec, tvec,
    and at them the weighted residuals (measured − projected)/σ, 2N, and their Jacobian, 2N × 6).

    ``cv2.solvePnPRefineLM`` weighs every point alike; a centre measured ten times worse than
    its neighbours then moves the pose as much as they do. Six parameters and cv2.projectPoints'
    Jacobian make each step cheap; it stops once a step lowers the cost by under a millionth of it.
    """
    obj = object_pts.reshape(-1, 1, 3).astype(np.float64)
    uv = np.asarray(image_pts, float).ravel()
    w = np.repeat(1.0 / np.asarray(sigma_px, float), 2)
    x = np.concatenate([np.ravel(rvec), np.ravel(tvec)]).astype(np.float64)

    K, dist, wc = intr.K, intr.dist_array, w[:, None]

    def residuals(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p, J = cv2.projectPoints(obj, x[:3], x[3:], K, dist)
        return (uv - p.ravel()) * w, J[:, :6] * wc

    x, r, J = _levenberg_marquardt(residuals, x, iterations)
    return x[:3], x[3:], r, J


def _levenberg_marquardt(residuals, x: np.ndarray, iterations: int  # noqa: ANN001 - x -> (r, J)
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Levenberg–Marquardt from ``x`` on ``residuals(x) -> (r, J)``: (x, r, J) at the end. Stops
    once a step lowers the cost by under a millionth of it, or after ``iterations`` steps."""
    r, J = residuals(x)
    n = len(x)
    cost, lam = float(r @ r), 1e-3
    for _ in range(iterations):
        A, g = J.T @ J, J.T @ r
        A.reshape(-1)[::n + 1] *= 1.0 + lam  # the diagonal, as a view (``A.flat``'s iterator costs more)
        ok, dx = cv2.solve(A, g.reshape(n, 1), flags=cv2.DECOMP_CHOLESKY)
        if not ok:
            break
        dx = dx.ravel()
        x1 = x + dx
        r1, J1 = residuals(x1)
        c1 = float(r1 @ r1)
        if c1 <= cost:
            converged = cost - c1 <= 1e-6 * cost or float(dx @ dx) < 1e-12
            x, r, J, cost, lam = x1, r1, J1, c1, lam * 0.1
            if converged:
                break
        else:
            lam *= 10.0
    return x, r, J


def weighted_lm_fit_depth(image_pts: np.ndarray, object_pts: np.ndarray, intr: Intrinsics, rvec: np.ndarray,
                          tvec: np.ndarray, sigma_px: np.ndarray, group: np.ndarray, prior_sigma_mm: np.ndarray,
                          iterations: int = 8) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                        np.ndarray, np.ndarray]:
    """``weighted_lm_fit`` with more unknowns: for each group g of points (``group``: its index per
    point, −1 for none), how much deeper (mm) than their object points they lie, with a Gaussian
    prior 0 ± ``prior_sigma_mm[g]``.

    The rims' edge depth moves every rim centre alike along the socket's axis; with one group
    alone that is the distance, and the priors hold the depths (where they are left). Two groups
    at different depths (the rims, a DC pin's tip 4 mm deeper) see one plane move against the
    other by a parallax that grows with the tilt: the fit reads their depth apart from it where
    it measures it better than the priors know it, and splits it between them by their priors
    (each group's depth is the socket model's with its own tolerance). Returns (rvec, tvec, the
    depths (mm), their σ (mm) from the fit's information, the weighted residuals (2N) and their
    Jacobian in the pose's six unknowns).
    """
    obj0 = object_pts.reshape(-1, 3).astype(np.float64)
    uv = np.asarray(image_pts, float).ravel()
    w = np.repeat(1.0 / np.asarray(sigma_px, float), 2)
    group = np.asarray(group, np.int64)
    prior = np.asarray(prior_sigma_mm, np.float64)
    n_g = len(prior)
    on = [np.repeat(group == g, 2) for g in range(n_g)]
    K, dist, wc = intr.K, intr.dist_array, w[:, None]
    n_x = 6 + n_g
    x = np.concatenate([np.ravel(rvec), np.ravel(tvec), np.zeros(n_g)]).astype(np.float64)

    def residuals(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        obj = obj0.copy()
        for g in range(n_g):
            obj[group == g, 2] += x[6 + g]
        p, J = cv2.projectPoints(obj.reshape(-1, 1, 3), x[:3], x[3:6], K, dist)
        Jt = J[:, 3:6] @ cv2.Rodrigues(x[:3])[0][:, 2]  # a point deeper is that point moved along the axis
        Jx = np.zeros((len(uv) + n_g, n_x))
        Jx[:-n_g, :6] = J[:, :6] * wc
        for g in range(n_g):
            Jx[:-n_g, 6 + g] = np.where(on[g], Jt, 0.0) * w
            Jx[len(uv) + g, 6 + g] = 1.0 / prior[g]
        return np.concatenate([(uv - p.ravel()) * w, -x[6:] / prior]), Jx

    x, r, J = _levenberg_marquardt(residuals, x, iterations)
    ok, inv = cv2.invert(J.T @ J, flags=cv2.DECOMP_CHOLESKY)
    sigma = np.sqrt(np.maximum(np.diag(inv)[6:], 0.0)) if ok else prior.copy()
    return x[:3], x[3:6], x[6:].copy(), np.minimum(sigma, prior), r[:-n_g], J[:-n_g, :6]
