"""With the upper box alone, the pose's roll read again from the pins' glows, free of its own guess.

Without a lower (DC) box, nothing but the pattern's own reading places the DC side: the first look
predicts it from the upper box turned by a guessed roll (``boxes.ONE_BOX_ROLLS_DEG``), and every
later fit is made in a window round where the pose before put it. On a dark crop a DC pin's edge
fit so made can sit on its glow's flank or on noise a roll off, within its lit ring's σ, and the
sleeves' fits follow: a pose 5-10° off in roll then fits all its centres within their σ and the
face plane, which knows the tilt, cannot see the roll.

The pins' glows are what such a crop shows plainly (``pins``): each is looked for here as the
strongest blob in a window as wide as it can be without reaching a neighbour's (a DC pin's: half
the two DC pins' spacing, which a roll error of about 17° still leaves it inside; a sleeve pin's:
its own hole), so where the glow lies does not depend on where the pose put it. The glows' offsets
from where the pose images the pins' tips are fitted by an image-plane similarity (shift, scale
and turn); its turn is the roll the pose missed. Its σ: each glow's peak noise (``sigma.of_pin``,
at the blob's scale) and its pin lit from one side (its centre anywhere up to the pin's radius
towards the light: ``sigma.of_sleeve_glow``), scaled up where the glows scatter more about the fit.
A shared light moves every glow alike, which the shift takes up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from ..geometry import R_from_rvec
from ..model import CIRCLES, LARGE_RADIUS_MM
from . import pins, predict
from . import sigma as centre_sigma
from .state import Look

DC_PINS = (3, 4)
"""The DC pins (their tips at ``Params.pin_depth_mm``): the roll's long lever, 42 mm below the shroud."""
DC_PIN_SPACING_MM = CIRCLES[4].center_mm[0] - CIRCLES[3].center_mm[0]
"""How far apart the two DC pins stand: a DC pin's window reaches half of it, so never the other pin."""
MIN_GLOWS = 3
"""Fewest glows for the similarity's four unknowns to leave a residual."""


@dataclass(frozen=True)
class FreeRoll:
    """The turn (about the camera's axis, degrees) that takes the pose's pin tips to the glows found."""

    deg: float
    sigma_deg: float
    glows: tuple[int, ...]
    """The circles whose pins' glows were found."""


def applies(look: Look) -> bool:
    """Whether the roll is checked: no lower box placed the DC side, and the crop's pins are looked
    for as blobs (``pins._applies``: dim or smoothed, where the pins are its brightest things)."""
    d = look.scene.darkness
    return (look.frame.rects.lower is None and d is not None and look.p.dark_pins
            and (d.cnr < look.p.dark_pin_max_cnr or d.smoothed))


def doubts(look: Look, rvec: np.ndarray, tvec: np.ndarray, alpha: float) -> list[str]:
    """Why the pose's roll is doubtful: the glows turn it beyond the two-sided ``alpha`` quantile of
    their σ."""
    free = free_roll(look, rvec, tvec)
    if free is None or not free.sigma_deg > 0:
        return []
    z = abs(free.deg) / free.sigma_deg
    if z <= NormalDist().inv_cdf(1.0 - alpha / 2.0):
        return []
    return [f"the pins' glows, found free of the pose's roll, turn it by {free.deg:+.1f}° ({z:.1f}σ): no lower "
            "box placed the DC side and the roll is not the pose's"]


