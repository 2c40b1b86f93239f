"""How well a depth map can fix the socket face's tilt at all, and the fit that gets there.

A stereo camera's depth error is a disparity error: σ_Z = Z²·σ_d / (f·B), so in disparity
(f·B / Z) the noise is the same everywhere, and a plane in 3-D is exactly a plane in
(u, v, 1/Z): ``1/Z = w·(α·u' + β·v' + 1)`` with u' = (u − cx)/fx, v' = (v − cy)/fy, its
normal along (α, β, 1). Several parallel levels (the face, the flange) share α, β and each
has its own w. The matcher's errors are shared by neighbouring pixels: here a field on a
grid ``node_px`` wide, interpolated bilinearly (each pixel's error a weighted mean of its
four nodes'), plus a small independent part ``white`` (as a share of a node's σ). Under that
model the plane's Cramér–Rao bound is the Fisher information of the samples' disparities;
the generalised least-squares fit in disparity reaches it (the model is linear but for the
levels' shared normal).

The covariance is never built as N × N: with K grid nodes, Σ = ε²·I + W·Wᵀ (W: N × K
bilinear weights, nodes of unit σ) is inverted through the K × K matrix (Woodbury).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from .frame import Intrinsics


def bilinear_weights(px: np.ndarray, node_px: float, origin_px: float = 0.0) -> np.ndarray:
    """(N, K) weights of the grid nodes every pixel's error is interpolated from: pixels ``px``
    (2, N: u, v), nodes every ``node_px`` px from ``origin_px``, only the nodes some pixel uses
    (K of them)."""
    g = (np.asarray(px, np.float64) - origin_px) / node_px
    i0 = np.floor(g).astype(np.int64)
    f = g - i0
    cols, wts = [], []
    for du in (0, 1):
        for dv in (0, 1):
            cols.append((i0[0] + du, i0[1] + dv))
            wts.append((f[0] if du else 1 - f[0]) * (f[1] if dv else 1 - f[1]))
    keys = np.concatenate([c[0] * 1_000_003 + c[1] for c in cols])
    uniq, idx = np.unique(keys, return_inverse=True)
    n = px.shape[1]
    W = np.zeros((n, len(uniq)))
    rows = np.tile(np.arange(n), 4)
    np.add.at(W, (rows, idx), np.concatenate(wts))
    return W


def whitener(W: np.ndarray, white: float) -> Callable[[np.ndarray], np.ndarray]:
    """B ↦ Σ⁻¹·B for Σ = white²·I + W·Wᵀ (Woodbury: the K × K matrix inverted once)."""
    e2 = white * white
    inner = np.linalg.inv(e2 * np.eye(W.shape[1]) + W.T @ W)

    def solve(B: np.ndarray) -> np.ndarray:
        return (B - W @ (inner @ (W.T @ B))) / e2

    return solve


class LevelPlane(NamedTuple):
    """Parallel planes 1/Z = w_l (α u' + β v' + 1) in a camera's rays."""

    alpha: float
    beta: float
    w: np.ndarray
    """Per level."""

    @property
    def normal(self) -> np.ndarray:
        """Unit normal, pointing away from the camera."""
        n = np.array([self.alpha, self.beta, 1.0])
        return n / math.sqrt(float(n @ n))

    def offsets_mm(self) -> np.ndarray:
        """n · X = offset per level."""
        s = math.sqrt(self.alpha**2 + self.beta**2 + 1.0)
        return 1.0 / (np.asarray(self.w) * s)

    @staticmethod
    def from_normal(normal: np.ndarray, offsets_mm: np.ndarray) -> LevelPlane:
        n = np.asarray(normal, float) / float(normal[2])
        s = math.sqrt(float(n @ n))
        return LevelPlane(float(n[0]), float(n[1]), 1.0 / (np.asarray(offsets_mm, float) * s))


