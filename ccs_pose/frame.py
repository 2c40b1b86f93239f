"""What one camera frame is, before any processing: the pipeline's only input.

Every source (simulator, dataset folder, ZED, RealSense, video) produces these, and a
recording stores exactly these fields, so a replay starts from the same bytes.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from .limits import MAX_PARSED_NUMBERS

MAX_PIXELS_VALUE = 1e6
"""Largest focal length, principal point or rectangle coordinate read from a file, in pixels:
no camera comes near it, and beyond it a stranger's file only buys an overflow downstream."""

DIST_LENGTHS = (4, 5, 8, 12, 14)
"""Distortion vectors OpenCV accepts."""


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of the left camera, pixels; ``dist`` is OpenCV's (k1, k2, p1, p2, k3)."""

    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        vals = (self.fx, self.fy, self.cx, self.cy, *self.dist)
        if not all(np.isfinite(v) for v in vals):
            raise ValueError(f"intrinsics must be finite numbers, got {vals}")
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        if max(self.fx, self.fy, abs(self.cx), abs(self.cy)) > MAX_PIXELS_VALUE:
            raise ValueError(f"intrinsics beyond {MAX_PIXELS_VALUE:g} px, got fx={self.fx}, fy={self.fy}, "
                             f"cx={self.cx}, cy={self.cy}")
        if len(self.dist) not in DIST_LENGTHS:
            raise ValueError(f"dist must hold {', '.join(map(str, DIST_LENGTHS))} coefficients (OpenCV's), "
                             f"got {len(self.dist)}")
        object.__setattr__(self, "dist", tuple(float(d) for d in self.dist))

    # Built once per Intrinsics (the pipeline asks for them dozens of times a frame), read-only
    # because they are shared.
    @cached_property
    def K(self) -> np.ndarray:
        """3×3 camera matrix."""
        return _frozen(np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]]))

    @cached_property
    def dist_array(self) -> np.ndarray:
        return _frozen(np.asarray(self.dist, dtype=np.float64))

    @cached_property
    def distorted(self) -> bool:
        """Whether ``dist`` is not all zero (a rectified camera's, like the ZED's, is)."""
        return any(self.dist)

    @property
    def f_mean(self) -> float:
        return 0.5 * (self.fx + self.fy)

    def to_dict(self) -> dict[str, Any]:
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy, "dist": list(self.dist)}

    @classmethod
    def from_json(cls, obj: Any) -> Intrinsics:
        """Accept both calibration forms of docs/data-format.md: a dict, or the thesis's flat list."""
        try:
            if isinstance(obj, dict):
                dist = obj.get("dist", [0.0] * 5)
                if not isinstance(dist, (list, tuple)):
                    raise ValueError(f"dist must be a list of numbers, got {type(dist).__name__}")
                return cls(_number(obj["fx"]), _number(obj["fy"]), _number(obj["cx"]), _number(obj["cy"]),
                           tuple(_number(d) for d in dist))
            if isinstance(obj, (list, tuple)) and len(obj) in (4, 9):
                v = [_number(x) for x in obj]
                return cls(v[0], v[1], v[2], v[3], tuple(v[4:]) or (0.0,) * 5)
        except KeyError as e:
            raise ValueError(f"calibration is missing {e.args[0]!r}") from None
        raise ValueError("calibration must be {fx, fy, cx, cy, dist} or [fx, fy, cx, cy, k1, k2, p1, p2, k3]")

    @classmethod
    def zed_mini_hd720(cls) -> Intrinsics:
        """A ZED Mini left camera at HD720, rectified (no distortion)."""
        return cls(700.0, 700.0, 640.0, 360.0)


@dataclass(frozen=True)
class Rect:
    """Axis-aligned pixel rectangle, ``x1 <= x < x2``, ``y1 <= y < y2`` once validated.

    Stored as given by the detector (integers), so an inverted rectangle survives until
    the pipeline rejects it with a reason instead of being silently swapped. The
    classifier's sub-rectangles may have half-pixel edges.
    """

    x1: float
    y1: float
    x2: float
    y2: float

    @property
    def is_inverted(self) -> bool:
        return self.x2 <= self.x1 or self.y2 <= self.y1

    @property
    def width(self) -> float:
        return self.x2 - self.x1

    @property
    def height(self) -> float:
        return self.y2 - self.y1

    @property
    def center(self) -> tuple[float, float]:
        return (0.5 * (self.x1 + self.x2), 0.5 * (self.y1 + self.y2))

    def contains(self, u: float, v: float) -> bool:
        """Strictly inside, as the thesis's ``is_inside``."""
        return self.x1 < u < self.x2 and self.y1 < v < self.y2

    def as_list(self) -> list[float]:
        return [self.x1, self.y1, self.x2, self.y2]

    def inside_image(self, width: int, height: int) -> bool:
        return 0 <= self.x1 and 0 <= self.y1 and self.x2 <= width and self.y2 <= height


