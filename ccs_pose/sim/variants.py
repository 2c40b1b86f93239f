"""Named, seeded variation families: what real inlets and real cameras vary beyond our renderer.

A ``Variant`` is one frame's draw: the inlet's make (rim chamfers, sleeve-hole tolerances,
housing flange, plastic) and what the camera does to the picture (exposure, processing,
a real-looking tone curve, detector boxes). ``FAMILIES`` maps each family's name to how it
draws a Variant from a seeded generator; the default Variant is the renderer as it was.

The families are the axis a method is validated along: tune on some, validate on the
others (``ccs-viz eval --by family``). Each frame's ground truth records its family and
the Variant's draw, so a result can be traced back to what the frame varied.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from . import socket3d as S

# ----------------------------------------------------------------------------- the inlet's make


@dataclass(frozen=True)
class Housing:
    """The flange the inlet is screwed to: makes differ in its size, its setback and its screws."""

    name: str = "default"
    flange_half: tuple[float, float] = S.FLANGE_HALF
    flange_corner: float = S.FLANGE_CORNER
    flange_z: float = S.FLANGE_Z
    screws: tuple[tuple[float, float], ...] = S.SCREWS


HOUSINGS: dict[str, Housing] = {h.name: h for h in (
    Housing(),
    Housing("narrow-deep", (36.0, 50.0), 6.0, 12.0, ((-30.0, -28.0), (30.0, -28.0), (-30.0, 62.0), (30.0, 62.0))),
    Housing("wide-shallow", (50.0, 60.0), 14.0, 4.5, ((-44.0, -36.0), (44.0, -36.0), (-44.0, 70.0), (44.0, 70.0))),
    Housing("two-screw", (40.0, 54.0), 18.0, 6.0, ((0.0, -33.0), (0.0, 67.0))),
)}


@dataclass(frozen=True)
class Variant:
    """One frame's variation; the defaults draw the renderer's own inlet and camera."""

    family: str = "default"
    chamfer_mm: float = S.CHAMFER_MM
    """Rounded-rim radius of the DC bores and the J1772 shroud (0 = a sharp edge)."""
    sleeve_rim_mm: float = S.SLEEVE_RIM_MM
    """Rounded-rim radius of the five sleeve holes."""
    sleeve_deltas_mm: tuple[float, ...] = (0.0,) * 5
    """Hole radius minus the model's, sleeves 5..9 (moulding tolerance; the centres stay)."""
    housing: Housing = field(default_factory=Housing)
    plastic: S.Material = S.BLACK_PLASTIC
    """The housing plastic, matte to glossy."""
    exposure: float = 1.0
    """Linear exposure factor applied to the optics' image before the noise (< 1 darker)."""
    target_mean: float | None = None
    """When set: the exposure is chosen so that the inlet's mean level is this (display levels)."""
    tone: tuple[float, float] | None = None
    """Real-looking tone: (face level, hole contrast) in display levels, the socket's levels
    compressed to a dark-grey face and holes only a little darker."""
    spot: tuple[float, float, float, float] | None = None
    """A bright spot inside the J1772 ring: (x mm, y mm, σ px, peak level)."""
    blur_px: float = 0.0
    """Extra defocus σ (px), before the noise."""
    motion_px: float = 0.0
    motion_deg: float = 0.0
    vignette: float = 0.0
    """Extra corner fall-off (0..1) before the noise."""
    denoise: float = 0.0
    """Camera denoising after the noise: bilateral σ in display levels (0 = none)."""
    sharpen: float = 0.0
    """Unsharp-mask amount after the noise."""
    jpeg_quality: int = 0
    """JPEG round trip at this quality after everything (0 = none)."""
    boxes_always: bool = False
    """Detector boxes on every frame (a network trained with brightness augmentation)."""
    dist: tuple[float, ...] = ()
    """Lens distortion, OpenCV's (k1, k2, p1, p2, k3): the camera is not rectified, and the
    frame's intrinsics carry these (empty = the rectified pinhole)."""
    h264_crf: int = 0
    """H.264 round trip at this constant rate factor after everything (0 = none; ``lens``)."""
    h264_shift_px: tuple[float, float] = (0.0, 0.0)
    """The camera's motion between the GOP's frames (px per frame), for the P-frame artefacts."""
    disparity_px: float | None = None
    """The stereo matcher's disparity error σ (px); None: the scene config's (0.5, the ZED Mini's)."""
    invalid_scale: float = 1.0
    """How many times more of the depth map is lost to blotches than the lighting's share."""

    def sleeve_delta(self, cid: int) -> float:
        return self.sleeve_deltas_mm[cid - 5]

    def to_json(self) -> dict[str, Any]:
        """The draw as JSON for the ground truth (only what differs from the default)."""
        base = Variant()
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v == getattr(base, f.name) and f.name != "family":
                continue
            if isinstance(v, Housing):
                v = v.name
            elif isinstance(v, S.Material):
                v = {"albedo": round(v.albedo[0], 4), "spec": v.spec, "shininess": v.shininess, "gloss": v.gloss}
            elif isinstance(v, tuple):
                v = [round(float(x), 3) for x in v]
            elif isinstance(v, float):
                v = round(v, 3)
            out[f.name] = v
        return out


