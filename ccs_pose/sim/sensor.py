"""What the lens and the sensor add to the painted scene: glare, vignetting, blur, noise.

All of it works on display values (uint8), through OpenCV calls on whole frames or
small regions, so one 1280×720 frame costs a few milliseconds on one core:

* glare: each mirror highlight is a Gaussian blob centred where the lamp's reflection
  in the glossy plane reaches the camera, weighted per pixel by the gloss of the surface
  seen there (a bore interior does not mirror the lamp, the polished face does);
* vignetting: a fixed cos⁴-like gain map, cached per image size;
* a daylight shadow edge: a soft half-plane gain;
* blur: Gaussian defocus, plus a motion streak for long exposures;
* noise: shot + read noise whose variance follows the linear signal and the gain
  (σ² = g·a·x + (g·b)² in linear units, mapped through the sRGB curve), drawn from a fixed
  bank of Gaussian samples at a per-frame random offset — deterministic by seed and
  much cheaper than drawing 2.8 million normals per frame.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from .lighting import Lighting, Shadow
from .raster import Canvas

SHOT_A = 0.0004
"""Shot-noise coefficient: σ² = g·a·x at unit gain (x linear, full scale 1)."""
NOISE_BANK_MARGIN = 64
_NOISE_SCALE = 32.0
"""The bank stores N(0, 1)·32 (clipped at ±8σ)."""


@lru_cache(maxsize=4)
def vignette_map(width: int, height: int, strength: float = 0.35) -> np.ndarray:
    """(H, W, 3) uint8 gain (255 = 1): 1 at the centre, 1 − strength at the corners (r⁴-shaped)."""
    y, x = np.mgrid[0:height, 0:width].astype(np.float32)
    r2 = ((x - 0.5 * (width - 1)) ** 2 + (y - 0.5 * (height - 1)) ** 2) / (0.25 * (width ** 2 + height ** 2))
    g = 1.0 - strength * r2 * r2 ** 0.5
    g8 = np.clip(np.round(255.0 * g), 0, 255).astype(np.uint8)
    return cv2.merge([g8, g8, g8])


@lru_cache(maxsize=2)
def noise_bank(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Standard normal samples ×32 for (H + 2m, W + 2m, 3), fixed for the process.

    Stored as two uint8 arrays, the positive and the negative parts, so adding the noise
    is two saturating uint8 operations instead of a round trip through int16.
    """
    rng = np.random.default_rng(20240601)
    m = NOISE_BANK_MARGIN
    n = rng.standard_normal((height + 2 * m, width + 2 * m, 3), dtype=np.float32) * _NOISE_SCALE
    n = np.clip(np.round(n), -255, 255)
    return np.maximum(n, 0).astype(np.uint8), np.maximum(-n, 0).astype(np.uint8)


@lru_cache(maxsize=64)
def sigma_lut(gain: float, read: float) -> np.ndarray:
    """(256,) uint8: noise σ in display levels ×4 for each display value, at this gain."""
    v = np.arange(256, dtype=np.float64) / 255.0
    x = np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)  # back to linear
    sig_lin = np.sqrt(gain * SHOT_A * x + (gain * read) ** 2)
    dvdx = np.where(x <= 0.0031308, 12.92, (1.055 / 2.4) * np.power(np.maximum(x, 1e-6), 1 / 2.4 - 1))
    sig = np.minimum(255.0 * dvdx * sig_lin, 60.0)
    return np.clip(np.round(4.0 * sig), 0, 255).astype(np.uint8)


def noise_sigma(gain: float, read: float) -> np.ndarray:
    """(256,) the noise σ that ``add_noise`` gives each display value, in display levels."""
    return sigma_lut(round(float(gain), 2), float(read)).astype(np.float64) / 4.0


def add_glare(canvas: Canvas, lighting: Lighting, body_z: float, face_z: float) -> list[tuple[float, float]]:
    """Add the mirror highlights of ``lighting.glare``; returns their pixel centres (socket plane)."""
    centres = []
    f = canvas.K[0, 0]
    for g in lighting.glare:
        lt = lighting.lights[g.light]
        if lt.position is None:
            continue
        for z_plane, group in ((face_z, 1), (body_z, 0)):
            P = _mirror_point(canvas.cam_pos, np.asarray(lt.position), z_plane)
            if P is None:
                continue
            z_cam = float(canvas.to_cam(P[None])[0, 2])
            if z_cam <= 20:
                continue
            uv = canvas.project(P[None])[0]
            if group == 1:
                centres.append((float(uv[0]), float(uv[1])))
            _blob(canvas, uv, g.sigma_mm * f / z_cam, 255.0 * g.strength, group)
    return centres


def _mirror_point(cam: np.ndarray, lamp: np.ndarray, z_plane: float) -> np.ndarray | None:
    """Where the lamp's reflection in the plane z = z_plane is seen from the camera (socket frame)."""
    mirrored = lamp.copy()
    mirrored[2] = 2.0 * z_plane - lamp[2]
    if cam[2] >= z_plane or lamp[2] >= z_plane:
        return None
    s = (z_plane - cam[2]) / (mirrored[2] - cam[2])
    return cam + s * (mirrored - cam)


