"""How deep below the face the rims' measured edges lie, estimated per frame from the depth map.

PnP on the circles' centres fixes the pose of the plane the *measured* edges lie in, not of
the face: a rim's strongest gradient sits wherever its chamfer, the wall seen inside it and
the light put it (between the face and the foot of its rounding, 0-2 mm on real makes:
``model.DIMENSIONS["rim_edge_depth"]``). Moving every rim point by the same depth ``d`` along
the socket's axis moves the solved pose by ``d`` along that axis and changes nothing
in the image, so the circles alone cannot tell ``d``: the error is all along the optical
axis. The depth map can: the J1772 ring's flat top (``model.RING_TOP_POINTS_MM``) shows the
face's own depth, and measured minus predicted depth there is ``−d``.

The top is only 3.3 mm wide, 6–12 px, between the 15 mm deep shroud and the web 3 mm behind
the face, and a depth camera smears every edge over a few pixels (its matching window and
the smoothing after it): a median over the top reads the face 0.2–0.6 mm too deep, more
the farther the socket. So the samples span the whole top, and the fit takes the smear for
what it is: per sample, measured − predicted = −d + a·α_in + b·α_out, where α is the share of
a Gaussian footprint of σ = ``Params.depth_smoothing_px`` that falls over the shroud's rim
(inside) or the ring's edge (outside), from the sample's distance to each in pixels; ``a``
and ``b`` (how much deeper what lies beyond each edge looks) are fitted with ``d``,
iteratively reweighted against outliers.

The DC boss's flat top (a stadium 3.2 mm round the two bores, 6 mm wide between them) is
read the same way (``Params.rim_depth_boss``), each top fitted with its own two smears and
weighed by the σ its fit gives when the depth's errors are shared within the camera's
correlation cells (``Params.depth_noise_cell_px``): near, the boss's samples halve the
noise; far, where both tops are a few pixels wide and the smears hard to tell from the depth,
each counts as much as its fit knows.

The depth map's own bias (a stereo camera's calibration) passes into the distance
unchanged, as it does in the face plane's fusion. Without depth the rims stay at
``Params.rim_depth_mm``: the socket model's middle of where a rounded rim's edge can sit
(``model.DIMENSIONS["rim_edge_depth"]``), which is also the estimate's prior (``shrunk``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from .frame import Intrinsics, depth_at, valid_depth
from .model import CIRCLES, DC_BOSS_MARGIN_MM, LOWER_IDS, RING_TOP_EDGES_MM, RING_TOP_POINTS_MM, RING_TOP_RADII_MM
from .stats import median

MIN_SAMPLES = 80
"""Fewer valid face samples than this give no estimate (the face mostly out of view or hidden) ..."""
MIN_CELLS = 5
"""... unless they fill at least this many of the depth's independent cells (``face_offset``'s
``by_cells``): more than a top's three unknowns (its depth and two smears) plus one, so that its
residuals still say how noisy the depth is, as the face plane asks of its cells."""
MAX_EDGE_DEPTH_MM = 4.0
"""An edge deeper (or higher) than this is no rim's: twice the deepest chamfer in the socket
model's range. Beyond it the depth map and the circles disagree about the distance itself
(a biased or misregistered depth map, wrong circles), which the trust check reports; the
pose is then left where the circles put it."""


@dataclass(frozen=True)
class RimDepth:
    """The edge depth found on one frame: ``mm`` below the rims' assumed depth, from ``samples``."""

    mm: float
    samples: int
    spread_mm: float
    """1.4826 × the median absolute deviation of the samples (the depth noise on the face)."""
    fit_sigma_mm: float | None = None
    """σ of ``mm`` from the fit itself (``face_offset`` with ``cell_px``), None: from the spread alone."""

    @property
    def sigma_mm(self) -> float:
        if self.fit_sigma_mm is not None:
            return self.fit_sigma_mm
        return self.spread_mm / max(np.sqrt(self.samples / 8.0), 1.0)

    @property
    def used(self) -> bool:
        """Whether the pose was moved by it (no rim's edge lies deeper than ``MAX_EDGE_DEPTH_MM``)."""
        return abs(self.mm) <= MAX_EDGE_DEPTH_MM

    def to_note(self) -> dict[str, float | int | bool]:
        return {"mm": round(self.mm, 3), "samples": self.samples, "spread_mm": round(self.spread_mm, 3),
                "sigma_mm": round(float(self.sigma_mm), 3), "used": self.used}


