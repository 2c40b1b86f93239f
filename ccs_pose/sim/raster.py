"""Projecting 3-D polygons and painting them, far to near, into three buffers.

The renderer is a painter's algorithm over flat-shaded convex polygons:

* ``image``: (H, W, 3) uint8 BGR, display values, anti-aliased edges (``cv2.LINE_AA`` with
  4 fractional bits, so edges sit at 1/16-pixel precision);
* ``label``: (H, W) uint8, which *plane* (and material) each pixel shows, no anti-aliasing;
  the depth map and the glare mask are read from it through per-label tables;
* the per-label tables: inverse-depth coefficients ``1/Z = a·u + b·v + c`` of each plane
  (exact for a pinhole camera) and the plane's gloss.

Occlusion inside a bore is handled by clipping everything seen through an opening to that
opening's projected (convex) outline, with ``cv2.intersectConvexConvex``.
"""

from __future__ import annotations

import cv2
import numpy as np

SHIFT = 4
_SCALE = float(1 << SHIFT)
NEAR_MM = 20.0
"""Polygons are clipped to camera z >= 20 mm before projection."""
MAX_LABELS = 256


class Canvas:
    """Buffers of one frame plus the camera that projects socket-frame points into them."""

    def __init__(self, image: np.ndarray, R: np.ndarray, t_mm: np.ndarray, K: np.ndarray,
                 dist: np.ndarray | None = None) -> None:
        self.image = image
        self.h, self.w = image.shape[:2]
        self.label = np.zeros((self.h, self.w), np.uint8)
        self.R = np.asarray(R, np.float64)
        self.t = np.asarray(t_mm, np.float64).reshape(3)
        self.K = np.asarray(K, np.float64)
        self.Kinv = np.linalg.inv(self.K)
        self.dist = None if dist is None or not np.any(dist) else np.asarray(dist, np.float64)
        self.cam_pos = -self.R.T @ self.t
        """Camera centre in the socket frame, mm."""
        self._RT = self.R.T
        self._f = np.array([self.K[0, 0], self.K[1, 1]])
        self._c = np.array([self.K[0, 2], self.K[1, 2]])
        """Focal lengths and principal point as arrays, made once (``project`` runs ~130 times a frame)."""
        self.inv_depth = np.zeros((MAX_LABELS, 3), np.float64)
        self.gloss = np.zeros(MAX_LABELS, np.uint8)
        self.group = np.zeros(MAX_LABELS, np.uint8)
        """0: the car (body, door), 1: the socket and its pocket; glare highlights differ per group."""
        self._labels: dict[tuple, int] = {}
        self.guard = np.array([[-2 * self.w, -2 * self.h], [3 * self.w, -2 * self.h],
                                [3 * self.w, 3 * self.h], [-2 * self.w, 3 * self.h]], np.float32)

    # ------------------------------------------------------------------ camera
    def to_cam(self, pts: np.ndarray) -> np.ndarray:
        """(n, 3) socket-frame mm → (n, 3) camera-frame mm."""
        return pts @ self._RT + self.t

    def project(self, pts: np.ndarray) -> np.ndarray:
        """(n, 3) socket-frame mm → (n, 2) pixels (points must be in front of the camera)."""
        pc = self.to_cam(np.asarray(pts, np.float64))
        if self.dist is None:
            return pc[:, :2] / pc[:, 2:3] * self._f + self._c
        out, _ = cv2.projectPoints(pc.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.K, self.dist)
        return out.reshape(-1, 2)

    def facing(self, normals: np.ndarray, points: np.ndarray) -> np.ndarray:
        """(n,) bool: the surface with these socket-frame normals faces the camera."""
        return np.einsum("ij,ij->i", normals, self.cam_pos - points) > 1e-9

    # ------------------------------------------------------------------ labels (planes)
    def plane_labels(self, normals: np.ndarray, points: np.ndarray, gloss: np.ndarray,
                     group: np.ndarray) -> np.ndarray:
        """(k,) labels of the planes through ``points`` with ``normals`` (socket frame).

        Each table row holds (a, b, c) with 1/Z = a·u + b·v + c for a pixel (u, v) showing
        the plane: from n_c · X = d with X = Z · K⁻¹ [u, v, 1]ᵀ. Patches on the same plane
        with the same gloss and group share a label; more than 255 planes is a bug of the
        scene (small parts use face-parallel planes to stay well below).
        """
        n_c = np.asarray(normals, np.float64) @ self.R.T
        x_c = np.asarray(points, np.float64) @ self.R.T + self.t
        d = np.einsum("ij,ij->i", n_c, x_c)
        d = np.where(np.abs(d) < 1e-9, 1e-9, d)
        coef = (n_c @ self.Kinv) / d[:, None]
        key = np.column_stack([np.round(n_c, 4), np.round(d, 2), gloss, group])
        uniq, first, inv = unique_rows(key)
        start = len(self._labels) + 1
        if start + len(uniq) > MAX_LABELS:
            raise ValueError(f"scene has {start + len(uniq) - 1} depth planes; the label buffer holds {MAX_LABELS - 1}")
        ids = start + np.arange(len(uniq))
        # the table rows in three fancy assignments, not four per plane (~100 planes a frame: ~0.3 ms)
        self.inv_depth[ids] = coef[first]
        self.gloss[ids] = gloss[first]
        self.group[ids] = group[first]
        self._labels.update(zip(map(tuple, uniq.tolist()), ids.tolist()))
        return ids[inv.ravel()]

    def set_background_plane(self, normal: np.ndarray, point: np.ndarray, gloss: int) -> None:
        """Label 0: the plane every pixel shows before anything is painted."""
        n_c = self.R @ np.asarray(normal, np.float64)
        d = float(n_c @ (self.R @ np.asarray(point, np.float64) + self.t))
        self.inv_depth[0] = (n_c @ self.Kinv) / d
        self.gloss[0] = gloss

    # ------------------------------------------------------------------ painting
    def fill_all(self, polys: list[np.ndarray], colours: list, labels: list[int]) -> None:
        """Paint convex or simple polygons ((n, 2) pixels each) in order: the colour into the
        image (anti-aliased), the plane label into the label map; fewer than 3 points paint nothing.

        The fixed-point conversion runs once over all vertices, not per polygon: a frame
        paints some 330 polygons of a handful of points.
        """
        if not polys:
            return
        pts = (np.concatenate(polys) * _SCALE + 0.5).astype(np.int32)
        start = 0
        for poly, colour, label in zip(polys, colours, labels):
            end = start + len(poly)
            if end - start >= 3:
                p = [pts[start:end]]
                cv2.fillPoly(self.image, p, colour, cv2.LINE_AA, SHIFT)
                cv2.fillPoly(self.label, p, label, cv2.LINE_8, SHIFT)
            start = end

    def polyline_3d(self, pts: np.ndarray, colour, thickness: int = 1) -> None:
        """A thin dark line (panel gap) on the image only; its depth is the plane's."""
        pts = clip_near(self, pts)
        if len(pts) >= 2:
            p = np.round(self.project(pts) * _SCALE).astype(np.int32).reshape(1, -1, 2)
            cv2.polylines(self.image, p, False, colour, thickness, cv2.LINE_AA, SHIFT)


