"""The YOLOv8 detector, emulated from the projected geometry (thesis §4.2.2).

* upper rectangle: encloses the J1772 part (circles 5–10): the box of the projected shroud
  rim (and the ground sleeve, which overhangs it) plus 1 mm;
* lower rectangle: encloses the DC part (circles 1–4): the box of both DC rims plus
  2.8 mm sideways and 1 mm up and down (the thesis's example file is 100×42 px at about
  350 mm, i.e. about 50×21 mm around 44.3×19 mm of bores);
* every corner jitters by ``jitter_px`` (Gaussian), as a network's boxes do;
* in poor light the network sometimes returns only the upper box, sometimes nothing.
  The thesis gives no rates; the ones below are a guess, stated here once;
* and it cannot find what the image does not show (the thesis: it fails "in complete
  darkness"). The emulation knows where the socket is, a network does not, so each
  outcome's chance is scaled by the socket's visibility: the contrast of its rims against
  the sensor noise (``rim_cnr``), through the Rose criterion — a feature below a
  contrast-to-noise ratio of about 1 is not seen at all, one above about 5 reliably.
"""

from __future__ import annotations

import numpy as np

from ..frame import Rect, Rectangles
from ..model import CIRCLES
from .raster import Canvas

OUTCOMES = {  # P(both), P(upper only); the rest is P(none)
    "led": (0.98, 0.02),
    "daylight": (0.93, 0.05),
    "dark": (0.65, 0.20),
    "glare": (0.70, 0.18),
}

ROSE_CNR = (1.0, 5.0)
"""Rim contrast-to-noise ratios at which detection starts, and at which it is no longer limited."""

UPPER_MARGIN_MM = (1.0, 1.0)
LOWER_MARGIN_MM = (2.8, 1.0)


def rim_points(circle_ids: tuple[int, ...], n: int = 48) -> np.ndarray:
    """(len·n, 3) socket-frame points on the rims (z = 0) of the given circles."""
    phi = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    out = []
    for cid in circle_ids:
        c = CIRCLES[cid]
        out.append(np.stack([c.center_mm[0] + c.radius_mm * np.cos(phi), c.center_mm[1] + c.radius_mm * np.sin(phi),
                             np.zeros(n)], axis=1))
    return np.concatenate(out)


def exact_boxes(canvas: Canvas) -> tuple[np.ndarray, np.ndarray]:
    """(4,) float upper and lower boxes x1, y1, x2, y2 from the geometry, before jitter."""
    return (_box(canvas, (10, 8), UPPER_MARGIN_MM), _box(canvas, (1, 2), LOWER_MARGIN_MM))


def _box(canvas: Canvas, ids: tuple[int, ...], margin_mm: tuple[float, float]) -> np.ndarray:
    pts = rim_points(ids)
    uv = canvas.project(pts)
    z = float(np.mean(canvas.to_cam(pts)[:, 2]))
    mx, my = (m * canvas.K[0, 0] / z for m in margin_mm)
    return np.array([uv[:, 0].min() - mx, uv[:, 1].min() - my, uv[:, 0].max() + mx, uv[:, 1].max() + my])


def detect(canvas: Canvas, condition: str, rng: np.random.Generator, jitter_px: float,
           cnr: float = np.inf) -> Rectangles:
    """The rectangles the network would return for this frame; ``cnr``: ``rim_cnr`` of the image."""
    upper, lower = exact_boxes(canvas)
    p_both, p_upper = OUTCOMES.get(condition, (0.95, 0.03))
    seen = visibility(cnr)
    draw = rng.random()
    jit = rng.normal(0.0, jitter_px, size=8) if jitter_px > 0 else np.zeros(8)
    if draw >= seen * (p_both + p_upper):
        return Rectangles()
    up = _to_rect(upper + jit[:4], canvas.w, canvas.h)
    if draw >= seen * p_both or up is None:
        return Rectangles(upper=up)
    return Rectangles(upper=up, lower=_to_rect(lower + jit[4:], canvas.w, canvas.h))


