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
from itertools import accumulate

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
def _unit_circle(n: int) -> np.ndarray:
    """(2, 1, n): cos t and sin t of n angles round the circle (read-only: shared between calls)."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    trig = np.stack([np.cos(t), np.sin(t)])[:, None, :]
    trig.flags.writeable = False
    return trig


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
    offset from its centre along its normal (``ray_planes``, with x and y as the last axis)."""
    pts, nrm, radial = ray_planes(C, A, angle_deg, n)
    return pts.transpose(1, 2, 0).copy(), nrm.transpose(1, 2, 0).copy(), radial


def ray_planes(C: np.ndarray, A: np.ndarray, angle_deg: np.ndarray, n: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(2, m, n) points on ellipses and their unit outward normals, x and y as two planes, and
    (m, n) each point's offset from its centre along its normal, (p − c)·n̂ = a·b / |∇|.

    Planes rather than (x, y) pairs: both coordinates are one operation each step, and the
    samples along the rays are laid out from them without interleaving. In the ellipse's own
    frame the point is (a cos t, b sin t) and the implicit form's gradient (b cos t, a sin t);
    the offset is a·cos t · b·cos t + b·sin t · a·sin t over the gradient's length, which the
    rotation leaves as it is.
    """
    m = len(C)
    turn = np.empty((3, m, 1))  # −sin θ, cos θ, sin θ: [1:] turns a frame's x, [:2] its y
    th = np.radians(angle_deg)
    np.cos(th, out=turn[1, :, 0])
    np.sin(th, out=turn[2, :, 0])
    np.negative(turn[2], out=turn[0])
    trig = _unit_circle(n)
    ab = A.T[:, :, None]
    xy, grad = ab * trig, ab[::-1] * trig
    pts = C.T[:, :, None] + turn[1:] * xy[0]
    pts += turn[:2] * xy[1]
    nrm = turn[1:] * grad[0]
    nrm += turn[:2] * grad[1]
    sq = nrm * nrm
    length = np.sqrt(sq[0] + sq[1])
    nrm /= length
    return pts, nrm, (A[:, 0] * A[:, 1])[:, None] / length


def edge_offsets(gray: np.ndarray, origin, P: np.ndarray, N: np.ndarray, half_window: np.ndarray,
                  polarity: np.ndarray | None, n_samples: int, min_contrast: float, all_inside: bool = False):
    """Sub-pixel offset of the edge along each ray, and which rays found one.

    The gradient peak nearest the prediction (weighted towards it, then climbed to the
    unweighted local maximum) is located by a parabola through its three samples.

    P, N: (2, m, rays) ray origins (on the predicted ellipse) and unit outward normals, x and y
    planes (``ray_planes``); half_window: (m,) px searched either side. polarity: (m,) +1 where
    the image gets brighter outwards (a hole in the face), -1 where darker (a bright pin), None
    to take each ellipse's dominant sign. all_inside: the caller knows every ray lies inside the image.

    The samples are laid out sample-major, (samples, m × rays): each sample position along
    every ray is one contiguous row, so the gradient, the climb and the parabola read a
    sample's neighbours as the rows above and below (with a zero row padded either side),
    and the operations run over long rows rather than 13-sample ones.
    """
    _, m, n_rays = P.shape
    n = m * n_rays
    step = 2 * half_window / (n_samples - 1)  # (m,) px between samples
    offs = (_sample_offsets(n_samples)[:, None, None] * step[:, None]).astype(np.float32)  # (samples, m, 1)
    P0 = (P - np.asarray(origin, float)[:, None, None]).astype(np.float32)
    # sample positions, (2, samples, m, rays): x and y apart (two single-channel maps for remap)
    S = offs * N.astype(np.float32)[:, None]
    S += P0[:, None]
    # one long row where OpenCV allows it (< 32767 columns): remap pays per row (the same bilinear values)
    shape = (1, n * n_samples) if n * n_samples < _REMAP_MAX_COLS else (n_samples * m, n_rays)
    prof = cv2.remap(gray, S[0].reshape(shape), S[1].reshape(shape), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE).reshape(n_samples, n)
    inside = True if all_inside else _segments_inside(S[0], S[1], gray.shape[1] - 1, gray.shape[0] - 1, axis=0)
    # the gradient along each ray, zero at both ends, in a buffer with one more zero row either side:
    # first the difference of the two neighbours (the central difference's halving comes with the
    # scale below: halving is exact, so the product is the same to the bit)
    buf = np.empty((n_samples + 2, n), np.float32)
    buf[:2] = buf[-2:] = 0.0
    np.subtract(prof[2:], prof[:-2], out=buf[2:-2])
    g = buf[1:-1]
    near_w2, pick_w = _weights(n_samples)
    if polarity is None:  # the sign that dominates close to the prediction, per ellipse:
        # Σ max(wg, 0)² ≥ Σ min(wg, 0)², i.e. Σ w²·g·|g| ≥ 0, with the along-ray sum a matrix product
        # (on the differences, 4 g·|g| exactly: the same signs)
        vote = near_w2 @ (g * np.abs(g))
        polarity = np.where(vote.reshape(m, n_rays).sum(axis=1) >= 0, 1.0, -1.0)
    # per px, and signed so that the edge sought is a maximum (one product: ±1/(2 step) per ray)
    g.reshape(n_samples, m, n_rays)[:] *= (np.asarray(polarity, float) / step * 0.5).astype(np.float32)[:, None]
    at = _climb(buf, cv2.reduceArgMax(g * pick_w[:, None], 0).ravel())  # the peak's flat index in g
    flat = buf.ravel()
    peak, km, kp = flat[at + n], flat[at], flat[at + 2 * n]  # (at a ray's end its zero padding)
    den = km - 2 * peak + kp
    den[np.abs(den) <= 1e-9] = np.inf  # no parabola: the peak sample itself (0.5 (km − kp) / ∞ = 0)
    frac = 0.5 * (km - kp) / den
    k, peak = (at // n).reshape(m, n_rays), peak.reshape(m, n_rays)
    frac = np.minimum(np.maximum(frac, -0.5), 0.5)  # clipped (what ndarray.clip does, without its checks)
    s = (k - (n_samples - 1) / 2 + frac.reshape(m, n_rays)) * step[:, None]
    ok = inside & (peak >= min_contrast)
    if min_contrast <= 0:  # (else no end sample is kept anyway: the gradient there is zero)
        ok &= (k > 0) & (k < n_samples - 1)
    return s, ok


_REMAP_MAX_COLS = 32767
"""cv2.remap's limit on the width of its output (SHRT_MAX)."""


@lru_cache(maxsize=4)
def _sample_offsets(n_samples: int) -> np.ndarray:
    """Sample positions along a ray, in steps from its middle."""
    return np.arange(n_samples) - (n_samples - 1) / 2


def _segments_inside(Sx: np.ndarray, Sy: np.ndarray, x_max: float, y_max: float, axis: int = -1) -> np.ndarray:
    """Whether each ray's segment (its samples along ``axis``) lies in [0, x_max] × [0, y_max], over the
    other axes: a segment is inside when both its ends are (a coordinate's two ends tested as one slice)."""
    inside = None
    for S, hi in ((Sx, x_max), (Sy, y_max)):
        ends = (S if axis == 0 else np.moveaxis(S, axis, 0))[::max(S.shape[axis] - 1, 1)]  # the first and last samples
        ok = ((ends >= 0) & (ends <= hi)).all(axis=0)
        inside = ok if inside is None else inside & ok
    return inside


def _clear_of_border(c: np.ndarray, axes: np.ndarray, half_window: np.ndarray, shape: tuple[int, ...]) -> bool:
    """Whether every ray of every ellipse (centres c in the gray image's px) stays inside it: each
    ray lies within the major semi-axis plus its half window of its centre (1 px spare for the
    float32 samples). The usual case, as the crop has a margin; ``_segments_inside`` then need
    not test each ray's ends (the same answer). In Python floats: for a few ellipses a dozen
    array operations cost more than the loop (the same arithmetic, so the same answer)."""
    x_max, y_max = shape[1] - 1, shape[0] - 1
    for (x, y), (a, b), h in zip(c.tolist(), axes.tolist(), half_window.tolist()):
        reach = max(a, b) + h + 1.0
        if not (x - reach >= 0 and y - reach >= 0 and x + reach <= x_max and y + reach <= y_max):
            return False
    return True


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
    flat = np.array([(p[0][0], p[0][1], p[1][0], p[1][1], p[2]) for p in predictions], float)
    centers, axes, angles = flat[:, :2], np.maximum(flat[:, 2:4], 1.0), flat[:, 4]
    P, N, radial = ray_planes(centers, axes, angles, n_rays)
    half_window = WINDOW_BASE_PX + window * axes.min(axis=1)
    s, ok = edge_offsets(gray, origin, P, N, half_window, polarity, n_samples, min_contrast,
                          _clear_of_border(centers - np.asarray(origin, float), axes, half_window, gray.shape))
    cast = _cast(P, N, exclude, hidden_side)
    x, res, sel, count = _trimmed_fit(N, radial, s, ok & cast)
    rms = np.sqrt(np.where(sel, res**2, 0.0).sum(axis=1) / np.maximum(count, 1))
    return _measurements(centers, axes, angles, P + s * N, x, sel, count, cast.sum(axis=1), rms, min_support)


def _cast(P: np.ndarray, N: np.ndarray, exclude: list[np.ndarray | None] | None,
          hidden_side: list[np.ndarray | None] | None) -> np.ndarray:
    """(m, rays) which rays are cast: not from inside an excluded disc, nor towards a hidden side
    (P, N: ``ray_planes``; exclude, hidden_side: as ``measure_centres``)."""
    cast = np.ones(P.shape[1:], bool)
    for i, discs in enumerate(exclude or []):
        if discs is not None and len(discs):
            d = np.asarray(discs, float).reshape(-1, 3)
            dx, dy = P[0, i][:, None] - d[:, 0], P[1, i][:, None] - d[:, 1]
            cast[i] = ~(dx * dx + dy * dy < d[:, 2] ** 2).any(axis=1)
    if any(d is not None for d in hidden_side or []):
        rows = N.transpose(1, 2, 0).copy()  # (m, rays, 2): the product with d the same, to the last bit, as ever
        for i, d in enumerate(hidden_side or []):
            if d is not None:
                cast[i] &= rows[i] @ np.asarray(d, float) < HIDDEN_SIDE_COS
    return cast


def _trimmed_fit(N: np.ndarray, radial: np.ndarray, s: np.ndarray, ok: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per ellipse, (δx, δy, κ) from the rays where ok, refitted after trimming at 3 robust σ (MAD),
    up to three times, so that a neighbour's edge does not drag the rim: (m, 3) solutions, (m,
    rays) residuals, the final selection and its count per ellipse."""
    m, n_rays = s.shape
    # per ray, s = a·(δx, δy, κ) with a = (n̂x, n̂y, radial): rows of rays, one (m, 3, rays) array
    At = np.empty((m, 3, n_rays))
    At[:, :2], At[:, 2] = N.transpose(1, 0, 2), radial
    G = _normal_products(At, s)
    sel, count = ok, ok.sum(axis=1)
    last = _arange(m) * n_rays + (n_rays - 1)  # each ellipse's last ray, flat
    for trim in range(TRIM_ROUNDS + 1):
        x = _weighted_lstsq(G, sel)
        res = np.matmul(x[:, None, :], At)[:, 0] - s
        if trim == TRIM_ROUNDS:
            break
        ares = np.abs(res)
        # the kept rays' median |res| (the lower one): with the others set to −1 it is sorted count // 2
        # from the end; with none kept it is the −1, so that the threshold is its floor
        ranked = np.where(sel, ares, -1.0)
        ranked.sort(axis=1)  # in place: the array is the round's own
        med = ranked.ravel().take(last - count // 2)  # (ranked[each, (n_rays − 1) − count // 2], flat)
        new = ok & (ares < np.maximum(TRIM_SIGMAS * (MAD_TO_SIGMA * med), TRIM_FLOOR_PX)[:, None])
        if not (new ^ sel).any():
            break  # x and res are already those of the final selection
        sel, count = new, new.sum(axis=1)
    return x, res, sel, count


def _measurements(centers: np.ndarray, axes: np.ndarray, angles: np.ndarray, edges: np.ndarray, x: np.ndarray,
                  sel: np.ndarray, count: np.ndarray, n_cast: np.ndarray, rms: np.ndarray,
                  min_support: float) -> list[EdgeMeasurement | None]:
    """One ``EdgeMeasurement`` per ellipse from the batched fit (edges: (2, m, rays) edge points).

    The per-ellipse values are read as Python lists first: indexing numpy scalars one by one
    costs more than the arithmetic.
    """
    finite = np.isfinite(x).all(axis=1).tolist()
    shift = (centers + x[:, :2]).tolist()
    scaled = (axes * (1.0 + x[:, 2:3])).tolist()
    angle, rms_px = angles.tolist(), rms.tolist()
    # every ellipse's kept points, (M, 2) (the rays picked with ``compress``, a boolean index's values at less
    # cost), each one's a view
    kept = edges.reshape(2, -1).compress(sel.ravel(), axis=1).T.copy()
    counts = count.tolist()
    ends = list(accumulate(counts))
    out: list[EdgeMeasurement | None] = []
    for i, (n_sel, n_all) in enumerate(zip(counts, n_cast.tolist())):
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
    AtA = sums.take(_SYMMETRIC, axis=1).reshape(-1, 3, 3) + _RIDGE
    return _solve(AtA, sums[:, 6:, None])[..., 0]


try:  # LAPACK's batched solve, which np.linalg.solve wraps: its checks and error state cost more than
    # solving a few 3×3 systems, and with the ridge the systems are never singular (the same values)
    from numpy.linalg._umath_linalg import solve as _solve
except ImportError:  # pragma: no cover - numpy moved it
    _solve = np.linalg.solve


@lru_cache(maxsize=8)
def _arange(n: int) -> np.ndarray:
    a = np.arange(n)
    a.flags.writeable = False
    return a


def _climb(padded: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Move each ray's chosen sample uphill to the local maximum of its unweighted profile; the
    flat index into the profiles (samples × rays, sample-major) of where each ray ends.

    padded: the profiles with a zero row either side; k: each ray's starting sample. Each
    sample's move (+1 to a higher next sample not below the previous one, −1 to a higher
    previous one, 0 at a maximum) is tabulated once over the whole array, as three long
    comparisons of shifted rows. The zero rows stand in for the neighbours beyond a ray's ends:
    its end samples are zero too, so nothing climbs past them (the first sample's move up needs
    only the next one higher, as the previous zero cannot be above it then). The three climbing
    steps gather the moves where the rays are, one row each.
    """
    n = padded.shape[1]
    below, here, above = padded[:-2], padded[1:-1], padded[2:]
    up = (above > here) & (above >= below)
    fall = below > here
    fall &= ~up
    step = (up.view(np.int8) - fall.view(np.int8)).ravel()
    at = k * n + _arange(n)
    row = np.intp(n)  # (a NumPy integer: the int8 steps times it are flat indices, not int8)
    for _ in range(3):
        at += step[at] * row
    return at
