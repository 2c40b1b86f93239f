"""``render``: one simulated frame (image, depth, rectangles) with its exact ground truth."""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from ..frame import Frame, Rect, Rectangles, Truth
from ..geometry import robot_from_pose
from ..model import CENTRES_MM, CIRCLE_IDS, CIRCLES
from . import lens
from . import socket3d as S
from . import variants as V
from .car import N_CARS
from .car import car as make_car
from .config import SceneConfig
from .depth import stereo_depth
from .detector import detect, detect_always, exact_boxes, rim_cnr, rim_levels
from .lighting import Shader, sample_lighting
from .raster import Canvas, inside_convex
from .scene import SceneDrawer
from .sensor import add_glare, add_noise, apply_optics, noise_sigma

SeedLike = int | list[int] | tuple[int, ...] | np.random.Generator | np.random.SeedSequence | None
Buffers = tuple[np.ndarray, np.ndarray | None]
"""Where ``render`` writes a frame: the image and (when the config has depth) the depth."""


def as_rng(seed: SeedLike) -> np.random.Generator:
    """A Generator from an int, a list of ints, a SeedSequence or a Generator (used as is)."""
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(seed)


def circle_centre_3d(cid: int) -> np.ndarray:
    """Socket-frame centre of the physical circle: rims at z = 0, DC pin tips (3, 4) deeper."""
    x, y = CIRCLES[cid].center_mm
    return np.array([x, y, S.DC_PIN_TIP_Z if cid in (3, 4) else 0.0])


def render(R: np.ndarray, t_mm: np.ndarray, condition: str = "led", seed: SeedLike = 0,
           config: SceneConfig | None = None, *, name: str = "sim", index: int = 0,
           timestamp_s: float | None = None, timings: dict[str, float] | None = None,
           car: int | None = None, out: Buffers | None = None, variant: V.Variant | None = None) -> Frame:
    """Render the CCS Type 1 inlet seen from the pose (socket → camera: X_cam = R X + t, mm).

    Everything random (lights, car, noise, jitter, detector outcome) comes from ``seed``,
    so the same arguments give the same bytes. ``timings``, when given, receives the
    milliseconds of each stage (scene, optics, noise, rects, depth). ``car`` puts this car
    body around the socket whatever the config and the seed say (one car for a whole
    approach); the seed's own draw still happens, so lights and noise stay as they were.
    ``out``: (H, W, 3) uint8 and (H, W) float32 arrays (shared memory, say) that the image
    and the depth are written into, and that the Frame then holds; the same bytes.
    ``variant``: the inlet's make and the camera's picture (``variants``); None is the default.
    """
    config = config or SceneConfig()
    R, t = _check_pose(R, t_mm)
    out_image, out_depth = _check_out(out, config)
    rng = as_rng(seed)
    clock = _Clock(timings)
    intr = config.intrinsics
    car_index = config.car if config.car is not None else int(rng.integers(N_CARS))
    car = make_car(car_index if car is None else car)
    canvas = Canvas(np.empty((config.height, config.width, 3), np.uint8), R, t, intr.K, intr.dist_array)
    lens_dist = variant.dist if variant is not None and variant.dist and not intr.distorted else ()
    lighting = sample_lighting(condition, rng, canvas.cam_pos, R)
    shader = Shader(lighting, canvas.cam_pos)
    exposure = shader.auto_expose(car.paint, S.BLACK_PLASTIC)
    v = variant or V.Variant()
    drawer = SceneDrawer(canvas, shader, car, variant=v)
    drawer.draw()
    glare_px = add_glare(canvas, lighting, S.BODY_Z, S.FACE_Z)
    clock.lap("scene")
    roi = drawer.detail_roi()
    image = apply_optics(canvas.image, lighting, roi)
    if v != V.Variant(family=v.family, boxes_always=v.boxes_always):
        image = _vary_picture(image, canvas, v)
    if lens_dist:  # the rim's CNR is the pinhole picture's: the warp moves the rims, not their contrast
        cnr_image, image = image, lens.distort_image(image, intr.K, lens_dist)
    clock.lap("optics")
    gain = max(1.0, exposure)
    cnr = rim_cnr(cnr_image if lens_dist else image, canvas, noise_sigma(gain, lighting.gain_noise))
    processed = v.denoise > 0 or v.sharpen > 0 or v.jpeg_quality > 0 or v.h264_crf > 0
    image = add_noise(image, gain, lighting.gain_noise, rng, dst=None if processed else out_image)
    if processed:
        image = V.process(image, v)
        if out_image is not None:
            out_image[...] = image
            image = out_image
    clock.lap("noise")
    if v.boxes_always:
        rects = detect_always(canvas, rng, config.rect_jitter_px)
    else:
        rects = detect(canvas, condition, rng, config.rect_jitter_px, cnr)
    if lens_dist:
        rects = _distort_rects(rects, intr.K, lens_dist, canvas.w, canvas.h)
    clock.lap("rects")
    depth = _depth(canvas, drawer, image, condition, rng, config, v, out_depth) if config.depth else None
    if lens_dist and depth is not None:
        warped = lens.distort_image(depth, intr.K, lens_dist, nearest=True)
        depth[...] = warped  # in place: ``out``'s buffer stays the Frame's
    clock.lap("depth")
    truth = _truth(canvas, drawer, condition, seed, car.index, exposure, gain, glare_px, cnr)
    if variant is not None:
        truth.extra["family"] = v.family
        truth.extra["variant"] = v.to_json()
    if lens_dist:
        truth = _distort_truth(truth, intr.K, lens_dist)
        intr = dataclasses.replace(intr, dist=tuple(float(d) for d in lens_dist))
    clock.lap("truth")
    return Frame(name=name, image=image, depth_mm=depth, intrinsics=intr, rects=rects, index=index,
                 timestamp_s=timestamp_s, truth=truth)


