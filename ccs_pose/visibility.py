"""The ideal observer's bound: which circles of a frame with ground truth a single frame shows at all.

A method that misses a circle may be at fault, or the frame may not hold it: in the dark a
rim's step is a fraction of a pixel's noise σ, and only its integral along the whole rim can
stand out. So for each circle the truth's pose and intrinsics put its ellipse where it is, and
the rim's step is read there exactly as ``robust.faint`` reads it (rays normal to the ellipse,
outside band minus inside band, sectors weighed by their rays, the sleeves' rays on the shroud
left out), with no search at all: shift 0, scale 1. In units of the step's noise σ (the crop's
own noise estimate, as ``darkness.edge_image`` has it, through the statistic's exact white-noise
norm, ``Params.faint_exact_noise``), that is what an observer that knows
where to look sees, with one hypothesis a circle and nothing lost to a search. A sleeve's
centre is also its pin's, which in the dark is a bright blob where its rim is not: it counts
as seen when either is, the blob read as ``robust.pins`` reads it (the difference of Gaussians
at the pin's size) at the pin tip's true image, over that filter's white-noise σ.

A circle is visible to it when the step stands ``IDEAL_SIGMAS`` σ clear: one-sided, a rim that
is not there reaches 3 σ with probability 1.35e-3, so over a frame's ten circles about one
frame in a hundred sees a circle that is not there. A frame whose eight PnP centres
(``model.CENTRE_SOURCES``: a DC bore's rim or its pin) are all visible is one where all 8 can
be had from that frame alone; one that is not needs more frames (stacking) or another sensor.

This reads the truth: it belongs to evaluation (``ccs-viz eval``), never to the pipeline.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import cv2
import numpy as np

from .conics import predict_circles_at
from .darkness import edge_image
from .frame import Rect, Rectangles
from .model import CENTRE_SOURCES, CIRCLES, DIMENSIONS, PIN_TIP_DEPTH_MM, RIM_CHAMFER_MM, SLEEVE_PIN_TIP_DEPTH_MM
from .robust.boxes import robust_crop
from .robust.faint import PINS as DC_PINS
from .robust.faint import _crowding, rim_step
from .robust.measure import SHROUD, SLEEVES
from .robust.pins import BLOB_RADIUS_MM, SURROUND
from .robust.predict import Prediction

IDEAL_SIGMAS = 3.0
"""The step (noise σ) from which a circle is visible to the ideal observer: a one-sided false-alarm
rate of 1.35e-3 a circle (see the module)."""
PINS = tuple(DC_PINS.values())
"""The DC pins: bright tips in their dark bores, so their step is inside minus outside."""


def circle_steps(gray: np.ndarray, truth: Mapping[str, Any], dark_smoothed_contrast: float) -> dict[int, float]:
    """Circle id → its rim's step on its true ellipse, in noise σ (a circle outside the crop, or
    with too few of its rays inside it, is left out). ``gray``: the whole frame; ``truth``: its
    ground truth (``R``, ``t_mm``, ``K``, ``rects_exact``, ``variant``)."""
    K = np.asarray(truth["K"], float)
    R, t = np.asarray(truth["R"], float), np.asarray(truth["t_mm"], float)
    h, w = gray.shape[:2]
    boxes = truth.get("rects_exact") or {}
    rects = Rectangles(*(Rect(*boxes[k]) if boxes.get(k) else None for k in ("upper", "lower")))
    if rects.upper is None:
        return {}
    crop = robust_crop(rects, w, h)
    sub = gray[int(crop.y1):int(crop.y2), int(crop.x1):int(crop.x2)]
    sigma_n = max(edge_image(sub, dark_smoothed_contrast)[1].noise_sigma, 0.05)
    pred = true_ellipses(R, t, K, truth.get("variant") or {})
    origin = (int(crop.x1), int(crop.y1))
    out = {}
    for cid, e in pred.items():
        found = rim_step(sub, origin, e.centre, e.axes, e.angle_deg, sigma_n,
                         _crowding(pred, cid) if cid == SHROUD else None, exact_noise=True)
        if found is not None:
            out[cid] = -found[0] if cid in PINS else found[0]
    blobs = _pin_blobs(sub, origin, R, t, K, sigma_n)
    for cid, snr in blobs.items():
        out[cid] = max(out.get(cid, -np.inf), snr)
    return out


def _pin_blobs(sub: np.ndarray, origin: tuple[int, int], R: np.ndarray, t: np.ndarray, K: np.ndarray,
               sigma_n: float) -> dict[int, float]:
    """Sleeve id → its pin's blob at the tip's true image: the difference of Gaussians of
    ``robust.pins`` (its scale from the true distance) over its white-noise σ."""
    dist = float(np.ravel(t)[2])
    if dist <= 0:
        return {}
    s = max(1.0, BLOB_RADIUS_MM * float(K[0, 0] + K[1, 1]) / 2 / dist)
    s2 = s * SURROUND
    g = sub.astype(np.float32)
    inner = cv2.GaussianBlur(g, (0, 0), s)
    dog = inner - cv2.GaussianBlur(inner, (0, 0), s * math.sqrt(SURROUND ** 2 - 1))
    # the DoG's kernel is G(s) − G(s·SURROUND); its L2 norm times the pixels' σ is its noise σ
    norm2 = 1 / (4 * math.pi * s * s) + 1 / (4 * math.pi * s2 * s2) - 1 / (math.pi * (s * s + s2 * s2))
    sigma = sigma_n * math.sqrt(norm2)
    X = np.array([[*CIRCLES[c].center_mm, SLEEVE_PIN_TIP_DEPTH_MM] for c in SLEEVES])
    uvw = (X @ R.T + np.ravel(t)) @ K.T
    uv = uvw[:, :2] / uvw[:, 2:] - np.asarray(origin, float)
    h, w = dog.shape
    out = {}
    for c, (u, v) in zip(SLEEVES, uv):
        if 0 <= u < w - 1 and 0 <= v < h - 1:
            out[c] = float(cv2.getRectSubPix(dog, (1, 1), (float(u), float(v)))[0, 0]) / sigma
    return out


def true_ellipses(R: np.ndarray, t: np.ndarray, K: np.ndarray, variant: Mapping[str, Any]) -> dict[int, Prediction]:
    """Each circle's image ellipse at the truth's pose: a rim along the middle of its chamfer (the
    variant's, else the socket model's), a pin at its tip."""
    chamfer = float(variant.get("chamfer_mm", RIM_CHAMFER_MM))
    sleeve = float(variant.get("sleeve_rim_mm", DIMENSIONS["sleeve_rim_chamfer"].mm))
    deltas = list(variant.get("sleeve_deltas_mm") or (0.0,) * len(SLEEVES))
    circles = {}
    for cid, c in CIRCLES.items():
        r, z = c.radius_mm, 0.0
        if cid in PINS:
            z = PIN_TIP_DEPTH_MM
        elif cid in SLEEVES:
            r += float(deltas[SLEEVES.index(cid)]) - sleeve / 2
            z = sleeve / 2
        else:
            r, z = r - chamfer / 2, chamfer / 2
        circles[cid] = (*c.center_mm, r, z)
    return {cid: Prediction(*v["ellipse"]) for cid, v in predict_circles_at(R, t, K, circles).items()}  # type: ignore[misc]


def pnp_visible(steps: Mapping[int, float], sigmas: float = IDEAL_SIGMAS) -> list[bool]:
    """For each of the eight PnP centres, whether one of its circles is visible."""
    return [any(steps.get(c, -np.inf) >= sigmas for c in ids) for ids in CENTRE_SOURCES]


def summary(steps_by_frame: Sequence[Mapping[int, float]], sigmas: float = IDEAL_SIGMAS) -> dict[str, float]:
    """Over frames: the share whose eight centres are all visible (``all8``), the share with at least
    6 and 4 (``ge6``, ``ge4``), and each circle's visible share (``c1`` … ``c10``)."""
    n = len(steps_by_frame)
    if not n:
        return {"n": 0.0}
    counts = [sum(pnp_visible(s, sigmas)) for s in steps_by_frame]
    out = {"n": float(n), "all8": sum(c == 8 for c in counts) / n, "ge6": sum(c >= 6 for c in counts) / n,
           "ge4": sum(c >= 4 for c in counts) / n}
    for cid in CIRCLES:
        out[f"c{cid}"] = sum(s.get(cid, -np.inf) >= sigmas for s in steps_by_frame) / n
    return out
