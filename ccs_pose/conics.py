"""Circles of the socket plane as image conics: where an ellipse is, and where its circle's centre is.

A circle (centre c, radius r) in the plane z = 0 of the socket frame is the conic
C = [[1, 0, -cx], [0, 1, -cy], [-cx, -cy, cx² + cy² - r²]]. Under the plane-to-image
homography H = K [r1 r2 t] it images to Q = H^-T C H^-1 (Hartley & Zisserman, Result
2.13). The centre of Q is the ellipse centre the fitter measures; H (cx, cy, 1) is the
projection of the circle's centre. They differ under perspective — by up to a pixel or
two for the larger circles at the angles a robot sees — which is why the robust method
corrects measured centres before PnP.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np


def plane_homography(R: np.ndarray, t_mm: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Socket plane (x, y, 1) mm → image (u, v, 1) px."""
    return K @ np.column_stack([R[:, 0], R[:, 1], np.asarray(t_mm, float).ravel()])


def circle_conic(cx: float, cy: float, r: float) -> np.ndarray:
    return np.array([[1.0, 0.0, -cx], [0.0, 1.0, -cy], [-cx, -cy, cx * cx + cy * cy - r * r]])


def image_conic(H: np.ndarray, C: np.ndarray) -> np.ndarray:
    Hi = np.linalg.inv(H)
    return Hi.T @ C @ Hi


def conic_centre(Q: np.ndarray) -> np.ndarray:
    """Centre of a central conic given as a symmetric 3×3 matrix."""
    return -np.linalg.solve(Q[:2, :2], Q[:2, 2])


def conic_ellipse(Q: np.ndarray) -> tuple[np.ndarray, tuple[float, float], float] | None:
    """(centre, (major, minor) semi-axes, major-axis angle in degrees), or None if Q is no real ellipse."""
    A = Q[:2, :2]
    if np.linalg.det(A) <= 0:
        return None
    c = conic_centre(Q)
    f0 = float(c @ A @ c + 2 * Q[:2, 2] @ c + Q[2, 2])
    lam, vec = np.linalg.eigh(A if f0 < 0 else -A)
    f = -f0 if f0 < 0 else f0
    if np.any(lam <= 0):
        return None
    semi = np.sqrt(f / lam)  # ascending λ → descending semi-axes
    angle = math.degrees(math.atan2(vec[1, 0], vec[0, 0])) % 180.0
    return c, (float(semi[0]), float(semi[1])), angle


def predict_circles(R: np.ndarray, t_mm: np.ndarray, K: np.ndarray, circles: dict[int, tuple[float, float, float]]
                    ) -> dict[int, dict[str, object]]:
    """For each circle id (cx, cy, r mm): its image ellipse and the projection of its centre."""
    return predict_circles_h(plane_homography(R, t_mm, K), circles)


def predict_circles_at(R: np.ndarray, t_mm: np.ndarray, K: np.ndarray,
                       circles: dict[int, tuple[float, float, float, float]]) -> dict[int, dict[str, object]]:
    """As ``predict_circles`` for circles (cx, cy, r, z) each in its own face-parallel plane z mm deep."""
    ids = list(circles)
    z = np.array([circles[i][3] for i in ids], float)
    cols = np.empty((len(ids), 3, 3))
    cols[:, :, 0], cols[:, :, 1] = R[:, 0], R[:, 1]
    cols[:, :, 2] = z[:, None] * R[:, 2] + np.asarray(t_mm, float).ravel()
    return predict_circles_h(K @ cols, {i: circles[i][:3] for i in ids})


def predict_circles_h(H: np.ndarray, circles: dict[int, tuple[float, float, float]]) -> dict[int, dict[str, object]]:
    """As ``predict_circles``, from a socket-plane → image homography (batched over circles).

    H: one (3, 3) homography, or (n, 3, 3), one per circle (planes at different depths).
    """
    ids = list(circles)
    if not ids:
        return {}
    Hi = np.linalg.inv(H)
    if Hi.ndim == 2:
        Hi = Hi[None]
        H = np.asarray(H)[None]
    C, centres_h = _circle_conics(tuple((i, *circles[i]) for i in ids))
    Q = Hi.transpose(0, 2, 1) @ C @ Hi
    A, b = Q[:, :2, :2], Q[:, :2, 2]
    det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] ** 2
    centre = -np.linalg.solve(A, b[..., None])[..., 0]
    f0 = np.einsum("ni,nij,nj->n", centre, A, centre) + 2 * np.einsum("ni,ni->n", b, centre) + Q[:, 2, 2]
    sgn = np.where(f0 < 0, 1.0, -1.0)  # make -f0 > 0 with A positive definite
    a11, a12, a22, f = A[:, 0, 0] * sgn, A[:, 0, 1] * sgn, A[:, 1, 1] * sgn, -f0 * sgn
    mid, rad = 0.5 * (a11 + a22), 0.5 * np.hypot(a11 - a22, 2 * a12)
    lam_small, lam_big = mid - rad, mid + rad
    with np.errstate(all="ignore"):
        major, minor = np.sqrt(f / lam_small), np.sqrt(f / lam_big)
    angle = np.degrees(0.5 * np.arctan2(2 * a12, a11 - a22) + 0.5 * np.pi) % 180.0
    ph = (H @ centres_h)[:, :, 0]
    proj = ph[:, :2] / ph[:, 2:3]
    ok = ((det > 0) & (lam_small > 0) & np.isfinite(major) & np.isfinite(minor) & (ph[:, 2] > 0)).tolist()
    major, minor, angle = major.tolist(), minor.tolist(), angle.tolist()  # Python floats, as float() gave
    return {cid: {"ellipse": (centre[k], (major[k], minor[k]), angle[k]), "centre_px": proj[k]}
            for k, cid in enumerate(ids) if ok[k]}


@lru_cache(maxsize=32)
def _circle_conics(circles: tuple[tuple[int, float, float, float], ...]) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3, 3) conics and (n, 3, 1) homogeneous centres of circles (id, cx, cy, r), socket plane.

    The same few circle sets (the model's, at their depths) are predicted several times a
    frame; their conics do not change. Read-only: the arrays are shared between calls.
    """
    c = np.array([ci[1:] for ci in circles], float)  # (n, 3)
    C = np.zeros((len(circles), 3, 3))
    C[:, 0, 0] = C[:, 1, 1] = 1.0
    C[:, 0, 2] = C[:, 2, 0] = -c[:, 0]
    C[:, 1, 2] = C[:, 2, 1] = -c[:, 1]
    C[:, 2, 2] = c[:, 0] ** 2 + c[:, 1] ** 2 - c[:, 2] ** 2
    centres_h = np.column_stack([c[:, 0], c[:, 1], np.ones(len(circles))])[:, :, None]
    C.flags.writeable = centres_h.flags.writeable = False
    return C, centres_h
