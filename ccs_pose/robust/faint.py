"""On a dark crop, the large rims (DC bores 1, 2 and the J1772 shroud 10) found by integrating along
the ellipses a pose predicts.

In the dark a rim's step (the bore a few gray levels darker than the face) is a fraction of
the noise σ of a pixel, and a ray's edge search, even on the smoothed crop, finds noise. But
once the pins have given a pose, each large rim's ellipse is known to a pixel or two, and
its edge runs over hundreds of pixels: averaged along the ellipse, the radial profile's
noise falls by the square root of the rim's length in pixels (10–17× for these rims).

So each rim is sampled on rays normal to its predicted ellipse (one ray per pixel of its
length, on the crop as it came: the averaging is the smoothing), and the rays' profiles
averaged over angular sectors; a sector's step at a radial position is the mean just
outside minus the mean just inside (the bore darker than the face). The centre's shift and
the rim's scale are searched, in turn, over a grid: each hypothesis reads every sector's
step where it puts the edge, and the best is refined by parabolas. Its mean step must stand
``Params.faint_rim_sigmas`` noise σ clear, σ being the pixels' noise over the √ of the
pixels averaged: a rim not clearly there stays missing. On the shroud, the rays the sleeves
crowd are not cast (as in ``measure``). A DC bore found takes its pin's place in PnP (rims
before their concentric pins, ``model.CENTRE_SOURCES``): the whole rim's average is the
steadier centre in the dark.

How far to search and how high the gate stand together (``Params.faint_false_alarm``): the
gate must hold noise alone under a false-alarm rate over every hypothesis the search tries,
and the search tries more the wider it is (look-elsewhere). The pose from the pins knows the
rim's centre far better than a fixed fraction of its size: its covariance, carried to the
rim's centre, gives that centre's σ, and the shift is searched over ``SHIFT_SIGMAS`` of it.
The step statistic of two hypotheses about ``BAND_PX`` apart (in shift or in size) reads
nearly independent noise, so the search holds about (1 + 2·range/BAND_PX) independent cells
along each of its three axes; their product M sets the gate at the one-sided Gaussian
quantile of α/M.

A rim the still run has already found (``Stack.rims``, ``Params.faint_confirm_in_run``) is known to
be there: that find stood the whole search's gate, and noise alone passes it at the rate α. What is
left to ask of the next stacked frame is whether the step at its peak stands clear of the noise
where a rim stands, not whether some cell of the window does: its gate is the quantile of α for one
cell (as hysteresis thresholds an edge that a stronger one has started). The window and the
placement stay the search's, and the centre's σ is the one its step gives (a peak this low places
the rim to a couple of pixels, which the search's window spans).
"""

from __future__ import annotations

import math
from statistics import NormalDist
from typing import TYPE_CHECKING, NamedTuple

import cv2
import numpy as np

from .. import trace as T
from ..edges import rays
from ..geometry import R_from_rvec, to_pixels
from ..model import CIRCLES, DIMENSIONS
from ..pose import pose_covariance
from ..stages import timed
from . import predict
from . import sigma as centre_sigma
from .measure import SHROUD, SLEEVE_CLEARANCE_MM, SLEEVES
from .predict import Predictions, circle_z
from .solve import Solution, again
from .state import Look

if TYPE_CHECKING:
    from ..params import Params

