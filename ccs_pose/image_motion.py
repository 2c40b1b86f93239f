"""How far the socket moved between a stack's frames and a new one, read from their pixels.

A still run (``stack.py``) must end when the socket moves, but the circles a stacked frame
finds cannot say so: they are measured on the crop averaged with the stack, so they lag with
it, and a slow drift reads as a fraction of itself. The frame's own crop against the mean of
the stack's crops (raw, each frame's pixels as the camera gave them) does not lag: where the
socket moved, its rims' edges stand off the mean's by that much.

The motion is read by Lucas–Kanade (one Gauss–Newton step, the motion being small next to the
band's reach) on both crops band-passed (``BAND_PX``), where they all overlap, as a shift, a
scale and a roll about the overlap's centre (an approach spreads the rims apart about the
socket without shifting them). What it moves a rim by at most, on the disc the overlap holds,
is the motion in px (``Motion.px``), and its σ there comes from the spread of the overlap's
cells' own scores (a sandwich estimate, ``MOTION_CELLS``), so neither the noise's level nor its
correlation need be modelled: a frame's own lights, blur and noise (which change from frame to
frame in the dark: a stray light, a longer exposure's shake) enter that spread as they are.

The motion read falls short of the true one: the mean's own noise adds to its gradient's energy
(on a dim crop, with a stack of seven, by about a quarter: a 1 px shift reads as 0.7 px), and
beyond a pixel and a half one linear step no longer reaches it. Subtracting that noise's share
(from the difference's spread) undid the first but made the scale and roll, whose curvature
is mostly noise, too uncertain to tell, so what is read is what the tolerance is held to.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

BAND_PX = (1.0, 9)
"""The band the motion is read in: a Gaussian of σ 1 px less two box filters 9 px wide (about a
Gaussian of σ 3.7 px, at a fraction of its cost). A rim's edge (the optics' blur is about a pixel)
passes it, the sensor's pixel noise is smoothed and a light that stays with the camera (smoother
than that: a lamp's falloff, vignetting) is left out, so it does not read as the socket standing
still."""
MOTION_CELLS = 6
"""Cells a side of the overlap whose scores give the motion's σ (36 cells, each tens of px across:
far wider than a demosaiced or encoded sensor's noise is correlated over)."""
MIN_CELL_PX = 4
"""The smallest cell side the σ is read from; a smaller overlap cannot tell (None)."""


@dataclass(frozen=True)
class Motion:
    """The socket's motion from the stack's mean to the frame, as the pixels read it."""

    px: float
    """The most the fitted motion (shift, scale, roll) moves a point of the overlap's inscribed disc, px."""
    sigma_px: float
    """That displacement's σ along its direction, from the cells' scores, px."""
    shift: tuple[float, float]
    """The fitted shift alone (x, y), px."""

    def beyond(self, tolerance_px: float) -> bool:
        """Whether the motion read exceeds ``tolerance_px``. On its own σ it is not held: on a dim crop
        that is a tenth or two of a pixel, and a margin of it let through the lag of a socket that moved
        a pixel a frame (a robot's approach, whose every frame moves)."""
        return self.px > tolerance_px


def _band(a: np.ndarray) -> np.ndarray:
    import cv2

    box = (BAND_PX[1], BAND_PX[1])
    return cv2.GaussianBlur(a, (0, 0), BAND_PX[0]) - cv2.blur(cv2.blur(a, box), box)