def _vary_picture(image: np.ndarray, canvas: Canvas, v: V.Variant) -> np.ndarray:
    """The Variant's tone, spot, optics and exposure on the optics' image (before the noise)."""
    if v.tone is not None:
        face, hole = rim_levels(image, canvas)
        image = V.tone(image, v, face, hole)
    if v.spot is not None:
        x, y, sig_px, peak = v.spot
        uv = canvas.project(np.array([[x, y, 0.0]]))[0]
        image = image.copy()
        V.add_spot(image, (float(uv[0]), float(uv[1])), sig_px, peak)
    image = V.optics(image, v)
    if v.exposure != 1.0 or v.target_mean is not None:
        upper, lower = exact_boxes(canvas)
        x0, y0 = np.floor(np.minimum(upper[:2], lower[:2])).astype(int)
        x1, y1 = np.ceil(np.maximum(upper[2:], lower[2:])).astype(int)
        mask = np.zeros(image.shape[:2], bool)
        mask[max(0, y0):max(0, y1), max(0, x0):max(0, x1)] = True
        image = V.expose(image, v, mask)
    return image


def _distort_rects(rects: Rectangles, K: np.ndarray, dist: tuple[float, ...], w: int, h: int) -> Rectangles:
    """The detector's boxes on the distorted picture: around each box's outline as the lens shows it."""
    def one(r: Rect | None) -> Rect | None:
        if r is None:
            return None
        x0, y0, x1, y1 = lens.distort_box(np.array(r.as_list(), np.float64), K, dist)
        return Rect(int(np.clip(np.floor(x0), 0, w - 1)), int(np.clip(np.floor(y0), 0, h - 1)),
                    int(np.clip(np.ceil(x1), 1, w)), int(np.clip(np.ceil(y1), 1, h)))
    return Rectangles(upper=one(rects.upper), lower=one(rects.lower))