RIMS = (1, 2, SHROUD)
"""The large rims integrated along: long enough for the averaging to lift their step out of the noise."""
SOURCE = "faint"
"""``EllipseFit.source`` of a rim found by integration along its predicted ellipse."""
PINS = {1: 3, 2: 4}
"""Each DC bore's concentric pin."""
CENTRE_PX_AT_ONE_SIGMA = 6.5
"""A found rim's centre scatters by this over its step's σ (px, each axis): on the tuning sets'
dark frames about 1.1 px at 6 σ."""
PIN_CENTRE_PX = 0.7
"""How far a dark DC pin's centre scatters (px, each axis) on the tuning sets' dark frames."""
SECTORS = 16
"""Angular sectors whose profiles are averaged apart (their normals make the centre's shift seen)."""
MIN_SECTORS = 4
"""Sectors with rays cast that a rim needs (the shroud keeps about a quarter of its rim)."""
STEP_PX = 0.5
"""Radial sampling step along each ray, px."""
BAND_PX = 3.0
"""Width of the bands just inside and just outside a candidate edge whose means make its step."""
MAX_SHIFT = 0.15
"""The most the found centre may lie from the predicted one, as a fraction of the minor semi-axis
(plus 1 px)."""
MAX_SHRINK, MAX_GROWTH = 0.15, 0.1
"""The most the rim may be smaller, larger than predicted (fractions): a dark rim's strongest step
lies a little inside its lit edge, and the shroud must not take the ring of its sleeves' holes,
0.7 of its size, for its own rim."""
SIZE_STEP = 0.025
"""The scale's search step."""
FINE = 3
"""The fine search of the shift spans this many steps each way around the coarse search's best."""
SHIFT_SIGMAS = 3.0
"""The shift searched spans this many σ of the predicted centre each way (``faint_false_alarm``)."""
MIN_SHIFT_PX = 1.5
"""The narrowest shift search: a peak within 1 px, with grid points (0.5 px steps) beyond it each way."""
WIDE_SHARE = 0.1
"""The share of ``faint_false_alarm`` a second search over the fixed window spends on a rim the pose's
window missed (``Params.faint_widen``): its gate then stands about 0.9 σ above the window's, so it
takes only a rim that stands clear, while the window's own gate rises by a few hundredths of a σ."""
EDGE_DEPTH_MM = 1.0
"""The σ of the depth at which a dark rim's edge is seen about ``rim_depth_mm`` (chamfers of 0–2 mm,
``model.DIMENSIONS``), which moves its predicted centre by the face's parallax on top of the pose's σ."""


def after_pose(look: Look, sol: Solution) -> Solution:
    """With PnP's pose, on a dark crop (or a smoothed one, ``Darkness.floored``): each large rim not
    found on its edges looked for by integration along its predicted ellipse, and the pose solved
    again when one was found."""
    d, p, tr = look.scene.darkness, look.p, look.tr
    if not p.faint_rims or d is None or not (d.dark or d.floored):  # floored: smoothed, dark or not
        return sol
    missing = [c for c in RIMS if c not in tr.circles or tr.fits[tr.circles[c]].source != "edges"]
    if not missing:
        return sol
    with timed(tr, "faint"):
        pred = predict.at_depth(R_from_rvec(sol[0]), sol[1], look.frame.intrinsics.K, p)
        spread = _centre_sigmas(look, sol, [c for c in missing if c in pred]) if p.faint_false_alarm > 0 else {}
        added = False
        for cid in missing:
            if cid in pred:
                added |= _place(look, pred, cid, max(d.noise_sigma, 0.05), sol, spread.get(cid))
    return again(look, sol) if added else sol


def _centre_sigmas(look: Look, sol: Solution, cids: list[int]) -> dict[int, float]:
    """Each rim's predicted centre's σ (px, its larger axis) from the pose's covariance (PnP's
    centres weighed by their own σ, ``solve``), carried through the projection of the rim's
    centre, and the parallax of its edge's depth (``EDGE_DEPTH_MM``); empty when the
    covariance is not finite."""
    tr, p = look.tr, look.p
    if not cids or tr.image_points is None or len(tr.image_points) < 4:
        return {}
    intr = look.frame.intrinsics
    cov = pose_covariance(tr.image_points, tr.object_points, intr, sol[0], sol[1], p.pnp_sigma_floor_px or 0.05,
                          look.pnp_sigma)
    if not np.isfinite(cov).all():
        return {}
    X = np.array([[*CIRCLES[c].center_mm, circle_z(c, p) + dz] for c in cids for dz in (0.0, EDGE_DEPTH_MM)])
    uv, J = cv2.projectPoints(X.reshape(-1, 1, 3), np.reshape(sol[0], (3, 1)), np.reshape(sol[1], (3, 1)),
                              intr.K, intr.dist_array)
    uv, J = uv.reshape(len(cids), 2, 2), J[::2, :6].reshape(len(cids), 2, 6)
    out = {}
    for i, c in enumerate(cids):
        depth = uv[i, 1] - uv[i, 0]  # the parallax of the edge's depth being EDGE_DEPTH_MM off
        out[c] = float(math.sqrt(max(np.linalg.eigvalsh(J[i] @ cov @ J[i].T + np.outer(depth, depth)).max(), 0.0)))
    return out