def image_motion(crops: Sequence[tuple[int, int, np.ndarray]], gray: np.ndarray, x0: int, y0: int) -> Motion | None:
    """The motion that takes the mean of ``crops`` (each (x0, y0, gray crop), full-image px) to the
    crop ``gray`` at (x0, y0), over where they all overlap; None when no crop is given or the overlap
    is too small to tell (the boxes then say whether the socket moved: ``Stack.moved``)."""
    h, w = gray.shape[:2]
    u1, v1, u2, v2 = x0, y0, x0 + w, y0 + h
    for cx, cy, g in crops:
        u1, v1 = max(u1, cx), max(v1, cy)
        u2, v2 = min(u2, cx + g.shape[1]), min(v2, cy + g.shape[0])
    edge = BAND_PX[1]  # the band's reach in from the overlap's border (two boxes' half-widths), and more
    ch, cw = (v2 - v1 - 2 * edge) // MOTION_CELLS, (u2 - u1 - 2 * edge) // MOTION_CELLS
    if not crops or ch < MIN_CELL_PX or cw < MIN_CELL_PX:
        return None
    ref = np.zeros((v2 - v1, u2 - u1), np.float32)
    for cx, cy, g in crops:
        ref += g[v1 - cy:v2 - cy, u1 - cx:u2 - cx]
    ref = _band(ref / np.float32(len(crops)))
    diff = _band(gray[v1 - y0:v2 - y0, u1 - x0:u2 - x0].astype(np.float32)) - ref
    rows, cols = slice(edge, edge + ch * MOTION_CELLS), slice(edge, edge + cw * MOTION_CELLS)
    diff = diff[rows, cols]
    # central differences, the kept region's neighbours inside the overlap
    gx = 0.5 * (ref[rows, edge + 1:edge + 1 + cw * MOTION_CELLS] - ref[rows, edge - 1:edge - 1 + cw * MOTION_CELLS])
    gy = 0.5 * (ref[edge + 1:edge + 1 + ch * MOTION_CELLS, cols] - ref[edge - 1:edge - 1 + ch * MOTION_CELLS, cols])
    hh, ww = diff.shape
    half = 0.5 * max(hh, ww)
    v = ((np.arange(hh, dtype=np.float32) - 0.5 * (hh - 1)) / half)[:, None]
    u = ((np.arange(ww, dtype=np.float32) - 0.5 * (ww - 1)) / half)[None, :]
    jac = np.stack([gx, gy, gx * u + gy * v, gy * u - gx * v])  # ∂image/∂(shift x, y, scale, roll)
    per_cell = _by_cell(jac, ch, cw)  # (cells, 4, px a cell)
    hess = np.matmul(per_cell, per_cell.transpose(0, 2, 1)).astype(np.float64).transpose(1, 2, 0)  # (4, 4, cells)
    score = np.matmul(per_cell, _by_cell(diff[None], ch, cw).transpose(0, 2, 1))[:, :, 0].astype(np.float64).T
    H, g = hess.sum(-1), score.sum(-1)
    try:
        Hinv = np.linalg.inv(H)
    except np.linalg.LinAlgError:
        return None
    p = -Hinv @ g
    res = score + np.einsum("abc,b->ac", hess, p)  # each cell's score at the fitted motion
    n = res.shape[1]
    cov = Hinv @ (res @ res.T * (n / (n - 1))) @ Hinv
    return _largest(p, cov, min(hh, ww) / (2.0 * half))


def _by_cell(a: np.ndarray, ch: int, cw: int) -> np.ndarray:
    """``a`` (k, rows, cols) regrouped by ch × cw cell: (cells, k, px a cell)."""
    k = a.shape[0]
    return np.ascontiguousarray(a.reshape(k, MOTION_CELLS, ch, MOTION_CELLS, cw).transpose(1, 3, 0, 2, 4)).reshape(
        MOTION_CELLS * MOTION_CELLS, k, ch * cw)


def _largest(p: np.ndarray, cov: np.ndarray, rho: float) -> Motion:
    """The fitted motion ``p`` (shift px; scale and roll as px at the overlap's half-side) at the point
    of the disc of radius ``rho`` (in half-sides) it moves most, and its σ there along the move."""
    t = complex(p[0], p[1])
    a = complex(p[2], p[3]) * rho  # px at the disc's edge
    phase = (t / abs(t)) if abs(t) > 0 else (a / abs(a) if abs(a) > 0 else 1.0)
    z = phase / (a / abs(a)) if abs(a) > 0 else 0.0  # where on the disc the scale and roll add to the shift
    # the displacement there, t + a·z, is linear in p: its 2 × 4 Jacobian
    jz = np.array([[1.0, 0.0, rho * z.real, -rho * z.imag],
                   [0.0, 1.0, rho * z.imag, rho * z.real]])
    disp = t + a * z
    along = np.array([disp.real, disp.imag]) / abs(disp) if abs(disp) > 0 else np.array([1.0, 0.0])
    var = float(along @ jz @ cov @ jz.T @ along)
    return Motion(float(abs(disp)), math.sqrt(max(var, 0.0)), (float(p[0]), float(p[1])))