def unique_rows(key: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``np.unique(key, axis=0, return_index=True, return_inverse=True)`` for a 2-D float array.

    The same rows in the same (lexicographic) order, the same first indices (a stable sort, so the
    earliest of equal rows; rows are equal when all their values compare equal, as in ``np.unique``)
    and the inverse: a stable ``lexsort`` instead of the structured-dtype sort, ~35 µs instead of
    ~220 µs for a frame's 330 patches.
    """
    order = np.lexsort(key.T[::-1])
    ordered = key[order]
    new = np.empty(len(key), bool)
    new[:1] = True
    np.any(ordered[1:] != ordered[:-1], axis=1, out=new[1:])
    inv = np.empty(len(key), np.intp)
    inv[order] = np.cumsum(new) - 1
    first = order[new]
    return key[first], first, inv


def clip_convex(poly: np.ndarray, clip: np.ndarray) -> np.ndarray | None:
    """Intersection of two convex pixel polygons, or None when they do not overlap."""
    return _intersect(np.asarray(poly, np.float32).reshape(-1, 1, 2), np.asarray(clip, np.float32).reshape(-1, 1, 2))


def clip_convex_many(polys: np.ndarray, clip: np.ndarray) -> list[np.ndarray | None]:
    """``clip_convex`` of each of (m, n, 2) polygons with one clip: the float32 conversions happen once."""
    clip32 = np.asarray(clip, np.float32).reshape(-1, 1, 2)
    return [_intersect(poly, clip32) for poly in np.asarray(polys, np.float32)]


def _intersect(poly32: np.ndarray, clip32: np.ndarray) -> np.ndarray | None:
    """``clip_convex`` on float32 polygons."""
    area, inter = cv2.intersectConvexConvex(poly32, clip32)
    if area <= 1e-3 or inter is None or len(inter) < 3:
        return None
    return inter.reshape(-1, 2).astype(np.float64)


def clip_near(canvas: Canvas, pts: np.ndarray) -> np.ndarray:
    """Sutherland–Hodgman clip of a 3-D polygon (socket frame) to camera z >= NEAR_MM."""
    pts = np.asarray(pts, np.float64)
    z = pts @ canvas.R[2] + canvas.t[2]
    if np.all(z >= NEAR_MM):
        return pts
    out = []
    n = len(pts)
    for i in range(n):
        a, b = pts[i], pts[(i + 1) % n]
        za, zb = z[i], z[(i + 1) % n]
        if za >= NEAR_MM:
            out.append(a)
        if (za >= NEAR_MM) != (zb >= NEAR_MM):
            s = (NEAR_MM - za) / (zb - za)
            out.append(a + s * (b - a))
    return np.array(out) if out else np.zeros((0, 3))


def inside_convex(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(n,) bool: which (n, 2) points lie strictly inside the convex polygon (either winding)."""
    poly = np.asarray(poly, np.float64).reshape(-1, 2)
    pts = np.asarray(pts, np.float64).reshape(-1, 2)
    a = poly
    b = np.roll(poly, -1, axis=0)
    cross = (b[None, :, 0] - a[None, :, 0]) * (pts[:, None, 1] - a[None, :, 1]) \
        - (b[None, :, 1] - a[None, :, 1]) * (pts[:, None, 0] - a[None, :, 0])
    return np.all(cross > 0, axis=1) | np.all(cross < 0, axis=1)


def convex_hull(pts: np.ndarray) -> np.ndarray:
    """(n, 2) → convex hull (m, 2), for cylinder silhouettes."""
    return cv2.convexHull(np.asarray(pts, np.float32)).reshape(-1, 2).astype(np.float64)
