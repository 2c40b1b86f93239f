"""The socket face as a plane in the depth map, to pin down the tilt that PnP cannot.

A planar target 50 mm across seen from 350 mm shows its tilt only through perspective
(the far side a few per cent smaller): a tenth of a pixel of centre noise is already
a degree of pitch or yaw, worst when the camera looks straight on, as a robot does on
its final approach. The depth map measures the same tilt to first order: 5° across
the face is 5 mm of depth. Sampling the depth only where the model has face (the top
of the J1772 ring and the DC boss around the bores, both in the plane z = 0), at the
pixels the current pose predicts, keeps the bores, pins and background out of the fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .frame import Intrinsics


def _annulus(cx: float, cy: float, r0: float, r1: float, n: int) -> np.ndarray:
    rr = np.sqrt(np.linspace(r0**2, r1**2, 3))
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.array([[cx + r * math.cos(t), cy + r * math.sin(t), 0.0] for r in rr for t in a])


FACE_POINTS_MM = np.vstack([_annulus(0.0, -1.76, 16.8, 18.5, 48), _annulus(-12.67, 39.79, 10.4, 12.0, 32),
                            _annulus(12.67, 39.79, 10.4, 12.0, 32)])
"""Points of the socket frame on the face (z = 0) away from every bore's rim."""


@dataclass(frozen=True)
class FacePlane:
    normal: np.ndarray
    """Unit normal in the camera frame, pointing away from the camera (like the socket's z axis)."""
    offset_mm: float
    """n · X = offset for points X on the plane."""
    sigma_rad: float
    """Standard deviation of the normal's direction."""
    n_points: int
    rms_mm: float


def fit_face_plane(depth_mm: np.ndarray, intr: Intrinsics, rvec: np.ndarray, tvec: np.ndarray,
                   min_points: int = 30) -> FacePlane | None:
    """Least-squares plane through the depth at the face points, trimmed twice at 2.5 σ. None if too few."""
    if np.any(intr.dist_array):
        uv, _ = cv2.projectPoints(FACE_POINTS_MM.reshape(-1, 1, 3), np.reshape(rvec, (3, 1)),
                                  np.reshape(tvec, (3, 1)), intr.K, intr.dist_array)
        uv = uv.reshape(-1, 2)
    else:  # rectified (ZED, RealSense, the simulator): the pinhole alone
        X = FACE_POINTS_MM @ cv2.Rodrigues(np.asarray(rvec, float).reshape(3, 1))[0].T + np.reshape(tvec, (1, 3))
        uv = X[:, :2] / X[:, 2:3] * (intr.fx, intr.fy) + (intr.cx, intr.cy)
    px = np.round(uv).astype(int)
    h, w = depth_mm.shape
    ok = (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)
    px = px[ok]
    z = depth_mm[px[:, 1], px[:, 0]].astype(np.float64)
    good = np.isfinite(z) & (z > 0)
    px, z = px[good], z[good]
    if len(z) < min_points:
        return None
    X = np.column_stack([(px[:, 0] - intr.cx) / intr.fx * z, (px[:, 1] - intr.cy) / intr.fy * z, z])
    keep = np.ones(len(X), bool)
    for _ in range(3):
        Xk = X[keep]
        c = Xk.mean(axis=0)
        D = Xk - c
        w, V = np.linalg.eigh(D.T @ D)  # ascending: the normal is the smallest axis of the scatter
        n = V[:, 0]
        res = (X - c) @ n
        sigma = float(np.sqrt(np.mean(res[keep] ** 2)))
        new = np.abs(res) < max(2.5 * sigma, 0.5)
        if new.sum() < min_points or np.array_equal(new, keep):
            break
        keep = new
    if n[2] < 0:
        n = -n
    # Normal direction σ: residual σ over the points' spread along the narrower in-plane axis
    # (√eigenvalue = √N · RMS spread). Stereo noise is spatially correlated, so this is a floor.
    sigma_n = float(sigma / max(float(np.sqrt(max(w[1], 0.0))), 1e-9))
    return FacePlane(n, float(n @ c), sigma_n, int(keep.sum()), sigma)


def align_normal(R: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """The rotation closest to R whose z axis is ``normal``: R rotated by the smallest angle."""
    z = R[:, 2]
    v = np.cross(z, normal)
    s, c = np.linalg.norm(v), float(z @ normal)
    if s < 1e-12:
        return R
    k = v / s
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    ang = math.atan2(s, c)
    rot = np.eye(3) + math.sin(ang) * Kx + (1 - math.cos(ang)) * Kx @ Kx
    return rot @ R


def fuse_normals(n_pnp: np.ndarray, sigma_pnp: float, n_depth: np.ndarray, sigma_depth: float) -> np.ndarray:
    """Inverse-variance weighted mean of two unit normals (small-angle approximation)."""
    w1, w2 = 1.0 / max(sigma_pnp, 1e-9) ** 2, 1.0 / max(sigma_depth, 1e-9) ** 2
    n = w1 * n_pnp + w2 * n_depth
    return n / np.linalg.norm(n)


def tilt_sigma(R: np.ndarray, rot_cov: np.ndarray) -> float:
    """σ (rad) of a pose's normal direction from the 3×3 covariance of its rotation vector."""
    n = R[:, 2]
    P = np.eye(3) - np.outer(n, n)
    return float(math.sqrt(max(np.trace(P @ rot_cov @ P) / 2.0, 0.0)))


def refine_translation(R: np.ndarray, t0: np.ndarray, obj: np.ndarray, uv: np.ndarray, intr: Intrinsics,
                       iterations: int = 5) -> np.ndarray:
    """Translation minimising the reprojection error with the rotation held fixed (Gauss–Newton)."""
    if np.any(intr.dist_array):
        xn = cv2.undistortPoints(uv.reshape(-1, 1, 2).astype(np.float64), intr.K, intr.dist_array).reshape(-1, 2)
    else:
        xn = (np.asarray(uv, float).reshape(-1, 2) - (intr.cx, intr.cy)) / (intr.fx, intr.fy)
    t = np.asarray(t0, float).copy()
    RX = obj @ R.T
    for _ in range(iterations):
        p = RX + t
        z = p[:, 2]
        r = np.concatenate([p[:, 0] / z - xn[:, 0], p[:, 1] / z - xn[:, 1]])
        J = np.zeros((2 * len(p), 3))
        J[: len(p), 0] = 1 / z
        J[: len(p), 2] = -p[:, 0] / z**2
        J[len(p):, 1] = 1 / z
        J[len(p):, 2] = -p[:, 1] / z**2
        step, *_ = np.linalg.lstsq(J, -r, rcond=None)
        t += step
        if np.linalg.norm(step) < 1e-6:
            break
    return t
