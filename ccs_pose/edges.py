"""Sub-pixel gray-level edges around a predicted ellipse (the robust method's measurement).

The thesis measures circles on contours of a binarised image, so every centre carries
the threshold's pixel quantisation and its bias. Here a circle is re-measured on the
gray image itself: rays are cast along the normals of the ellipse the current pose
predicts, each ray's intensity profile is differentiated, and the gradient peak nearest
the prediction is located to a fraction of a pixel by a parabola through its three
samples. The centre and scale of the predicted ellipse that best explain those edge
points are the measurement; the share of rays that found a clear edge is its support.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

HIDDEN_SIDE_COS = -0.2
"""Rays are cast only where the normal points at least this much away from a hidden side."""
WINDOW_BASE_PX = 1.5
"""Each ray searches ±(this + window × minor axis) around the predicted rim."""
TRIM_SIGMAS, TRIM_FLOOR_PX, TRIM_ROUNDS = 3.0, 0.25, 3
"""Edge points farther than this many robust σ (but at least the floor) from the fit are
dropped and the fit repeated, at most this many times."""
MAD_TO_SIGMA = 1.4826
"""Median absolute deviation → σ of a normal distribution."""
VOTE_WIDTH, PEAK_WIDTH = 0.35, 0.6
"""Widths (fractions of the half window) of the along-ray weights favouring the prediction:
for the polarity vote, and for picking the edge's peak."""


@dataclass(frozen=True)
class EdgeMeasurement:
    center: tuple[float, float]
    axes: tuple[float, float]
    angle_deg: float
    support: float
    """Share of rays whose edge was found and kept (0..1)."""
    rms_px: float
    """RMS geometric distance of the kept edge points to the fitted ellipse."""
    points: np.ndarray
    """(M, 2) kept sub-pixel edge points, full-image px."""


@lru_cache(maxsize=8)
def _unit_circle(n: int) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)[None, :]
    return np.cos(t), np.sin(t)


