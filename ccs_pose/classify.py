"""Which fitted ellipse is which of the ten circles (thesis §4.5.2, Listing A.3).

Two cues: the mean radius (a + b) / 2 against the radius each size class should have
at the crop's mean depth, and the centre's position in the sub-rectangles of the
detector's boxes (Figure 4.17). Ellipses are taken in ascending residual order and
each circle keeps the first ellipse that qualifies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .frame import Rect, Rectangles, valid_depth
from .model import LARGE_RADIUS_MM, SIZE_RATIOS
from .params import Params
from .trace import EllipseFit

SUBRECT_CIRCLES: dict[str, tuple[int, ...]] = {
    "lower_left": (1, 3),
    "lower_right": (2, 4),
    "upper_top_left": (7,),
    "upper_top_right": (9,),
    "upper_bottom_left": (5,),
    "upper_bottom_right": (6,),
    "upper_bottom": (8,),
}


@dataclass(frozen=True)
class Classification:
    circles: dict[int, int]
    """Circle id → index into the fits list."""
    expected_radius_px: dict[str, float]
    subrects: dict[str, Rect]


def mean_depth(depth_mm: np.ndarray | None, crop: Rect) -> float | None:
    """Mean of the valid depth in the crop (NaN, inf and 0 are invalid), mm."""
    if depth_mm is None:
        return None
    d = depth_mm[int(crop.y1):int(crop.y2), int(crop.x1):int(crop.x2)]
    # above 0 already leaves out NaN and −inf: only a +inf, which makes the mean infinite, needs
    # the full test (the same values in the same order, so the same mean)
    v = d[d > 0]
    if not v.size:
        return None
    mean = float(v.mean())
    if math.isfinite(mean):
        return mean
    v = d[valid_depth(d)]  # a +inf among them
    return float(v.mean()) if v.size else None


def subrectangles(rects: Rectangles) -> dict[str, Rect]:
    """Figure 4.17: the lower box in halves, the upper box in quarters and its bottom half."""
    out: dict[str, Rect] = {}
    lo, up = rects.lower, rects.upper
    if lo is not None:
        xm = 0.5 * (lo.x1 + lo.x2)
        out["lower_left"] = Rect(lo.x1, lo.y1, xm, lo.y2)
        out["lower_right"] = Rect(xm, lo.y1, lo.x2, lo.y2)
    if up is not None:
        xm, ym = 0.5 * (up.x1 + up.x2), 0.5 * (up.y1 + up.y2)
        out["upper_top_left"] = Rect(up.x1, up.y1, xm, ym)
        out["upper_top_right"] = Rect(xm, up.y1, up.x2, ym)
        out["upper_bottom_left"] = Rect(up.x1, ym, xm, up.y2)
        out["upper_bottom_right"] = Rect(xm, ym, up.x2, up.y2)
        out["upper_bottom"] = Rect(up.x1, ym, up.x2, up.y2)
    return out


def classify_thesis(fits: list[EllipseFit], rects: Rectangles, z_mean_mm: float, f_mean: float,
                    p: Params) -> Classification:
    """The thesis's classifier, for both the two-box and the one-box case."""
    large_px = LARGE_RADIUS_MM * f_mean / z_mean_mm
    sub = subrectangles(rects)
    order = sorted((i for i, f in enumerate(fits) if f.accepted), key=lambda i: fits[i].residual)
    if rects.lower is not None:
        expected = {k: r * large_px for k, r in SIZE_RATIOS.items()}
        circles = _assign_two_boxes(fits, order, sub, rects, expected, p.size_tol)
    else:
        order = [i for i in order if fits[i].mean_radius >= p.one_rect_min_fraction * large_px]
        if not order:
            return Classification({}, {}, sub)
        small = fits[order[0]].mean_radius  # the best-fitting ellipse sets the scale
        expected = {"small": small, "medium": p.one_rect_medium_ratio * small,
                    "xlarge": p.one_rect_xlarge_ratio * small}
        circles = _assign_one_box(fits, order, sub, expected, p.size_tol)
    return Classification(circles, expected, sub)


def _in_size(r: float, expected: float, tol: float) -> bool:
    return expected * (1 - tol) < r < expected * (1 + tol)


def _first_free(circles: dict[int, int], i: int, centre: tuple[float, float], sub: dict[str, Rect],
                options: tuple[tuple[str, int], ...]) -> None:
    """Give ellipse i to the first (sub-rectangle, circle) whose box holds its centre and whose
    circle is still free; an ellipse that finds none is left unclassified."""
    for name, cid in options:
        if name in sub and sub[name].contains(*centre) and cid not in circles:
            circles[cid] = i
            return


def _assign_two_boxes(fits, order, sub, rects, expected, tol) -> dict[int, int]:
    circles: dict[int, int] = {}
    for i in order:
        f = fits[i]
        r, c = f.mean_radius, f.center
        if _in_size(r, expected["small"], tol):
            _first_free(circles, i, c, sub, (("lower_left", 3), ("lower_right", 4),
                                             ("upper_bottom_left", 5), ("upper_bottom_right", 6)))
        elif _in_size(r, expected["medium"], tol):
            _first_free(circles, i, c, sub, (("upper_top_left", 7), ("upper_top_right", 9), ("upper_bottom", 8)))
        elif _in_size(r, expected["large"], tol):
            _first_free(circles, i, c, sub, (("lower_left", 1), ("lower_right", 2)))
        elif _in_size(r, expected["xlarge"], tol) and rects.upper.contains(*c) and 10 not in circles:
            circles[10] = i
    return circles


def _assign_one_box(fits, order, sub, expected, tol) -> dict[int, int]:
    circles: dict[int, int] = {}
    for i in order:
        f = fits[i]
        r, c = f.mean_radius, f.center
        if _in_size(r, expected["small"], tol):
            _first_free(circles, i, c, sub, (("upper_bottom_left", 5), ("upper_bottom_right", 6)))
        elif _in_size(r, expected["medium"], tol):
            _first_free(circles, i, c, sub, (("upper_top_left", 7), ("upper_top_right", 9), ("upper_bottom", 8)))
        elif _in_size(r, expected["xlarge"], tol) and 10 not in circles:
            circles[10] = i
    return circles