NO_ESTIMATE = f"fewer than {MIN_SAMPLES} valid depth samples on the ring's top"
"""What the notes say when a frame's depth gives no edge depth."""


BOSS_STEP_MM = 1.2
"""Grid step of the DC boss's samples: as many per mm² as the ring top's (``model._ring_top_profile``)."""


def _boss_top() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points on the DC boss's flat top (z = 0): the stadium ``DC_BOSS_MARGIN_MM`` wider than the two
    bores all round, less the bores; and each one's distance (mm) to the nearest bore's rim and to
    the boss's outside (the web beyond it lies behind the face). The top is as narrow as the ring's
    round the bores (3.2 mm), 6 mm wide between them."""
    (x1, y1), (x2, _) = (CIRCLES[c].center_mm for c in LOWER_IDS[:2])
    r_bore = CIRCLES[LOWER_IDS[0]].radius_mm
    r_boss = r_bore + DC_BOSS_MARGIN_MM
    xs, ys = np.meshgrid(np.arange(x1 - r_boss, x2 + r_boss + 1e-9, BOSS_STEP_MM),
                         np.arange(y1 - r_boss, y1 + r_boss + 1e-9, BOSS_STEP_MM))
    xs, ys = xs.ravel(), ys.ravel()
    to_rim = np.minimum(np.hypot(xs - x1, ys - y1), np.hypot(xs - x2, ys - y1)) - r_bore
    to_out = r_boss - np.hypot(xs - np.clip(xs, x1, x2), ys - y1)  # the stadium round the bores' centre line
    on = (to_rim > 0.0) & (to_out > 0.0)
    return np.stack([xs[on], ys[on], np.zeros(int(on.sum()))], axis=1), to_rim[on], to_out[on]


BOSS_TOP_POINTS_MM, BOSS_TO_RIM_MM, BOSS_TO_OUTSIDE_MM = _boss_top()
"""(n, 3) socket-frame points on the DC boss's flat top, their distances (mm) to the nearest bore's
rim and to the boss's outside."""
_TOPS_MM = np.vstack([RING_TOP_POINTS_MM, BOSS_TOP_POINTS_MM])
_TO_INNER_MM = np.concatenate([RING_TOP_RADII_MM - RING_TOP_EDGES_MM[0], BOSS_TO_RIM_MM])
_TO_OUTER_MM = np.concatenate([RING_TOP_EDGES_MM[1] - RING_TOP_RADII_MM, BOSS_TO_OUTSIDE_MM])
_N_RING = len(RING_TOP_POINTS_MM)
"""The face's flat tops, the ring's points then the boss's, and each point's distance (mm) to its
top's inner edge (a bore's rim) and outer edge."""


def face_offset(depth: np.ndarray, intr: Intrinsics, R: np.ndarray, t: np.ndarray,
                smoothing_px: float = 2.0, cell_px: int = 0, by_cells: bool = False) -> RimDepth | None:
    """The rims' edge depth from the face's depth profile at the pose (R, t) (see the module).

    cell_px = 0: the ring top's alone, its σ from the samples' spread as if one in eight were
    independent. cell_px > 0: the ring top's and the DC boss's apart, each from at least
    ``MIN_SAMPLES`` samples, each with the σ its own fit gives when the depth's errors are
    shared within cells that wide (``Params.depth_noise_cell_px``, as the face plane takes
    them), weighed together by them. A far socket's tops are a few pixels wide and every
    sample on them partly smeared: the depth and the smears are then hard to tell apart, and
    how hard differs between the ring and the boss (its top runs between two bores).

    by_cells (with cell_px > 0): a top with fewer than ``MIN_SAMPLES`` valid samples is fitted
    still when they fill ``MIN_CELLS`` cells. In the dark a stereo camera matches only by the lit
    pins, so the face keeps a few pixels next to the holes, each smeared deep; the fit's σ says
    what so few are worth, and ``shrunk`` weighs them by it.
    """
    n = _N_RING if cell_px <= 0 else len(_TOPS_MM)
    ok, d, u, v, scale = _sampled(depth, intr, R, t, _TOPS_MM[:n], smoothing_px)
    tops = [np.flatnonzero(ok[top]) + top.start for top in (slice(0, _N_RING), slice(_N_RING, n))]
    tops = [sel for sel in tops if len(sel) >= MIN_SAMPLES
            or (by_cells and cell_px > 0 and len(sel) > 0 and _cells(u[sel], v[sel], cell_px) >= MIN_CELLS)]
    if not tops:
        return None
    if cell_px <= 0:
        sel = tops[0] if tops[0][0] < _N_RING else None
        return None if sel is None else _top_offset([sel], d, scale, u, v, 0)[0]
    found = [e for e in _top_offset(tops, d, scale, u, v, cell_px)
             if e.fit_sigma_mm is not None and 0 < e.fit_sigma_mm < math.inf]
    if not found:
        return None
    w = [1.0 / float(e.fit_sigma_mm) ** 2 for e in found]
    mm = sum(wi * e.mm for wi, e in zip(w, found)) / sum(w)
    return RimDepth(mm=mm, samples=sum(e.samples for e in found), spread_mm=found[0].spread_mm,
                    fit_sigma_mm=1.0 / math.sqrt(sum(w)))