def _blob(canvas: Canvas, uv: np.ndarray, sigma_px: float, peak: float, group: int) -> None:
    h, w = canvas.h, canvas.w
    rad = int(np.ceil(3.0 * sigma_px))
    x0, x1 = int(max(0, np.floor(uv[0]) - rad)), int(min(w, np.ceil(uv[0]) + rad + 1))
    y0, y1 = int(max(0, np.floor(uv[1]) - rad)), int(min(h, np.ceil(uv[1]) + rad + 1))
    if x1 <= x0 or y1 <= y0 or sigma_px < 0.5:
        return
    xs = np.exp(-0.5 * ((np.arange(x0, x1, dtype=np.float32) - uv[0]) / sigma_px) ** 2)
    ys = np.exp(-0.5 * ((np.arange(y0, y1, dtype=np.float32) - uv[1]) / sigma_px) ** 2)
    # integer arithmetic: blob (may exceed 255 — it saturates where the surface is glossy
    # enough) × per-pixel gloss of the surface seen / 255, added with saturation
    blob = np.minimum(np.outer(ys, xs) * np.float32(peak), np.float32(65535)).astype(np.uint16)
    table = np.where(canvas.group == group, canvas.gloss, 0).astype(np.uint16)
    weight = cv2.LUT(canvas.label[y0:y1, x0:x1], table.reshape(1, 256).astype(np.float32)).astype(np.uint16)
    add = cv2.multiply(blob, weight, scale=1.0 / 255.0)
    add8 = cv2.convertScaleAbs(add)  # saturates at 255
    roi = canvas.image[y0:y1, x0:x1]
    cv2.add(roi, cv2.merge([add8, add8, add8]), dst=roi)


def apply_optics(image: np.ndarray, lighting: Lighting, roi: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """Vignetting, the shadow edge, veiling glare and blur; returns a new uint8 image.

    roi (x0, y0, x1, y1): blur only there. Outside it the scene is the smoothly shaded
    body, which blur would not change; skipping it saves most of the blur's cost.
    """
    h, w = image.shape[:2]
    out = cv2.multiply(image, vignette_map(w, h), scale=1.0 / 255.0)
    if lighting.shadow is not None:
        out = _shadow(out, lighting.shadow)
    if lighting.veil > 0:
        out = cv2.add(out, (lighting.veil,) * 3 + (0,))
    x0, y0, x1, y1 = roi if roi is not None else (0, 0, w, h)
    if x1 - x0 < 8 or y1 - y0 < 8:
        return out
    # blur with the frame around the region as context (no artificial border inside the image)
    m = 8
    bx0, by0, bx1, by1 = max(0, x0 - m), max(0, y0 - m), min(w, x1 + m), min(h, y1 + m)
    patch = out[by0:by1, bx0:bx1]
    if lighting.blur_sigma_px > 0.3:
        patch = cv2.GaussianBlur(patch, (0, 0), lighting.blur_sigma_px)
    if lighting.motion_px >= 1.0:
        patch = cv2.filter2D(patch, -1, _motion_kernel(lighting.motion_px, lighting.motion_angle_deg))
    out[y0:y1, x0:x1] = patch[y0 - by0:y1 - by0, x0 - bx0:x1 - bx0]
    return out


def _shadow(image: np.ndarray, sh: Shadow) -> np.ndarray:
    h, w = image.shape[:2]
    nx, ny = sh.normal
    # signed distance from the edge line, in pixels, through the image centre offset by offset_px
    ramp_x = (np.arange(w, dtype=np.float32) - 0.5 * w) * np.float32(nx)
    ramp_y = (np.arange(h, dtype=np.float32) - 0.5 * h) * np.float32(ny)
    d = ramp_y[:, None] + ramp_x[None, :] - np.float32(sh.offset_px)
    t = np.clip(0.5 + d / np.float32(sh.softness_px), 0.0, 1.0)
    gain = (1.0 - (1.0 - sh.factor) * t) * 255.0
    g8 = gain.astype(np.uint8)
    return cv2.multiply(image, cv2.merge([g8, g8, g8]), scale=1.0 / 255.0)


def _motion_kernel(length: float, angle_deg: float) -> np.ndarray:
    k = int(np.ceil(length)) | 1
    ker = np.zeros((k, k), np.float32)
    c = (k - 1) / 2.0
    a = np.radians(angle_deg)
    dx, dy = np.cos(a) * length / 2.0, np.sin(a) * length / 2.0
    cv2.line(ker, (int(round(16 * (c - dx))), int(round(16 * (c - dy)))),
             (int(round(16 * (c + dx))), int(round(16 * (c + dy)))), 1.0, 1, cv2.LINE_AA, 4)
    return ker / max(float(ker.sum()), 1e-6)


def add_noise(image: np.ndarray, gain: float, read: float, rng: np.random.Generator,
              dst: np.ndarray | None = None) -> np.ndarray:
    """Signal-dependent sensor noise; ``gain`` ≥ 1 is the analogue gain of this exposure.

    dst: an (H, W, 3) uint8 array to write the result into (and return), else a new one."""
    h, w = image.shape[:2]
    bank = noise_bank(w, h)
    m = NOISE_BANK_MARGIN
    ox, oy = (int(v) for v in rng.integers(0, 2 * m + 1, size=2))
    n = (bank[0][oy:oy + h, ox:ox + w], bank[1][oy:oy + h, ox:ox + w])
    pos, neg = n
    sig = cv2.LUT(image, sigma_lut(round(float(gain), 2), float(read)))
    # noise in display levels = (σ·4) · (|N|·32) / 128, added and subtracted with saturation
    out = cv2.add(image, cv2.multiply(sig, pos, scale=1.0 / 128.0))
    return cv2.subtract(out, cv2.multiply(sig, neg, scale=1.0 / 128.0), dst=dst)