def detect_always(canvas: Canvas, rng: np.random.Generator, jitter_px: float) -> Rectangles:
    """Both boxes on every frame, jittered: a network trained with brightness augmentation,
    which still fires on a dark socket (what the method is held to: boxes on every frame)."""
    upper, lower = exact_boxes(canvas)
    jit = rng.normal(0.0, jitter_px, size=8) if jitter_px > 0 else np.zeros(8)
    return Rectangles(upper=_to_rect(upper + jit[:4], canvas.w, canvas.h),
                      lower=_to_rect(lower + jit[4:], canvas.w, canvas.h))


def visibility(cnr: float) -> float:
    """0..1: how far the socket's rims stand out of the noise, on the Rose criterion's ramp."""
    lo, hi = ROSE_CNR
    return float(np.clip((cnr - lo) / (hi - lo), 0.0, 1.0))


def rim_levels(image: np.ndarray, canvas: Canvas) -> tuple[float, float]:
    """(face, hole): median gray levels just outside and just inside the rims of circles 1, 2, 10."""
    pairs = _rim_level_pairs(image, canvas)
    if not pairs:
        return 0.0, 0.0
    return float(np.median([a for a, _ in pairs])), float(np.median([b for _, b in pairs]))


def _rim_level_pairs(image: np.ndarray, canvas: Canvas) -> list[tuple[float, float]]:
    h, w = image.shape[:2]
    phi = np.linspace(0.0, 2.0 * np.pi, 64, endpoint=False)
    rings = [(cid, k) for cid, ks in ((1, (1.15, 0.75)), (2, (1.15, 0.75)), (10, (1.05, 0.97))) for k in ks]
    pts = np.concatenate([np.stack([CIRCLES[c].center_mm[0] + k * CIRCLES[c].radius_mm * np.cos(phi),
                                    CIRCLES[c].center_mm[1] + k * CIRCLES[c].radius_mm * np.sin(phi),
                                    np.zeros_like(phi)], axis=1) for c, k in rings])
    uv = np.round(canvas.project(pts)).astype(int).reshape(len(rings), len(phi), 2)  # one projection for all
    ok = (uv[..., 0] >= 0) & (uv[..., 0] < w) & (uv[..., 1] >= 0) & (uv[..., 1] < h)
    out = []
    for j in range(0, len(rings), 2):  # (outside, inside) ring pairs
        levels = []
        for r in (j, j + 1):
            if ok[r].sum() < 16:
                break
            bgr = image[uv[r, ok[r], 1], uv[r, ok[r], 0]].astype(np.float64)
            levels.append(float(np.median(bgr @ np.array([0.114, 0.587, 0.299]))))
        if len(levels) == 2:
            out.append((levels[0], levels[1]))
    return out


def rim_cnr(image: np.ndarray, canvas: Canvas, noise_sigma: np.ndarray) -> float:
    """Contrast-to-noise ratio of the socket's rims in the noise-free image.

    For the two DC bores and the J1772 shroud (circles 1, 2, 10): the gray level just
    outside the rim (the face) against the level inside (the bore), medians over a ring of
    samples, divided by the sensor's noise σ at the face's level (``noise_sigma``: σ per
    display value, from the sensor model). The median over the three rims is returned;
    0 when they are out of the image.
    """
    ratios = []
    for outside, inside in _rim_level_pairs(image, canvas):
        face = int(np.clip(round(outside), 0, 255))
        ratios.append(abs(outside - inside) / max(float(noise_sigma[face]), 0.25))
    return float(np.median(ratios)) if ratios else 0.0


def _to_rect(box: np.ndarray, w: int, h: int) -> Rect | None:
    x1, y1, x2, y2 = (int(round(v)) for v in box)
    x1, x2 = max(0, min(w, x1)), max(0, min(w, x2))
    y1, y2 = max(0, min(h, y1)), max(0, min(h, y2))
    if x2 - x1 < 2 or y2 - y1 < 2:
        return None
    return Rect(x1, y1, x2, y2)
