"""The car around the socket: paint, panel lines, the charge-port door, reflections.

A handful of cars is made once per process from fixed seeds and cached, so rendering a
frame never pays for building its background. A frame picks its car by index.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from .socket3d import Material

N_CARS = 8

_PAINTS = (  # linear albedo (B, G, R)
    ("white", (0.70, 0.70, 0.68)),
    ("silver", (0.34, 0.35, 0.35)),
    ("black", (0.025, 0.025, 0.027)),
    ("red", (0.035, 0.04, 0.42)),
    ("blue", (0.33, 0.11, 0.04)),
    ("grey", (0.12, 0.12, 0.12)),
    ("green", (0.05, 0.14, 0.05)),
    ("pearl", (0.55, 0.58, 0.60)),
)


@dataclass(frozen=True)
class Car:
    """One car body: everything is fixed per car, nothing per frame."""

    index: int
    paint_name: str
    paint: Material
    gap_x_mm: float
    """A vertical panel gap (door/fender seam) at this x on the body plane."""
    crease_y_mm: float
    """A horizontal character line: below it the body tilts by ``crease_tilt_deg``."""
    crease_tilt_deg: float
    door_side: int
    """-1: the charge-port door is hinged on the left edge of the pocket, +1 on the right."""
    door_open_deg: float
    reflection_gain: float
    """How strongly the environment (garage clutter) shows in the paint, display levels."""
    seed: int


def car(index: int) -> Car:
    """Car number ``index`` (0..N_CARS-1)."""
    if not 0 <= index < N_CARS:
        raise ValueError(f"car index must be 0..{N_CARS - 1}, got {index}")
    rng = np.random.default_rng([7919, index])
    name, albedo = _PAINTS[index]
    return Car(index=index, paint_name=name, paint=Material(albedo, spec=0.05, shininess=6.0, gloss=230),
               gap_x_mm=float(rng.choice([-1, 1]) * rng.uniform(120, 260)),
               crease_y_mm=float(rng.uniform(-150, -90) if rng.random() < 0.5 else rng.uniform(140, 200)),
               crease_tilt_deg=float(rng.uniform(8, 20)), door_side=int(rng.choice([-1, 1])),
               door_open_deg=float(rng.uniform(140, 165)), reflection_gain=float(rng.uniform(12, 40)), seed=index)


@lru_cache(maxsize=N_CARS)
def reflection_texture(index: int, width: int, height: int, margin: int) -> np.ndarray:
    """(H + 2m, W + 2m, 3) uint8 blurred clutter (garage, lights, people) reflected in the paint.

    Values 0..255 are scaled by the car's ``reflection_gain`` and added to the paint;
    the frame picks a window that moves with the camera, as a reflection does.
    """
    rng = np.random.default_rng([104729, index])
    h, w = height + 2 * margin, width + 2 * margin
    small = np.zeros((h // 4, w // 4, 3), np.float32)
    for _ in range(60):
        x, y = rng.integers(0, w // 4), rng.integers(0, h // 4)
        sx, sy = rng.integers(4, w // 10), rng.integers(3, h // 8)
        c = rng.uniform(0.0, 1.0, 3) * rng.uniform(0.2, 1.0)
        cv2.rectangle(small, (int(x), int(y)), (int(x + sx), int(y + sy)), c.tolist(), -1)
    for _ in range(6):  # ceiling lights: bright bars
        x, y = rng.integers(0, w // 4), rng.integers(0, h // 4)
        cv2.line(small, (int(x), int(y)), (int(x + rng.integers(20, 120)), int(y + rng.integers(-10, 10))),
                 (1.0, 1.0, 1.0), int(rng.integers(2, 5)))
    # one blur at quarter resolution stands for the blur there (σ 3) and the one a full-size
    # image would get (σ 6 = 1.5 here): within one level of blurring at full size, at 1/20 of the cost
    small = cv2.GaussianBlur(small, (0, 0), float(np.hypot(3.0, 6.0 / 4)))
    small = np.clip(small * car(index).reflection_gain, 0, 255).astype(np.uint8)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)
