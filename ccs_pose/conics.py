"""Circles of the socket plane as image conics: where an ellipse is, and where its circle's centre is.

A circle (centre c, radius r) in the plane z = 0 of the socket frame is the conic
C = [[1, 0, -cx], [0, 1, -cy], [-cx, -cy, cx² + cy² - r²]]. Under the plane-to-image
homography H = K [r1 r2 t] it images to Q = H^-T C H^-1, and its dual C* = C^-1 (up to
scale) to Q* = H C* H^T (Hartley & Zisserman, Results 2.13 and 2.14), which needs no
inverse. The centre of Q is the ellipse centre the fitter measures; H (cx, cy, 1) is the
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


def predict_circles(R: np.ndarray, t_mm: np.ndarray, K: np.ndarray, circles: dict[int, tuple[float, float, float]]
                    ) -> dict[int, dict[str, object]]:
    """For each circle id (cx, cy, r mm): its image ellipse and the projection of its centre."""
    return predict_circles_h(plane_homography(R, t_mm, K), circles)


def predict_circles_at(R: np.ndarray, t_mm: np.ndarray, K: np.ndarray,
                       circles: dict[int, tuple[float, float, float, float]]) -> dict[int, dict[str, object]]:
    """As ``predict_circles`` for circles (cx, cy, r, z) each in its own face-parallel plane z mm deep."""
    return predict_circles_h(homographies_at(R, t_mm, K, [c[3] for c in circles.values()]),
                             {i: c[:3] for i, c in circles.items()})


def homographies_at(R: np.ndarray, t_mm: np.ndarray, K: np.ndarray, z_mm) -> np.ndarray:
    """(n, 3, 3) plane → image homographies of the face-parallel planes z mm deep (z: n depths)."""
    z = np.asarray(z_mm, float)
    cols = np.empty((len(z), 3, 3))
    cols[:, :, 0], cols[:, :, 1] = R[:, 0], R[:, 1]
    cols[:, :, 2] = z[:, None] * R[:, 2] + np.asarray(t_mm, float).ravel()
    return K @ cols


def predict_circles_h(H: np.ndarray, circles: dict[int, tuple[float, float, float]]) -> dict[int, dict[str, object]]:
    """As ``predict_circles``, from a socket-plane → image homography (batched over circles).

    H: one (3, 3) homography, or (n, 3, 3), one per circle (planes at different depths).

    Through the dual conics, which map forwards, Q* = H C* Hᵀ, so no inverse is needed: the
    ellipse's centre is the pole of the line at infinity, Q* (0, 0, 1)ᵀ, and scaled so that
    Q*₃₃ = −1 the dual is [[S − ccᵀ, −c], [−cᵀ, −1]] with S the ellipse's shape matrix,
    whose eigenvalues are the squared semi-axes. Q*₃₃ < 0 says the circle stays clear of
    the vanishing line, i.e. that it images to an ellipse.
    """
    ids = list(circles)
    if not ids:
        return {}
    H = np.asarray(H, float)
    if H.ndim == 2:
        H = H[None]
    D, centres_h = _circle_duals(tuple((i, *circles[i]) for i in ids))
    with np.errstate(all="ignore"):  # what is no ellipse (or no finite one) is dropped below
        Q = H @ D @ H.transpose(0, 2, 1)
        w = -Q[:, 2, 2]
        ph = (H @ centres_h)[:, :, 0]
        centre = -Q[:, :2, 2] / w[:, None]  # (n, 2), both coordinates in one division
        major, minor, angle, small = _shapes(Q[:, :2, :2] / w[:, None, None] + centre[:, :, None] * centre[:, None, :])
        proj = ph[:, :2] / ph[:, 2:3]
    major, minor, angle = major.tolist(), minor.tolist(), angle.tolist()  # Python floats, as float() gave
    # which are ellipses, tested in Python floats: a dozen circles' flags cost less so than as arrays
    ok = [w_k > 0 and small_k > 0 and z_k > 0 and math.isfinite(major_k) and math.isfinite(u) and math.isfinite(v)
          for w_k, small_k, z_k, major_k, (u, v) in zip(w.tolist(), small.tolist(), ph[:, 2].tolist(), major,
                                                          centre.tolist())]
    return {cid: {"ellipse": (centre[k], (major[k], minor[k]), angle[k]), "centre_px": proj[k]}
            for k, cid in enumerate(ids) if ok[k]}


def _shapes(S: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Semi-axes (major, minor), angle (degrees in [0, 180)) and the smaller eigenvalue of (n, 2, 2)
    ellipse shape matrices (only S₁₁, S₁₂, S₂₂ are read); NaN where a matrix is no ellipse's."""
    s11, s12, s22 = S[:, 0, 0], S[:, 0, 1], S[:, 1, 1]
    diff, twice = s11 - s22, 2 * s12
    mid, rad = 0.5 * (s11 + s22), 0.5 * np.hypot(diff, twice)
    small = mid - rad
    # a circle's angle is 0, not whatever the rounding of a zero-width difference gives: it
    # decides where measure_centres starts its rays, and so should not vary with the machine
    angle = np.where(rad > CIRCULAR * mid, np.degrees(0.5 * np.arctan2(twice, diff)) % 180.0, 0.0)
    return np.sqrt(mid + rad), np.sqrt(small), angle, small


