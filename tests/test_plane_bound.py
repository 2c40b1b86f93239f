"""The face plane's Cramér–Rao bound under correlated stereo noise: the generalised least-squares
fit in inverse depth reaches it and says so, and the face plane's normal from such a fit, the
errors' correlation known only by its length, is closer than the trimmed fit's."""

import math

import cv2
import numpy as np

from ccs_pose.frame import Intrinsics
from ccs_pose.geometry import rotation_from_euler_deg
from ccs_pose.plane import fit_face_plane
from ccs_pose.plane_bound import (
    LevelPlane,
    bilinear_weights,
    gls_plane,
    normal_covariance,
    tilt_bound,
    whitener,
)

INTR = Intrinsics(fx=700.0, fy=700.0, cx=640.0, cy=360.0)
R_TRUE = rotation_from_euler_deg(6.0, -9.0, 2.0)
T_TRUE = np.array([15.0, -10.0, 360.0])
FB = INTR.fx * 63.0  # a ZED Mini's focal length × baseline, px·mm


def _tilt_deg(normal: np.ndarray, true: np.ndarray) -> float:
    return math.degrees(math.acos(min(1.0, abs(float(normal @ true)))))


def _angle_deg(n: np.ndarray) -> float:
    return _tilt_deg(n, R_TRUE[:, 2])


