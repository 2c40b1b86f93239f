"""Direct least-squares ellipse fitting (Halíř & Flusser 1998), batched over contours.

The thesis fits every contour with the numerically stable form of Fitzgibbon's direct
fit and gates on the algebraic residual ``||D θ||`` with ``θ = [θ1; θ2]`` and
``|θ1| = 1`` (thesis Eqs. 4.16–4.19). That residual depends on the coordinate scale
but not on translation, so each contour is centred and scaled before fitting and the
residual is scaled back: ``||D θ||_raw = s² ||D θ||_normalised``. The results are
those of a fit in raw full-image pixels, with far better conditioning.

All contours of a frame are fitted at once: their scatter matrices come from one
pass over the concatenated points, and the 3×3 eigenproblems are solved as a stack.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .trace import EllipseFit

_C1_INV = np.linalg.inv(np.array([[0.0, 0.0, 2.0], [0.0, -1.0, 0.0], [2.0, 0.0, 0.0]]))


@dataclass(frozen=True)
class FitGates:
    """The thesis's acceptance gates (Listing A.3)."""

    min_points: int = 5
    max_residual: float = 700.0
    axis_ratio_tol: float = 0.3


def fit_contours(contours: list[np.ndarray], gates: FitGates = FitGates()) -> list[EllipseFit]:
    """Fit every contour; return one ``EllipseFit`` per contour, in order.

    contours: each (N, 2) pixel coordinates (u, v). Rejections carry a reason:
    too few points, singular scatter matrix, no (or no unique) elliptical solution,
    residual above the gate, axis ratio outside the gate.
    """
    fits: list[EllipseFit | None] = [None] * len(contours)
    big = []
    for i, c in enumerate(contours):
        if len(c) >= gates.min_points:
            big.append(i)
        else:
            fits[i] = _rejected(i, len(c), f"too few points ({len(c)} < {gates.min_points})")
    if big:
        for i, fit in zip(big, _fit_batch([contours[i] for i in big], big, gates)):
            fits[i] = fit
    return fits  # type: ignore[return-value]


def fit_ellipse(points: np.ndarray) -> EllipseFit:
    """Fit one point set, ungated (for tests and interactive use)."""
    return _fit_batch([np.asarray(points)], [0], None)[0]


# --------------------------------------------------------------------------- internals
def _rejected(i: int, n: int, reason: str) -> EllipseFit:
    return EllipseFit(i, n, None, None, None, None, None, reason)


