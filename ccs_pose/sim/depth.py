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

from . import socket3d as S
from .raster import Canvas

BASELINE_MM = 63.0
"""ZED Mini stereo baseline."""
MAX_DEPTH_MM = 20000.0
COARSE = 8
"""Correlation length of the depth noise and blotches, pixels."""

INVALID_FRACTION = {"led": 0.02, "daylight": 0.03, "dark": 0.10, "glare": 0.06}
"""Share of the frame lost to random blotches, per lighting condition (a ZED-like guess)."""
DARK_LEVEL = {"led": 6, "daylight": 6, "dark": 14, "glare": 6}
"""Display level below which stereo matching fails (texture-less black)."""


@lru_cache(maxsize=4)
def pixel_grids(width: int, height: int, step: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(H/step, W/step) float32 full-resolution pixel coordinates of a grid's samples.

    Sample (i, j) of a grid with ``step`` 2 stands for the 2×2 block whose centre is
    pixel (2j + 0.5, 2i + 0.5), which is where ``cv2.resize`` puts it when upsampling.
    """
    off = 0.5 * (step - 1)
    u = np.tile(np.arange(width // step, dtype=np.float32) * step + off, (height // step, 1))
    v = np.tile((np.arange(height // step, dtype=np.float32) * step + off)[:, None], (1, width // step))
    return u, v


Box = tuple[int, int, int, int]


def true_depth(canvas: Canvas, roi: Box | None = None, single_planes: tuple[tuple[Box, int], ...] = (),
               step: int = 1) -> np.ndarray:
    """(H/step, W/step) float32 mm: the exact depth of the surface each (sampled) pixel shows.

    roi (x0, y0, x1, y1), full-resolution pixels: where labels of many planes occur (the
    pocket and the socket); single_planes: (box, label) of big regions of one plane (the
    open door). Elsewhere the body's plane (label 0) is evaluated directly, which is far
    cheaper than the per-pixel table look-up. Exact for a pinhole camera (the ZED's rectified
    images); with lens distortion in the intrinsics it is the depth at the undistorted pixel.
    """
    u, v = pixel_grids(canvas.w, canvas.h, step)
    label = canvas.label if step == 1 else np.ascontiguousarray(canvas.label[::step, ::step][:u.shape[0], :u.shape[1]])
    a0, b0, c0 = (float(x) for x in canvas.inv_depth[0])
    inv = cv2.addWeighted(u, a0, v, b0, c0)

    def sub(box: Box) -> tuple[slice, slice] | None:
        x0, y0, x1, y1 = (int(b) // step for b in box)
        x1, y1 = min(x1 + 1, u.shape[1]), min(y1 + 1, u.shape[0])
        return (slice(y0, y1), slice(x0, x1)) if x1 > x0 and y1 > y0 else None

    for box, lab in single_planes:
        sl = sub(box)
        if sl is not None:
            a, b, c = (float(x) for x in canvas.inv_depth[lab])
            plane = cv2.addWeighted(u[sl], a, v[sl], b, c)
            np.copyto(inv[sl], plane, where=label[sl] == lab)
    sl = sub(roi if roi is not None else (0, 0, canvas.w, canvas.h))
    if sl is not None:
        tab = canvas.inv_depth.astype(np.float32)
        lab = np.ascontiguousarray(label[sl])
        a = cv2.LUT(lab, tab[:, 0].reshape(1, 256))
        b = cv2.LUT(lab, tab[:, 1].reshape(1, 256))
        c = cv2.LUT(lab, tab[:, 2].reshape(1, 256))
        inv[sl] = cv2.add(cv2.add(cv2.multiply(a, u[sl]), cv2.multiply(b, v[sl])), c)
    # A facet seen almost edge-on covers a pixel or two whose centre is off the facet, where its
    # plane may be anywhere: clamp to the depth range the scene's geometry can have.
    z_lo, z_hi = scene_depth_range(canvas)
    inv = np.clip(inv, np.float32(1.0 / z_hi), np.float32(1.0 / z_lo))
    return cv2.divide(1.0, inv, dtype=cv2.CV_32F)


def scene_depth_range(canvas: Canvas) -> tuple[float, float]:
    """(min, max) camera depth, mm, of the box holding the pocket, the socket and the open door."""
    xs, ys, zs = (-260.0, 260.0), (-120.0, 160.0), (S.BODY_Z - 140.0, S.DC_BORE_DEPTH + 1.0)
    corners = np.array(np.meshgrid(xs, ys, zs, indexing="ij")).reshape(3, -1).T
    zc = canvas.to_cam(corners)[:, 2]
    return max(float(zc.min()), 10.0), min(max(float(zc.max()), 20.0), MAX_DEPTH_MM)


def stereo_depth(canvas: Canvas, image: np.ndarray, condition: str, rng: np.random.Generator,
                 sigma_disparity_px: float = 0.5, roi: Box | None = None,
                 single_planes: tuple[tuple[Box, int], ...] = (), dst: np.ndarray | None = None,
                 invalid_scale: float = 1.0) -> np.ndarray:
    """(H, W) float32 mm with NaN where invalid: what the stereo camera would report
    (written into ``dst`` when given); ``invalid_scale`` multiplies the lighting's share of
    random blotches.

    Computed on a half-resolution grid and upsampled bilinearly: stereo depth has no
    full-resolution detail (the matching window is several pixels wide), and a quarter
    of the pixels is a quarter of the cost. Invalid cells stay NaN after upsampling (and
    spread by a pixel, as a matcher's invalid regions do).
    """
    h, w = canvas.h, canvas.w
    step = 2
    z = cv2.blur(true_depth(canvas, roi, single_planes, step), (3, 3))
    zh, zw = z.shape
    c = COARSE // step
    hs, ws = zh // c + 2, zw // c + 2
    # noise: σ_Z = k·Z², on the coarse grid (it varies slowly), bilinearly upsampled
    z_small = cv2.copyMakeBorder(np.ascontiguousarray(z[c // 2::c, c // 2::c][:hs - 2, :ws - 2]),
                                 1, 1, 1, 1, cv2.BORDER_REPLICATE)
    k = sigma_disparity_px / (canvas.K[0, 0] * BASELINE_MM)
    noise_small = (1.5 * k) * z_small * z_small * rng.standard_normal((hs, ws), dtype=np.float32)
    # summed in float64, stored in float32: OpenCV >= 5.1's cv2.add does the same for mixed types,
    # older ones refuse them
    np.add(z, _upsample(noise_small, zw, zh, c), out=z, casting="unsafe")
    # invalid: blotches, dark texture-less areas, burnt-out glare — decided on the coarse grid
    blot = cv2.GaussianBlur(rng.standard_normal((hs, ws), dtype=np.float32), (0, 0), 1.5)
    frac = min(0.5, INVALID_FRACTION.get(condition, 0.03) * invalid_scale)
    blot -= np.float32(np.quantile(blot, 1.0 - frac))
    g_small = cv2.cvtColor(np.ascontiguousarray(image[COARSE // 2::COARSE, COARSE // 2::COARSE][:hs - 2, :ws - 2]),
                           cv2.COLOR_BGR2GRAY)
    g_small = cv2.copyMakeBorder(g_small, 1, 1, 1, 1, cv2.BORDER_REPLICATE)
    lost = (g_small < DARK_LEVEL.get(condition, 6)) | (g_small > 250)
    blot[lost] = np.float32(1.0)
    z[_upsample(blot, zw, zh, c) > 0] = np.nan
    z = cv2.resize(z, (w, h), dst=dst, interpolation=cv2.INTER_LINEAR)
    z_far = float(np.nanmedian(z[::32, ::32])) if np.isfinite(z[::32, ::32]).any() else 1000.0
    band = int(min(w, canvas.K[0, 0] * BASELINE_MM / max(z_far, 1.0)))
    z[:, :band] = np.nan
    return z


def _upsample(small: np.ndarray, w: int, h: int, cell: int) -> np.ndarray:
    """Bilinear upsampling of a coarse grid (cells of ``cell`` px, one-cell border) to (h, w)."""
    big = cv2.resize(small, ((small.shape[1]) * cell, (small.shape[0]) * cell), interpolation=cv2.INTER_LINEAR)
    return big[cell:cell + h, cell:cell + w]