def _sampled(depth: np.ndarray, intr: Intrinsics, R: np.ndarray, t: np.ndarray, pts: np.ndarray,
             smoothing_px: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Per point of ``pts`` (socket frame): whether the depth map holds a valid depth where the pose
    puts it, measured minus predicted depth (mm), its pixel (u, v), and pixels per σ of the
    camera's smoothing at its distance (None without smoothing)."""
    X = pts @ R.T + t
    if intr.distorted:
        rvec, _ = cv2.Rodrigues(R)
        uv, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), rvec, t.reshape(3, 1), intr.K, intr.dist_array)
        u, v = uv[:, 0, 0], uv[:, 0, 1]
    else:
        u, v = X[:, 0] / X[:, 2] * intr.fx + intr.cx, X[:, 1] / X[:, 2] * intr.fy + intr.cy
    u, v = np.round(u).astype(np.intp), np.round(v).astype(np.intp)
    h, w = depth.shape
    # as unsigned integers a negative pixel lies past the far edge: one comparison a coordinate
    inside = np.flatnonzero((u.view(np.uintp) < w) & (v.view(np.uintp) < h) & (X[:, 2] > 0))
    z = np.full(len(pts), np.nan, np.float32)
    ui, vi = u.take(inside), v.take(inside)
    z[inside] = depth_at(depth, vi, ui)
    ok = valid_depth(z)
    d = z.astype(np.float64) - X[:, 2]
    scale = intr.f_mean / smoothing_px / X[:, 2] if smoothing_px > 0 else None
    return ok, d, u, v, scale


def _top_offset(tops: list[np.ndarray], d: np.ndarray, scale: np.ndarray | None, u: np.ndarray, v: np.ndarray,
                cell_px: int) -> list[RimDepth]:
    """The edge depth from each flat top's valid samples (``tops``: their indices into the measured
    minus predicted depths ``d``): per top its depth, and how much deeper what lies beyond each of
    its edges looks, fitted together in one reweighted fit (the tops share the camera's noise);
    each top's σ from its own columns (``_cell_sigma``) when ``cell_px`` > 0."""
    rows = np.concatenate(tops)
    k = 3 if scale is not None else 1
    A = _design(tops, scale)
    sol, resid, wt = _irls(A, d[rows])
    spread = float(1.4826 * median(np.abs(resid)))
    sigmas = _cell_sigma(A, wt, u[rows], v[rows], cell_px, spread, [k * j for j in range(len(tops))]) \
        if cell_px > 0 else [None] * len(tops)
    return [RimDepth(mm=-float(sol[k * j]), samples=len(sel), spread_mm=spread, fit_sigma_mm=sigmas[j])
            for j, sel in enumerate(tops)]


def _design(tops: list[np.ndarray], scale: np.ndarray | None) -> np.ndarray:
    """The fit's design matrix over the tops' samples (``tops``: their indices), a top after the
    other: per top its depth's column, and with ``scale`` (pixels per σ of the smoothing) the share
    of each sample's footprint beyond the top's inner edge and beyond its outer one."""
    k = 3 if scale is not None else 1
    A = np.zeros((sum(len(sel) for sel in tops), k * len(tops)))
    start = 0
    for j, sel in enumerate(tops):
        block = slice(start, start + len(sel))
        A[block, k * j] = 1.0
        if scale is not None:
            A[block, k * j + 1] = _gauss_tail(_TO_INNER_MM[sel] * scale[sel])
            A[block, k * j + 2] = _gauss_tail(_TO_OUTER_MM[sel] * scale[sel])
        start += len(sel)
    return A