def search_and_gate(b: float, a: float, centre_sigma_px: float | None, false_alarm: float,
                    sizes: tuple[float, float] | None = None, confirmed: bool = False) -> tuple[float, float]:
    """The shift search's half-width (px) and the gate (noise σ) for a rim of semi-axes a ≥ b.

    With no false-alarm rate (or no centre σ), the fixed ±(``MAX_SHIFT``·b + 1) px; else
    ``SHIFT_SIGMAS`` of the predicted centre's σ, at least ``MIN_SHIFT_PX`` and at most the
    fixed width, with the gate at the Gaussian quantile of ``false_alarm`` over the search's
    independent cells (see the module). The gate is returned as 0 when ``false_alarm`` is 0
    (the caller's fixed gate then applies). ``sizes``: the scale offsets searched (lowest, highest;
    ``size_range``), else −``MAX_SHRINK`` to ``MAX_GROWTH``. confirmed: the still run has found the rim
    (see the module): the gate for one cell."""
    fixed = MAX_SHIFT * b + 1.0
    if not false_alarm > 0:
        return fixed, 0.0
    shift = fixed if centre_sigma_px is None else min(fixed, max(MIN_SHIFT_PX, SHIFT_SIGMAS * centre_sigma_px))
    lo, hi = sizes if sizes is not None else (-MAX_SHRINK, MAX_GROWTH)
    cells = 1.0 if confirmed else (1.0 + 2.0 * shift / BAND_PX) ** 2 * (1.0 + (hi - lo) * a / BAND_PX)
    return shift, NormalDist().inv_cdf(1.0 - false_alarm / cells)


def _place(look: Look, pred: Predictions, cid: int, sigma_n: float, sol: Solution,
           centre_sigma_px: float | None = None) -> bool:
    """Find rim ``cid`` along its predicted ellipse; True (and the fit added) if it stands clear.

    A DC bore's centre is PnP's in place of its pin's (``model.CENTRE_SOURCES``), so where the
    pin was found the two are averaged, each weighed by its scatter, the pin's moved by the
    pose's parallax from its tip to the rim's depth."""
    tr = look.tr
    assert tr.crop is not None and look.edges is not None
    centre, axes, angle = pred[cid].ellipse
    sizes = _run_sizes(look, cid, max(axes)) if look.p.faint_scale_from_run else None
    confirmed = bool(look.p.faint_confirm_in_run) and _run_found(look, cid)
    found = find_rim(look.scene.gray(), (int(tr.crop.x1), int(tr.crop.y1)), (centre, axes, angle), sigma_n,
                     centre_sigma_px, look.p, _crowding(pred, cid), sizes, confirmed)
    if found is None:
        look.edges[f"{cid} faint"] = "not clear of the noise"
        return False
    uv, scale, step_sigmas, sectors = found
    pin = PINS.get(cid)
    w = (step_sigmas / CENTRE_PX_AT_ONE_SIGMA) ** 2
    if pin in tr.circles:
        w_rim, w_pin = w, PIN_CENTRE_PX ** -2
        uv = (w_rim * uv + w_pin * _pin_at_rim(look, sol, cid, pin)) / (w_rim + w_pin)
        w = w_rim + w_pin
    sig = centre_sigma.of_faint(w ** -0.5)
    if cid == SHROUD and look.p.faint_arc_sigma:
        spread, rounding = arc_sigma(look.scene.gray(), (int(tr.crop.x1), int(tr.crop.y1)),
                                     (uv, (axes[0] * scale, axes[1] * scale), angle), _crowding(pred, cid))
        sig = math.hypot(centre_sigma.of_faint(spread * w ** -0.5), rounding)
    look.centre_sigma[cid] = (SOURCE, sig)
    look.edges[f"{cid} faint"] = {"step_sigmas": round(step_sigmas, 1), "sectors": sectors,
                                  "offset_px": round(float(np.hypot(*(uv - centre))), 3), "scale": round(scale, 3)}
    fit = T.EllipseFit(-1, 0, (float(uv[0]), float(uv[1])), (axes[0] * scale, axes[1] * scale), float(angle),
                       None, None, None, None, SOURCE)
    if cid in tr.circles:
        tr.fits[tr.circles[cid]] = fit  # a contour's fit of a dark rim is the weaker measurement
    else:
        tr.fits.append(fit)
        tr.circles[cid] = len(tr.fits) - 1
    return True