# ----------------------------------------------------------------------------- families
Draw = Callable[[np.random.Generator], dict[str, Any]]


def _fixed_chamfer(rho: float) -> Draw:
    return lambda rng: {"chamfer_mm": rho, "sleeve_rim_mm": min(0.5 * rho, 0.6)}


def _tolerance(rng: np.random.Generator) -> dict[str, Any]:
    rho = float(rng.uniform(0.0, 2.0))
    return {"chamfer_mm": rho, "sleeve_rim_mm": float(rng.uniform(0.0, 0.6)),
            "sleeve_deltas_mm": tuple(float(v) for v in rng.uniform(-0.2, 0.2, 5))}


def _housing(rng: np.random.Generator) -> dict[str, Any]:
    names = sorted(HOUSINGS)
    return {"housing": HOUSINGS[names[int(rng.integers(len(names)))]], "chamfer_mm": float(rng.uniform(0.2, 1.2))}


def _material(rng: np.random.Generator) -> dict[str, Any]:
    g = float(rng.uniform(0.0, 1.0))  # 0 matte .. 1 glossy
    albedo = float(rng.uniform(0.02, 0.06))
    mat = S.Material((albedo, albedo, albedo * 1.05), spec=0.01 + 0.09 * g, shininess=4.0 + 116.0 * g,
                     gloss=int(20 + 235 * g))
    return {"plastic": mat}


def _exposure(rng: np.random.Generator) -> dict[str, Any]:
    """Half the frames very dark (inlet mean 5–25 levels), half bright to over-exposed (×1.5–4)."""
    if rng.random() < 0.5:
        return {"target_mean": float(rng.uniform(5.0, 25.0))}
    return {"exposure": float(rng.uniform(1.5, 4.0))}


def _dark(rng: np.random.Generator) -> dict[str, Any]:
    """Very dark only: the inlet's mean 5–12 display levels, the sensor's shot and read noise on it."""
    return {"target_mean": float(rng.uniform(5.0, 12.0))}


def _processing(rng: np.random.Generator) -> dict[str, Any]:
    out: dict[str, Any] = {"jpeg_quality": int(rng.integers(35, 90))}
    if rng.random() < 0.5:
        out["denoise"] = float(rng.uniform(8.0, 25.0))
    if rng.random() < 0.5:
        out["sharpen"] = float(rng.uniform(0.3, 1.2))
    if rng.random() < 0.5:
        out["blur_px"] = float(rng.uniform(0.8, 2.0))
    if rng.random() < 0.3:
        out["motion_px"], out["motion_deg"] = float(rng.uniform(2.0, 5.0)), float(rng.uniform(0, 180))
    out["vignette"] = float(rng.uniform(0.0, 0.5))
    return out