SMEAR_GRID_PX = tuple(float(s) for s in np.arange(0.5, 6.01, 0.25))
"""The smoothing σ (px) ``smear_sigma_px`` tries: from a camera that barely smooths to one whose
footprint spans the ring's whole top at arm's length."""


def smear_sigma_px(depth: np.ndarray, intr: Intrinsics, R: np.ndarray, t: np.ndarray,
                   grid: tuple[float, ...] = SMEAR_GRID_PX) -> float | None:
    """The depth camera's smoothing σ (px) the face's flat tops show at the pose (R, t): the
    smoothing whose smears, fitted with each top's depth as ``face_offset`` fits them, leave the
    least weighted residual over the same samples (refined by a parabola through the best three).

    The shape of a top's profile across its width tells the footprint: a narrow one leaves the
    middle of the top at the face's depth and bends only at its edges, a wide one bends it all.
    It does not depend on the pose's distance being right (each top's depth is fitted with it),
    and it is the camera's, not the frame's: ``Params.depth_smoothing_px`` is set from its median
    over many frames (``ccs-viz bench depth-smear``), as a lens from its calibration. None when
    neither top has ``MIN_SAMPLES`` valid samples, or the best σ is the grid's edge."""
    t = np.asarray(t, np.float64).reshape(3)
    costs = []
    for sigma in grid:
        ok, d, _, _, scale = _sampled(depth, intr, R, t, _TOPS_MM, sigma)
        tops = [np.flatnonzero(ok[top]) + top.start for top in (slice(0, _N_RING), slice(_N_RING, len(_TOPS_MM)))]
        tops = [sel for sel in tops if len(sel) >= MIN_SAMPLES]
        if not tops:
            return None
        rows = np.concatenate(tops)
        _, resid, wt = _irls(_design(tops, scale), d[rows])
        costs.append(float(wt @ (resid * resid)))
    i = int(np.argmin(costs))
    if i == 0 or i == len(grid) - 1:
        return None
    c0, c1, c2 = costs[i - 1:i + 2]
    bend = c0 - 2.0 * c1 + c2
    step = 0.5 * (c0 - c2) / bend if bend > 0 else 0.0
    return grid[i] + float(np.clip(step, -1.0, 1.0)) * (grid[i + 1] - grid[i])