def free_roll(look: Look, rvec: np.ndarray, tvec: np.ndarray) -> FreeRoll | None:
    """The roll the glows show against the pose; None with fewer than ``MIN_GLOWS`` or no DC pin's."""
    glows = _glows(look, rvec, tvec)
    if len(glows) < MIN_GLOWS or not any(c in DC_PINS for c, *_ in glows):
        return None
    pred = np.array([g[1] for g in glows])
    found = np.array([g[2] for g in glows])
    w = 1.0 / np.array([g[3] for g in glows]) ** 2
    q = pred - np.sum(pred * w[:, None], axis=0) / np.sum(w)
    # found − pred = shift + (scale − 1)·q + turn·J q, J the quarter turn (image y down: turn > 0 is clockwise)
    A = np.zeros((2 * len(glows), 4))
    A[0::2, 0], A[1::2, 1] = 1.0, 1.0
    A[0::2, 2], A[1::2, 2] = q[:, 0], q[:, 1]
    A[0::2, 3], A[1::2, 3] = -q[:, 1], q[:, 0]
    sw = np.repeat(np.sqrt(w), 2)
    Aw, bw = A * sw[:, None], (found - pred).ravel() * sw
    info = Aw.T @ Aw
    try:
        cov = np.linalg.inv(info)
    except np.linalg.LinAlgError:
        return None
    x = cov @ Aw.T @ bw
    res = bw - Aw @ x
    dof = len(bw) - 4
    s2 = max(float(res @ res) / dof, 1.0) if dof > 0 else 1.0
    return FreeRoll(math.degrees(x[3]), math.degrees(math.sqrt(s2 * cov[3, 3])), tuple(g[0] for g in glows))


def _glows(look: Look, rvec: np.ndarray, tvec: np.ndarray) -> list[tuple[int, np.ndarray, np.ndarray, float]]:
    """Each pin whose glow stands clear of the noise in its window: (circle, where the pose images its
    tip, the glow's centre, its σ), full-image px."""
    tr, p = look.tr, look.p
    if tr.crop is None:
        return []
    K = look.frame.intrinsics.K
    pred = predict.at_depth(R_from_rvec(rvec), tvec, K, p)
    px_mm = float(K[0, 0]) / max(float(np.ravel(tvec)[2]), 1.0)
    x0, y0 = int(tr.crop.x1), int(tr.crop.y1)
    out = []
    small, small_sigma = pins.blob_image(look)
    tips = pins.project(np.array([CIRCLES[c].center_mm for c in pins.PIN_IDS], float), p.sleeve_pin_depth_mm,
                         (rvec, tvec), look.frame.intrinsics)
    s_small = max(1.0, pins.BLOB_RADIUS_MM / LARGE_RADIUS_MM * (look.scene.large_px or 20.0))
    for c, tip in zip(pins.PIN_IDS, tips):
        if c in pred:
            reach = max(pins.WINDOW_MIN_PX, pins.WINDOW * pred[c].axes[1])
            r_pin = centre_sigma.sleeve_pin_mm(c) * px_mm
            out += _glow(c, small, small_sigma, tip, reach, (x0, y0), look, 1.0, r_pin)
    r_dc = CIRCLES[3].radius_mm * px_mm
    big, big_sigma, s_big = _dc_blob_image(look, r_dc)
    reach = 0.5 * DC_PIN_SPACING_MM * px_mm
    for c in DC_PINS:
        if c in pred:
            out += _glow(c, big, big_sigma, pred[c].centre, reach, (x0, y0), look, s_big / s_small, r_dc)
    return out


def _glow(cid: int, dog: np.ndarray, noise: float, at: np.ndarray, reach: float, origin: tuple[int, int],
          look: Look, scale: float, r_pin_px: float) -> list[tuple[int, np.ndarray, np.ndarray, float]]:
    """The pin's glow as ``pins`` finds a blob, in a window of radius ``reach`` round ``at``; its σ the
    peak's noise at the filter's ``scale`` (relative to ``pins``') and the pin lit from one side."""
    h, w = dog.shape
    peak = pins.strongest(dog, at[0] - origin[0], at[1] - origin[1], reach, w, h)
    if peak is None or peak[2] < pins.gate(look, reach) * noise:
        return []
    sigma = math.hypot(scale * centre_sigma.of_pin(peak[2] / noise), centre_sigma.of_sleeve_glow(r_pin_px))
    return [(cid, np.asarray(at, float), np.array([peak[0] + origin[0], peak[1] + origin[1]]), sigma)]


def _dc_blob_image(look: Look, r_px: float) -> tuple[np.ndarray, float, float]:
    """The crop's difference of Gaussians at a DC pin's size (its inner σ r/√2, a disc's best match),
    its noise σ and that inner σ."""
    s = max(1.0, r_px / math.sqrt(2.0))
    dog, sigma = pins.dog_at(look.scene.gray().astype(np.float32), s)
    return dog, sigma, s
