"""Which candidate ellipse is which circle, by the socket's geometry rather than by sub-rectangles.

The thesis assigns an ellipse to a circle when its size fits the class and its centre
falls in the right sub-rectangle, first come first served; a pin, a wall crescent or a
neighbour with the right size in the right box is then taken for the circle, and one
wrong correspondence is enough for a gross pose error. Here the ten circles are
matched as one rigid pattern:

1. hypotheses from pairs of candidates taken as a distinctive pair of model circles
   (the DC bores 1–2, the AC sleeves 7–9, the signal sleeves 5–6, the shroud 10 with
   a DC bore), each giving a similarity transform socket plane → image whose scale
   must agree with the candidates' radii (and with the depth map, when there is one);
2. each hypothesis predicts all ten circles; it scores the candidates that sit where
   a circle should be with the size it should have;
3. the best hypothesis's matches fit a homography, which predicts again, tighter.

Nothing here depends on the detector's boxes beyond the crop, so jittered boxes and the
one-box case are handled alike.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass

import cv2
import numpy as np

from .model import CENTRE_SOURCES, CIRCLES

_IDS = np.array(sorted(CIRCLES))
_XY = np.array([CIRCLES[i].center_mm for i in _IDS])  # (10, 2) mm
_R = np.array([CIRCLES[i].radius_mm for i in _IDS])  # (10,) mm
# Pairs of circles with distinct centres and a long baseline, each able to seed a hypothesis:
# any two circles the contours found can start the match.
_ANCHORS = [(1, 2), (3, 4), (7, 9), (5, 6), (10, 1), (10, 2), (10, 3), (10, 4), (10, 8), (1, 9), (2, 7),
            (3, 9), (4, 7), (5, 4), (6, 3), (8, 1), (8, 2), (8, 3), (8, 4), (7, 6), (9, 5), (7, 8), (9, 8)]


@dataclass(frozen=True)
class Candidate:
    index: int
    """Index into the trace's fits."""
    center: np.ndarray
    radius: float
    """Mean radius (a + b) / 2, px."""


@dataclass(frozen=True)
class Match:
    circles: dict[int, int]
    """Circle id → candidate index (into the trace's fits)."""
    H: np.ndarray
    """Socket plane (mm) → image (px) homography of the final prediction."""
    score: float
    hypotheses: int


