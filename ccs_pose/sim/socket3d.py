"""The CCS Type 1 inlet in 3-D, as the renderer draws it.

Socket frame of ``ccs_pose.model``: millimetres, x right, y down, z *into* the face, every
circle's rim in the plane z = 0. Depths below the face are therefore positive z.

The ten circles keep the positions and radii of ``ccs_pose.model.CIRCLES``; what this
module adds is what the thesis's camera saw around them:

* circles 1, 2 are the rims of the DC bores (20 mm deep, rounded edges); circles 3, 4 are
  the metal DC pins standing in them, their tips 5 mm below the face, each with a
  touch-proof plastic cap as real CCS pins have;
* circle 10 is the rim of the J1772 shroud bore (15 mm deep) at the top of a raised ring;
* circles 5–9 are the holes of the pin sleeves: plastic tubes rising from the shroud's
  floor to the face, a metal pin inside each hole. The circle is the hole's rim, not the
  tube's outside: with the model's positions and radii, circles 5–9 come within 0.1 mm
  of the shroud's rim (8 even crosses it), which fits holes in tubes whose walls are
  moulded into the shroud wall, and no tube standing free in the cavity. So the tubes'
  outsides (2 mm and 2.5 mm walls) merge with the shroud wall and break circle 10's
  outline, while the holes stay clean;
* a web plate 3 mm behind the face joins the ring and the DC boss; a flange, screws,
  a latch catch, the car's charge-port pocket and its door complete the scene.

The dimensions that the thesis does not give (depths, wall thicknesses, pin sizes,
housing) are plausible values for a production inlet, stated here once.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from ..model import CIRCLES

# ----------------------------------------------------------------------------- materials
# Linear diffuse albedo (B, G, R); specular reflectance at normal incidence and Blinn-Phong
# exponent (the shader normalises the lobe, so a glossy surface's highlight peaks at
# spec·(n+8)/8 of the irradiance, ~7× the diffuse of black plastic); gloss (0..255: how
# strongly a lamp's mirror highlight shows on a flat patch of it).


@dataclass(frozen=True)
class Material:
    albedo: tuple[float, float, float]
    spec: float = 0.0
    shininess: float = 30.0
    gloss: int = 0


BLACK_PLASTIC = Material((0.032, 0.032, 0.034), spec=0.04, shininess=60.0, gloss=200)
"""The inlet's glossy black housing plastic."""
MATTE_PLASTIC = Material((0.026, 0.026, 0.028), spec=0.03, shininess=8.0, gloss=40)
"""Inside the bores: the same plastic, rougher, never polished by a plug."""
CAP_PLASTIC = Material((0.06, 0.06, 0.065), spec=0.04, shininess=20.0, gloss=80)
"""Touch-proof caps on the DC pins."""
METAL = Material((0.42, 0.47, 0.52), spec=0.6, shininess=25.0, gloss=255)
"""Silver-plated copper pins."""
SCREW = Material((0.30, 0.31, 0.32), spec=0.4, shininess=15.0, gloss=220)
POCKET = Material((0.05, 0.05, 0.05), spec=0.0, gloss=30)
"""The charge-port pocket's moulded liner."""

# ----------------------------------------------------------------------------- dimensions
FACE_Z = 0.0
"""Plane of every circle's rim."""
WEB_Z = 3.0
"""The plate joining shroud ring and DC boss, 3 mm behind the face."""
FLANGE_Z = 8.0
"""The housing flange the inlet is screwed to."""
POCKET_FLOOR_Z = 9.0
BODY_Z = -35.0
"""The car's outer body panel: 35 mm in front of the socket face."""

CHAMFER_MM = 0.6
"""Radius of the rounded rim of the DC bores and the shroud (a moulded edge, not a sharp corner)."""
SLEEVE_RIM_MM = 0.3
"""Radius of the rounded rim of the sleeve holes."""

DC_BORE_DEPTH = 20.0
DC_PIN_TIP_Z = 5.0
DC_CAP_RADIUS = 2.0
DC_CAP_Z = 4.4
DC_BOSS_MARGIN = 3.2
"""DC boss: a stadium 3.2 mm wider than the bores all round."""

SHROUD_DEPTH = 15.0
SHROUD_RING_OUTER = 19.0

