"""Painting the car, the pocket and the inlet, far to near, with parallax and cast shadows.

Every surface is a set of flat-shaded convex patches in the socket frame; the camera's
view of them follows from the pose alone, so at an angle the bore walls, the pin sides
and the floors' lit crescents shift against the rims exactly as on the real part.

Cast shadows are computed where they shape the image the pipeline sees: inside a
circular bore, the lit part of the floor for a light is the floor disk intersected with
the opening shifted along the light (a lens-shaped crescent), and a wall facet is lit
from the rim down to where the opposite rim cuts the light off.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from functools import cache, cached_property
from itertools import combinations

import cv2
import numpy as np

from ..model import CIRCLES
from . import socket3d as S
from .car import Car, reflection_texture
from .lighting import Shader
from .raster import Canvas, clip_convex, clip_convex_many, clip_near, convex_hull
from .variants import Variant

Z_AXIS_OUT = np.array([0.0, 0.0, -1.0])
"""Normal of every face-parallel surface: towards the camera side (−z)."""

Clip = np.ndarray | None
Contents = Callable[[np.ndarray | None], None]


_FIXED: dict[tuple, tuple] = {}
"""Geometry derived from the fixed outlines, by (function, id of the outline, argument)."""


def _per_fixed_outline(make: Callable[[np.ndarray, object], tuple], xy: np.ndarray, arg: object) -> tuple:
    """``make(xy, arg)``, computed once for the fixed outlines of ``socket3d`` (read-only and
    cached there) and afresh for any other; the arrays it returns are made read-only too.

    Keyed by the outline's id: the entry keeps the outline alive, so no other array can take
    its id while the entry exists.
    """
    if xy.flags.writeable:
        return make(xy, arg)
    key = (make, id(xy), arg)
    hit = _FIXED.get(key)
    if hit is None:
        out = make(xy, arg)
        for a in out:
            if isinstance(a, np.ndarray) and a is not xy:
                a.setflags(write=False)
        hit = _FIXED[key] = (xy, out)
    return hit[1]


@cache
def _matte(mat: S.Material) -> S.Material:
    """The material without its specular lobe (for flat-shaded large patches)."""
    return dataclasses.replace(mat, spec=0.0)


def _prism_geometry(xy: np.ndarray, outward: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(xy, next vertex, edge midpoints, horizontal facet normals) of a convex outline.

    Cached for the fixed (read-only, cached) outlines of ``socket3d``; computed afresh for others.
    """
    return _per_fixed_outline(_make_prism_geometry, xy, outward)  # type: ignore[return-value]


def _make_prism_geometry(xy: np.ndarray, outward: object) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    xy = np.asarray(xy, np.float64)
    nxt = np.roll(xy, -1, axis=0)
    mid = 0.5 * (xy + nxt)
    edge = nxt - xy
    nrm = np.stack([edge[:, 1], -edge[:, 0]], axis=1)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True) + 1e-12
    flip = np.einsum("ij,ij->i", nrm, mid - xy.mean(axis=0)) < 0
    nrm[flip] *= -1.0
    if not outward:
        nrm = -nrm
    return xy, nxt, mid, np.concatenate([nrm, np.zeros((len(nrm), 1))], axis=1)


@cache
def _chamfer_geometry(cx: float, cy: float, r_rim: float, rho: float, z_rim: float, n: int,
                      bands: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[float, ...]]:
    """A rounded rim's fixed geometry (socket frame): the band edges (bands + 1, n + 1, 3), each
    band facet's normal and centre (bands, n, 3), and each band's mean depth.

    Only the projection and the shading change from frame to frame; this part was most of the
    chamfer's numpy calls, eight rims a frame. Read-only, as the outlines of ``socket3d`` are.
    """
    phi = np.linspace(0.0, 2.0 * np.pi, n + 1)
    mid = 0.5 * (phi[:-1] + phi[1:])
    r_w = r_rim - rho
    th = np.linspace(0.0, 0.5 * np.pi, bands + 1)
    # profile points (radius, depth) and band normals in the (r, z) half-plane
    prof_r = r_w + rho - rho * np.sin(th)
    prof_z = z_rim + rho - rho * np.cos(th)
    rings = np.stack([np.stack([cx + pr * np.cos(phi), cy + pr * np.sin(phi), np.full_like(phi, pz)], axis=1)
                      for pr, pz in zip(prof_r, prof_z)])
    normals, cents, zcs = [], [], []
    for b in range(bands):
        tm = 0.5 * (th[b] + th[b + 1])
        nr, nz = -np.sin(tm), -np.cos(tm)
        normals.append(np.stack([nr * np.cos(mid), nr * np.sin(mid), np.full_like(mid, nz)], axis=1))
        rc = 0.5 * (prof_r[b] + prof_r[b + 1])
        zc = 0.5 * (prof_z[b] + prof_z[b + 1])
        cents.append(np.stack([cx + rc * np.cos(mid), cy + rc * np.sin(mid), np.full_like(mid, zc)], axis=1))
        zcs.append(zc)
    out = (rings, np.stack(normals), np.stack(cents))
    for a in out:
        a.setflags(write=False)
    return (*out, tuple(zcs))