def find_rim(gray: np.ndarray, origin: tuple[int, int], ellipse: tuple, sigma_n: float,
             centre_sigma_px: float | None, p: Params, exclude: np.ndarray | None = None,
             sizes: tuple[float, float] | None = None,
             confirmed: bool = False) -> tuple[np.ndarray, float, float, int] | None:
    """``measure_rim`` over the window and under the gate ``faint_false_alarm`` sets around the
    predicted ``ellipse`` (centre, axes, angle; a rim the still run has found, ``confirmed``, under
    one cell's gate); with ``faint_widen``, a rim not found there is searched again over the fixed
    window, ``WIDE_SHARE`` of the rate spent on it, under the whole wide search's gate."""
    centre, axes, angle = ellipse
    alpha = p.faint_false_alarm
    wider = bool(p.faint_widen) and alpha > 0 and centre_sigma_px is not None
    shift, gate = search_and_gate(min(axes), max(axes), centre_sigma_px, alpha * (1 - WIDE_SHARE if wider else 1),
                                  sizes, confirmed)
    exact = bool(p.faint_exact_noise)
    found = measure_rim(gray, origin, centre, axes, angle, sigma_n, gate or p.faint_rim_sigmas, exclude, shift,
                        sizes, exact)
    if found is None and wider:
        wide, wide_gate = search_and_gate(min(axes), max(axes), None, alpha * WIDE_SHARE, sizes)
        if wide > shift:
            found = measure_rim(gray, origin, centre, axes, angle, sigma_n, wide_gate, exclude, wide, sizes, exact)
    return found


def size_range(run_major_px: float, run_sigma_px: float, major_px: float) -> tuple[float, float]:
    """The scale offsets to search for a rim the still run found at ``run_major_px`` (its mean major
    semi-axis) with a centre σ of ``run_sigma_px`` (the σ its finds claimed), predicted at
    ``major_px`` now: ``SHIFT_SIGMAS`` of that σ (a find's radius is read off the same rays as its
    centre) each way around the run's scale, on the search's own grid and within its fixed range."""
    grid = np.arange(-MAX_SHRINK, MAX_GROWTH + 1e-9, SIZE_STEP)
    mid = run_major_px / major_px - 1.0
    half = max(SIZE_STEP, SHIFT_SIGMAS * run_sigma_px / major_px)
    inside = grid[(grid >= mid - half - 1e-9) & (grid <= mid + half + 1e-9)]
    if len(inside) == 0:  # the run's scale lies outside the fixed range: the fixed range
        return float(grid[0]), float(grid[-1])
    return float(inside[0]), float(inside[-1])


def _run_sizes(look: Look, cid: int, major_px: float) -> tuple[float, float] | None:
    """The scale offsets to search from the still run's finds of rim ``cid`` (``Stack.rims``); None
    when the frame runs alone or the run has not found it."""
    stack = look.scene.stack
    if stack is None or not len(stack) or look.p.stack_frames <= 1:
        return None
    found = dict((c, (m, sg)) for c, m, sg, _ in stack.rims).get(cid)
    return None if found is None else size_range(found[0], found[1], major_px)