def _distort_truth(truth: Truth, K: np.ndarray, dist: tuple[float, ...]) -> Truth:
    """The truth's pixels where the distorting lens shows them (the pose stays the camera's)."""
    ex = truth.extra
    for key in ("circles_px", "ellipse_centres_px"):
        ex[key] = {c: [float(x) for x in lens.distort_points(np.array([uv]), K, dist)[0]] for c, uv in ex[key].items()}
    if ex.get("glare_px"):
        ex["glare_px"] = [[round(float(u), 1), round(float(v), 1)]
                          for u, v in lens.distort_points(np.array(ex["glare_px"]), K, dist)]
    ex["rects_exact"] = {k: [round(float(x), 2) for x in lens.distort_box(np.array(b), K, dist)]
                         for k, b in ex["rects_exact"].items()}
    return dataclasses.replace(truth, centres_px=lens.distort_points(truth.centres_px, K, dist))


def _depth(canvas: Canvas, drawer: SceneDrawer, image: np.ndarray, condition: str, rng: np.random.Generator,
           config: SceneConfig, v: V.Variant, dst: np.ndarray | None = None) -> np.ndarray:
    doors = ()
    if drawer.door_px is not None and drawer.door_label is not None:
        doors = ((drawer.box_of(drawer.door_px, 2), drawer.door_label),)
    sigma_px = config.sigma_disparity_px if v.disparity_px is None else v.disparity_px
    return stereo_depth(canvas, image, condition, rng, sigma_px, drawer.detail_roi(door=False), doors, dst,
                        v.invalid_scale)


def _check_out(out: Buffers | None, config: SceneConfig) -> tuple[np.ndarray | None, np.ndarray | None]:
    if out is None:
        return None, None
    image, depth = out
    h, w = config.height, config.width
    if not (isinstance(image, np.ndarray) and image.shape == (h, w, 3) and image.dtype == np.uint8
            and image.flags.c_contiguous):
        raise ValueError(f"out image must be a contiguous ({h}, {w}, 3) uint8 array")
    if config.depth and not (isinstance(depth, np.ndarray) and depth.shape == (h, w) and depth.dtype == np.float32
                             and depth.flags.c_contiguous):
        raise ValueError(f"out depth must be a contiguous ({h}, {w}) float32 array")
    return image, depth if config.depth else None


def _check_pose(R: np.ndarray, t_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    R = np.asarray(R, np.float64)
    t = np.asarray(t_mm, np.float64).reshape(-1)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6) \
            or np.linalg.det(R) < 0:
        raise ValueError("R must be a 3×3 rotation matrix (socket → camera)")
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        raise ValueError(f"t_mm must be 3 finite numbers, got {t_mm!r}")
    if t[2] < 100.0:
        raise ValueError(f"the socket must be at least 100 mm in front of the camera, got t_z = {t[2]:.1f} mm")
    return R, t


def ellipse_centre_px(canvas: Canvas, cx: float, cy: float, r: float, z: float) -> tuple[float, float]:
    """Centre of the image ellipse of a circle (socket plane z), from its image conic.

    The plane z = const maps to the image by H = K [r1 r2 r3·z + t]; the circle's conic
    C0 maps to C = H⁻ᵀ C0 H⁻¹, whose centre solves [[A, B], [B, C]]·x = −[D, E].
    Under perspective this differs from the projection of the circle's centre.
    """
    H = canvas.K @ np.column_stack([canvas.R[:, 0], canvas.R[:, 1], canvas.R[:, 2] * z + canvas.t])
    C0 = np.array([[1.0, 0.0, -cx], [0.0, 1.0, -cy], [-cx, -cy, cx * cx + cy * cy - r * r]])
    Hi = np.linalg.inv(H)
    C = Hi.T @ C0 @ Hi
    u, v = np.linalg.solve(C[:2, :2], -C[:2, 2])
    return float(u), float(v)