def _colour_runs(cols: np.ndarray, tol: float) -> list[tuple[int, int, np.ndarray]]:
    """(first, end, mean colour) of runs of consecutive facets within ``tol`` levels of the run's first.

    A run ends at the first facet whose colour differs from its first facet's by more than
    ``tol`` in some channel (the colours are finite display values). The scan is on plain floats:
    each facet is compared once, with its run's first; the (n, n, 3) table of all pairwise
    differences it replaces cost ~37 µs for a 24-facet band, the scan ~5 µs (11 bands a frame).
    """
    rows = cols.tolist()
    n = len(rows)
    sums = np.vstack([np.zeros((1, 3)), np.cumsum(cols, axis=0)])
    bounds = []
    start = 0
    while start < n:
        r0, g0, b0 = rows[start]
        end = start + 1
        while end < n:
            r, g, b = rows[end]
            if abs(r - r0) > tol or abs(g - g0) > tol or abs(b - b0) > tol:
                break
            end += 1
        bounds.append((start, end))
        start = end
    ix = np.array(bounds)
    means = (sums[ix[:, 1]] - sums[ix[:, 0]]) / (ix[:, 1] - ix[:, 0])[:, None]
    return [(i0, i1, means[k]) for k, (i0, i1) in enumerate(bounds)]