def _face_depth(R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The depth (mm) every pixel of the 1280×720 image sees of the face plane at (R, t), and its rvec."""
    v, u = np.mgrid[0:720, 0:1280].astype(np.float64)
    n, d = R[:, 2], float(R[:, 2] @ t)
    return d / (n[0] * (u - INTR.cx) / INTR.fx + n[1] * (v - INTR.cy) / INTR.fy + n[2]), cv2.Rodrigues(R)[0].ravel()


def _samples() -> tuple[np.ndarray, np.ndarray, LevelPlane]:
    """Pixels of two parallel levels of a tilted socket (an annulus of face, a flange frame 8 mm
    behind), and the true planes."""
    a = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    face = np.concatenate([np.stack([r * np.cos(a), r * np.sin(a)]) for r in (16.5, 17.5, 18.5)], axis=1)
    g = np.arange(-40.0, 40.1, 6.0)
    X, Y = np.meshgrid(g, g + 17.0)
    ring = np.hypot(X, Y - 17.0) > 30.0
    flange = np.stack([X[ring], Y[ring]])
    pts = np.concatenate([np.vstack([face, np.zeros(face.shape[1])]),
                          np.vstack([flange, np.full(flange.shape[1], 8.0)])], axis=1)
    cam = R_TRUE @ pts + T_TRUE[:, None]
    px = np.unique(np.rint(np.stack([INTR.fx * cam[0] / cam[2] + INTR.cx, INTR.fy * cam[1] / cam[2] + INTR.cy])),
                   axis=1)
    n = R_TRUE[:, 2]
    rays = np.stack([(px[0] - INTR.cx) / INTR.fx, (px[1] - INTR.cy) / INTR.fy, np.ones(px.shape[1])])
    # which level each pixel sees: the face where its ray meets the face inside the annulus's radii
    on_face = n @ T_TRUE / (n @ rays)
    local = (R_TRUE.T @ (rays * on_face - T_TRUE[:, None]))[:2]
    level = (np.hypot(*local) > 20.0).astype(np.int64)
    return px, level, LevelPlane.from_normal(n, np.array([n @ T_TRUE, n @ T_TRUE + 8.0]))


def _depth(px: np.ndarray, level: np.ndarray, plane: LevelPlane, noise_disp: np.ndarray) -> np.ndarray:
    """Depth (mm) of the samples: the true planes' disparity plus a disparity error (px)."""
    up, vp = (px[0] - INTR.cx) / INTR.fx, (px[1] - INTR.cy) / INTR.fy
    inv = plane.w[level] * (plane.alpha * up + plane.beta * vp + 1.0)
    return 1.0 / (inv + noise_disp / FB)


def test_the_gls_plane_reaches_the_bound_and_says_so():
    """Disparity errors drawn from the bound's own model (an 8 px grid, bilinear, 0.75 px at a node,
    a tenth of that each pixel's own): the GLS plane's tilt errors are the bound's size, the σ it
    claims from its residuals agrees with them, and the plain least-squares fit is worse."""
    px, level, plane = _samples()
    W = bilinear_weights(px, 8.0)
    bound = math.degrees(math.sqrt(np.trace(tilt_bound(px, level, INTR, plane, 0.75, 63.0, 8.0, 0.1))))
    errs, claims, ols = [], [], []
    correlated, white = whitener(W, 0.1), whitener(W, 1e3)
    for seed in range(30):
        rng = np.random.default_rng(seed)
        noise = 0.75 * (W @ rng.standard_normal(W.shape[1]) + 0.1 * rng.standard_normal(px.shape[1]))
        z = _depth(px, level, plane, noise)
        start = LevelPlane(plane.alpha + 0.01, plane.beta - 0.01, plane.w * 1.001)
        fit, cab, _, _ = gls_plane(px, z, level, INTR, start, 8.0, 0.1, solve=correlated)
        errs.append(_angle_deg(fit.normal))
        claims.append(math.degrees(math.sqrt(np.trace(normal_covariance(fit, cab)))))
        flat, _, _, _ = gls_plane(px, z, level, INTR, start, 8.0, 1e3, solve=white)  # least squares
        ols.append(_angle_deg(flat.normal))
    rms = math.sqrt(np.mean(np.square(errs)))
    assert 0.75 * bound < rms < 1.3 * bound
    assert 0.75 < math.sqrt(np.mean(np.square(claims))) / rms < 1.3
    assert math.sqrt(np.mean(np.square(ols))) > rms


def test_face_plane_with_the_stationary_gls_normal_is_closer_on_a_noisy_stereo_face():
    """Stereo noise on an 8 px grid that the fit does not know the place of: the face plane's normal
    from the fit that takes the errors as correlated over 8 px wherever the grid falls
    (``depth_plane_corr_px``) errs less, over 10 draws, than the trimmed fit's own."""
    z, rvec = _face_depth(R_TRUE, T_TRUE)
    e_gls, e_ls = [], []
    for seed in range(10):
        rng = np.random.default_rng(50 + seed)
        coarse = rng.normal(0.0, 1.5, (720 // 8 + 2, 1280 // 8 + 2)).astype(np.float32)
        noise = cv2.resize(coarse, None, fx=8, fy=8, interpolation=cv2.INTER_LINEAR)[3:723, 5:1285]
        depth = (z + noise).astype(np.float32)
        e_gls.append(_angle_deg(fit_face_plane(depth, INTR, rvec, T_TRUE, cell_px=24, corr_px=8.0).normal))
        e_ls.append(_angle_deg(fit_face_plane(depth, INTR, rvec, T_TRUE, cell_px=24).normal))
    assert math.sqrt(np.mean(np.square(e_gls))) < 0.95 * math.sqrt(np.mean(np.square(e_ls)))


def test_face_plane_normal_by_window_means_is_closer_on_a_steep_stereo_face():
    """A matcher's disparity error shared within each 8 px window (and a little of each pixel's own),
    on a face tilted 20° at 420 mm: the normal through the samples' inverse depths averaged in 8 px
    cells (``depth_plane_window_px``) errs less, over 8 draws, than the trimmed fit's own in
    millimetres, which counts a window by its samples and the far side of the face as the near."""
    R = rotation_from_euler_deg(4.0, 20.0, -8.0)
    t = np.array([-20.0, 15.0, 420.0])
    z, rvec = _face_depth(R, t)
    n = R[:, 2]
    e_cells, e_ls = [], []
    for seed in range(8):
        rng = np.random.default_rng(70 + seed)
        shared = np.kron(rng.normal(0.0, 0.5, (720 // 8, 1280 // 8)), np.ones((8, 8)))
        depth = (1.0 / (1.0 / z + (shared + rng.normal(0.0, 0.15, z.shape)) / FB)).astype(np.float32)
        e_cells.append(_tilt_deg(fit_face_plane(depth, INTR, rvec, t, cell_px=24, window_px=8.0).normal, n))
        e_ls.append(_tilt_deg(fit_face_plane(depth, INTR, rvec, t, cell_px=24).normal, n))
    assert math.sqrt(np.mean(np.square(e_cells))) < 0.9 * math.sqrt(np.mean(np.square(e_ls)))
