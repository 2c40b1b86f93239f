"""Where each circle's rim should appear: from a plane map (the boxes, a match) or a pose at depth."""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from ..conics import homographies_at, predict_circles_h
from ..model import CIRCLES
from ..params import Params

MODEL = {cid: (*c.center_mm, c.radius_mm) for cid, c in CIRCLES.items()}
"""Circle id → (x, y, radius) in the socket frame, mm."""
PIN_IDS = (3, 4)
"""The DC pins: their tips stand below the face, inside the bores."""
PIN_BASE_MM = 20.0
"""Depth of the DC bores' floor, where the pins stand (a CCS1 inlet's bores are about 20 mm deep)."""


@dataclass(frozen=True)
class Prediction:
    """One circle's predicted image ellipse (full-image px)."""

    centre: np.ndarray
    """Ellipse centre (u, v)."""
    axes: tuple[float, float]
    """Semi-axes (major, minor)."""
    angle_deg: float
    axis_px: np.ndarray | None = None
    """A pin's image direction from its tip to its foot (the way its cylinder runs); None for a rim."""

    @property
    def ellipse(self) -> tuple[np.ndarray, tuple[float, float], float]:
        return self.centre, self.axes, self.angle_deg

    def moved(self, offset: np.ndarray) -> Prediction:
        return replace(self, centre=self.centre + offset)


Predictions = dict[int, Prediction]


def circle_z(cid: int, p: Params) -> float:
    """Effective depth below the face at which a circle's measured edge behaves (see Params)."""
    return p.pin_depth_mm if cid in PIN_IDS else p.rim_depth_mm


def from_map(H: np.ndarray) -> Predictions:
    """Every circle's ellipse through the socket plane → image map H (all at the face)."""
    return _typed(predict_circles_h(H, MODEL))


def at_depth(R: np.ndarray, t: np.ndarray, K: np.ndarray, p: Params) -> Predictions:
    """Each circle's image ellipse with the pose, at its effective depth (rims, pin tips), and for
    the pins the image direction in which their cylinders run (``axis_px``).

    ``predict_circles_at`` of the model at its depths, which depend on the parameters alone: the
    depths and the pins' ends are made once per parameters (``_depths``, ``_pin_ends``), not on
    each of a frame's predictions."""
    pred = _typed(predict_circles_h(homographies_at(R, t, K, _depths(p.pin_depth_mm, p.rim_depth_mm)), MODEL))
    pins = tuple(cid for cid in PIN_IDS if cid in pred)
    if pins:  # each pin's tip and foot, projected together
        ends = _pin_ends(pins, p.pin_depth_mm)
        uv = (ends @ R.T + np.ravel(t)) @ K.T
        uv = uv[:, :2] / uv[:, 2:]
        for j, cid in enumerate(pins):
            c = pred[cid]  # (built directly: dataclasses.replace costs more than the projection)
            pred[cid] = Prediction(c.centre, c.axes, c.angle_deg, uv[2 * j + 1] - uv[2 * j])
    return pred


@lru_cache(maxsize=8)
def _depths(pin_depth_mm: float, rim_depth_mm: float) -> tuple[float, ...]:
    """Each of ``MODEL``'s circles' effective depth (``circle_z``), in its order."""
    return tuple(pin_depth_mm if c in PIN_IDS else rim_depth_mm for c in MODEL)


@lru_cache(maxsize=8)
def _pin_ends(pins: tuple[int, ...], pin_depth_mm: float) -> np.ndarray:
    """(2 × pins, 3) each pin's tip (at its effective depth) and foot (``PIN_BASE_MM``), socket frame
    (read-only: shared between calls)."""
    ends = np.array([(*CIRCLES[cid].center_mm, z) for cid in pins for z in (pin_depth_mm, PIN_BASE_MM)])
    ends.flags.writeable = False
    return ends


def _typed(raw: dict[int, dict]) -> Predictions:
    return {cid: Prediction(*v["ellipse"]) for cid, v in raw.items()}  # type: ignore[misc]