def _run_found(look: Look, cid: int) -> bool:
    """Whether the still run this frame is stacked with has found rim ``cid`` by integration
    (``Stack.rims``); False when the frame runs alone."""
    stack = look.scene.stack
    if stack is None or not len(stack) or look.p.stack_frames <= 1:
        return False
    return any(c == cid and n > 0 for c, _, _, n in stack.rims)


def _pin_at_rim(look: Look, sol: Solution, cid: int, pin: int) -> np.ndarray:
    """The pin's centre moved from its tip's depth to the rim's, as the pose images them."""
    p = look.p
    X = np.array([[*CIRCLES[cid].center_mm, circle_z(cid, p)], [*CIRCLES[cid].center_mm, circle_z(pin, p)]])
    u, v, _ = to_pixels(X.T, sol[0], sol[1], look.frame.intrinsics)
    return np.array(look.tr.fits[look.tr.circles[pin]].center) + (u[0] - u[1], v[0] - v[1])


EDGE_ON_RIM_MM = DIMENSIONS["rim_chamfer"].mm + DIMENSIONS["rim_chamfer"].tolerance_mm
"""The widest rounded rim a large rim may have (``model.DIMENSIONS``): its edge is seen anywhere across it."""


def arc_sigma(gray: np.ndarray, origin: tuple[int, int], ellipse: tuple, exclude: np.ndarray | None
              ) -> tuple[float, float]:
    """What the arcs a large rim's rays keep (``_sector_steps``' sectors, normals nₖ, ray shares wₖ)
    make of its centre's σ (px, the larger axis), the rim's scale free in both:

    * how much more the step's noise moves the centre than on a rim with rays all round (the
      scatter ``CENTRE_PX_AT_ONE_SIGMA`` states, measured on the DC bores' full rims): a shift's
      step changes with Σ wₖ(nₖ·d)² less what the scale takes, M_w = Σ wₖnₖnₖᵀ − (Σ wₖnₖ)(Σ wₖnₖ)ᵀ,
      ½·I all round, so the factor is √(½ / its least eigenvalue);
    * where on its rounded rim each sector's edge is seen: anywhere across the widest rounding
      (``EDGE_ON_RIM_MM``; uniform, σ_r its width over √12), independently from sector to sector,
      least squares give the centre σ_r²·M⁻¹, M = Σ nₖnₖᵀ − (Σ nₖ)(Σ nₖ)ᵀ/K; at most the
      rounding's width (no light moves the edge off its rim).

    Where the sectors keep one side of the rim (the shroud's arcs between its sleeves) a shift
    towards them reads as the scale, and both grow."""
    centre, axes, angle = ellipse
    st = _sector_steps(gray, origin, centre, axes, angle, 0.0, exclude)
    width = EDGE_ON_RIM_MM * 0.5 * (axes[0] + axes[1]) / CIRCLES[SHROUD].radius_mm
    if st is None:
        return 1.0, width
    n = st.normals / np.maximum(np.linalg.norm(st.normals, axis=1, keepdims=True), 1e-9)
    w = st.weight / st.weight.sum()
    sw = (n * w[:, None]).sum(axis=0)
    low_w = float(np.linalg.eigvalsh((n * w[:, None]).T @ n - np.outer(sw, sw))[0])
    s = n.sum(axis=0)
    low = float(np.linalg.eigvalsh(n.T @ n - np.outer(s, s) / len(n))[0])
    sigma_r = width / math.sqrt(12.0)
    spread = math.sqrt(0.5 / low_w) if low_w > 1e-3 else math.sqrt(0.5 / 1e-3)
    return spread, width if low <= (sigma_r / width) ** 2 else min(width, sigma_r / math.sqrt(low))