def _lifted(xy: np.ndarray, z: float) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) outline ``xy`` at depth z and its mean point; cached for the fixed outlines.

    Some 50 face-parallel patches a frame lift the same cached outlines to the same depths.
    """
    return _per_fixed_outline(_make_lifted, xy, z)  # type: ignore[return-value]


def _make_lifted(xy: np.ndarray, z: object) -> tuple[np.ndarray, np.ndarray]:
    pts = S.with_z(xy, z)
    return pts, pts.mean(axis=0)


def _area(xy: np.ndarray) -> float:
    """Area of a simple polygon (shoelace), in its units squared.

    The next vertices by slicing (the arrays ``np.roll`` makes, without its ~5 µs of Python): the
    small floors' lit shares call this ten times a frame.
    """
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * abs(float(np.dot(x, np.concatenate((y[1:], y[:1]))) - np.dot(y, np.concatenate((x[1:], x[:1])))))


class SceneDrawer:
    """Draws one frame's scene into a ``Canvas`` with a ``Shader``."""

    def __init__(self, canvas: Canvas, shader: Shader, car: Car, n_facets: int = 24,
                 variant: Variant | None = None) -> None:
        self.c = canvas
        self.v = variant or Variant()
        """The inlet's make: chamfers, sleeve tolerances, housing flange, plastic."""
        self.sh = shader
        self.car = car
        self.n = n_facets
        self.door_px: np.ndarray | None = None
        """Projected outline of the charge-port door (for occlusion in the ground truth)."""
        self.pocket_px: np.ndarray | None = None
        # deferred patches: shaded and labelled in one vectorised pass at the end
        self._polys: list[np.ndarray] = []
        self._mats: list[S.Material] = []
        self._door_patch: int | None = None
        self.door_label: int | None = None
        """Label of the door's plane once painted (one big single-plane region)."""
        # (shade normal, shade point, ao, light_frac | None, label normal, label point, group)
        self._rows: list[tuple] = []
        self._shaded: dict[int, np.ndarray] = {}
        """Patches shaded when queued (merged runs of the rounded rims): index → display colour."""

    # ================================================================== top level
    def draw(self) -> None:
        self.body()
        self.pocket()
        self.flange()
        self.inlet_body()
        self.dc_part()
        self.j1772_part()
        self.latch()
        self.door()
        self.flush()

    def emit(self, poly_px: np.ndarray | None, mat: S.Material, normal, point, ao: float = 1.0,
             light_frac: np.ndarray | None = None, clip: Clip = None, label_normal=None, label_point=None,
             group: int = 1) -> None:
        """Queue one convex patch (pixels), clipped now, shaded and painted at ``flush``."""
        if poly_px is None:
            return
        if clip is not None:
            poly_px = clip_convex(poly_px, clip)
            if poly_px is None:
                return
        self._polys.append(poly_px)
        self._mats.append(mat)
        self._rows.append((normal, point, ao, light_frac,
                           normal if label_normal is None else label_normal,
                           point if label_point is None else label_point, group))

    def _emit_facets(self, quads: np.ndarray, mat: S.Material, normals: np.ndarray, points: np.ndarray, ao: float,
                     fracs: np.ndarray | None, clip: Clip, label_normal: np.ndarray | None,
                     label_points: np.ndarray) -> None:
        """Queue (m, 4, 2) wall quads as ``emit`` one by one would (the same polygons, rows and order).

        The quads and the clip are converted to float32 once for all facets instead of twice per
        facet: prism walls are about 200 of the 330 patches of a frame.
        """
        if clip is None:
            polys: list[np.ndarray | None] = list(quads)
        else:
            polys = clip_convex_many(quads, clip)
        for k, poly in enumerate(polys):
            if poly is None:
                continue
            n = normals[k]
            self._polys.append(poly)
            self._mats.append(mat)
            self._rows.append((n, points[k], ao, None if fracs is None else fracs[k],
                               n if label_normal is None else label_normal, label_points[k], 1))

    def flush(self) -> None:
        """Shade all queued patches per material, label their planes, paint far to near."""
        k = len(self._polys)
        if not k:
            return
        L = self.sh.n_lights
        normals = np.array([r[0] for r in self._rows], np.float64).reshape(k, 3)
        points = np.array([r[1] for r in self._rows], np.float64).reshape(k, 3)
        ao = np.array([r[2] for r in self._rows], np.float64)
        frac = np.ones((k, L))
        for i, r in enumerate(self._rows):
            if r[3] is not None:
                frac[i] = np.asarray(r[3]).reshape(L)
        cols = np.empty((k, 3))
        mat_ids: dict[int, list[int]] = {}
        for i, m in enumerate(self._mats):
            if i in self._shaded:
                cols[i] = self._shaded[i]
            else:
                mat_ids.setdefault(id(m), []).append(i)
        for idx in mat_ids.values():
            ix = np.array(idx)
            cols[ix] = self.sh.shade(self._mats[idx[0]], normals[ix], points[ix], ao[ix], frac[ix] if L else None)
        lab_n = np.array([r[4] for r in self._rows], np.float64).reshape(k, 3)
        lab_p = np.array([r[5] for r in self._rows], np.float64).reshape(k, 3)
        gloss = np.array([m.gloss for m in self._mats])
        group = np.array([r[6] for r in self._rows])
        labels = self.c.plane_labels(lab_n, lab_p, gloss, group)
        if self._door_patch is not None:
            self.door_label = int(labels[self._door_patch])
        self.c.fill_all(self._polys, np.round(cols).astype(int).tolist(), labels.tolist())
        self._polys, self._mats, self._rows, self._shaded = [], [], [], {}

    def detail_roi(self, pad: int = 8, door: bool = True) -> tuple[int, int, int, int]:
        """(x0, y0, x1, y1): the region holding everything but the plain body (pocket, door)."""
        polys = [p for p in (self.pocket_px, self.door_px if door else None) if p is not None]
        if not polys:
            return (0, 0, 0, 0)
        return self.box_of(np.concatenate(polys), pad)

    def box_of(self, pts: np.ndarray, pad: int) -> tuple[int, int, int, int]:
        x0, y0 = np.floor(pts.min(axis=0)).astype(int) - pad
        x1, y1 = np.ceil(pts.max(axis=0)).astype(int) + pad + 1
        return (int(np.clip(x0, 0, self.c.w)), int(np.clip(y0, 0, self.c.h)),
                int(np.clip(x1, 0, self.c.w)), int(np.clip(y1, 0, self.c.h)))

    # ================================================================== primitives
    def flat(self, xy: np.ndarray, z: float, mat: S.Material, ao: float = 1.0, clip: Clip = None,
             light_frac: np.ndarray | None = None, spec: bool = True) -> None:
        """A face-parallel convex patch (outline ``xy`` at depth ``z``).

        spec=False for large flat patches: a lamp's mirror highlight on them is a localised
        blob (``sensor.add_glare``), which flat shading at the centroid would smear over
        the whole patch.
        """
        if not spec:
            mat = _matte(mat)
        pts, centre = _lifted(xy, z)
        self.emit(self.c.project(pts), mat, Z_AXIS_OUT, centre, ao, light_frac, clip)

    def prism_sides(self, xy: np.ndarray, z_front: float, z_back: float, mat: S.Material, outward: bool,
                    ao: float = 1.0, clip: Clip = None, shadow_chord: float | None = None,
                    exact_planes: bool = True, sharp_shadow: bool = True) -> None:
        """Side walls of a straight prism with convex outline ``xy`` from ``z_front`` to ``z_back``.

        outward=True: the outside of a boss (normals away from the outline's centre);
        False: the inside of a hole (normals towards it). ``shadow_chord``: for a
        circular hole of that diameter, split each wall facet at the depth where the
        opposite rim shadows the strongest light.
        """
        xy, nxt, mid, normals = _prism_geometry(xy, outward)
        cent = _lifted(mid, 0.5 * (z_front + z_back))[0]
        vis = self.c.facing(normals, cent)
        if not vis.any():
            return
        idx = np.flatnonzero(vis)
        height = z_back - z_front
        # depth planes: each facet's own, or (small parts) the face-parallel plane at mid-depth,
        # which keeps the label count (≤ 255 planes) for the parts that matter
        lab_n = None if exact_planes else Z_AXIS_OUT
        split = None
        if shadow_chord is not None and self.sh.n_lights:
            split = self._wall_split(normals[idx], cent[idx], shadow_chord, height)
        if split is None:
            quads = self._quads(xy[idx], nxt[idx], np.full(len(idx), z_front), np.full(len(idx), z_back))
            self._emit_facets(quads, mat, normals[idx], cent[idx], ao, None, clip, lab_n, cent[idx])
            return
        depth_lit, lit_frac_rest = split
        key = self._key_light
        if not sharp_shadow:  # small holes: each facet's lit fraction instead of a shadow line
            frac = lit_frac_rest.copy()
            frac[:, key] = np.clip(depth_lit / max(height, 1e-6), 0.0, 1.0)
            quads = self._quads(xy[idx], nxt[idx], np.full(len(idx), z_front), np.full(len(idx), z_back))
            self._emit_facets(quads, mat, normals[idx], cent[idx], ao, frac, clip, lab_n, cent[idx])
            return
        zs = z_front + np.clip(depth_lit, 0.0, height)
        m = len(idx)
        # facet k's lit top part (rows 2k) then its shadowed bottom part (rows 2k + 1), as drawn,
        # the parts that are there projected in one call
        z0 = np.stack([np.full(m, z_front), zs], axis=1).ravel()
        z1 = np.stack([zs, np.full(m, z_back)], axis=1).ravel()
        keep = np.stack([zs > z_front + 1e-3, zs < z_back - 1e-3], axis=1).ravel()
        two = np.repeat(idx, 2)[keep]
        quads = self._quads(xy[two], nxt[two], z0[keep], z1[keep])
        pts = np.concatenate([mid[two], (0.5 * (z0 + z1))[keep, None]], axis=1)
        fracs = np.repeat(lit_frac_rest, 2, axis=0)
        fracs[1::2, key] = 0.0
        self._emit_facets(quads, mat, normals[two], pts, ao, fracs[keep], clip, lab_n, cent[two])

    def _quads(self, a: np.ndarray, b: np.ndarray, z0: np.ndarray, z1: np.ndarray) -> np.ndarray:
        """(m, 4, 2) projected wall quads between x–y edges a→b and depths z0 → z1."""
        m = len(a)
        pts = np.empty((m, 4, 3))
        pts[:, 0, :2], pts[:, 0, 2] = a, z0
        pts[:, 1, :2], pts[:, 1, 2] = b, z0
        pts[:, 2, :2], pts[:, 2, 2] = b, z1
        pts[:, 3, :2], pts[:, 3, 2] = a, z1
        return self.c.project(pts.reshape(-1, 3)).reshape(m, 4, 2)

    @cached_property
    def _key_light(self) -> int:
        """Index of the strongest light (its shadow line is drawn sharp); the frame's lights are fixed,
        so it is found once, not on each of the walls that ask."""
        return int(np.argmax(self._light_power))

    @cached_property
    def _light_power(self) -> np.ndarray:
        """(L,) each light's summed irradiance, for the key light and the crescents (eight floors a frame)."""
        return np.array([sum(lt.irradiance) for lt in self.sh.lighting.lights])

    def _wall_split(self, normals, cents, chord_d, height):
        """Depth below the rim to which each inner-wall facet is lit by the key light.

        A wall point s mm below the opening sees a light at polar angle θ when the ray
        travels less than the chord across the hole before rising s: s·tanθ < chord, with
        chord = d·(n_in · l̂_xy) for a circle of diameter d. Other lights get the lit
        fraction of the facet instead of a sharp line.
        """
        dirs, _ = self.sh.light_dirs(cents)
        lz = -dirs[:, :, 2]
        dxy = dirs[:, :, :2]
        lxy = np.sqrt(np.add.reduce(dxy * dxy, axis=2))  # np.linalg.norm(dxy, axis=2)'s arithmetic
        cosang = np.einsum("kj,klj->kl", normals[:, :2], dxy) / (lxy + 1e-12)
        chord = chord_d * np.maximum(cosang, 0.0)  # what np.clip(cosang, 0.0, None) runs
        tan = lxy / np.maximum(lz, 1e-6)
        lit_depth = np.where(lz > 0, chord / np.maximum(tan, 1e-6), 0.0)
        frac = np.clip(lit_depth / max(height, 1e-6), 0.0, 1.0)
        key = self._key_light
        frac_rest = frac.copy()
        frac_rest[:, key] = 1.0
        return lit_depth[:, key], frac_rest

    # ------------------------------------------------------------------ circular bore
    def bore(self, cx: float, cy: float, r_rim: float, chamfer: float, z_floor: float, wall: S.Material,
             floor: S.Material, n: int, contents: Contents | None = None, z_rim: float = 0.0,
             after_chamfer: Contents | None = None) -> np.ndarray:
        """A round hole in the face-parallel plane ``z_rim``: chamfer, wall, floor, what stands in it.

        Returns the projected outline of the opening's inner edge (the clip used inside).
        """
        r_w = r_rim - chamfer
        z_top = z_rim + chamfer
        open_xy = S.circle_xy(cx, cy, r_w, n)
        clip = self.c.project(S.with_z(open_xy, z_top))
        depth = z_floor - z_top
        sky = r_w * r_w / (r_w * r_w + depth * depth)
        # 1. the whole opening in the wall's mean shade (hides seams between facets)
        self.emit(clip, wall, Z_AXIS_OUT, (cx, cy, z_top + 0.5 * depth), 0.5 * sky)
        # 2. walls, lit from the rim down to the shadow line
        n_wall = max(8, n // 2)
        self.prism_sides(S.circle_xy(cx, cy, r_w, n_wall), z_top, z_floor, wall, outward=False,
                         ao=0.3 + 0.7 * sky, clip=clip, shadow_chord=2.0 * r_w, exact_planes=r_w > 5.0,
                         sharp_shadow=r_w > 5.0)
        # 3. floor and its lit crescents
        self.floor_with_crescents(cx, cy, r_w, z_top, z_floor, floor, sky, clip, n)
        if contents is not None:
            contents(clip)
        # 4. the rounded rim (in front of everything inside)
        if chamfer > 0:
            self.chamfer(cx, cy, r_rim, chamfer, z_rim, n, 2 if chamfer >= 0.4 else 1)
        if after_chamfer is not None:
            after_chamfer(clip)
        return clip

    def floor_with_crescents(self, cx, cy, r, z_top, z_floor, mat, sky, clip, n) -> None:
        """The floor of a round hole, lit where a lamp shines past the rim (a lens-shaped crescent).

        Small floors (the sleeve holes, a few pixels across) get the lit share of their
        area as one shade instead of drawn crescents.
        """
        floor_xy = S.circle_xy(cx, cy, r, max(8, n // 2))
        if not self.sh.n_lights:
            self.flat(floor_xy, z_floor, mat, ao=sky, clip=clip, spec=False)
            return
        lits = self._crescents(cx, cy, r, z_top, z_floor, floor_xy)
        if r < 6.0:
            frac = np.zeros((1, self.sh.n_lights))
            area = _area(floor_xy)
            for j, lens in lits.items():
                frac[0, j] = _area(lens) / area
            self.flat(floor_xy, z_floor, mat, ao=sky, clip=clip, light_frac=frac, spec=False)
            return
        self.flat(floor_xy, z_floor, mat, ao=sky, clip=clip, light_frac=np.zeros((1, self.sh.n_lights)), spec=False)
        keys = sorted(lits)
        for size in range(1, len(keys) + 1):
            for subset in combinations(keys, size):
                region = lits[subset[0]]
                for j in subset[1:]:
                    region = clip_convex(region, lits[j]) if region is not None else None
                if region is None:
                    continue
                frac = np.zeros((1, self.sh.n_lights))
                frac[0, list(subset)] = 1.0
                self.flat(region, z_floor, mat, ao=sky, clip=clip, light_frac=frac, spec=False)

    def _crescents(self, cx, cy, r, z_top, z_floor, floor_xy) -> dict[int, np.ndarray]:
        """Light index → the floor's lit lens (x–y, mm) for the (up to three) strongest lamps."""
        centre = np.array([[cx, cy, z_floor]])
        dirs, fall = self.sh.light_dirs(centre)
        strength = self._light_power * fall[0] * np.maximum(-dirs[0, :, 2], 0)  # np.clip(.., 0, None) runs maximum
        lits: dict[int, np.ndarray] = {}
        for j in np.flatnonzero(strength > 0.02 * max(strength.max(), 1e-9))[:3]:
            d = dirs[0, j]
            if d[2] >= -1e-6:
                continue
            s = (z_top - z_floor) / d[2]
            shifted = floor_xy - s * d[:2]
            lens = clip_convex(floor_xy, shifted)
            if lens is not None:
                lits[int(j)] = lens
        return lits

    def chamfer(self, cx, cy, r_rim, rho, z_rim, n, bands: int = 2) -> None:
        """The rounded rim: a quarter-round of radius ``rho`` from the face into the bore.

        It starts on the face at the circle (r_rim, z_rim), tangent to it, and ends on the
        wall at (r_rim − rho, z_rim + rho); ``bands`` flat bands approximate the curve, each
        with the normal of its middle. A glossy rounded rim always has a band whose normal
        halves the angle between a lamp and the camera, so it shows bright arcs — the
        strongest cue a real bore's outline gives.
        """
        rings3d, normals, cents, zcs = _chamfer_geometry(cx, cy, r_rim, rho, z_rim, n, bands)
        # all the band edges in one projection
        rings = self.c.project(rings3d.reshape(-1, 3))
        for b in range(bands):
            # shade the band now and paint runs of facets whose colours differ by at most three
            # levels (below the sensor noise) as one non-convex, simple polygon: a fraction of the fills
            cols = self.sh.shade(self.v.plastic, normals[b], cents[b], 0.9)
            self._queue_runs(rings, b * (n + 1), (b + 1) * (n + 1), _colour_runs(cols, 3.0), normals[b], cents[b],
                             (cx, cy, zcs[b]))

    def _queue_runs(self, rings: np.ndarray, outer: int, inner: int, runs: list[tuple[int, int, np.ndarray]],
                    normals: np.ndarray, cents: np.ndarray, label_point: tuple[float, float, float]) -> None:
        """Queue a band's runs (already shaded) as ``emit`` would: facets i0..i1 of the outer edge, then
        back along the inner one; ``rings`` holds all the band edges' pixels, ``outer``/``inner`` where
        this band's two edges start in it.

        All the runs' vertices are gathered by one fancy index and each run is a slice of it: per run
        a concatenation and two slices cost ~7 µs, and a frame queues some 100 runs.
        """
        idx: list[int] = []
        ends = []
        for i0, i1, _ in runs:
            idx.extend(range(outer + i0, outer + i1 + 1))
            idx.extend(range(inner + i1, inner + i0 - 1, -1))
            ends.append(len(idx))
        pts = rings[idx]
        start = 0
        for (i0, _, col), end in zip(runs, ends):
            self._shaded[len(self._polys)] = col
            self._polys.append(pts[start:end])
            self._mats.append(self.v.plastic)
            self._rows.append((normals[i0], cents[i0], 0.9, None, Z_AXIS_OUT, label_point, 1))
            start = end

    def pin(self, cx, cy, r, z_tip, z_base, mat: S.Material, clip: Clip, n: int,
            cap: tuple[float, float, S.Material] | None = None) -> None:
        """A metal pin (cylinder) standing from ``z_base`` up to its tip at ``z_tip``."""
        ring = S.circle_xy(cx, cy, r, n)
        tip_pts, tip_centre = _lifted(ring, z_tip)
        both_px = self.c.project(np.concatenate([tip_pts, S.with_z(ring, z_base)]))  # tip and base in one call
        tip_px = both_px[:len(tip_pts)]
        hull = convex_hull(both_px)
        self.emit(hull, mat, (1.0, 0.0, 0.0), (cx + r, cy, 0.5 * (z_tip + z_base)), 0.5, None, clip,
                  label_normal=Z_AXIS_OUT, label_point=(cx, cy, 0.5 * (z_tip + z_base)))
        if r >= 1.5:  # thinner pins are 2–3 px wide: their silhouette in one shade is the picture
            self.prism_sides(ring, z_tip, z_base, mat, outward=True, ao=0.5, clip=clip, exact_planes=False)
        self.emit(tip_px, mat, Z_AXIS_OUT, tip_centre, 0.8, None, clip)  # the tip: flat(ring, z_tip), projected once
        if cap is not None:
            rc, zc, cmat = cap
            self.flat(S.circle_xy(cx, cy, rc, n), zc, cmat, ao=0.8, clip=clip)

    # ================================================================== the car
    def body(self) -> None:
        """Paint with smooth lighting (shaded on a coarse grid), reflections, lines."""
        c = self.c
        paint = self.car.paint
        c.set_background_plane(Z_AXIS_OUT, (0.0, 0.0, S.BODY_Z), paint.gloss)
        gw, gh = 16, 9
        us = (np.arange(gw) + 0.5) * c.w / gw - 0.5
        vs = (np.arange(gh) + 0.5) * c.h / gh - 0.5
        uu, vv = np.meshgrid(us, vs)
        rays = np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)], axis=1) @ c.Kinv.T @ c.R  # socket frame
        s = (S.BODY_Z - c.cam_pos[2]) / np.where(np.abs(rays[:, 2]) < 1e-9, 1e-9, rays[:, 2])
        pts = c.cam_pos + s[:, None] * rays
        behind = s <= 0
        pts[behind] = (0.0, 0.0, S.BODY_Z)
        normals = np.tile(Z_AXIS_OUT, (len(pts), 1))
        below = self._crease_side(pts)
        normals[below] = self._crease_normal()
        cols = np.round(self.sh.shade(paint, normals, pts, 1.0)).reshape(gh, gw, 3).astype(np.uint8)
        cv2.resize(cols, (c.w, c.h), dst=c.image, interpolation=cv2.INTER_LINEAR)
        self._add_reflection()
        # the character line and a panel gap
        y = self.car.crease_y_mm
        line = np.array([[-900.0, y, S.BODY_Z], [900.0, y, S.BODY_Z]])
        hl = self.sh.shade(paint, np.array([[0.0, -0.5, -0.87] if y < 0 else [0.0, 0.5, -0.87]]), line[:1], 1.0)[0]
        c.polyline_3d(line, (np.clip(hl * 1.2 + 10, 0, 255)).tolist(), 2)
        gx = self.car.gap_x_mm
        c.polyline_3d(np.array([[gx, -900.0, S.BODY_Z], [gx, 900.0, S.BODY_Z]]), (8, 8, 8), 2)

    def _crease_side(self, pts: np.ndarray) -> np.ndarray:
        y = self.car.crease_y_mm
        return pts[:, 1] > y if y > 0 else pts[:, 1] < y

    def _crease_normal(self) -> np.ndarray:
        a = np.radians(self.car.crease_tilt_deg)
        sgn = 1.0 if self.car.crease_y_mm > 0 else -1.0
        return np.array([0.0, sgn * np.sin(a), -np.cos(a)])

    def _add_reflection(self) -> None:
        c = self.c
        margin = 96
        tex = reflection_texture(self.car.index, c.w, c.h, margin)
        far = np.array([[0.85 * c.cam_pos[0], 0.85 * c.cam_pos[1], S.BODY_Z + 2000.0]])
        off = c.project(far)[0] - (c.K[0, 2], c.K[1, 2])
        x0 = int(np.clip(margin - off[0], 0, 2 * margin))
        y0 = int(np.clip(margin - off[1], 0, 2 * margin))
        cv2.add(c.image, tex[y0:y0 + c.h, x0:x0 + c.w], dst=c.image)

    def door(self) -> None:
        """The open charge-port door, hinged on one side of the pocket, in front of everything."""
        side = self.car.door_side
        hx, hy = S.POCKET_HALF
        cy = S.POCKET_CENTRE[1]
        a = np.radians(180.0 - self.car.door_open_deg)
        width = 2.0 * hx
        hinge_x = side * hx
        far_x = hinge_x + side * width * np.cos(a)
        far_z = S.BODY_Z - width * np.sin(a)
        quad = np.array([[hinge_x, cy - hy, S.BODY_Z], [far_x, cy - hy, far_z], [far_x, cy + hy, far_z],
                         [hinge_x, cy + hy, S.BODY_Z]])
        n = np.cross(quad[1] - quad[0], quad[3] - quad[0])
        n /= np.linalg.norm(n)
        cent = quad.mean(axis=0)
        if n @ (self.c.cam_pos - cent) < 0:
            n = -n
        inner = S.Material(tuple(0.6 * a for a in self.car.paint.albedo), spec=0.05, shininess=30.0, gloss=150)
        near = clip_near(self.c, quad)
        if len(near) >= 3:
            poly = self.c.project(near)
            poly = clip_convex(poly, self.c.guard) if np.abs(poly).max() > 4 * max(self.c.w, self.c.h) else poly
            self.emit(poly, inner, n, cent, 1.0, group=0)
            self.door_px = poly
            self._door_patch = len(self._polys) - 1

    # ================================================================== pocket and housing
    def pocket(self) -> None:
        xy = S.rounded_rect_xy(*S.POCKET_CENTRE, *S.POCKET_HALF, S.POCKET_CORNER, 4)
        clip = self.c.project(S.with_z(xy, S.BODY_Z))
        self.pocket_px = clip
        self.emit(clip, S.POCKET, Z_AXIS_OUT, (0.0, 17.0, S.POCKET_FLOOR_Z), 0.6)
        self.prism_sides(xy, S.BODY_Z, S.POCKET_FLOOR_Z, S.POCKET, outward=False, ao=0.7, clip=clip)
        self.flat(xy, S.POCKET_FLOOR_Z, S.POCKET, ao=0.7, clip=clip, spec=False)

    def flange(self) -> None:
        h = self.v.housing
        xy = S.rounded_rect_xy(*S.FLANGE_CENTRE, *h.flange_half, h.flange_corner)
        self.flat(xy, h.flange_z, self.v.plastic, ao=0.8, clip=self.pocket_px, spec=False)
        for sx, sy in h.screws:
            head = S.circle_xy(sx, sy, S.SCREW_RADIUS, 8)
            self.flat(head, h.flange_z - 1.2, S.SCREW, ao=0.9)
            hexa = S.circle_xy(sx, sy, 1.2, 6)
            self.flat(hexa, h.flange_z - 1.2, S.MATTE_PLASTIC, ao=0.3)

    def inlet_body(self) -> None:
        xy = S.web_outline_xy()
        self.prism_sides(xy, S.WEB_Z, self.v.housing.flange_z, self.v.plastic, outward=True, ao=0.8)
        self.flat(xy, S.WEB_Z, self.v.plastic, ao=0.9, spec=False)

    def latch(self) -> None:
        x1, x2, y1, y2, zf = S.LATCH
        xy = np.array([[x1, y1], [x2, y1], [x2, y2], [x1, y2]])
        self.prism_sides(xy, zf, S.WEB_Z, self.v.plastic, outward=True, ao=0.9)
        self.flat(xy, zf, self.v.plastic, ao=1.0, spec=False)

    # ================================================================== the inlet's two parts
    def dc_part(self) -> None:
        c1, c2 = S.dc_centres()
        r_boss = CIRCLES[1].radius_mm + S.DC_BOSS_MARGIN
        boss = S.stadium_xy(c1, c2, r_boss, 12)
        self.prism_sides(boss, S.FACE_Z, S.WEB_Z, self.v.plastic, outward=True, ao=0.9)
        self.flat(boss, S.FACE_Z, self.v.plastic, spec=False)
        for cid, pin_id in ((1, 3), (2, 4)):
            cx, cy = CIRCLES[cid].center_mm
            r_pin = CIRCLES[pin_id].radius_mm

            def contents(clip, cx=cx, cy=cy, r_pin=r_pin):
                self.pin(cx, cy, r_pin, S.DC_PIN_TIP_Z, S.DC_BORE_DEPTH, S.METAL, clip, 16,
                         cap=(S.DC_CAP_RADIUS, S.DC_CAP_Z, S.CAP_PLASTIC))

            self.bore(cx, cy, CIRCLES[cid].radius_mm, self.v.chamfer_mm, S.DC_BORE_DEPTH, S.MATTE_PLASTIC,
                      S.MATTE_PLASTIC, self.n, contents)

    def j1772_part(self) -> None:
        sx, sy = S.shroud_centre()
        ring = S.circle_xy(sx, sy, S.SHROUD_RING_OUTER, self.n)
        self.prism_sides(ring, S.FACE_Z, S.WEB_Z, self.v.plastic, outward=True, ao=0.9)
        self.flat(ring, S.FACE_Z, self.v.plastic, spec=False)
        order = sorted(S.sleeve_ids(), key=lambda i: -np.linalg.norm(
            self.c.cam_pos - np.array([*CIRCLES[i].center_mm, 0.5 * S.SHROUD_DEPTH])))

        def sleeve_sides(clip):
            for i in order:
                x, y = CIRCLES[i].center_mm
                tube = S.circle_xy(x, y, S.sleeve_outer_radius(i) + self.v.sleeve_delta(i), 10)
                self.prism_sides(tube, S.FACE_Z, S.SHROUD_DEPTH, self.v.plastic, outward=True, ao=0.6, clip=clip,
                                 exact_planes=False)

        def sleeve_tops(_clip):
            for i in order:
                self.sleeve_top(i)

        self.bore(sx, sy, CIRCLES[10].radius_mm, self.v.chamfer_mm, S.SHROUD_DEPTH, S.MATTE_PLASTIC, S.MATTE_PLASTIC,
                  self.n + 8, sleeve_sides, after_chamfer=sleeve_tops)

    def sleeve_top(self, cid: int) -> None:
        circ = CIRCLES[cid]
        x, y = circ.center_mm
        self.flat(S.circle_xy(x, y, S.sleeve_outer_radius(cid) + self.v.sleeve_delta(cid), 20), S.FACE_Z,
                  self.v.plastic, spec=False)
        r_hole = circ.radius_mm + self.v.sleeve_delta(cid)
        r_pin = S.SLEEVE_PIN_RADIUS[circ.size]

        def contents(clip):
            self.pin(x, y, r_pin, S.SLEEVE_PIN_TIP_Z, S.SLEEVE_HOLE_DEPTH, S.METAL, clip, 8)

        self.bore(x, y, r_hole, self.v.sleeve_rim_mm, S.SLEEVE_HOLE_DEPTH, S.MATTE_PLASTIC, S.MATTE_PLASTIC, 12,
                  contents)