CIRCULAR = 1e-9
"""An ellipse whose (a² − b²) / (a² + b²) is below this is a circle: rounding leaves ~1e-12,
a face tilted by a tenth of a degree already gives ~1e-6."""


def centre_offsets(H: np.ndarray, circles: dict[int, tuple[float, float, float]]) -> np.ndarray:
    """(n, 2) projected circle centre minus image-ellipse centre, per circle (``predict_circles_h``'s
    ``centre_px`` − ``ellipse[0]``, without the shapes); NaN for a circle that images to no ellipse."""
    ids = list(circles)
    if not ids:
        return np.zeros((0, 2))
    H = np.asarray(H, float)
    if H.ndim == 2:
        H = np.broadcast_to(H, (len(ids), 3, 3))
    D, centres_h = _circle_duals(tuple((i, *circles[i]) for i in ids))
    with np.errstate(all="ignore"):
        pole = (H @ (D @ H[:, 2, :, None]))[:, :, 0]  # Q* (0, 0, 1)ᵀ: the ellipse's centre, homogeneous
        ph = (H @ centres_h)[:, :, 0]
        out = ph[:, :2] / ph[:, 2:3] - pole[:, :2] / pole[:, 2:3]
    ok = (pole[:, 2] < 0) & (ph[:, 2] > 0)
    out[~ok] = np.nan
    return out


@lru_cache(maxsize=32)
def _circle_duals(circles: tuple[tuple[int, float, float, float], ...]) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3, 3) dual conics and (n, 3, 1) homogeneous centres of circles (id, cx, cy, r), socket plane.

    The dual of a circle is [[r² − cx², −cx·cy, −cx], [−cx·cy, r² − cy², −cy], [−cx, −cy, −1]]
    (the translated diag(r², r², −1)). The same few circle sets (the model's, at their depths)
    are predicted several times a frame; their duals do not change. Read-only: the arrays are
    shared between calls.
    """
    c = np.array([ci[1:] for ci in circles], float)  # (n, 3)
    x, y, r2 = c[:, 0], c[:, 1], c[:, 2] ** 2
    D = np.empty((len(circles), 3, 3))
    D[:, 0, 0], D[:, 1, 1], D[:, 2, 2] = r2 - x * x, r2 - y * y, -1.0
    D[:, 0, 1] = D[:, 1, 0] = -x * y
    D[:, 0, 2] = D[:, 2, 0] = -x
    D[:, 1, 2] = D[:, 2, 1] = -y
    centres_h = np.column_stack([x, y, np.ones(len(circles))])[:, :, None]
    D.flags.writeable = centres_h.flags.writeable = False
    return D, centres_h