def _moments(contours: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per-contour mean, scale and the 15 monomial sums x^i y^j (i + j <= 4) of normalised points."""
    lengths = np.array([len(c) for c in contours])
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    pts = np.concatenate(contours).reshape(-1, 2).astype(np.float64)
    mean = np.add.reduceat(pts, starts, axis=0) / lengths[:, None]
    centred = pts - np.repeat(mean, lengths, axis=0)
    scale = np.sqrt(np.add.reduceat((centred**2).sum(axis=1), starts) / lengths)
    scale[scale == 0] = 1.0
    q = centred / np.repeat(scale, lengths)[:, None]
    x, y = q[:, 0], q[:, 1]
    mono = np.empty((len(q), 15))
    mono[:, 0] = 1.0
    mono[:, 1], mono[:, 2] = x, y
    np.multiply(x, x, out=mono[:, 3])
    np.multiply(x, y, out=mono[:, 4])
    np.multiply(y, y, out=mono[:, 5])
    np.multiply(mono[:, 3], x, out=mono[:, 6])
    np.multiply(mono[:, 3], y, out=mono[:, 7])
    np.multiply(mono[:, 5], x, out=mono[:, 8])
    np.multiply(mono[:, 5], y, out=mono[:, 9])
    np.multiply(mono[:, 3], mono[:, 3], out=mono[:, 10])
    np.multiply(mono[:, 3], mono[:, 4], out=mono[:, 11])
    np.multiply(mono[:, 3], mono[:, 5], out=mono[:, 12])
    np.multiply(mono[:, 4], mono[:, 5], out=mono[:, 13])
    np.multiply(mono[:, 5], mono[:, 5], out=mono[:, 14])
    return mean, scale, np.add.reduceat(mono, starts, axis=0), lengths, q, starts


# index of each monomial x^i y^j in the stack built by _moments
_MONO = {(0, 0): 0, (1, 0): 1, (0, 1): 2, (2, 0): 3, (1, 1): 4, (0, 2): 5, (3, 0): 6, (2, 1): 7, (1, 2): 8,
         (0, 3): 9, (4, 0): 10, (3, 1): 11, (2, 2): 12, (1, 3): 13, (0, 4): 14}
_Q = [(2, 0), (1, 1), (0, 2)]  # D1 columns: x², xy, y²
_L = [(1, 0), (0, 1), (0, 0)]  # D2 columns: x, y, 1


def _scatter(m: np.ndarray, rows: list, cols: list) -> np.ndarray:
    idx = [[_MONO[(a[0] + b[0], a[1] + b[1])] for b in cols] for a in rows]
    return m[:, idx]


def _fit_batch(contours: list[np.ndarray], ids: list[int], gates: FitGates | None) -> list[EllipseFit]:
    mean, scale, m, lengths, q, starts = _moments(contours)
    S1, S2, S3 = _scatter(m, _Q, _Q), _scatter(m, _Q, _L), _scatter(m, _L, _L)
    ok = np.abs(np.linalg.det(S3)) > 1e-9 * np.maximum(1.0, lengths.astype(float)) ** 3
    S3 = np.where(ok[:, None, None], S3, np.eye(3))
    T = -np.linalg.solve(S3, np.transpose(S2, (0, 2, 1)))  # θ2 = T θ1  (Eq. 4.19)
    M = _C1_INV @ (S1 + S2 @ T)  # reduced scatter matrix
    with np.errstate(all="ignore"):
        _, V = np.linalg.eig(M)
    V = V.real
    con = 4.0 * V[:, 0, :] * V[:, 2, :] - V[:, 1, :] ** 2  # (K, 3): 4ac - b² of each eigenvector
    n_pos = (con > 0).sum(axis=1)
    pick = np.argmax(con > 0, axis=1)
    t1 = V[np.arange(len(V)), :, pick]
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.einsum("kij,kj->ki", T, t1)
    r2 = (np.einsum("ki,kij,kj->k", t1, S1, t1) + 2 * np.einsum("ki,kij,kj->k", t1, S2, t2)
          + np.einsum("ki,kij,kj->k", t2, S3, t2))
    residual = np.sqrt(np.maximum(r2, 0.0)) * scale**2
    theta = np.concatenate([t1, t2], axis=1)
    edge_rms = _sampson_rms(theta, q, starts, lengths) * scale
    centre, axes, angle, real = _geometry(theta)
    conic = _denormalise(theta, mean, scale)
    centre = centre * scale[:, None] + mean
    axes = axes * scale[:, None]

    good = ok & (n_pos == 1) & real
    with np.errstate(all="ignore"):
        ratio = axes[:, 0] / axes[:, 1]
    if gates is not None:
        res_bad = ~(residual < gates.max_residual)
        lo, hi = 1 - gates.axis_ratio_tol, 1 + gates.axis_ratio_tol
        ratio_bad = ~((lo < ratio) & (ratio < hi))
    else:
        res_bad = ratio_bad = np.zeros(len(ids), bool)
    # Python floats once for the whole batch: per-element numpy scalars are slow to build.
    c_l, a_l, ang_l, res_l = centre.tolist(), axes.tolist(), angle.tolist(), residual.tolist()
    con_l, rms_l, n_l, good_l = conic.tolist(), edge_rms.tolist(), lengths.tolist(), good.tolist()
    rb_l, qb_l, q_l = res_bad.tolist(), ratio_bad.tolist(), ratio.tolist()
    out = []
    for k, i in enumerate(ids):
        if good_l[k]:
            reason = None
            if rb_l[k]:
                reason = f"residual {res_l[k]:.0f} >= {gates.max_residual:g}"
            elif qb_l[k]:
                reason = f"axis ratio {q_l[k]:.2f} outside ({lo:g}, {hi:g})"
            out.append(EllipseFit(i, n_l[k], tuple(c_l[k]), tuple(a_l[k]), ang_l[k], res_l[k], tuple(con_l[k]),
                                  reason, rms_l[k]))
        elif not ok[k]:
            out.append(_rejected(i, n_l[k], "singular scatter matrix (degenerate contour)"))
        elif n_pos[k] != 1:
            why = "no elliptical solution" if n_pos[k] == 0 else "ambiguous elliptical solution"
            out.append(_rejected(i, n_l[k], why))
        else:
            out.append(_rejected(i, n_l[k], "conic is not a real ellipse"))
    return out


def _sampson_rms(theta: np.ndarray, q: np.ndarray, starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Per contour, RMS of |F| / |∇F| over its (normalised) points: first-order geometric distance."""
    A, B, C, D, E, F = (np.repeat(theta[:, k], lengths) for k in range(6))
    x, y = q[:, 0], q[:, 1]
    val = A * x * x + B * x * y + C * y * y + D * x + E * y + F
    gx, gy = 2 * A * x + B * y + D, B * x + 2 * C * y + E
    with np.errstate(all="ignore"):
        d2 = val * val / np.maximum(gx * gx + gy * gy, 1e-24)
    return np.sqrt(np.add.reduceat(d2, starts) / lengths)


def _geometry(theta: np.ndarray):
    """Centres, semi-axes (major, minor), major-axis angles (deg) of conics A x² + B xy + C y² + D x + E y + F.

    theta: (K, 6). Returns also a mask of the conics that are real ellipses.
    """
    theta = np.where((theta[:, 0] + theta[:, 2] < 0)[:, None], -theta, theta)  # positive-definite quadratic
    A, B, C, D, E, F = theta.T
    den = 4 * A * C - B * B
    with np.errstate(all="ignore"):
        cx = (B * E - 2 * C * D) / den
        cy = (B * D - 2 * A * E) / den
        f0 = A * cx * cx + B * cx * cy + C * cy * cy + D * cx + E * cy + F
        # eigenvalues of [[A, B/2], [B/2, C]], ascending
        mid, rad = 0.5 * (A + C), 0.5 * np.hypot(A - C, B)
        lam_small, lam_big = mid - rad, mid + rad
        major = np.sqrt(-f0 / lam_small)
        minor = np.sqrt(-f0 / lam_big)
        # eigenvector of the smaller eigenvalue gives the major axis direction
        angle = np.degrees(0.5 * np.arctan2(B, A - C) + 0.5 * np.pi) % 180.0
    real = (den > 0) & (lam_small > 0) & (f0 < 0) & np.isfinite(major) & np.isfinite(minor)
    return np.stack([cx, cy], 1), np.stack([major, minor], 1), angle, real


def _denormalise(theta: np.ndarray, mean: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Conic coefficients in raw pixel coordinates (substituting x = (u - mx)/s), scaled so |θ1| = 1."""
    A, B, C, D, E, F = theta.T
    mx, my = mean.T
    a, b, c = A / s**2, B / s**2, C / s**2
    d = D / s - 2 * a * mx - b * my
    e = E / s - 2 * c * my - b * mx
    f = F - (D / s) * mx - (E / s) * my + a * mx * mx + b * mx * my + c * my * my
    raw = np.stack([a, b, c, d, e, f], axis=1)
    return raw / np.linalg.norm(raw[:, :3], axis=1, keepdims=True)