def rays(px: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """(u', v') normalised image coordinates of pixels (2, N)."""
    return (px[0] - intr.cx) / intr.fx, (px[1] - intr.cy) / intr.fy


def design(plane: LevelPlane, up: np.ndarray, vp: np.ndarray, level: np.ndarray, n_levels: int) -> np.ndarray:
    """(N, 2 + levels) derivative of each sample's inverse depth by (α, β, w_0, w_1, ...)."""
    w = np.asarray(plane.w)[level]
    A = np.zeros((len(up), 2 + n_levels))
    A[:, 0], A[:, 1] = w * up, w * vp
    A[np.arange(len(up)), 2 + level] = plane.alpha * up + plane.beta * vp + 1.0
    return A


def normal_covariance(plane: LevelPlane, cov_ab: np.ndarray) -> np.ndarray:
    """3 × 3 covariance (rad²) of the unit normal's direction from that of (α, β)."""
    n = plane.normal
    s = math.sqrt(plane.alpha**2 + plane.beta**2 + 1.0)
    G = np.zeros((3, 2))
    G[0, 0] = G[1, 1] = 1.0
    P = np.eye(3) - np.outer(n, n)
    J = P @ G / s
    return J @ cov_ab @ J.T


def tilt_bound(px: np.ndarray, level: np.ndarray, intr: Intrinsics, plane: LevelPlane, sigma_disp_px: float,
               baseline_mm: float, node_px: float, white: float, origin_px: float = 0.0) -> np.ndarray:
    """3 × 3 Cramér–Rao bound (rad²) of the normal's direction from depth samples at pixels ``px``
    (2, N) on ``level`` (N,: 0 face, 1 flange, ...) of the true ``plane``, for a stereo camera of
    baseline ``baseline_mm`` whose disparity errors (σ ``sigma_disp_px`` at a grid node) are
    shared over a grid ``node_px`` wide, with an independent part ``white`` of that σ.

    The whole tilt angle's RMS is at least √trace."""
    up, vp = rays(px, intr)
    n_lev = int(level.max()) + 1
    A = design(plane, up, vp, level, n_lev)
    used = [0, 1] + [2 + j for j in range(n_lev) if np.any(level == j)]
    A = A[:, used] * (intr.fx * baseline_mm / sigma_disp_px)  # in disparity, node σ = 1
    info = A.T @ whitener(bilinear_weights(px, node_px, origin_px), white)(A)
    return normal_covariance(plane, np.linalg.inv(info)[:2, :2])


def gls_plane(px: np.ndarray, z_mm: np.ndarray, level: np.ndarray, intr: Intrinsics, start: LevelPlane,
              node_px: float, white: float, iterations: int = 4,
              solve: Callable[[np.ndarray], np.ndarray] | None = None) -> tuple[LevelPlane, np.ndarray, float, int]:
    """The generalised least-squares plane in inverse depth under the grid model's correlation,
    Gauss–Newton from ``start``: (plane, its (α, β) covariance with the noise's σ estimated from
    the whitened residuals, that σ in inverse depth per node, the residual degrees of freedom).
    ``solve``: the ``whitener`` of these pixels, when already made.

    The σ is the frame's own (Σ's shape is the camera's, its scale is measured), so the
    covariance says what this frame's depth knew."""
    up, vp = rays(px, intr)
    y = 1.0 / np.asarray(z_mm, np.float64)
    present = sorted(set(level.tolist()))
    lev = np.searchsorted(present, level)
    n_lev = len(present)
    if solve is None:
        solve = whitener(bilinear_weights(px, node_px), white)
    w0 = np.asarray(start.w, float)[present]
    plane = LevelPlane(start.alpha, start.beta, w0)
    scale = float(np.median(y))  # the sums in units of the samples' inverse depth
    for _ in range(iterations):
        A = design(plane, up, vp, lev, n_lev) / scale
        r = (y - np.asarray(plane.w)[lev] * (plane.alpha * up + plane.beta * vp + 1.0)) / scale
        SA = solve(A)
        info = A.T @ SA
        step = np.linalg.solve(info, SA.T @ r)
        plane = LevelPlane(plane.alpha + step[0], plane.beta + step[1], np.asarray(plane.w) + step[2:])
        if float(np.abs(step[:2]).max()) < 1e-10:
            break
    A = design(plane, up, vp, lev, n_lev) / scale
    r = (y - np.asarray(plane.w)[lev] * (plane.alpha * up + plane.beta * vp + 1.0)) / scale
    info = A.T @ solve(A)
    dof = max(len(y) - A.shape[1], 1)
    s2 = float(r @ solve(r[:, None]).ravel()) / dof
    w_full = np.full(len(start.w), math.nan)
    w_full[present] = plane.w
    return (LevelPlane(plane.alpha, plane.beta, w_full), np.linalg.inv(info)[:2, :2] * s2,
            math.sqrt(s2) * scale, dof)


def spline_correlation(d: np.ndarray) -> np.ndarray:
    """Correlation of a field interpolated linearly between independent nodes one unit apart, at
    separation ``d`` (units), averaged over where the nodes fall: the triangle's autocorrelation
    (a cubic B-spline), 1 at 0, 0 beyond 2 units."""
    t = np.minimum(np.abs(d), 2.0)
    far = np.maximum(t - 1.0, 0.0)  # the part beyond one unit
    near = np.minimum(t, 1.0)
    # (2 − t)³/4 beyond one unit; 1 − 1.5 t² + 0.75 t³ within it (the two meet at t = 1 with 1/4)
    return np.where(t <= 1.0, 1.0 - near * near * (1.5 - 0.75 * near), 0.25 * (1.0 - far) ** 3)


def _correlation_matrix(u: np.ndarray, v: np.ndarray, corr_px: float) -> np.ndarray:
    """``spline_correlation`` of every pair of points (u, v) in u times in v, computed only for the
    pairs within its support (two units both ways)."""
    du, dv = np.abs(u[:, None] - u[None]) / corr_px, np.abs(v[:, None] - v[None]) / corr_px
    near = (du < 2.0) & (dv < 2.0)
    C = np.zeros(du.shape)
    C[near] = spline_correlation(du[near]) * spline_correlation(dv[near])
    return C


def stationary_gls_normal(px: np.ndarray, z_mm: np.ndarray, level: np.ndarray, intr: Intrinsics, start: LevelPlane,
                          corr_px: float, white: float, bin_px: int, iterations: int = 3) -> np.ndarray:
    """The unit normal of the generalised least-squares planes (one per level, sharing it) in inverse
    depth when the depth's errors are correlated as a field interpolated between independent
    nodes ``corr_px`` apart, wherever those fall (``spline_correlation`` in u times in v), plus
    ``white`` of their σ each pixel's own.

    The samples are first averaged in bins ``bin_px`` wide (a bin's mean keeps its pixels' shared
    error and 1/m of their own), so the covariance C is one row per bin. Every column of the
    design is a level's u', v' or 1 times a number, so C⁻¹ is applied once, to those columns and
    the inverse depths; the Gauss–Newton steps from a close ``start`` (the trimmed fit) then cost
    nothing."""
    up, vp = rays(px, intr)
    y = 1.0 / np.asarray(z_mm, np.float64)
    lev = np.asarray(level, np.int64)
    key = ((px[1].astype(np.int64) // bin_px) * 100_003 + px[0].astype(np.int64) // bin_px) * 4 + lev
    _, idx, m = np.unique(key, return_inverse=True, return_counts=True)
    idx = idx.ravel()

    def mean(x: np.ndarray) -> np.ndarray:
        return np.bincount(idx, weights=x, minlength=len(m)) / m

    bu, bv = mean(np.asarray(px[0], np.float64)), mean(np.asarray(px[1], np.float64))
    blev = np.zeros(len(m), np.int64)
    blev[idx] = lev
    C = _correlation_matrix(bu, bv, corr_px)
    C[np.diag_indices_from(C)] += white * white / m
    present = [j for j in range(len(start.w)) if np.any(blev == j)]
    scale = float(y.mean())
    # F: per level u', v', 1 (zero off the level), then y; all in units of the mean inverse depth
    bup, bvp, by = mean(up), mean(vp), mean(y) / scale
    F = np.zeros((len(m), 3 * len(present) + 1))
    for k, j in enumerate(present):
        on = blev == j
        F[on, 3 * k], F[on, 3 * k + 1], F[on, 3 * k + 2] = bup[on], bvp[on], 1.0
    F[:, -1] = by
    Q = F.T @ np.linalg.solve(C, F)  # Fᵀ C⁻¹ F
    alpha, beta, w = start.alpha, start.beta, np.asarray(start.w, np.float64).copy()
    for _ in range(iterations):
        # the design M = F T and the residual column: d/dα = w_l u', d/dβ = w_l v',
        # d/dw_l = α u' + β v' + 1 on level l; residual y − w_l (α u' + β v' + 1)
        T = np.zeros((F.shape[1], 3 + len(present)))
        for k, j in enumerate(present):
            wj = w[j] / scale
            T[3 * k, 0] = T[3 * k + 1, 1] = wj
            T[3 * k, 2 + k], T[3 * k + 1, 2 + k], T[3 * k + 2, 2 + k] = alpha / scale, beta / scale, 1.0 / scale
            T[3 * k, -1], T[3 * k + 1, -1], T[3 * k + 2, -1] = -wj * alpha, -wj * beta, -wj
        T[-1, -1] = 1.0
        G = T.T @ Q @ T
        step = np.linalg.solve(G[:-1, :-1], G[:-1, -1])
        alpha, beta = alpha + step[0], beta + step[1]
        for k, j in enumerate(present):
            w[j] += step[2 + k]
        if max(abs(step[0]), abs(step[1])) < 1e-10:
            break
    return LevelPlane(alpha, beta, w).normal
