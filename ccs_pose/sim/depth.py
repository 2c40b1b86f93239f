"""A depth map like a stereo camera's (the ZED Mini's), from the painted plane labels.

* Exact part: every pixel shows one plane (its label); ``1/Z = a·u + b·v + c`` with that
  plane's coefficients gives the true depth of what the pixel sees, bores included
  (their floors are 15–20 mm deeper than the face), so ``Z`` is the distance along the
  optical axis in mm, as the ZED SDK reports it.
* Stereo smoothing: a 5×5 box over the depth, as block matching fattens edges and
  fills small holes with intermediate values.
* Noise: σ_Z = Z²·σ_d / (f·B), the stereo triangulation error for a disparity error
  σ_d (0.5 px by default) and the ZED Mini's baseline B = 63 mm; at 300 mm that is 1.0 mm,
  at 450 mm 2.3 mm. The error is spatially correlated (a coarse random field, bilinearly
  upsampled), as matching windows are.
* Invalid pixels (NaN): random blotches (more in poor light), texture-less dark areas
  where matching fails, burnt-out glare, and the band at the left border that the right
  camera does not see.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from .raster import Canvas

BASELINE_MM = 63.0
"""ZED Mini stereo baseline."""
COARSE = 8
"""Correlation length of the depth noise and blotches, pixels."""

INVALID_FRACTION = {"led": 0.02, "daylight": 0.03, "dark": 0.10, "glare": 0.06}
"""Share of the frame lost to random blotches, per lighting condition (a ZED-like guess)."""
DARK_LEVEL = {"led": 6, "daylight": 6, "dark": 14, "glare": 6}
"""Display level below which stereo matching fails (texture-less black)."""


@lru_cache(maxsize=2)
def pixel_grids(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) float32 u and v pixel coordinates."""
    u = np.tile(np.arange(width, dtype=np.float32), (height, 1))
    v = np.tile(np.arange(height, dtype=np.float32)[:, None], (1, width))
    return u, v


Box = tuple[int, int, int, int]


def true_depth(canvas: Canvas, roi: Box | None = None, single_planes: tuple[tuple[Box, int], ...] = ()) -> np.ndarray:
    """(H, W) float32 mm: the exact depth of the surface each pixel shows.

    roi (x0, y0, x1, y1): where labels of many planes occur (the pocket and the socket);
    single_planes: (box, label) of big regions of one plane (the open door). Elsewhere
    the body's plane (label 0) is evaluated directly, which is far cheaper than the
    per-pixel table look-up.
    """
    u, v = pixel_grids(canvas.w, canvas.h)
    a0, b0, c0 = (float(x) for x in canvas.inv_depth[0])
    inv = cv2.addWeighted(u, a0, v, b0, c0)
    for (x0, y0, x1, y1), lab in single_planes:
        if x1 > x0 and y1 > y0:
            a, b, c = (float(x) for x in canvas.inv_depth[lab])
            plane = cv2.addWeighted(u[y0:y1, x0:x1], a, v[y0:y1, x0:x1], b, c)
            np.copyto(inv[y0:y1, x0:x1], plane, where=canvas.label[y0:y1, x0:x1] == lab)
    x0, y0, x1, y1 = roi if roi is not None else (0, 0, canvas.w, canvas.h)
    if x1 > x0 and y1 > y0:
        tab = canvas.inv_depth.astype(np.float32)
        lab = canvas.label[y0:y1, x0:x1]
        a = cv2.LUT(lab, tab[:, 0].reshape(1, 256))
        b = cv2.LUT(lab, tab[:, 1].reshape(1, 256))
        c = cv2.LUT(lab, tab[:, 2].reshape(1, 256))
        inv[y0:y1, x0:x1] = cv2.add(cv2.add(cv2.multiply(a, u[y0:y1, x0:x1]), cv2.multiply(b, v[y0:y1, x0:x1])), c)
    inv = np.maximum(inv, np.float32(1e-6))
    return cv2.divide(1.0, inv, dtype=cv2.CV_32F)


def stereo_depth(canvas: Canvas, image: np.ndarray, condition: str, rng: np.random.Generator,
                 sigma_disparity_px: float = 0.5, roi: Box | None = None,
                 single_planes: tuple[tuple[Box, int], ...] = ()) -> np.ndarray:
    """(H, W) float32 mm with NaN where invalid: what the stereo camera would report."""
    h, w = canvas.h, canvas.w
    z = cv2.blur(true_depth(canvas, roi, single_planes), (5, 5))
    hs, ws = h // COARSE + 2, w // COARSE + 2
    # noise: σ_Z = k·Z², on the coarse grid (it varies slowly), bilinearly upsampled
    half = COARSE // 2
    z_small = cv2.copyMakeBorder(np.ascontiguousarray(z[half::COARSE, half::COARSE][:hs - 2, :ws - 2]),
                                 1, 1, 1, 1, cv2.BORDER_REPLICATE)
    k = sigma_disparity_px / (canvas.K[0, 0] * BASELINE_MM)
    noise_small = (1.5 * k) * z_small * z_small * rng.standard_normal((hs, ws), dtype=np.float32)
    z = cv2.add(z, _upsample(noise_small, w, h))
    # invalid: blotches, dark texture-less areas, burnt-out glare — decided on the coarse grid
    blot = cv2.GaussianBlur(rng.standard_normal((hs, ws), dtype=np.float32), (0, 0), 1.5)
    frac = INVALID_FRACTION.get(condition, 0.03)
    blot -= np.float32(np.quantile(blot, 1.0 - frac))
    g_small = cv2.cvtColor(np.ascontiguousarray(image[half::COARSE, half::COARSE][:hs - 2, :ws - 2]),
                           cv2.COLOR_BGR2GRAY)
    g_small = cv2.copyMakeBorder(g_small, 1, 1, 1, 1, cv2.BORDER_REPLICATE)
    lost = (g_small < DARK_LEVEL.get(condition, 6)) | (g_small > 250)
    blot[lost] = np.float32(1.0)
    bad = _upsample(blot, w, h) > 0
    z[bad] = np.nan
    z_far = float(np.nanmedian(z[::32, ::32])) if np.isfinite(z[::32, ::32]).any() else 1000.0
    band = int(min(w, canvas.K[0, 0] * BASELINE_MM / max(z_far, 1.0)))
    z[:, :band] = np.nan
    return z


def _upsample(small: np.ndarray, w: int, h: int) -> np.ndarray:
    """Bilinear upsampling of a coarse grid with a one-cell border to (H, W)."""
    big = cv2.resize(small, (w + 2 * COARSE, h + 2 * COARSE), interpolation=cv2.INTER_LINEAR)
    return big[COARSE:COARSE + h, COARSE:COARSE + w]