SLEEVE_WALL = {"small": 2.0, "medium": 2.5}
"""Tube wall of the pin sleeves; the circle is the hole, the tube's outside is this much larger."""
SLEEVE_PIN_RADIUS = {"small": 0.8, "medium": 1.4}
SLEEVE_PIN_TIP_Z = 2.5
SLEEVE_HOLE_DEPTH = 11.0

LATCH = (-4.5, 4.5, -23.2, -20.3, -1.5)
"""Latch catch on top of the ring: x1, x2, y1, y2 (mm), front z (it protrudes 1.5 mm)."""

FLANGE_HALF = (42.0, 56.0)
FLANGE_CENTRE = (0.0, 17.0)
FLANGE_CORNER = 10.0
SCREWS = ((-35.0, -32.0), (35.0, -32.0), (-35.0, 66.0), (35.0, 66.0))
SCREW_RADIUS = 2.6

POCKET_HALF = (66.0, 82.0)
POCKET_CENTRE = (0.0, 17.0)
POCKET_CORNER = 18.0


def dc_centres() -> list[tuple[float, float]]:
    return [CIRCLES[1].center_mm, CIRCLES[2].center_mm]


def shroud_centre() -> tuple[float, float]:
    return CIRCLES[10].center_mm


def sleeve_ids() -> tuple[int, ...]:
    return (5, 6, 7, 8, 9)


def sleeve_outer_radius(circle_id: int) -> float:
    """Outside radius of the tube around hole ``circle_id`` (5–9), mm."""
    c = CIRCLES[circle_id]
    return c.radius_mm + SLEEVE_WALL[c.size]


# ----------------------------------------------------------------------------- outlines
# Outlines are fixed geometry: cached, and returned read-only so no caller can alter them.
def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@cache
def circle_xy(cx: float, cy: float, r: float, n: int) -> np.ndarray:
    """(n, 2) points on a circle, counter-clockwise in the socket's x–y plane."""
    phi = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return _frozen(np.stack([cx + r * np.cos(phi), cy + r * np.sin(phi)], axis=1))


@cache
def rounded_rect_xy(cx: float, cy: float, hx: float, hy: float, corner: float, n_corner: int = 6) -> np.ndarray:
    """(4·n_corner, 2) convex outline of a rounded rectangle."""
    pts = []
    for (sx, sy), a0 in (((1, 1), 0.0), ((-1, 1), 0.5 * np.pi), ((-1, -1), np.pi), ((1, -1), 1.5 * np.pi)):
        ox, oy = cx + sx * (hx - corner), cy + sy * (hy - corner)
        a = a0 + np.linspace(0.0, 0.5 * np.pi, n_corner)
        pts.append(np.stack([ox + corner * np.cos(a), oy + corner * np.sin(a)], axis=1))
    return _frozen(np.concatenate(pts))


@cache
def stadium_xy(c1: tuple[float, float], c2: tuple[float, float], r: float, n_half: int = 16) -> np.ndarray:
    """Convex outline of two circles of radius r joined by their tangents (c1 left of c2)."""
    a = np.linspace(0.5 * np.pi, 1.5 * np.pi, n_half)
    left = np.stack([c1[0] + r * np.cos(a), c1[1] + r * np.sin(a)], axis=1)
    b = np.linspace(-0.5 * np.pi, 0.5 * np.pi, n_half)
    right = np.stack([c2[0] + r * np.cos(b), c2[1] + r * np.sin(b)], axis=1)
    return _frozen(np.concatenate([right, left]))


@cache
def web_outline_xy() -> np.ndarray:
    """The web plate: convex hull of the shroud ring and the DC boss, 3 mm margin."""
    import cv2

    sc = shroud_centre()
    pts = np.concatenate([circle_xy(sc[0], sc[1], SHROUD_RING_OUTER + 3.0, 24),
                          stadium_xy(*dc_centres(), CIRCLES[1].radius_mm + DC_BOSS_MARGIN + 3.0, 8)])
    hull = cv2.convexHull(pts.astype(np.float32)).reshape(-1, 2)
    return _frozen(hull.astype(np.float64))


def with_z(xy: np.ndarray, z: float) -> np.ndarray:
    """Lift (n, 2) x–y points to (n, 3) at depth z."""
    return np.concatenate([xy, np.full((len(xy), 1), z)], axis=1)
