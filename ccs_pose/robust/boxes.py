"""What the detector's boxes alone say: the crop to search, and where the socket plane lies."""

from __future__ import annotations

import math

import numpy as np

from ..frame import Rect, Rectangles
from ..model import CIRCLES
from ..preprocess import CropError, check_rectangles

CROP_MARGIN = 0.06
"""The crop's margin round the boxes, as a fraction of their union's size."""
ONE_BOX_SIDEWAYS, ONE_BOX_DOWN = 0.6, 1.2
"""With the upper box alone, the DC part is looked for this many box widths to each side and box
heights below it."""
MIN_CROP_PX = 8
"""Smallest crop side that still holds a circle's edges."""
ONE_BOX_ROLLS_DEG = (6.0, -6.0, 12.0, -12.0)
"""Rolls tried, in turn, when the upper box alone (roll taken as 0) found too little: the first
look finds the circles within about 3° of roll, and a socket is seldom rolled beyond 15°."""


def robust_crop(rects: Rectangles, width: int, height: int) -> Rect:
    """Union of the boxes plus a margin; with only the upper box, grown down and sideways to the DC part.

    In the socket frame the J1772 box spans about 31 mm and the DC part reaches 35 mm
    below it and 6.5 mm beyond it on each side (docs/socket-model.md); one box shows no roll, and
    rolled by 15° the DC part's lower corners swing 13 mm further out: hence the factors.
    """
    check_rectangles(rects, width, height)
    up = rects.upper
    assert up is not None
    boxes = [up] if rects.lower is None else [up, rects.lower]
    if rects.lower is None:
        boxes.append(Rect(up.x1 - ONE_BOX_SIDEWAYS * up.width, up.y2, up.x2 + ONE_BOX_SIDEWAYS * up.width,
                          up.y2 + ONE_BOX_DOWN * up.height))
    x1, y1 = min(b.x1 for b in boxes), min(b.y1 for b in boxes)
    x2, y2 = max(b.x2 for b in boxes), max(b.y2 for b in boxes)
    mx, my = CROP_MARGIN * (x2 - x1), CROP_MARGIN * (y2 - y1)
    crop = Rect(max(0, int(x1 - mx)), max(0, int(y1 - my)), min(width, int(math.ceil(x2 + mx))),
                min(height, int(math.ceil(y2 + my))))
    if crop.is_inverted or crop.width < MIN_CROP_PX or crop.height < MIN_CROP_PX:
        raise CropError(f"crop {crop.as_list()} is empty or smaller than {MIN_CROP_PX}×{MIN_CROP_PX} px")
    return crop


def box_hypothesis(rects: Rectangles) -> np.ndarray:
    """Socket plane → image similarity from the detector's boxes alone.

    The upper box is centred on the J1772 shroud (circle 10), the lower on the middle of
    the DC bores (docs/socket-model.md): two points give scale and roll.
    With only the upper box, its size gives the scale (the shroud is 31.4 mm across) and
    the roll is taken as zero. Good to a few pixels: enough for the edge search.
    """
    up = rects.upper
    assert up is not None
    cu = np.array(up.center)
    top, bottom = np.array([0.0, CIRCLES[10].center_mm[1]]), np.array([0.0, CIRCLES[1].center_mm[1]])
    if rects.lower is not None:
        v = np.array(rects.lower.center) - cu
        s = float(np.hypot(*v)) / float(bottom[1] - top[1])
        roll = math.atan2(v[1], v[0]) - math.pi / 2
    else:
        s = 0.5 * (up.width + up.height) / (2 * CIRCLES[10].radius_mm)
        roll = 0.0
    c, si = s * math.cos(roll), s * math.sin(roll)
    M = np.array([[c, -si, 0.0], [si, c, 0.0], [0.0, 0.0, 1.0]])
    M[:2, 2] = cu - M[:2, :2] @ top
    return M


def dc_swapped_pose(R: np.ndarray, t_mm: np.ndarray, seen: int) -> tuple[np.ndarray, np.ndarray]:
    """The pose that takes the DC bore ``seen`` (1 or 2) for the other one: turned about the shroud's
    centre (about 34°) so that the other bore lands where the pose puts ``seen``.

    With the upper box alone nothing but the circles shows the roll, and a lone DC bore fits either
    reading; each then finds the sleeves where it puts them. The plane does not tell them apart
    either: both lie on it."""
    c = np.array([*CIRCLES[10].center_mm, 0.0])
    a = np.subtract(CIRCLES[seen].center_mm, c[:2])
    b = np.subtract(CIRCLES[3 - seen].center_mm, c[:2])
    psi = math.atan2(a[1], a[0]) - math.atan2(b[1], b[0])  # turns the other bore onto the seen one
    cos, sin = math.cos(psi), math.sin(psi)
    Rz = np.array([[cos, -sin, 0.0], [sin, cos, 0.0], [0.0, 0.0, 1.0]])
    R = np.asarray(R, float)
    return R @ Rz, np.asarray(t_mm, float).ravel() + R @ (c - Rz @ c)
