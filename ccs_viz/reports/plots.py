"""Bar charts, heat-maps and line charts drawn with OpenCV, for PNG files and Rerun images.

matplotlib is not a dependency; these are deliberately plain: white background, labelled
axes, the value printed on every bar and cell. Every function returns a BGR uint8 image.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np

FONT = cv2.FONT_HERSHEY_SIMPLEX
INK = (40, 40, 40)
GRID = (225, 225, 225)
PALETTE = [(180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148), (75, 86, 140),
           (194, 119, 227), (127, 127, 127), (34, 189, 188), (207, 190, 23)]
"""BGR of the usual ten categorical colours."""


def _text(img: np.ndarray, s: str, org: tuple[int, int], scale: float = 0.5, color=INK, thick: int = 1,
          anchor: str = "left") -> None:
    """Draw text with its baseline at org; anchor 'left' | 'center' | 'right'."""
    (w, _), _ = cv2.getTextSize(s, FONT, scale, thick)
    x = org[0] - (w // 2 if anchor == "center" else w if anchor == "right" else 0)
    cv2.putText(img, s, (int(x), int(org[1])), FONT, scale, color, thick, cv2.LINE_AA)


def _vtext(img: np.ndarray, s: str, center: tuple[int, int], scale: float = 0.5, anchor: str = "center") -> None:
    """Text rotated 90° counter-clockwise (reads upwards), centred on ``center``, or with
    its start at ``center`` when anchor is 'bottom'."""
    (w, h), base = cv2.getTextSize(s, FONT, scale, 1)
    tile = np.full((h + base + 4, w + 4, 3), 255, np.uint8)
    cv2.putText(tile, s, (2, h + 2), FONT, scale, INK, 1, cv2.LINE_AA)
    tile = cv2.rotate(tile, cv2.ROTATE_90_COUNTERCLOCKWISE)
    y0 = center[1] - (tile.shape[0] if anchor == "bottom" else tile.shape[0] // 2)
    x0 = center[0] - tile.shape[1] // 2
    y0, x0 = max(0, y0), max(0, x0)
    th, tw = min(tile.shape[0], img.shape[0] - y0), min(tile.shape[1], img.shape[1] - x0)
    img[y0:y0 + th, x0:x0 + tw] = np.minimum(img[y0:y0 + th, x0:x0 + tw], tile[:th, :tw])


def _nice_ticks(vmax: float, max_ticks: int = 6) -> tuple[float, float]:
    """(top, step): a round step (1, 2, 2.5, 5 × 10^k) and the first multiple of it above vmax."""
    if not math.isfinite(vmax) or vmax <= 0:
        vmax = 1.0
    vmax *= 1.06  # room for the value printed above the tallest bar
    e = 10 ** math.floor(math.log10(vmax / max_ticks))
    for m in (1, 2, 2.5, 5, 10, 20):
        step = m * e
        if vmax / step <= max_ticks:
            return math.ceil(vmax / step - 1e-9) * step, step
    return vmax, vmax / max_ticks


def _legend(img: np.ndarray, names: Sequence[str], x: int, y: int) -> None:
    for i, n in enumerate(names):
        c = PALETTE[i % len(PALETTE)]
        cv2.rectangle(img, (x, y + 20 * i - 10), (x + 14, y + 20 * i + 2), c, -1)
        _text(img, n, (x + 20, y + 20 * i + 1), 0.45)


class _Axes:
    """A plotting area inside a canvas, mapping data (x index/value, y value) to pixels."""

    def __init__(self, img: np.ndarray, left: int, top: int, right: int, bottom: int, ymin: float, ymax: float):
        self.img, self.l, self.t, self.r, self.b = img, left, top, right, bottom
        self.ymin, self.ymax = ymin, ymax

    def y(self, v: float) -> int:
        f = (v - self.ymin) / (self.ymax - self.ymin)
        return int(round(self.b - f * (self.b - self.t)))

    def draw_y_axis(self, fmt: Callable[[float], str], step: float | None = None) -> None:
        ticks = 5 if step is None else max(1, int(round((self.ymax - self.ymin) / step)))
        for i in range(ticks + 1):
            v = self.ymin + (self.ymax - self.ymin) * i / ticks
            yy = self.y(v)
            cv2.line(self.img, (self.l, yy), (self.r, yy), GRID, 1)
            _text(self.img, fmt(v), (self.l - 6, yy + 4), 0.42, anchor="right")
        cv2.line(self.img, (self.l, self.t), (self.l, self.b), INK, 1)
        cv2.line(self.img, (self.l, self.b), (self.r, self.b), INK, 1)


def _canvas(size: tuple[int, int], title: str, subtitle: str = "") -> np.ndarray:
    img = np.full((size[1], size[0], 3), 255, np.uint8)
    _text(img, title, (size[0] // 2, 26), 0.62, thick=1, anchor="center")
    if subtitle:
        _text(img, subtitle, (size[0] // 2, 46), 0.45, color=(90, 90, 90), anchor="center")
    return img


def percent(v: float) -> str:
    return f"{100 * v:.0f}%"


def bar_chart(title: str, categories: Sequence[str], series: Mapping[str, Sequence[float]], *,
              xlabel: str = "", ylabel: str = "", fmt: Callable[[float], str] = percent,
              tick_fmt: Callable[[float], str] | None = None, ymax: float | None = None,
              size: tuple[int, int] = (960, 540)) -> np.ndarray:
    """Grouped bars: one group per category, one bar per series, the value printed on each bar."""
    img = _canvas(size, title)
    names = list(series)
    vals = np.array([[float(v) for v in series[n]] for n in names], dtype=np.float64)
    finite = vals[np.isfinite(vals)]
    top, step = _nice_ticks(ymax if ymax is not None else (float(finite.max()) if finite.size else 1.0))
    legend_w = (max(cv2.getTextSize(n, FONT, 0.45, 1)[0][0] for n in names) + 40) if len(names) > 1 else 0
    ax = _Axes(img, 78, 56, size[0] - 20 - legend_w, size[1] - 62, 0.0, top)
    ax.draw_y_axis(tick_fmt or fmt, step)
    n_cat, n_ser = len(categories), len(names)
    slot = (ax.r - ax.l) / max(n_cat, 1)
    bw = max(2.0, 0.8 * slot / n_ser)
    label_scale = 0.42 if bw >= 34 else 0.36 if bw >= 26 else 0.0
    for i, cat in enumerate(categories):
        x0 = ax.l + slot * i + 0.1 * slot
        for j in range(n_ser):
            v = vals[j, i]
            xa, xb = int(x0 + j * bw), int(x0 + (j + 1) * bw) - 2
            if math.isfinite(v):
                cv2.rectangle(img, (xa, ax.y(min(v, top))), (xb, ax.b), PALETTE[j % len(PALETTE)], -1)
                if label_scale:
                    _text(img, fmt(v), ((xa + xb) // 2, ax.y(min(v, top)) - 5), label_scale, anchor="center")
                elif v != 0:  # too thin for horizontal text: the value reads upwards from the bar's top
                    _vtext(img, fmt(v), ((xa + xb) // 2, ax.y(min(v, top)) - 4), 0.36, anchor="bottom")
        _text(img, cat, (int(ax.l + slot * (i + 0.5)), ax.b + 20), 0.48, anchor="center")
    if xlabel:
        _text(img, xlabel, ((ax.l + ax.r) // 2, size[1] - 16), 0.5, anchor="center")
    if ylabel:
        _vtext(img, ylabel, (18, (ax.t + ax.b) // 2))
    if n_ser > 1:
        _legend(img, names, ax.r + 16, ax.t + 14)
    return img


def line_chart(title: str, x: Sequence[float], series: Mapping[str, Sequence[float]], *,
               xlabel: str = "", ylabel: str = "", fmt: Callable[[float], str] = percent,
               x_fmt: Callable[[float], str] = lambda v: f"{v:g}", ylim: tuple[float, float] | None = None,
               hline: tuple[float, str] | None = None, size: tuple[int, int] = (960, 540)) -> np.ndarray:
    """One polyline per series over shared x values, markers at the data points."""
    img = _canvas(size, title)
    names = list(series)
    vals = np.array([[float(v) for v in series[n]] for n in names], dtype=np.float64)
    finite = vals[np.isfinite(vals)]
    step = None
    if ylim is None:  # round ticks around the data
        lo = float(finite.min()) if finite.size else 0.0
        hi = float(finite.max()) if finite.size else 1.0
        _, step = _nice_ticks(max(hi - lo, 1e-6))
        ylim = (max(0.0, math.floor(lo / step - 1e-9) * step), math.ceil(hi / step + 1e-9) * step)
    legend_w = max(cv2.getTextSize(n, FONT, 0.45, 1)[0][0] for n in names) + 40
    ax = _Axes(img, 78, 56, size[0] - 20 - legend_w, size[1] - 62, *ylim)
    ax.draw_y_axis(fmt, step)
    xs = np.asarray(x, dtype=np.float64)
    x0, x1 = float(xs.min()), float(xs.max())
    px = (lambda v: int(round(ax.l + 20 + (v - x0) / (x1 - x0) * (ax.r - ax.l - 40)))) if x1 > x0 else \
        (lambda v: (ax.l + ax.r) // 2)
    for v in xs:
        cv2.line(img, (px(v), ax.b), (px(v), ax.b + 4), INK, 1)
        _text(img, x_fmt(v), (px(v), ax.b + 20), 0.45, anchor="center")
    if hline is not None and ylim[0] <= hline[0] <= ylim[1]:
        yy = ax.y(hline[0])
        for xa in range(ax.l, ax.r, 12):
            cv2.line(img, (xa, yy), (min(xa + 6, ax.r), yy), (90, 90, 90), 1)
        _text(img, hline[1], (ax.r - 4, yy - 5), 0.42, anchor="right")
    for j in range(len(names)):
        c = PALETTE[j % len(PALETTE)]
        pts = [(px(xv), ax.y(float(np.clip(v, *ylim)))) for xv, v in zip(xs, vals[j]) if math.isfinite(v)]
        if len(pts) > 1:
            cv2.polylines(img, [np.array(pts, np.int32)], False, c, 2, cv2.LINE_AA)
        for p in pts:
            cv2.circle(img, p, 4, c, -1, cv2.LINE_AA)
    if xlabel:
        _text(img, xlabel, ((ax.l + ax.r) // 2, size[1] - 16), 0.5, anchor="center")
    if ylabel:
        _vtext(img, ylabel, (18, (ax.t + ax.b) // 2))
    _legend(img, names, ax.r + 16, ax.t + 14)
    return img


def heat_map(title: str, values: Sequence[Sequence[float]], row_labels: Sequence[str], col_labels: Sequence[str],
             *, subtitle: str = "", row_title: str = "", col_title: str = "",
             fmt: Callable[[float], str] = lambda v: f"{100 * v:.1f}",
             vrange: tuple[float, float] | None = None, mark: tuple[int, int] | None = None,
             outline: Sequence[Sequence[bool]] | None = None, cell: tuple[int, int] = (78, 40)) -> np.ndarray:
    """A table of coloured cells (viridis) with the value printed in each.

    ``mark`` (row, col) gets a thick frame (the chosen cell); ``outline`` a thin one (e.g.
    the cells passing a threshold).
    """
    v = np.asarray(values, dtype=np.float64)
    n_r, n_c = v.shape
    left, top = 110, 110
    w, h = left + n_c * cell[0] + 110, top + n_r * cell[1] + 30
    w = max(w, cv2.getTextSize(title, FONT, 0.62, 1)[0][0] + 40, cv2.getTextSize(subtitle, FONT, 0.45, 1)[0][0] + 40)
    img = _canvas((w, h), title, subtitle)
    finite = v[np.isfinite(v)]
    lo, hi = vrange if vrange is not None else ((float(finite.min()), float(finite.max())) if finite.size else (0, 1))
    norm = np.clip((v - lo) / max(hi - lo, 1e-12), 0, 1)
    colours = cv2.applyColorMap(np.nan_to_num(norm * 255).astype(np.uint8).reshape(-1, 1), cv2.COLORMAP_VIRIDIS)
    colours = colours.reshape(n_r, n_c, 3)
    for i in range(n_r):
        for j in range(n_c):
            x0, y0 = left + j * cell[0], top + i * cell[1]
            if math.isfinite(v[i, j]):
                col = tuple(int(c) for c in colours[i, j])
                cv2.rectangle(img, (x0, y0), (x0 + cell[0] - 1, y0 + cell[1] - 1), col, -1)
                lum = 0.114 * col[0] + 0.587 * col[1] + 0.299 * col[2]
                _text(img, fmt(v[i, j]), (x0 + cell[0] // 2, y0 + cell[1] // 2 + 6), 0.5,
                      color=(0, 0, 0) if lum > 110 else (255, 255, 255), anchor="center")
            if outline is not None and outline[i][j]:
                cv2.rectangle(img, (x0 + 2, y0 + 2), (x0 + cell[0] - 3, y0 + cell[1] - 3), (255, 255, 255), 1)
    if mark is not None:
        x0, y0 = left + mark[1] * cell[0], top + mark[0] * cell[1]
        cv2.rectangle(img, (x0, y0), (x0 + cell[0] - 1, y0 + cell[1] - 1), (0, 0, 230), 3)
    for j, lab in enumerate(col_labels):
        _text(img, lab, (left + j * cell[0] + cell[0] // 2, top - 10), 0.5, anchor="center")
    for i, lab in enumerate(row_labels):
        _text(img, lab, (left - 12, top + i * cell[1] + cell[1] // 2 + 6), 0.5, anchor="right")
    if col_title:
        _text(img, col_title, (left + n_c * cell[0] // 2, top - 36), 0.52, anchor="center")
    if row_title:
        _vtext(img, row_title, (24, top + n_r * cell[1] // 2), 0.52)
    # colour bar
    bx, by, bh = left + n_c * cell[0] + 30, top, n_r * cell[1]
    ramp = cv2.applyColorMap(np.linspace(255, 0, bh).astype(np.uint8).reshape(-1, 1), cv2.COLORMAP_VIRIDIS)
    img[by:by + bh, bx:bx + 16] = np.repeat(ramp, 16, axis=1)
    _text(img, fmt(hi), (bx + 20, by + 10), 0.42)
    _text(img, fmt(lo), (bx + 20, by + bh), 0.42)
    return img


def save_png(path: Path, img: np.ndarray) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), img):
        raise OSError(f"{path}: could not write PNG")
    return path
