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


# ----------------------------------------------------------------------------- the inlet's depths
# Where each number comes from. The standards that fix a CCS Type 1 inlet's dimensions are
# SAE J1772 (the AC part: shroud, five sleeves) and IEC 62196-3:2022, configuration FF
# ("Combo 1": the DC part); their standard sheets are not public and were not consulted, so
# no number below is quoted from them. The circles' positions and radii are the thesis's
# (its Figure 4.20 and its size ratios: measured by the thesis on a real inlet; see
# docs/socket-model.md). Everything else is ASSUMED: plausible values for a production inlet,
# which the simulator renders and the pipeline never relies on as exact (the rims' edge depth
# is estimated per frame: ``rim_depth``). Replace an assumed value by a measured one by
# measuring a real inlet with callipers and a depth gauge; the tolerances say how far the
# simulator varies it (``sim.variants``, family ``tolerance``).


RIM_CHAMFER_RANGE_MM = (0.0, 2.0)
"""ASSUMED: the radii of the rounded rims of the DC bores and the shroud on real makes, from a
sharp edge to 2 mm (``DIMENSIONS["rim_chamfer"]`` is the nominal the simulator varies about)."""


@dataclass(frozen=True)
class Dimension:
    """One dimension of the inlet: nominal value, ± tolerance the simulator varies, its source."""

    mm: float
    tolerance_mm: float
    source: str


THESIS = "thesis (Fig. 4.20 and size ratios; measured by the thesis on a real inlet)"
ASSUMED = "assumed (no public standard sheet consulted; plausible for a moulded inlet)"

DIMENSIONS: dict[str, Dimension] = {
    "large_radius": Dimension(LARGE_RADIUS_MM, 0.2, THESIS),
    "rim_chamfer": Dimension(0.6, 0.6, ASSUMED + "; rounded rim of the DC bores and the shroud, 0–2 mm on real makes"),
    "sleeve_rim_chamfer": Dimension(0.3, 0.3, ASSUMED + "; rounded rim of the five sleeve holes"),
    "sleeve_hole_radius": Dimension(0.0, 0.2, ASSUMED + "; deviation of a sleeve hole from the thesis's radius"),
    "dc_bore_depth": Dimension(20.0, 2.0, ASSUMED),
    "dc_pin_tip_depth": Dimension(5.0, 1.0, ASSUMED + "; tips of the DC pins below the face (circles 3, 4)"),
    "sleeve_pin_tip_depth": Dimension(2.5, 1.0, ASSUMED + "; tips of the pins in sleeves 5–9 below the face"),
    "shroud_depth": Dimension(15.0, 2.0, ASSUMED + "; J1772 shroud bore"),
    "shroud_ring_outer_radius": Dimension(19.0, 0.5, ASSUMED + "; outside of the raised J1772 ring"),
    "dc_boss_margin": Dimension(3.2, 0.5, ASSUMED + "; DC boss face beyond the bores' rims"),
    "flange_depth": Dimension(8.0, 4.0, ASSUMED + "; housing flange behind the face, varies by make"),
    "rim_edge_depth": Dimension(
        sum(RIM_CHAMFER_RANGE_MM) / 2, (RIM_CHAMFER_RANGE_MM[1] - RIM_CHAMFER_RANGE_MM[0]) / 2,
        ASSUMED + "; where below the face a rim's measured edge lies: its strongest gradient is on its "
        "rounding, between the face (a sharp rim, or light grazing the rounding) and the rounding's foot "
        "on the wall (its radius deep); where between, the light and the view decide, so the middle of "
        "RIM_CHAMFER_RANGE_MM ± half its width"),
}
"""Every dimension of the inlet beyond the circles' centres, with its tolerance and source."""

RIM_CHAMFER_MM = DIMENSIONS["rim_chamfer"].mm
PIN_TIP_DEPTH_MM = DIMENSIONS["dc_pin_tip_depth"].mm
SLEEVE_PIN_TIP_DEPTH_MM = DIMENSIONS["sleeve_pin_tip_depth"].mm
SHROUD_RING_OUTER_MM = DIMENSIONS["shroud_ring_outer_radius"].mm
DC_BOSS_MARGIN_MM = DIMENSIONS["dc_boss_margin"].mm
RIM_EDGE_DEPTH_MM = DIMENSIONS["rim_edge_depth"].mm
"""Where below the face the rims' measured edges are expected before a frame's depth shows it
(``Params.rim_depth_mm``'s default): the middle of the range a rounded rim's edge can sit in."""
RIM_EDGE_DEPTH_SIGMA_MM = DIMENSIONS["rim_edge_depth"].tolerance_mm
"""The doubt about it (``Params.rim_depth_prior_sigma_mm``): half the range, so that 1 σ spans
every rounding of 0-2 mm and the wall seen inside a sharp rim."""


def _ring_top_profile() -> tuple[np.ndarray, np.ndarray]:
    """Points across the J1772 ring's flat top (z = 0), on six radii from 16.2 to 18.7 mm.

    The top runs from the shroud's rim (15.7 mm) to the ring's outside (19 mm); the points
    leave the top where the latch stands. A depth map smears each edge over a few pixels,
    so the points sample the whole profile across the top: ``rim_depth`` fits the face's
    depth and the smear from both sides together.
    """
    pts, radii = [], []
    sx, sy = CIRCLES[10].center_mm
    for r in np.linspace(16.2, 18.7, 6):
        for a in np.linspace(0.0, 2.0 * np.pi, 48, endpoint=False):
            x, y = sx + r * np.cos(a), sy + r * np.sin(a)
            if abs(x) < 6.5 and y < sy:  # the latch on top of the ring
                continue
            pts.append((x, y, 0.0))
            radii.append(r)
    return np.array(pts, dtype=np.float64), np.array(radii, dtype=np.float64)


RING_TOP_POINTS_MM, RING_TOP_RADII_MM = _ring_top_profile()
"""(n, 3) socket-frame points on the ring's flat top and (n,) their radii from the shroud's centre."""
RING_TOP_EDGES_MM = (CIRCLES[10].radius_mm, SHROUD_RING_OUTER_MM)
"""Inner and outer radius of the ring's flat top: the shroud's rim and the ring's outside."""