def ellipse_points(center, axes, angle_deg, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Points on ellipses and their unit outward normals.

    center (m, 2), axes (m, 2) semi-axes, angle_deg (m,) — or one ellipse's scalars.
    Returns (m, n, 2) points and (m, n, 2) normals (squeezed to (n, 2) for one ellipse).
    """
    single = np.ndim(angle_deg) == 0
    pts, nrm, _ = rays(np.atleast_2d(np.asarray(center, float)), np.atleast_2d(np.asarray(axes, float)),
                       np.atleast_1d(np.asarray(angle_deg, float)), n)
    return (pts[0], nrm[0]) if single else (pts, nrm)


def rays(C: np.ndarray, A: np.ndarray, angle_deg: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``ellipse_points`` of (m, 2) centres and semi-axes and (m,) angles, and (m, n) each point's
    offset from its centre along its normal, (p − c)·n̂ = a·b / |∇|: rotating both leaves it as in
    the ellipse's own frame, where it is a·cos t · b·cos t + b·sin t · a·sin t over the gradient's length."""
    th = np.radians(angle_deg)[:, None]
    cos_t, sin_t = _unit_circle(n)
    a, b = A[:, :1], A[:, 1:2]
    c, s = np.cos(th), np.sin(th)
    x, y = a * cos_t, b * sin_t
    # written into preallocated (m, n, 2) arrays: np.stack and np.linalg.norm over a last axis of
    # two cost more than the arithmetic itself (the same operations, the same values)
    pts = np.empty((len(C), n, 2))
    pts[..., 0] = C[:, :1] + c * x - s * y
    pts[..., 1] = C[:, 1:2] + s * x + c * y
    nx, ny = b * cos_t, a * sin_t  # gradient of the implicit form, in the ellipse frame
    ux, uy = c * nx - s * ny, s * nx + c * ny
    length = np.sqrt(ux * ux + uy * uy)
    nrm = np.empty_like(pts)
    nrm[..., 0], nrm[..., 1] = ux / length, uy / length
    return pts, nrm, (a * b) / length


def _edge_offsets(gray: np.ndarray, origin, P: np.ndarray, N: np.ndarray, half_window: np.ndarray,
                  polarity: np.ndarray | None, n_samples: int, min_contrast: float, all_inside: bool = False):
    """Sub-pixel offset of the edge along each ray, and which rays found one.

    The gradient peak nearest the prediction (weighted towards it, then climbed to the
    unweighted local maximum) is located by a parabola through its three samples.

    P, N: (m, rays, 2) ray origins (on the predicted ellipse) and unit outward normals;
    half_window: (m,) px searched either side. polarity: (m,) +1 where the image gets
    brighter outwards (a hole in the face), -1 where darker (a bright pin), None to take
    each ellipse's dominant sign. all_inside: the caller knows every ray lies inside the image.
    """
    m, n_rays = P.shape[:2]
    step = 2 * half_window / (n_samples - 1)  # (m,) px between samples
    offs = (_sample_offsets(n_samples)[None, None, :] * step[:, None, None]).astype(np.float32)
    P0 = (P - np.asarray(origin, float)).astype(np.float32)
    N32 = N.astype(np.float32)
    # sample positions, x and y apart (two single-channel maps for remap: no interleaving)
    Sx = np.multiply(offs, N32[:, :, 0, None])
    Sx += P0[:, :, 0, None]
    Sy = np.multiply(offs, N32[:, :, 1, None])
    Sy += P0[:, :, 1, None]
    # one long row where OpenCV allows it (< 32767 columns): remap pays per row (the same bilinear values)
    shape = (1, Sx.size) if Sx.size < _REMAP_MAX_COLS else (m * n_rays, n_samples)
    prof = cv2.remap(gray, Sx.reshape(shape), Sy.reshape(shape), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    inside = True if all_inside else _segments_inside(Sx, Sy, gray.shape[1] - 1, gray.shape[0] - 1)
    # gradient along each ray, zero-padded at both ends; taken on the flattened profiles (one
    # contiguous difference, cheaper than on 13-sample rows), whose differences across two rays
    # are then zeroed with the ends. It sits in a buffer with one spare zero either side, so that
    # a sample's neighbours are read by flat index without bounds checks.
    flat = prof.ravel()
    buf = np.empty(flat.size + 2, np.float32)
    buf[0] = buf[1] = buf[-2] = buf[-1] = 0.0
    buf[2:-2] = (flat[2:] - flat[:-2]) * 0.5
    g = buf[1:-1].reshape(m * n_rays, n_samples)
    g[:, 0] = g[:, -1] = 0.0
    near_w2, pick_w = _weights(n_samples)
    if polarity is None:  # the sign that dominates close to the prediction, per ellipse:
        # Σ max(wg, 0)² ≥ Σ min(wg, 0)², i.e. Σ w²·g·|g| ≥ 0, with the along-ray sum a matrix product
        vote = (g * np.abs(g)) @ near_w2
        polarity = np.where(vote.reshape(m, n_rays).sum(axis=1) >= 0, 1.0, -1.0)
    # per px, and signed so that the edge sought is a maximum (one product: ±1/step per ray)
    g3 = g.reshape(m, n_rays, n_samples)
    g3 *= (np.asarray(polarity, float) / step).astype(np.float32)[:, None, None]
    rows = np.arange(m * n_rays)
    k = _climb(g, rows, np.argmax(g * pick_w, axis=1))
    at = rows * n_samples + k + 1  # the peak's index in buf
    peak, km, kp = buf[at], buf[at - 1], buf[at + 1]  # (at a row's end a neighbour is another row's: never kept)
    den = km - 2 * peak + kp
    den[np.abs(den) <= 1e-9] = np.inf  # no parabola: the peak sample itself (0.5 (km − kp) / ∞ = 0)
    frac = 0.5 * (km - kp) / den
    k, peak = k.reshape(m, n_rays), peak.reshape(m, n_rays)
    s = (k - (n_samples - 1) / 2 + frac.reshape(m, n_rays).clip(-0.5, 0.5)) * step[:, None]
    return s, inside & (peak >= min_contrast) & (k > 0) & (k < n_samples - 1)


_REMAP_MAX_COLS = 32767
"""cv2.remap's limit on the width of its output (SHRT_MAX)."""


@lru_cache(maxsize=4)
def _sample_offsets(n_samples: int) -> np.ndarray:
    """Sample positions along a ray, in steps from its middle."""
    return np.arange(n_samples) - (n_samples - 1) / 2


def _segments_inside(Sx: np.ndarray, Sy: np.ndarray, x_max: float, y_max: float) -> np.ndarray:
    """(m, rays) whether each ray's segment (samples along the last axis) lies in [0, x_max] × [0, y_max]:
    a segment is inside when both its ends are."""
    inside = np.ones(Sx.shape[:2], bool)
    for S, hi in ((Sx, x_max), (Sy, y_max)):
        for end in (S[:, :, 0], S[:, :, -1]):
            inside &= (end >= 0) & (end <= hi)
    return inside


def _clear_of_border(c: np.ndarray, axes: np.ndarray, half_window: np.ndarray, shape: tuple[int, ...]) -> bool:
    """Whether every ray of every ellipse (centres c in the gray image's px) stays inside it: each
    ray lies within the major semi-axis plus its half window of its centre (1 px spare for the
    float32 samples). The usual case, as the crop has a margin; ``_segments_inside`` then need
    not test each ray's ends (the same answer)."""
    reach = (axes.max(axis=1) + half_window + 1.0)[:, None]
    return bool((c - reach >= 0).all() and (c[:, 0:1] + reach <= shape[1] - 1).all()
                and (c[:, 1:2] + reach <= shape[0] - 1).all())


@lru_cache(maxsize=4)
def _weights(n_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Along-ray weights favouring the prediction: squared, for the polarity vote; and for picking the peak."""
    u = np.linspace(-1, 1, n_samples)
    return (np.exp(-0.5 * (u / VOTE_WIDTH) ** 2).astype(np.float32) ** 2,
            np.exp(-0.5 * (u / PEAK_WIDTH) ** 2).astype(np.float32))


def measure_centres(gray: np.ndarray, origin: tuple[int, int], predictions: list[tuple],
                    polarity: np.ndarray | None = None, *, n_rays: int = 48, n_samples: int = 13,
                    min_contrast: float = 3.0, min_support: float = 0.5,
                    window: float = 0.2, exclude: list[np.ndarray | None] | None = None,
                    hidden_side: list[np.ndarray | None] | None = None) -> list[EdgeMeasurement | None]:
    """Re-measure the centres (and scale) of ellipses whose shape the pose predicts.

    A free ellipse fit to the edge points drifts where neighbours' edges, lit chamfers or
    the visible walls of a bore disturb part of the rim. Here the shape (axis ratio, angle) is the
    prediction's, and only the centre shift δ and a scale κ are estimated, by least
    squares over the rays, ``s_i = n_i·δ + κ (p_i − c)·n_i``, trimmed at 3 robust σ.

    predictions: (center, (major, minor), angle_deg) in full-image px. window: each ray
    searches ±(1.5 px + window × minor axis); smaller once the pose is good. polarity:
    (m,) +1 for holes, −1 for pins, or None to let each ellipse's edges decide. exclude:
    per prediction, None or (k, 3) discs (cx, cy, r px) known to hide or crowd the rim
    (the sleeves inside the J1772 shroud): rays starting inside one are not cast, and the
    support counts only the rays that were. hidden_side: per prediction, None or an image
    direction (2,) in which the rim is not seen against its background (the side of a pin
    towards which its cylinder runs): rays whose normal points that way are not cast. An
    entry is None when fewer than ``min_support`` of the cast rays keep an edge.
    """
    m = len(predictions)
    if m == 0:
        return []
    centers = np.array([p[0] for p in predictions], float).reshape(m, 2)
    axes = np.maximum(np.array([p[1] for p in predictions], float).reshape(m, 2), 1.0)
    angles = np.array([p[2] for p in predictions], float)
    P, N, radial = rays(centers, axes, angles, n_rays)
    half_window = WINDOW_BASE_PX + window * axes.min(axis=1)
    s, ok = _edge_offsets(gray, origin, P, N, half_window, polarity, n_samples, min_contrast,
                          _clear_of_border(centers - np.asarray(origin, float), axes, half_window, gray.shape))
    cast = np.ones(ok.shape, bool)
    for i, discs in enumerate(exclude or []):
        if discs is not None and len(discs):
            d = np.asarray(discs, float).reshape(-1, 3)
            dx, dy = P[i][:, 0:1] - d[:, 0], P[i][:, 1:2] - d[:, 1]
            cast[i] = ~(dx * dx + dy * dy < d[:, 2] ** 2).any(axis=1)
    for i, d in enumerate(hidden_side or []):
        if d is not None:
            cast[i] &= N[i] @ np.asarray(d, float) < HIDDEN_SIDE_COS
    ok &= cast
    # per ray, s = a·(δx, δy, κ) with a = (n̂x, n̂y, radial): rows of rays, one (m, 3, rays) array
    At = np.empty((m, 3, n_rays))
    At[:, 0], At[:, 1], At[:, 2] = N[..., 0], N[..., 1], radial
    n_cast = cast.sum(axis=1)
    G = _normal_products(At, s)
    sel, count, each = ok, ok.sum(axis=1), np.arange(m)
    # fit, then trim at 3 robust σ (MAD) and refit, up to three times: a neighbour's edge must not drag the rim
    for trim in range(TRIM_ROUNDS + 1):
        x = _weighted_lstsq(G, sel)
        res = np.matmul(x[:, None, :], At)[:, 0] - s
        if trim == TRIM_ROUNDS:
            break
        ares = np.abs(res)
        med = np.sort(np.where(sel, ares, np.inf), axis=1)[each, np.maximum(count - 1, 0) // 2]
        sigma = MAD_TO_SIGMA * np.where(count > 0, med, 0.0)
        new = ok & (ares < np.maximum(TRIM_SIGMAS * sigma, TRIM_FLOOR_PX)[:, None])
        if not (new ^ sel).any():
            break  # x and res are already those of the final selection
        sel, count = new, new.sum(axis=1)
    rms = np.sqrt(np.where(sel, res**2, 0.0).sum(axis=1) / np.maximum(count, 1))
    return _measurements(centers, axes, angles, P + s[..., None] * N, x, sel, count, n_cast, rms, min_support)


def _measurements(centers: np.ndarray, axes: np.ndarray, angles: np.ndarray, edges: np.ndarray, x: np.ndarray,
                  sel: np.ndarray, count: np.ndarray, n_cast: np.ndarray, rms: np.ndarray,
                  min_support: float) -> list[EdgeMeasurement | None]:
    """One ``EdgeMeasurement`` per ellipse from the batched fit (edges: (m, rays, 2) edge points).

    The per-ellipse values are read as Python lists first: indexing numpy scalars one by one
    costs more than the arithmetic.
    """
    finite = np.isfinite(x).all(axis=1).tolist()
    shift = (centers + x[:, :2]).tolist()
    scaled = (axes * (1.0 + x[:, 2:3])).tolist()
    angle, rms_px = angles.tolist(), rms.tolist()
    kept = edges[sel]  # every ellipse's kept points in one gather; each one's are a view into it
    ends = np.cumsum(count).tolist()
    out: list[EdgeMeasurement | None] = []
    for i, (n_sel, n_all) in enumerate(zip(count.tolist(), n_cast.tolist())):
        support = n_sel / max(n_all, 1)
        if n_sel < 8 or support < min_support or not finite[i]:
            out.append(None)
            continue
        out.append(EdgeMeasurement(tuple(shift[i]), tuple(scaled[i]), angle[i], support, rms_px[i],
                                   kept[ends[i] - n_sel:ends[i]]))
    return out


def _normal_products(At: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(m, 9, rays): per ray the six distinct entries of aᵀa and the three of aᵀb (At: (m, 3, rays),
    the rays' a as rows), so that each trimming round's normal equations are one weighted sum over
    the rays (one matmul). Rows of rays, not rays of rows: the products are nine long
    multiplications, not a broadcast over axes of three."""
    G = np.empty((At.shape[0], 9, At.shape[2]))
    np.multiply(At[:, :1], At, out=G[:, 0:3])  # a0a0 a0a1 a0a2
    np.multiply(At[:, 1:2], At[:, 1:], out=G[:, 3:5])  # a1a1 a1a2
    np.multiply(At[:, 2], At[:, 2], out=G[:, 5])  # a2a2
    np.multiply(At, b[:, None, :], out=G[:, 6:9])  # aᵀb
    return G


_SYMMETRIC = np.array([0, 1, 2, 1, 3, 4, 2, 4, 5])
"""The 3×3 normal matrix, row-major, from its six distinct entries."""
_RIDGE = np.eye(3) * 1e-9
"""Added to each normal matrix: an ellipse without kept rays solves to zeros, not an error."""


def _weighted_lstsq(G: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Per ellipse, least squares over the rays where w is true, from ``_normal_products`` G."""
    sums = np.matmul(G, w[:, :, None].astype(float))[..., 0]  # (m, 9)
    AtA = sums[:, _SYMMETRIC].reshape(-1, 3, 3) + _RIDGE
    return np.linalg.solve(AtA, sums[:, 6:, None])[..., 0]


def _climb(g: np.ndarray, rows: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Move each chosen sample uphill to the local maximum of the unweighted profile (g: rays × samples).

    Each sample's step (+1 to a higher right neighbour not below the left one, −1 to a higher
    left one, 0 at a maximum) is tabulated once, on the flattened profiles (contiguous
    comparisons are much cheaper than on 13-sample rows; the rows' ends are then patched), so
    the three climbing steps are one gather each.
    """
    n = g.shape[1]
    f = g.ravel()
    rise = np.empty(f.size, bool)  # the right neighbour is higher
    rise[:-1] = f[1:] > f[:-1]
    rise.reshape(-1, n)[:, -1] = False
    fall = np.empty(f.size, bool)  # the left neighbour is higher
    fall[1:] = f[:-1] > f[1:]
    fall.reshape(-1, n)[:, 0] = False
    not_below = np.empty(f.size, bool)  # the right neighbour not below the left one (at a row's start: itself)
    not_below[1:-1] = f[2:] >= f[:-2]
    not_below.reshape(-1, n)[:, 0] = True
    not_below[-1] = True
    up = rise & not_below
    step = up.view(np.int8) - (fall & ~up).view(np.int8)
    base = rows * n  # flat indices: cheaper than (row, column) pairs
    for _ in range(3):
        k = k + step[base + k]
    return k