def _truth(canvas: Canvas, drawer: SceneDrawer, condition: str, seed: SeedLike, car_index: int,
           exposure: float, gain: float, glare_px: list, cnr: float) -> Truth:
    centres = canvas.project(CENTRES_MM)
    circles_px: dict[str, list[float]] = {}
    ell_px: dict[str, list[float]] = {}
    visible: list[int] = []
    c3s = np.array([circle_centre_3d(cid) for cid in CIRCLE_IDS])
    seen = _visible(canvas, drawer, c3s)
    for k, cid in enumerate(CIRCLE_IDS):
        c3 = c3s[k]
        circles_px[str(cid)] = [float(v) for v in canvas.project(c3[None])[0]]
        ell_px[str(cid)] = list(ellipse_centre_px(canvas, c3[0], c3[1], CIRCLES[cid].radius_mm, c3[2]))
        if seen[k]:
            visible.append(cid)
    upper, lower = exact_boxes(canvas)
    extra: dict[str, Any] = {
        "K": canvas.K.tolist(),
        "circles_px": circles_px,
        "ellipse_centres_px": ell_px,
        "visible": visible,
        "robot": robot_from_pose(canvas.R, canvas.t),
        "seed": _seed_json(seed),
        "car": car_index,
        "exposure": round(exposure, 4),
        "gain": round(gain, 3),
        "rim_cnr": round(cnr, 2),
        "glare_px": [[round(u, 1), round(v, 1)] for u, v in glare_px],
        "rects_exact": {"upper": [round(float(v), 2) for v in upper], "lower": [round(float(v), 2) for v in lower]},
    }
    return Truth(R=canvas.R.copy(), t_mm=canvas.t.copy(), condition=condition, centres_px=centres, extra=extra)


def _visible(canvas: Canvas, drawer: SceneDrawer, c3s: np.ndarray) -> list[bool]:
    """Per circle (in ``CIRCLE_IDS`` order, centres ``c3s``): the whole rim is inside the image,
    not behind the door, and (pins) not hidden by the bore."""
    phi = np.linspace(0.0, 2.0 * np.pi, 32, endpoint=False)
    r = np.array([CIRCLES[cid].radius_mm for cid in CIRCLE_IDS])[:, None]
    rim = np.stack([c3s[:, :1] + r * np.cos(phi), c3s[:, 1:2] + r * np.sin(phi),
                    np.broadcast_to(c3s[:, 2:3], (len(c3s), len(phi)))], axis=2)
    uv = canvas.project(rim.reshape(-1, 3)).reshape(len(c3s), len(phi), 2)  # every rim in one projection
    seen = ((uv[..., 0] >= 1) & (uv[..., 0] <= canvas.w - 2) & (uv[..., 1] >= 1) & (uv[..., 1] <= canvas.h - 2)).all(1)
    if drawer.door_px is not None:
        seen &= ~inside_convex(drawer.door_px, uv.reshape(-1, 2)).reshape(len(c3s), len(phi)).any(axis=1)
    out = [bool(v) for v in seen]
    for k, cid in enumerate(CIRCLE_IDS):
        if cid in (3, 4) and out[k]:
            bore = CIRCLES[cid - 2]
            rho = drawer.v.chamfer_mm
            ring = np.stack([bore.center_mm[0] + (bore.radius_mm - rho) * np.cos(phi),
                             bore.center_mm[1] + (bore.radius_mm - rho) * np.sin(phi),
                             np.full_like(phi, rho)], axis=1)
            out[k] = bool(inside_convex(canvas.project(ring), uv[k]).all())
    return out


def _seed_json(seed: SeedLike) -> int | list[int] | None:
    """The seed as JSON (an int or a list of ints), None when a Generator was passed."""
    if isinstance(seed, (int, np.integer)):
        return int(seed)
    if isinstance(seed, (list, tuple)) and all(isinstance(s, (int, np.integer)) for s in seed):
        return [int(s) for s in seed]
    return None


class _Clock:
    def __init__(self, out: dict[str, float] | None) -> None:
        self.out = out
        self.t = time.perf_counter()

    def lap(self, name: str) -> None:
        if self.out is None:
            return
        now = time.perf_counter()
        self.out[name] = self.out.get(name, 0.0) + 1000.0 * (now - self.t)
        self.t = now