def _cells(u: np.ndarray, v: np.ndarray, cell_px: int) -> int:
    """How many cell_px-wide cells of the depth map the pixels (u, v) fall in."""
    return len(np.unique((v // cell_px) * (int(u.max()) // cell_px + 1) + u // cell_px))


def _cell_sigma(A: np.ndarray, wt: np.ndarray, u: np.ndarray, v: np.ndarray, cell_px: int, spread: float,
                columns: list[int]) -> list[float]:
    """σ of each of the fit's unknowns ``columns`` (the tops' depths) when each sample's error is
    ``spread`` and shared by every sample in its cell_px-wide cell, independent between cells: each
    sample pulls an unknown by its row of W A (AᵀWA)⁻¹; a cell's pulls add up before their squares do."""
    Aw = A * wt[:, None]
    solved, inv = cv2.invert(Aw.T @ A, flags=cv2.DECOMP_LU)
    if not solved:
        return [math.inf] * len(columns)
    cells = (v // cell_px) * (int(u.max()) // cell_px + 1) + u // cell_px
    cells -= cells.min()
    out = []
    for c in columns:
        per_cell = np.bincount(cells, weights=Aw @ inv[:, c])
        out.append(spread * math.sqrt(float(per_cell @ per_cell)))
    return out


def _gauss_tail(x: np.ndarray) -> np.ndarray:
    """P(N(0, 1) > x): the share of a Gaussian footprint beyond an edge x σ away (tanh approximation,
    within 0.002 of the normal CDF; the cube as products: ``**`` is many times slower)."""
    return 0.5 * (1.0 - np.tanh(0.7978845608 * (x + 0.044715 * (x * x * x))))


def _irls(A: np.ndarray, d: np.ndarray, rounds: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least squares with Huber weights at 2 robust σ: blotches and glare in a depth map are outliers.
    (Normal equations: three unknowns, a few hundred rows; lstsq's SVD costs several times more, and
    numpy's solve several times OpenCV's on a 3×3.) Returns (solution, residuals, the last weights)."""
    wt = np.ones_like(d)
    sol = np.zeros(A.shape[1])
    ridge = 1e-9 * np.eye(A.shape[1])
    resid = None  # d − A sol, once a round has solved (then the last round's, with the sol returned)
    for _ in range(rounds):
        Aw = A * wt[:, None]
        solved, x = cv2.solve(Aw.T @ A + ridge, (Aw.T @ d)[:, None], flags=cv2.DECOMP_LU)
        if not solved:
            break
        sol = x.ravel()
        resid = d - A @ sol
        res = np.abs(resid)
        s = 1.4826 * median(res) + 1e-6
        wt = 1.0 / np.maximum(1.0, res / (2.0 * s))
    return sol, d - A @ sol if resid is None else resid, wt


def shift_to_face(R: np.ndarray, t: np.ndarray, rim: RimDepth) -> np.ndarray:
    """The translation once the rims are ``rim.mm`` deeper than assumed: the face moves towards
    the camera along the socket's axis until its predicted depth meets the measured one.

    The face plane ``n·X = d`` seen along the ray through the socket's centre (``t / t_z``) is
    at depth ``d t_z / (n·t)``; moving it by ``s`` along ``n`` changes that depth by
    ``s t_z / (n·t)``, so a depth offset ``mm`` is the shift ``s = mm (n·t) / t_z``.
    """
    axis = R[:, 2]
    return t - axis * (rim.mm * float(axis @ t) / float(t[2]))


def correct_distance(object_points: np.ndarray | None, depth: np.ndarray, intr: Intrinsics, R: np.ndarray,
                     t: np.ndarray, rim_rows: np.ndarray | None = None, smoothing_px: float = 2.0,
                     prior_sigma_mm: float = 0.0, cell_px: int = 0,
                     by_cells: bool = False) -> tuple[np.ndarray, RimDepth | None]:
    """The pose's translation with the rims' edge depth found on this frame's depth map, and the estimate.

    Deepens the rims' object points by it (``rim_rows`` marks them; not the pins'), so the
    reprojection reported stays the one of the pose. Returns ``t`` unchanged when there is no
    estimate (None) or it is not used (``RimDepth.used``). prior_sigma_mm > 0: the estimate is
    weighed against the assumed depth (``shrunk``) by its own σ and this one. cell_px > 0: the DC
    boss's top too, each top weighed by its own fit's σ (``face_offset``, as ``by_cells``).
    """
    rim = face_offset(depth, intr, R, np.asarray(t, np.float64).reshape(3), smoothing_px, cell_px, by_cells)
    if rim is None or not rim.used:
        return t, rim
    if prior_sigma_mm > 0:
        rim = shrunk(rim, prior_sigma_mm)
    if object_points is not None and len(object_points):
        rows = np.ones(len(object_points), bool) if rim_rows is None else rim_rows
        object_points[rows, 2] += rim.mm
    return shift_to_face(R, np.asarray(t, np.float64).reshape(3), rim).reshape(np.shape(t)), rim


def shrunk(rim: RimDepth, prior_sigma_mm: float) -> RimDepth:
    """The estimate weighed against the rims' assumed depth (offset 0, σ ``prior_sigma_mm``): a far
    socket's ring top is a few noisy pixels wide, and its estimate alone moved the distance by
    its noise; a near one's, well measured, keeps nearly all of its own."""
    w = prior_sigma_mm**2 / (prior_sigma_mm**2 + float(rim.sigma_mm) ** 2)
    return replace(rim, mm=rim.mm * w)


DISAGREEMENT_SHARE = 0.01
"""A depth camera's distance error that is not the circles' fault: 1 % of the distance (a ZED
Mini's stated accuracy at these ranges is of this order)."""


def trust_reasons(rim: RimDepth | None, distance_mm: float) -> list[str]:
    """Why the pose is not to be trusted from the ring top's depth: it puts the face farther from
    the circles' distance than any rim's edge depth plus the camera's own distance error."""
    if rim is None:
        return []
    limit = MAX_EDGE_DEPTH_MM + DISAGREEMENT_SHARE * distance_mm
    if abs(rim.mm) <= limit:
        return []
    return [f"the ring top's depth puts the face {-rim.mm:+.1f} mm from the circles' distance (limit {limit:.1f})"]