def _crowding(pred: Predictions, cid: int) -> np.ndarray | None:
    """The sleeves' discs (cx, cy, r px) no shroud ray is cast from (``measure.SLEEVE_CLEARANCE_MM``)."""
    if cid != SHROUD:
        return None
    major, minor = pred[SHROUD].axes
    px_per_mm = (major + minor) / 2 / CIRCLES[SHROUD].radius_mm
    return np.array([[*pred[c].centre, max(pred[c].axes) + SLEEVE_CLEARANCE_MM[CIRCLES[c].size] * px_per_mm]
                     for c in SLEEVES if c in pred])


class _Steps(NamedTuple):
    """A rim's sectors' steps along their rays' radial positions (``_sector_steps``)."""

    step: np.ndarray
    """(sectors, positions): mean outside minus mean inside at each radial position."""
    pos: np.ndarray
    """The radial positions (px from the ellipse, outward)."""
    normals: np.ndarray
    rads: np.ndarray
    weight: np.ndarray
    """Each sector's share of the rays."""
    rays: int
    sectors: int
    norm: float | None = None
    """The mean step's noise σ for a pixel noise σ of 1, exactly (``_statistic_norm``); None when not made."""

    def noise(self, sigma_n: float) -> float:
        """The mean step's noise σ at the pixels' noise ``sigma_n``: exact when ``norm`` was made, else
        as if every pixel averaged were independent (``step_noise``)."""
        return sigma_n * self.norm if self.norm is not None else step_noise(sigma_n, self.rays)


def _sector_steps(gray: np.ndarray, origin: tuple[int, int], centre: np.ndarray, axes: tuple[float, float],
                  angle_deg: float, reach: float, exclude: np.ndarray | None, exact: bool = False) -> _Steps | None:
    """The rays normal to the ellipse (one per px of its length, none starting in ``exclude``'s
    discs, each reaching ``reach`` + a band each way inside the crop), their profiles averaged
    per sector and turned into the step at each radial position; None with too few sectors.
    exact: also the mean step's exact white-noise norm at the radial position 0 (``_statistic_norm``)."""
    a, b = float(axes[0]), float(axes[1])
    n = int(min(720, max(32, 2 * math.pi * math.sqrt((a * a + b * b) / 2))))  # a ray per px of rim
    P, N, radial = (v[0] for v in rays(np.reshape(np.asarray(centre, float), (1, 2)),
                                        np.array([[a, b]]), np.array([angle_deg]), n))
    keep = np.ones(n, bool)
    if exclude is not None and len(exclude):
        dx, dy = P[:, 0:1] - exclude[:, 0], P[:, 1:2] - exclude[:, 1]
        keep = ~(dx * dx + dy * dy < exclude[:, 2] ** 2).any(axis=1)
    s = np.arange(-reach - BAND_PX, reach + BAND_PX + 1e-9, STEP_PX)
    P = P - np.asarray(origin, float)
    h, w = gray.shape[:2]
    for end in (P + N * s[0], P + N * s[-1]):  # a ray inside the crop at both ends is inside all along
        keep &= (end[:, 0] >= 0) & (end[:, 0] <= w - 1) & (end[:, 1] >= 0) & (end[:, 1] <= h - 1)
    rows = np.flatnonzero(keep)
    sector = (rows * SECTORS) // n
    used, first, counts = np.unique(sector, return_index=True, return_counts=True)
    if len(used) < MIN_SECTORS:
        return None
    Pk, Nk = P[rows].astype(np.float32), N[rows].astype(np.float32)
    sf = s.astype(np.float32)
    prof = cv2.remap(np.ascontiguousarray(gray, dtype=np.float32), Pk[:, None, 0] + Nk[:, None, 0] * sf,
                     Pk[:, None, 1] + Nk[:, None, 1] * sf, cv2.INTER_LINEAR)
    band = int(round(BAND_PX / STEP_PX))
    # each sector's mean profile (rows are in sector order), and its step at each position: the
    # mean of the band just outside minus the band just inside
    mean = np.add.reduceat(prof, first, axis=0) / counts[:, None]
    c = np.concatenate([np.zeros((len(used), 1)), np.cumsum(mean, axis=1)], axis=1)
    at = np.arange(band, len(s) - band)
    step = (c[:, at + band] - 2 * c[:, at] + c[:, at - band]) / band
    normals = np.add.reduceat(N[rows], first, axis=0) / counts[:, None]
    rads = np.add.reduceat(radial[rows], first) / counts
    norm = _statistic_norm(Pk, Nk, sf, int(np.argmin(np.abs(s))), band, gray.shape[1]) if exact else None
    return _Steps(step, s[at], normals, rads, counts / float(counts.sum()), len(rows), len(used), norm)


