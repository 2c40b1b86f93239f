"""How deep below the face the rims' measured edges lie, estimated per frame from the depth map.

PnP on the circles' centres fixes the pose of the plane the *measured* edges lie in, not of
the face: a rim's strongest gradient sits wherever its chamfer, the wall seen inside it and
the light put it (on our renderer from 0.5 mm with a sharp edge to 1.3 mm with a 1 mm
chamfer; 1.6 mm less on an independent one). Moving every rim point by the same depth ``d``
along the socket's axis moves the solved pose by ``d`` along that axis and changes nothing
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

The depth map's own bias (a stereo camera's calibration) passes into the distance
unchanged, as it does in the face plane's fusion. Without depth the rims stay at
``Params.rim_depth_mm``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from .frame import Intrinsics, valid_depth
from .model import RING_TOP_EDGES_MM, RING_TOP_POINTS_MM, RING_TOP_RADII_MM

MIN_SAMPLES = 80
"""Fewer valid face samples than this give no estimate (the face mostly out of view or hidden)."""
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

    @property
    def sigma_mm(self) -> float:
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


def face_offset(depth: np.ndarray, intr: Intrinsics, R: np.ndarray, t: np.ndarray,
                smoothing_px: float = 2.0) -> RimDepth | None:
    """The rims' edge depth from the ring top's depth profile at the pose (R, t) (see the module)."""
    pts = RING_TOP_POINTS_MM
    X = pts @ R.T + t
    if intr.distorted:
        rvec, _ = cv2.Rodrigues(R)
        uv, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), rvec, t.reshape(3, 1), intr.K, intr.dist_array)
        u, v = uv[:, 0, 0], uv[:, 0, 1]
    else:
        u, v = X[:, 0] / X[:, 2] * intr.fx + intr.cx, X[:, 1] / X[:, 2] * intr.fy + intr.cy
    u, v = np.round(u).astype(int), np.round(v).astype(int)
    h, w = depth.shape
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h) & (X[:, 2] > 0)
    z = np.full(len(pts), np.nan, np.float32)
    z[inside] = depth[v[inside], u[inside]]
    ok = valid_depth(z)
    if ok.sum() < MIN_SAMPLES:
        return None
    d = (z[ok] - X[ok, 2]).astype(np.float64)
    if smoothing_px > 0:
        # the share of each sample's footprint beyond the shroud's rim (column 1) and the ring's edge (column 2)
        r, scale = RING_TOP_RADII_MM[ok], intr.f_mean / smoothing_px / X[ok, 2]
        A = np.empty((len(d), 3))
        A[:, 0] = 1.0
        A[:, 1] = _gauss_tail((r - RING_TOP_EDGES_MM[0]) * scale)
        A[:, 2] = _gauss_tail((RING_TOP_EDGES_MM[1] - r) * scale)
    else:
        A = np.ones((len(d), 1))
    sol, resid = _irls(A, d)
    spread = float(1.4826 * _median(np.abs(resid)))
    return RimDepth(mm=-float(sol[0]), samples=len(d), spread_mm=spread)


def _gauss_tail(x: np.ndarray) -> np.ndarray:
    """P(N(0, 1) > x): the share of a Gaussian footprint beyond an edge x σ away (tanh approximation,
    within 0.002 of the normal CDF; the cube as products: ``**`` is many times slower)."""
    return 0.5 * (1.0 - np.tanh(0.7978845608 * (x + 0.044715 * (x * x * x))))


def _median(x: np.ndarray) -> float:
    """``np.median`` of a 1-D array without NaN, without its overhead (a few times its partition's cost)."""
    n = len(x)
    k = n // 2
    if n % 2:
        return float(np.partition(x, k)[k])
    part = np.partition(x, (k - 1, k))
    return float((part[k - 1] + part[k]) / 2.0)


def _irls(A: np.ndarray, d: np.ndarray, rounds: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Least squares with Huber weights at 2 robust σ: blotches and glare in a depth map are outliers.
    (Normal equations: three unknowns, a few hundred rows; lstsq's SVD costs several times more, and
    numpy's solve several times OpenCV's on a 3×3.)"""
    wt = np.ones_like(d)
    sol = np.zeros(A.shape[1])
    ridge = 1e-9 * np.eye(A.shape[1])
    for _ in range(rounds):
        Aw = A * wt[:, None]
        solved, x = cv2.solve(Aw.T @ A + ridge, (Aw.T @ d)[:, None], flags=cv2.DECOMP_LU)
        if not solved:
            break
        sol = x.ravel()
        res = np.abs(d - A @ sol)
        s = 1.4826 * _median(res) + 1e-6
        wt = 1.0 / np.maximum(1.0, res / (2.0 * s))
    return sol, d - A @ sol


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
                     prior_sigma_mm: float = 0.0) -> tuple[np.ndarray, RimDepth | None]:
    """The pose's translation with the rims' edge depth found on this frame's depth map, and the estimate.

    Deepens the rims' object points by it (``rim_rows`` marks them; not the pins'), so the
    reprojection reported stays the one of the pose. Returns ``t`` unchanged when there is no
    estimate (None) or it is not used (``RimDepth.used``). prior_sigma_mm > 0: the estimate is
    weighed against the assumed depth (``shrunk``) by its own σ and this one.
    """
    rim = face_offset(depth, intr, R, np.asarray(t, np.float64).reshape(3), smoothing_px)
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
