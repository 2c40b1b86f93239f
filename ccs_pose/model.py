"""The CCS Type 1 inlet as the pipeline knows it: ten circles and eight PnP centres.

Socket frame (thesis Figure 4.20): millimetres, x to the right, y down, z into the
socket face; every rim lies in the plane z = 0. A camera looking straight at the
socket therefore sees ``R ≈ I`` and ``t ≈ (x, y, distance)``.

Circle ids follow the thesis's Figure 4.14 (1-based); the eight PnP centres follow
the thesis's ``known_center`` order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LARGE_RADIUS_MM = 9.5
"""Radius of the DC bores; the thesis states every other size as a ratio of it."""

SIZE_RATIOS: dict[str, float] = {"small": 0.35, "medium": 0.55, "large": 1.0, "xlarge": 1.65}


@dataclass(frozen=True)
class Circle:
    """One of the ten circles the classifier looks for."""

    id: int
    what: str
    center_mm: tuple[float, float]
    size: str

    @property
    def radius_mm(self) -> float:
        return SIZE_RATIOS[self.size] * LARGE_RADIUS_MM


CIRCLES: dict[int, Circle] = {
    c.id: c
    for c in (
        Circle(1, "DC- bore, outer", (-12.67, 39.79), "large"),
        Circle(2, "DC+ bore, outer", (12.67, 39.79), "large"),
        Circle(3, "DC- pin, inner", (-12.67, 39.79), "small"),
        Circle(4, "DC+ pin, inner", (12.67, 39.79), "small"),
        Circle(5, "signal sleeve, left", (-10.5, 4.63), "small"),
        Circle(6, "signal sleeve, right", (10.5, 4.63), "small"),
        Circle(7, "AC sleeve, upper left", (-7.5, -8.14), "medium"),
        Circle(8, "ground sleeve, bottom", (0.0, 9.32), "medium"),
        Circle(9, "AC sleeve, upper right", (7.5, -8.14), "medium"),
        Circle(10, "J1772 shroud bore", (0.0, -1.76), "xlarge"),
    )
}

CIRCLE_IDS: tuple[int, ...] = tuple(sorted(CIRCLES))

# The eight distinct PnP centres: (circle ids that provide it, in order of preference).
# Centres 0 and 1 are the DC bores, found either as the outer rim (1, 2) or, when that
# is missing, as the concentric pin (3, 4).
CENTRE_SOURCES: tuple[tuple[int, ...], ...] = ((1, 3), (2, 4), (5,), (6,), (7,), (8,), (9,), (10,))

CENTRES_MM: np.ndarray = np.array(
    [(*CIRCLES[ids[0]].center_mm, 0.0) for ids in CENTRE_SOURCES], dtype=np.float64
)
"""(8, 3) PnP object points in the socket frame, mm."""

LOWER_IDS = (1, 2, 3, 4)
"""Circles inside the detector's lower (DC) rectangle."""


def centre_index_of(circle_id: int) -> int:
    """Index (0..7) of the PnP centre a circle id provides."""
    for k, ids in enumerate(CENTRE_SOURCES):
        if circle_id in ids:
            return k
    raise ValueError(f"unknown circle id {circle_id}")


def circle_points_mm(circle_id: int, n: int = 64) -> np.ndarray:
    """(n, 3) points on a circle's rim in the socket frame, for drawing and checks."""
    c = CIRCLES[circle_id]
    phi = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.stack(
        [c.center_mm[0] + c.radius_mm * np.cos(phi), c.center_mm[1] + c.radius_mm * np.sin(phi), np.zeros(n)],
        axis=1,
    )