def _statistic_norm(P: np.ndarray, N: np.ndarray, s: np.ndarray, j: int, band: int, width: int) -> float:
    """The L2 norm of the mean step at sample ``j`` as a linear map of the pixels: every ray's samples
    in the band outside (``j`` … ``j + band − 1``) count +1, those inside −1, all over rays × band
    (the sectors, weighed by their rays, weigh every ray alike), each sample spread over the four
    pixels its bilinear interpolation reads. White noise of σ 1 gives the step a σ of this norm;
    counting the samples' pixels as independent (``step_noise``) overstates it, as neighbouring
    samples and rays read the same pixels and interpolation averages them."""
    idx = np.r_[j - band:j + band]
    coef = np.where(idx >= j, 1.0, -1.0) / (len(P) * band)
    x = (P[:, None, 0] + N[:, None, 0] * s[idx]).ravel()
    y = (P[:, None, 1] + N[:, None, 1] * s[idx]).ravel()
    c = np.tile(coef, len(P))
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    flat = np.concatenate([y0 * width + x0, y0 * width + x0 + 1, (y0 + 1) * width + x0, (y0 + 1) * width + x0 + 1])
    w = np.concatenate([c * (1 - fx) * (1 - fy), c * fx * (1 - fy), c * (1 - fx) * fy, c * fx * fy])
    # each pixel's weight summed, the pixels read in index order (as a sort of their indices would
    # give them), by counting into the crop's pixels rather than sorting the samples' indices
    touched = np.bincount(flat) > 0
    return float(math.sqrt(float((np.bincount(flat, weights=w)[touched] ** 2).sum())))


def step_noise(sigma_n: float, n_rays: int) -> float:
    """The noise σ of a rim's mean step: two bands of ``BAND_PX`` px on every ray (rays ~1 px
    apart: independent pixels), each pixel's noise ``sigma_n``."""
    return sigma_n * math.sqrt(2.0 / (n_rays * BAND_PX))


def rim_step(gray: np.ndarray, origin: tuple[int, int], centre: np.ndarray, axes: tuple[float, float],
             angle_deg: float, sigma_n: float, exclude: np.ndarray | None = None,
             exact_noise: bool = False) -> tuple[float, int] | None:
    """The rim's mean step exactly on the given ellipse (no search), in units of its noise σ, and
    the sectors used; None with too few sectors inside the crop. What an observer that knows
    where the rim is reads (``visibility``); arguments as ``measure_rim``'s."""
    st = _sector_steps(gray, origin, centre, axes, angle_deg, 0.0, exclude, exact_noise)
    if st is None:
        return None
    j = int(np.argmin(np.abs(st.pos)))  # the position 0 (the grid holds it)
    return float((st.step[:, j] * st.weight).sum()) / st.noise(sigma_n), st.sectors