def _real(rng: np.random.Generator) -> dict[str, Any]:
    """Black plastic as photographs show it: face 35–75 levels, holes 10–30 darker, soft edges,
    a bright reflection or indicator inside the J1772 ring, the camera's denoising and JPEG."""
    r = float(rng.uniform(0.0, 0.75)) * 15.7
    a = float(rng.uniform(0.0, 2.0 * np.pi))
    cx, cy = 0.0 + r * np.cos(a), -1.76 + r * np.sin(a)
    return {"tone": (float(rng.uniform(35.0, 75.0)), float(rng.uniform(10.0, 30.0))),
            "spot": (cx, cy, float(rng.uniform(2.0, 6.0)), float(rng.uniform(150.0, 255.0))),
            "blur_px": float(rng.uniform(1.0, 2.2)), "denoise": float(rng.uniform(0.0, 15.0)),
            "jpeg_quality": int(rng.integers(60, 92)), "chamfer_mm": float(rng.uniform(0.3, 1.5)),
            **_material(rng)}


def _distortion(rng: np.random.Generator) -> dict[str, Any]:
    """An uncalibrated wide lens: barrel to mild pincushion (k1 −0.3..0.1), a k2 and k3 that keep
    the radial map monotonic (k2 > 0.45 k1², k3 ≥ 0: a real lens's image does not fold), a
    slightly decentred lens (p1, p2 within ±0.002)."""
    k1 = float(rng.uniform(-0.3, 0.1))
    k2 = 0.5 * k1 * k1 + float(rng.uniform(0.0, 0.05))
    p1, p2 = (float(v) for v in rng.uniform(-0.002, 0.002, 2))
    k3 = float(rng.uniform(0.0, 0.01))
    return {"dist": (k1, k2, p1, p2, k3)}


def _video(rng: np.random.Generator) -> dict[str, Any]:
    """A robot's video link: libx264 at crf 28–38, a P-frame of a camera moving 0.3–2 px a frame."""
    speed, ang = float(rng.uniform(0.3, 2.0)), float(rng.uniform(0.0, 2.0 * np.pi))
    return {"h264_crf": int(rng.integers(28, 39)),
            "h264_shift_px": (speed * float(np.cos(ang)), speed * float(np.sin(ang)))}


def _stereo(rng: np.random.Generator) -> dict[str, Any]:
    """A depth map of another quality: disparity σ 0.25–2 px, log-uniform (a better camera to a
    poor match in low light or on black plastic), and up to three times the invalid blotches."""
    return {"disparity_px": float(np.exp(rng.uniform(np.log(0.25), np.log(2.0)))),
            "invalid_scale": float(rng.uniform(1.0, 3.0))}


FAMILIES: dict[str, Draw] = {
    "default": lambda rng: {},
    "chamfer0": _fixed_chamfer(0.0),
    "chamfer1": _fixed_chamfer(1.0),
    "chamfer2": _fixed_chamfer(2.0),
    "tolerance": _tolerance,
    "housing": _housing,
    "material": _material,
    "exposure": _exposure,
    "dark": _dark,
    "processing": _processing,
    "real": _real,
    "distortion": _distortion,
    "video": _video,
    "stereo": _stereo,
}
"""Family name → its draw. ``default`` is the renderer as it was; the others each vary one
thing real inlets or cameras vary (``real`` several at once, as a photograph does;
``distortion`` an unrectified lens, ``video`` a P-frame of an H.264 stream, ``stereo`` the
depth map's quality)."""


def draw_variant(family: str, rng: np.random.Generator, boxes_always: bool = False) -> Variant:
    """One frame's Variant of ``family`` (``a+b`` composes families, later ones winning)."""
    changes: dict[str, Any] = {}
    for name in family.split("+"):
        if name not in FAMILIES:
            raise ValueError(f"unknown family {name!r}; known: {', '.join(FAMILIES)}")
        changes.update(FAMILIES[name](rng))
    return Variant(family=family, boxes_always=boxes_always, **changes)