@dataclass(frozen=True)
class Rectangles:
    """The detector's output: upper (J1772) and lower (DC) boxes; either may be missing."""

    upper: Rect | None = None
    lower: Rect | None = None

    @property
    def count(self) -> int:
        return (self.upper is not None) + (self.lower is not None)

    def as_numbers(self) -> list[int]:
        """The 0, 4 or 8 integers of a ``NAME.txt`` file (upper first)."""
        out: list[float] = []
        if self.upper is not None:
            out += self.upper.as_list()
            if self.lower is not None:
                out += self.lower.as_list()
        return [int(round(v)) for v in out]

    @classmethod
    def from_numbers(cls, nums: Sequence[float]) -> Rectangles:
        """0, 4 or 8 numbers (rounded to pixels); non-finite or beyond ±1e6 px is a ValueError."""
        if len(nums) not in (0, 4, 8):
            raise ValueError(f"rectangles need 0, 4 or 8 numbers, got {len(nums)}")
        bad = [n for n in nums if not (np.isfinite(float(n)) and abs(float(n)) <= MAX_PIXELS_VALUE)]
        if bad:
            raise ValueError(f"rectangle coordinates must be finite pixels within ±{MAX_PIXELS_VALUE:g}, got {bad[0]}")
        nums = [int(round(float(n))) for n in nums]
        if len(nums) == 0:
            return cls()
        if len(nums) == 4:
            return cls(upper=Rect(*nums))
        if len(nums) == 8:
            return cls(upper=Rect(*nums[:4]), lower=Rect(*nums[4:]))
        raise ValueError(f"rectangles need 0, 4 or 8 numbers, got {len(nums)}")


@dataclass(frozen=True)
class Truth:
    """Ground truth a simulated frame carries; never seen by the pipeline."""

    R: np.ndarray  # (3, 3) socket -> camera
    t_mm: np.ndarray  # (3,)
    condition: str = "unknown"
    centres_px: np.ndarray | None = None  # (8, 2) projected PnP centres
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"R": np.asarray(self.R).tolist(), "t_mm": np.asarray(self.t_mm).tolist(),
                             "condition": self.condition}
        if self.centres_px is not None:
            d["centres_px"] = np.asarray(self.centres_px).tolist()
        d.update(self.extra)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Truth:
        """From ``gt/NAME.json``; a ValueError unless R is 3×3, t_mm 3 and centres_px N×2, all finite."""
        if not isinstance(d, dict):
            raise ValueError(f"ground truth must be a JSON object, got {type(d).__name__}")
        known = {"R", "t_mm", "condition", "centres_px"}
        cp = d.get("centres_px")
        R, t = np.asarray(d["R"], dtype=np.float64), np.asarray(d["t_mm"], dtype=np.float64)
        cp = None if cp is None else np.asarray(cp, dtype=np.float64)
        if R.shape != (3, 3) or t.shape != (3,) or (cp is not None and (cp.ndim != 2 or cp.shape[1] != 2)):
            raise ValueError(f"ground truth needs R 3×3, t_mm 3 and centres_px N×2, got {R.shape}, {t.shape}"
                             + ("" if cp is None else f", {cp.shape}"))
        if not (np.isfinite(R).all() and np.isfinite(t).all() and (cp is None or np.isfinite(cp).all())):
            raise ValueError("ground truth holds non-finite numbers")
        return cls(R, t, str(d.get("condition", "unknown")), cp, {k: v for k, v in d.items() if k not in known})


DEPTH_STEP_MM = 0.1
"""Every frame's depth is rounded to this step once, when the Frame is made: far below any stereo
camera's noise (a ZED Mini's is millimetres at 0.3 m), and it lets a recording hold the depth the
pipeline read exactly in a third of the bytes of the float (``ccs_viz.recording.log``)."""


def quantise_depth(depth_mm: np.ndarray, step_mm: float = DEPTH_STEP_MM) -> np.ndarray:
    """``rint(d / step) · step`` in float32, in place when the array allows it; NaN, ±inf stay.

    Idempotent (a quantised map comes back bit for bit), so a Frame rebuilt from another one or
    from a recording holds the same numbers. ``x / 10`` rather than ``x * 0.1``: the division
    is correctly rounded, so the recording's decoder can repeat it exactly from the integer.
    """
    d = depth_mm if depth_mm.flags.writeable else depth_mm.copy()
    scale = np.float32(1.0 / step_mm)
    np.multiply(d, scale, out=d)
    np.rint(d, out=d)
    np.divide(d, scale, out=d)
    return d