def measure_rim(gray: np.ndarray, origin: tuple[int, int], centre: np.ndarray, axes: tuple[float, float],
                angle_deg: float, sigma_n: float, sigmas: float, exclude: np.ndarray | None = None,
                shift_max: float | None = None, size_offsets: tuple[float, float] | None = None,
                exact_noise: bool = False) -> tuple[np.ndarray, float, float, int] | None:
    """A dark rim's centre (full-image px) and scale from profiles averaged along its predicted
    ellipse: (centre, scale, the whole rim's step in noise σ, sectors used), or None when the
    step does not stand ``sigmas`` σ clear or too few sectors find it.

    gray: the crop (unsmoothed) at ``origin``; sigma_n: its pixels' noise σ; exclude: discs
    (cx, cy, r) no ray may start in; shift_max: the centre's search half-width, px (None: the
    fixed ``MAX_SHIFT``·b + 1); size_offsets: the scale offsets searched, lowest and highest, on the
    fixed range's grid (``size_range``; None: the fixed range); exact_noise: the step held to its
    exact white-noise σ (``Params.faint_exact_noise``).
    """
    a, b = float(axes[0]), float(axes[1])
    if shift_max is None:
        shift_max = MAX_SHIFT * b + 1.0
    sizes = np.arange(-MAX_SHRINK, MAX_GROWTH + 1e-9, SIZE_STEP)
    if size_offsets is not None:
        sizes = sizes[(sizes >= size_offsets[0] - 1e-9) & (sizes <= size_offsets[1] + 1e-9)]
    st = _sector_steps(gray, origin, centre, axes, angle_deg, shift_max + float(np.abs(sizes).max()) * a + 1.0,
                       exclude, exact_noise)
    if st is None:
        return None
    step, pos, normals, rads, weight = st.step, st.pos, st.normals, st.rads, st.weight
    k = np.arange(st.sectors)

    def score(dx: np.ndarray, dy: np.ndarray, ds: np.ndarray) -> np.ndarray:
        """The rim's mean step where each hypothesis (shift dx, dy; scale 1 + ds) puts its edge."""
        off = dx[..., None] * normals[:, 0] + dy[..., None] * normals[:, 1] + ds[..., None] * rads
        j = np.clip((off - pos[0]) / STEP_PX, 0, len(pos) - 1.001)
        j0 = j.astype(int)
        f = j - j0
        return ((step[k, j0] * (1 - f) + step[k, j0 + 1] * f) * weight).sum(axis=-1)

    # the scale and the shift searched in turn (the one radial, the other antisymmetric, they
    # hardly interact), the sectors' steps read where each hypothesis puts the edge: the shift
    # first over every other point of the grid, then over the fine grid around the best
    g = np.arange(-shift_max, shift_max + 1e-9, STEP_PX)
    ix = iy = len(g) // 2
    best = 0.0
    for fine in (False, True):
        iz = int(np.argmax(score(np.full(len(sizes), g[ix]), np.full(len(sizes), g[iy]), sizes)))
        xs, ys = ((np.arange(max(0, i - FINE), min(len(g), i + FINE + 1)) for i in (ix, iy)) if fine
                  else (np.arange(0, len(g), 2),) * 2)
        gx, gy = np.meshgrid(g[xs], g[ys], indexing="ij")
        grid = score(gx, gy, np.full(gx.shape, sizes[iz]))
        a, b = np.unravel_index(int(np.argmax(grid)), grid.shape)
        ix, iy, best = int(xs[a]), int(ys[b]), float(grid[a, b])
    step_sigmas = best / st.noise(sigma_n)
    if not step_sigmas >= sigmas:
        return None
    if ix in (0, len(g) - 1) or iy in (0, len(g) - 1):
        return None  # at the search's border: no peak of its own
    three = np.arange(-1, 2)
    along_x = score(g[ix + three], np.full(3, g[iy]), np.full(3, sizes[iz]))
    along_y = score(np.full(3, g[ix]), g[iy + three], np.full(3, sizes[iz]))
    shift = np.array([g[ix] + STEP_PX * _vertex(*along_x), g[iy] + STEP_PX * _vertex(*along_y)])
    return np.asarray(centre, float) + shift, 1.0 + float(sizes[iz]), step_sigmas, st.sectors


def _vertex(a: float, b: float, c: float) -> float:
    den = a - 2 * b + c
    return 0.0 if abs(den) < 1e-12 else float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))