# ----------------------------------------------------------------------------- the picture
def expose(image: np.ndarray, v: Variant, inlet_mask: np.ndarray | None) -> np.ndarray:
    """Scale the optics' image in linear light by the Variant's exposure (or to its target mean
    over ``inlet_mask``), clipping at full scale: before the noise, as a shorter exposure is."""
    k = v.exposure
    if v.target_mean is not None and inlet_mask is not None and inlet_mask.any():
        lin = _LIN[image[inlet_mask]].mean()
        k = float(_LIN[round(v.target_mean)] / max(lin, 1e-6))
    if k == 1.0:
        return image
    lut = np.clip(np.round(255.0 * _to_display(np.minimum(_LIN_ALL * k, 1.0))), 0, 255).astype(np.uint8)
    return cv2.LUT(image, lut)


def tone(image: np.ndarray, v: Variant, face: float, hole: float) -> np.ndarray:
    """The real-looking tone: face level → ``v.tone[0]``, face−hole contrast → ``v.tone[1]``."""
    if v.tone is None:
        return image
    f_target, c_target = v.tone
    gain = c_target / max(abs(face - hole), 1.0)
    lut = np.clip(np.round(f_target + (np.arange(256) - face) * gain), 0, 255).astype(np.uint8)
    return cv2.LUT(image, lut)


def optics(image: np.ndarray, v: Variant) -> np.ndarray:
    """Extra defocus, motion blur and vignetting (before the noise)."""
    out = image
    if v.blur_px > 0.3:
        out = cv2.GaussianBlur(out, (0, 0), v.blur_px)
    if v.motion_px >= 1.0:
        from .sensor import _motion_kernel

        out = cv2.filter2D(out, -1, _motion_kernel(v.motion_px, v.motion_deg))
    if v.vignette > 0:
        from .sensor import vignette_map

        h, w = out.shape[:2]
        out = cv2.multiply(out, vignette_map(w, h, round(v.vignette, 2)), scale=1.0 / 255.0)
    return out


def add_spot(image: np.ndarray, uv: tuple[float, float], sigma_px: float, peak: float) -> None:
    """A bright Gaussian spot (a reflection or an indicator lamp) added in place."""
    h, w = image.shape[:2]
    r = int(np.ceil(3 * sigma_px))
    x0, y0 = int(uv[0]) - r, int(uv[1]) - r
    x1, y1 = x0 + 2 * r + 1, y0 + 2 * r + 1
    if x1 <= 0 or y1 <= 0 or x0 >= w or y0 >= h:
        return
    yy, xx = np.mgrid[y0:y1, x0:x1]
    g = peak * np.exp(-((xx - uv[0]) ** 2 + (yy - uv[1]) ** 2) / (2 * sigma_px ** 2))
    cx0, cy0, cx1, cy1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
    g = g[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0]
    roi = image[cy0:cy1, cx0:cx1].astype(np.float64)
    image[cy0:cy1, cx0:cx1] = np.clip(roi + g[..., None], 0, 255).astype(np.uint8)


def process(image: np.ndarray, v: Variant) -> np.ndarray:
    """What the camera's processing does after the sensor: denoise, sharpen, JPEG, H.264."""
    out = image
    if v.denoise > 0:
        out = cv2.bilateralFilter(out, 5, v.denoise, 3.0)
    if v.sharpen > 0:
        soft = cv2.GaussianBlur(out, (0, 0), 1.2)
        out = cv2.addWeighted(out, 1.0 + v.sharpen, soft, -v.sharpen, 0)
    if v.jpeg_quality > 0:
        ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(v.jpeg_quality)])
        if ok:
            out = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    if v.h264_crf > 0:
        from .lens import h264_round_trip

        out = h264_round_trip(out, v.h264_crf, v.h264_shift_px)
    return out


def _to_display(x: np.ndarray) -> np.ndarray:
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(np.maximum(x, 1e-12), 1 / 2.4) - 0.055)


_V = np.arange(256, dtype=np.float64) / 255.0
_LIN_ALL = np.where(_V <= 0.04045, _V / 12.92, ((_V + 0.055) / 1.055) ** 2.4)
_LIN = _LIN_ALL
"""Display level → linear light (the sRGB curve the sensor model uses)."""