@dataclass(frozen=True, eq=False)
class Frame:
    """One frame of input.

    image: (H, W, 3) uint8 BGR, the left camera.
    depth_mm: (H, W) float32 millimetres in ``DEPTH_STEP_MM`` steps, NaN where invalid; None for
    cameras without depth.
    depth_step_mm: the step the depth is rounded to (0: kept as given, the recordings made before
    the step existed).
    stored: for a frame rebuilt from a recording, what the recording holds of it
    (``ccs_pose.reach.Stored``: the regions of image and depth kept exactly); None for a
    frame whose every pixel is real.
    """

    name: str
    image: np.ndarray
    depth_mm: np.ndarray | None
    intrinsics: Intrinsics
    rects: Rectangles
    index: int = 0
    timestamp_s: float | None = None
    truth: Truth | None = None
    depth_step_mm: float = DEPTH_STEP_MM
    stored: Any = None

    def __post_init__(self) -> None:
        img = self.image
        if not (isinstance(img, np.ndarray) and img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3):
            raise ValueError(f"frame {self.name}: image must be (H, W, 3) uint8 BGR, got "
                             f"{getattr(img, 'shape', None)} {getattr(img, 'dtype', type(img).__name__)}")
        if self.depth_mm is not None:
            d = self.depth_mm
            if not isinstance(d, np.ndarray) or d.shape != img.shape[:2]:
                raise ValueError(f"frame {self.name}: depth must be {img.shape[:2]}, got {getattr(d, 'shape', None)}")
            if d.dtype != np.float32:
                d = d.astype(np.float32)
            if self.depth_step_mm > 0 and self.stored is None:  # a recording's depth is in its steps already
                d = quantise_depth(d, self.depth_step_mm)
            object.__setattr__(self, "depth_mm", d)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return (self.image.shape[1], self.image.shape[0])


def with_fields(frame: Frame, **fields: Any) -> Frame:
    """``frame`` with ``fields`` replaced, as a copy that skips ``__post_init__``: for a frame already
    valid, whose depth is in its steps (``dataclasses.replace`` would check it and quantise the
    whole map again), or must stay as given (a watched map, a still run's mean)."""
    out = copy.copy(frame)
    for name, value in fields.items():
        object.__setattr__(out, name, value)
    return out


def depth_at(depth_mm: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``depth_mm[v, u]`` at integer pixels inside the map: as the flat map's entries (one ``take``,
    not a 2-D gather, at a fraction of its cost: the same values) where the map is a plain
    C-contiguous array; else indexed as ever, so that a map that notes where it is read
    (``reach.Watched``) sees the same reads."""
    if type(depth_mm) is np.ndarray and depth_mm.flags.c_contiguous:
        return depth_mm.ravel().take(v * depth_mm.shape[1] + u)
    return depth_mm[v, u]


def valid_depth(depth_mm: np.ndarray) -> np.ndarray:
    """Where a depth map (or samples of one) holds a distance: not NaN, not ±inf, above 0.

    ``Frame.depth_mm`` marks invalid depth with NaN, but cameras and files use 0, ±inf or
    negative values too (PNG, RealSense, ZED): everything that reads depth asks this.
    """
    return np.isfinite(depth_mm) & (depth_mm > 0)


def parse_numbers(text: str, cap: int = MAX_PARSED_NUMBERS) -> list[float]:
    """All numbers in a rectangle file, whatever the separators (brackets, commas, spaces).

    Exponents, ``inf`` and ``nan`` are read as numbers (and then refused by ``Rectangles``).
    More than ``cap`` numbers is a ValueError (a rectangle file holds 0, 4 or 8), found
    without building the whole list.
    """
    import re

    out: list[float] = []
    # exponents, inf and nan are numbers too: "1e308" must read as one (absurd) number, not as 1 and 308
    for m in re.finditer(r"[-+]?(?:(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?|inf(?:inity)?|nan)", text, re.IGNORECASE):
        if len(out) >= cap:
            raise ValueError(f"more than {cap} numbers (rectangles need 0, 4 or 8)")
        out.append(float(m.group()))
    return out


def _number(x: Any) -> float:
    """A JSON number as a float; a string, bool, list or null is a ValueError naming it."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ValueError(f"expected a number, got {x!r:.40}")
    try:
        return float(x)
    except OverflowError:
        raise ValueError(f"number out of range: {str(x)[:20]}...") from None