def _similarity(a_mm: np.ndarray, b_mm: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """3×3 similarity taking model points a, b to image points p, q."""
    dm, di = b_mm - a_mm, q - p
    s = np.hypot(*di) / np.hypot(*dm)
    th = np.arctan2(di[1], di[0]) - np.arctan2(dm[1], dm[0])
    c, si = s * np.cos(th), s * np.sin(th)
    M = np.array([[c, -si, 0.0], [si, c, 0.0], [0.0, 0.0, 1.0]])
    M[:2, 2] = p - M[:2, :2] @ a_mm
    return M


def _predict(H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Predicted centres (10, 2) px and radii (10,) px of the circles under a plane→image map."""
    ph = (H @ np.column_stack([_XY, np.ones(len(_XY))]).T).T
    centres = ph[:, :2] / ph[:, 2:3]
    # local scale: sqrt |det| of the Jacobian of H at each centre
    J = np.empty((len(_XY), 2, 2))
    w = ph[:, 2]
    for k in range(2):
        J[:, :, k] = (H[:2, k][None, :] - centres * H[2, k]) / w[:, None]
    scale = np.sqrt(np.abs(np.linalg.det(J)))
    return centres, scale * _R


def _assign(centres: np.ndarray, radii: np.ndarray, cands: list[Candidate], cand_xy: np.ndarray,
            cand_r: np.ndarray, tol_px: float, size_tol: float) -> tuple[dict[int, int], float]:
    """Greedy best-first matching of predicted circles to candidates. Returns (id → cand idx, score)."""
    d = np.linalg.norm(centres[:, None, :] - cand_xy[None, :, :], axis=2)  # (10, n)
    ratio = cand_r[None, :] / radii[:, None]
    ok = (d < tol_px) & (np.abs(np.log(ratio)) < np.log1p(size_tol))
    cost = np.where(ok, d / tol_px + np.abs(np.log(ratio)), np.inf)
    circles: dict[int, int] = {}
    used: set[int] = set()
    score = 0.0
    for flat in np.argsort(cost, axis=None):
        i, j = divmod(int(flat), cost.shape[1])
        if not np.isfinite(cost[i, j]):
            break
        cid = int(_IDS[i])
        if cid in circles or j in used:
            continue
        circles[cid] = cands[j].index
        used.add(j)
        score += 1.0 - 0.5 * min(cost[i, j], 1.0)
    return circles, score


def distinct_centres(circles: Collection[int]) -> int:
    """How many PnP centres the circle ids give (a bore and its pin are one); a dict counts its keys."""
    return len({_CENTRE_OF[c] for c in circles if c in _CENTRE_OF})


_CENTRE_OF = {c: k for k, src in enumerate(CENTRE_SOURCES) for c in src}
"""Circle id → the PnP centre it gives (``CENTRE_SOURCES``' index): each id is in one source."""


_IA = np.array([int(np.flatnonzero(_IDS == a)[0]) for a, _ in _ANCHORS])
_IB = np.array([int(np.flatnonzero(_IDS == b)[0]) for _, b in _ANCHORS])
_DM = _XY[_IB] - _XY[_IA]  # (A, 2) model baselines, mm
_DM_LEN = np.hypot(_DM[:, 0], _DM[:, 1])
_DM_ANG = np.arctan2(_DM[:, 1], _DM[:, 0])


def _hypotheses(xy: np.ndarray, r: np.ndarray, large_px: float | None, size_tol: float,
                max_roll_deg: float, anchors: tuple[tuple[int, int], ...] | None = None) -> np.ndarray:
    """All anchor-pair similarities at once, as rows (scale px/mm, roll rad, tx, ty).

    anchors: only these model pairs seed hypotheses (default: every pair in ``_ANCHORS``).
    """
    d = np.maximum(np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2), 1e-9)
    ang = np.arctan2(xy[None, :, 1] - xy[:, None, 1], xy[None, :, 0] - xy[:, None, 0])
    log_r = np.log(np.maximum(r, 1e-9))
    s_pair = d[None] / _DM_LEN[:, None, None]  # (A, n, n) px per mm if (i, j) were anchor (a, b)
    log_s = np.log(s_pair)
    lim = np.log1p(size_tol)
    # each candidate's radius must agree with the scale the pair implies
    ok = (np.abs(log_r[None, :, None] - np.log(_R[_IA])[:, None, None] - log_s) < lim) & \
         (np.abs(log_r[None, None, :] - np.log(_R[_IB])[:, None, None] - log_s) < lim)
    if large_px is not None:
        ok &= np.abs(log_s + np.log(_R[0] / large_px)) < np.log1p(0.35)
    ok[:, np.arange(len(r)), np.arange(len(r))] = False
    if anchors is not None:
        ok &= np.isin(np.arange(len(_ANCHORS)), [_ANCHORS.index(a) for a in anchors])[:, None, None]
    A, i, j = np.nonzero(ok)
    th = (ang[i, j] - _DM_ANG[A] + np.pi) % (2 * np.pi) - np.pi
    keep = np.abs(th) <= np.radians(max_roll_deg)
    A, i, th = A[keep], i[keep], th[keep]
    s = s_pair[A, i, j[keep]]
    c, si = s * np.cos(th), s * np.sin(th)
    ax, ay = _XY[_IA[A], 0], _XY[_IA[A], 1]
    tx = xy[i, 0] - (c * ax - si * ay)
    ty = xy[i, 1] - (si * ax + c * ay)
    return np.stack([s, th, tx, ty], 1)


def _score_all(hyp: np.ndarray, xy: np.ndarray, r: np.ndarray, tol: float, size_tol: float) -> np.ndarray:
    """Approximate score of every hypothesis: for each circle, its best candidate's quality."""
    s, th = hyp[:, 0:1], hyp[:, 1:2]
    c, si = s * np.cos(th), s * np.sin(th)
    px = c * _XY[None, :, 0] - si * _XY[None, :, 1] + hyp[:, 2:3]
    py = si * _XY[None, :, 0] + c * _XY[None, :, 1] + hyp[:, 3:4]
    radii = s * _R[None, :]  # (h, 10)
    d = np.hypot(px[:, :, None] - xy[None, None, :, 0], py[:, :, None] - xy[None, None, :, 1])
    tol_px = tol * s[:, :, None] * _R[0]
    lr = np.abs(np.log(r[None, None, :] / radii[:, :, None]))
    cost = np.where((d < tol_px) & (lr < np.log1p(size_tol)), d / tol_px + lr, np.inf)
    best = cost.min(axis=2)
    return np.where(np.isfinite(best), 1.0 - 0.5 * np.minimum(best, 1.0), 0.0).sum(axis=1)


def match(cands: list[Candidate], large_px: float | None, *, tol: float = 0.35, size_tol: float = 0.3,
          max_roll_deg: float = 60.0, top: int = 4, min_distinct: int = 3,
          anchors: tuple[tuple[int, int], ...] | None = None) -> Match | None:
    """Match candidates to the ten circles; None when no hypothesis explains ``min_distinct`` centres.

    large_px: expected radius of the DC bores from the depth map (None: no depth, the
    scale comes from the hypotheses alone). tol: matching radius as a fraction of the
    hypothesis's large-circle radius. anchors: seed hypotheses from these model pairs only.
    """
    if len(cands) < 2:
        return None
    xy = np.array([c.center for c in cands], float)
    r = np.array([c.radius for c in cands], float)
    hyp = _hypotheses(xy, r, large_px, size_tol, max_roll_deg, anchors)
    if len(hyp) == 0:
        return None
    scores = _score_all(hyp, xy, r, tol, size_tol)
    best: tuple[float, dict[int, int], np.ndarray] | None = None
    for h in np.argsort(-scores)[:top]:
        s, th, tx, ty = hyp[h]
        S = np.array([[s * np.cos(th), -s * np.sin(th), tx], [s * np.sin(th), s * np.cos(th), ty], [0, 0, 1.0]])
        circles, score = _refine(S, cands, xy, r, tol, size_tol, min_distinct)
        if circles is not None and (best is None or score > best[0]):
            best = (score, circles, S)
            if distinct_centres(circles) >= 7:  # nothing left to gain from weaker hypotheses
                break
    if best is None:
        return None
    score, circles, S = best
    return Match(circles, _fit_map(circles, cands, S), score, len(hyp))


def _refine(S: np.ndarray, cands: list[Candidate], xy: np.ndarray, r: np.ndarray, tol: float,
            size_tol: float, min_distinct: int = 3) -> tuple[dict[int, int] | None, float]:
    """Greedy matches under S, then twice: fit a map to them, predict, match with a smaller radius."""
    centres, radii = _predict(S)
    circles, score = _assign(centres, radii, cands, xy, r, tol * radii[0], size_tol)
    H = S
    for tighten in (0.5,):
        if distinct_centres(circles) < min_distinct:
            return None, 0.0
        H = _fit_map(circles, cands, H)
        centres, radii = _predict(H)
        circles, score = _assign(centres, radii, cands, xy, r, tol * tighten * radii[0], size_tol)
    return (circles, score) if distinct_centres(circles) >= min_distinct else (None, 0.0)


def _fit_map(circles: dict[int, int], cands: list[Candidate], H0: np.ndarray) -> np.ndarray:
    by_index = {c.index: c for c in cands}
    return plane_map({cid: by_index[i].center for cid, i in circles.items()}, H0)


def plane_map(centres_px: dict[int, np.ndarray], H0: np.ndarray | None = None) -> np.ndarray | None:
    """Socket plane (mm) → image (px) map through circle centres (circle id → image point).

    Concentric circles give one point (the rim's, the lower id, is kept). A homography
    from six points, where the perspective terms no longer chase the noise; a
    least-squares affine from three to five; a similarity from two; H0 with fewer.
    """
    seen: dict[tuple[float, float], np.ndarray] = {}
    for cid in sorted(centres_px):
        seen.setdefault(CIRCLES[cid].center_mm, np.asarray(centres_px[cid], float))
    S, D = np.array(list(seen), float).reshape(-1, 2), np.array(list(seen.values()), float).reshape(-1, 2)
    if len(S) >= 6:
        H, _ = cv2.findHomography(S, D, 0)
        if H is not None and np.all(np.isfinite(H)):
            return H / H[2, 2]
    if len(S) >= 3:
        X = np.column_stack([S, np.ones(len(S))])
        A, *_ = np.linalg.lstsq(X, D, rcond=None)
        return np.vstack([A.T, [0, 0, 1]])
    if len(S) == 2:
        return _similarity(S[0], S[1], D[0], D[1])
    return H0
