"""Which pixels of a frame the pipeline reads: the a-priori bound, and the reads themselves.

A recording keeps the image and the depth losslessly only where the pipeline reads them
(``ccs_viz.recording.log``); a replay must then know, for its own parameters, whether the frame holds
everything it needs. Two answers, both here so that the pipeline's reach is defined next to it:

* ``read_region``: a pure function of the frame's boxes, its size and the parameters; the
  region of the image (the method's crop: the edge rays and the stage images never leave the
  gray crop) and of the depth map (the crop's mean depth, the face plane's and the flange's
  samples, the ring-top check) that the stages can reach. The depth samplers sit where a pose
  projects the socket model, so their reach is the box round the model's samples, scaled
  from the J1772 box (31 mm across), on that box, turned by the roll the boxes show.
* ``run_watched``: the pipeline on a frame whose arrays record every read (slices and index
  arrays), so a recording can store what the live run really read, and a replay can prove it
  read nothing outside what was stored (a frame that did is failed as ``outside_recording``,
  never reported as a result computed on pixels that were not recorded).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .frame import Frame, Rect, Rectangles, with_fields
from .params import Params
from .trace import Reads

OUTSIDE_RECORDING = "outside_recording"
"""Failure code of a replayed frame whose run read pixels the recording does not hold."""
J1772_BOX_MM = 31.0
"""Width of the J1772 part the upper box encloses (docs/socket-model.md): the boxes' scale, px per mm."""
PERSPECTIVE = 1.15
"""Allowance for a tilted face: its near side images larger than the box's scale says."""


@dataclass(frozen=True)
class Reach:
    """Regions (integer pixel rectangles, clipped to the image) read from the image and the depth."""

    image: Rect | None
    depth: Rect | None

    def grown(self, fraction: float, pixels: int, width: int, height: int) -> Reach:
        return Reach(grow(self.image, fraction, pixels, width, height),
                     grow(self.depth, fraction, pixels, width, height))


def grow(r: Rect | None, fraction: float, pixels: int, width: int, height: int) -> Rect | None:
    """``r`` widened by ``fraction`` of its size plus ``pixels`` on every side, clipped to the image."""
    if r is None:
        return None
    mx, my = fraction * r.width + pixels, fraction * r.height + pixels
    return Rect(max(0, math.floor(r.x1 - mx)), max(0, math.floor(r.y1 - my)),
                min(width, math.ceil(r.x2 + mx)), min(height, math.ceil(r.y2 + my)))


def union(a: Rect | None, b: Rect | None) -> Rect | None:
    if a is None:
        return b
    if b is None:
        return a
    return Rect(min(a.x1, b.x1), min(a.y1, b.y1), max(a.x2, b.x2), max(a.y2, b.y2))


def contains(outer: Rect | None, inner: Rect | None) -> bool:
    """Whether ``inner`` (None: nothing read) lies inside ``outer`` (None: nothing stored)."""
    if inner is None:
        return True
    return outer is not None and outer.x1 <= inner.x1 and outer.y1 <= inner.y1 and inner.x2 <= outer.x2 \
        and inner.y2 <= outer.y2


def read_region(rects: Rectangles, width: int, height: int, params: Params, has_depth: bool = True) -> Reach:
    """What the pipeline with ``params`` can read of a ``width``×``height`` frame with these boxes.

    Nothing (both None) when the boxes give no crop: the run stops at the crop then.
    """
    from .preprocess import CropError, thesis_crop
    from .robust import robust_crop

    try:
        crop = (robust_crop if params.method == "robust" else thesis_crop)(rects, width, height)
    except CropError:
        return Reach(None, None)
    if not has_depth:
        return Reach(crop, None)
    depth = crop
    if params.method == "robust" and rects.upper is not None:
        depth = union(crop, sampler_reach(rects, width, height, bool(params.depth_plane_flange)))
    return Reach(crop, depth)


SAMPLES_BOX_MM = {True: (-38.0, 38.0, -33.3, 69.3), False: (-24.7, 24.7, -18.5, 53.6)}
"""Where the face plane's samples lie (x min, x max, y min, y max; mm from the shroud's centre,
socket frame) with the flange and without it (``plane.FLANGE_POINTS_MM``, ``FACE_POINTS_MM``)."""
ROLL_SLACK_DEG = 15.0
"""How far the socket's roll may be from the line through the two boxes' centres."""


def sampler_reach(rects: Rectangles, width: int, height: int, flange: bool) -> Rect | None:
    """The image rectangle the depth samplers can reach: their box in the socket frame, scaled
    from the J1772 box (``J1772_BOX_MM`` across; ``PERSPECTIVE`` for a tilted face), placed on
    that box's centre and turned by the roll the two boxes show (give or take ``ROLL_SLACK_DEG``);
    with the upper box alone, any roll."""
    up = rects.upper
    if up is None:
        return None
    scale = max(up.width, up.height) / J1772_BOX_MM * PERSPECTIVE
    x0, x1, y0, y1 = SAMPLES_BOX_MM[flange]
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]) * scale
    lo = rects.lower
    if lo is None:
        rolls = np.radians(np.arange(0.0, 360.0, 5.0))
        pad = float(np.max(np.hypot(corners[:, 0], corners[:, 1])) * (1 - math.cos(math.radians(2.5))))
    else:
        du, dv = lo.center[0] - up.center[0], lo.center[1] - up.center[1]
        roll = math.atan2(-du, dv)
        rolls = roll + np.radians(np.linspace(-ROLL_SLACK_DEG, ROLL_SLACK_DEG, 7))
        pad = float(np.max(np.hypot(corners[:, 0], corners[:, 1])) * (1 - math.cos(math.radians(2.5))))
    c, s = np.cos(rolls)[:, None], np.sin(rolls)[:, None]
    u = corners[:, 0] * c - corners[:, 1] * s
    v = corners[:, 0] * s + corners[:, 1] * c
    cu, cv = up.center
    return grow(Rect(cu + float(u.min()), cv + float(v.min()), cu + float(u.max()), cv + float(v.max())),
                0.0, math.ceil(pad), width, height)


# ----------------------------------------------------------------------------- the reads themselves
class Extent:
    """The bounding rectangle of every read of one array (None until something is read)."""

    def __init__(self, width: int, height: int) -> None:
        self.width, self.height = width, height
        self.rect: Rect | None = None

    def add(self, x1: int, y1: int, x2: int, y2: int) -> None:
        x1, y1 = max(0, x1), max(0, y1)
        x2, y2 = min(self.width, x2), min(self.height, y2)
        if x2 <= x1 or y2 <= y1:
            return
        self.rect = union(self.rect, Rect(x1, y1, x2, y2))

    def everything(self) -> None:
        self.add(0, 0, self.width, self.height)


class Watched(np.ndarray):
    """An image or depth map that notes where it is read; what a read returns is a plain array.

    The pipeline reads frames through slices (the crop) and index arrays (the depth samplers);
    anything else on the whole array (a ufunc, a NumPy function) counts as reading all of it.
    """

    extent: Extent

    def __getitem__(self, key: Any) -> Any:
        _note(self.extent, key, self.shape)
        return np.asarray(self).__getitem__(key)

    def __array_ufunc__(self, ufunc: Any, method: str, *inputs: Any, **kw: Any) -> Any:
        self.extent.everything()
        inputs = tuple(np.asarray(i) if isinstance(i, Watched) else i for i in inputs)
        return getattr(ufunc, method)(*inputs, **kw)

    def __array_function__(self, func: Any, types: Any, args: Any, kwargs: Any) -> Any:
        self.extent.everything()
        args = tuple(np.asarray(a) if isinstance(a, Watched) else a for a in args)
        return func(*args, **kwargs)


def watch(a: np.ndarray) -> Watched:
    w = np.asarray(a).view(Watched)
    w.extent = Extent(a.shape[1], a.shape[0])
    return w


def _note(ext: Extent, key: Any, shape: tuple[int, ...]) -> None:
    if not isinstance(key, tuple) or len(key) < 2:
        key = (key, slice(None))
    rows, cols = key[0], key[1]
    span = [_span(rows, shape[0]), _span(cols, shape[1])]
    if span[0] is None or span[1] is None:
        ext.everything()
        return
    (y1, y2), (x1, x2) = span
    ext.add(x1, y1, x2, y2)


def _span(k: Any, n: int) -> tuple[int, int] | None:
    """[first, last + 1) of the indices ``k`` selects along an axis of length n; None if unknown."""
    if isinstance(k, slice):
        start, stop, step = k.indices(n)
        return (start, stop) if step == 1 else (0, n)
    if isinstance(k, (int, np.integer)):
        i = int(k) % n if n else 0
        return (i, i + 1)
    if isinstance(k, np.ndarray) and k.dtype.kind in "iu":
        if k.size == 0:
            return (0, 0)
        lo, hi = int(k.min()), int(k.max())
        return (lo % n, hi % n + 1) if lo >= 0 else (0, n)
    return None


@dataclass(frozen=True)
class Stored:
    """What a recording holds of a frame: the regions kept exactly, and its context image
    (the whole image, compressed: ``context`` bytes of ``context_media`` type) for the views."""

    image: Rect | None
    depth: Rect | None
    context: bytes | None = None
    context_media: str | None = None
    tracker: dict[str, Any] | None = None
    """The live tracker's state before this frame (``Tracker.snapshot``), when it tracked."""
    blobs: dict[str, Any] | None = None
    """The recording's own encodings of the regions (and ``depth_encoding``), reused as they are
    when a replay logs the frame again: decoded, they are the frame's pixels bit for bit."""
    stack: dict[str, Any] | None = None
    """The live stack this frame ran with (``ccs_pose.stack.Stacker.state``), when one was held."""
    lead_in: dict[int, Any] | None = None
    """A clip's first frame: the stack's member frames (``Frame``) by offset, from the clip's lead-in."""


def run_watched(frame: Frame, params: Params, prior: tuple | None = None, stack: Any = None) -> tuple[Any, Reads]:
    """``ccs_pose.run`` on ``frame``, with the regions it read.

    For a frame rebuilt from a recording (``frame.stored``), a run that read outside what the
    recording holds is failed as ``outside_recording`` with the regions in its reason: its
    result came from pixels that were not recorded.
    """
    from .pipeline import run

    image = watch(frame.image)
    depth = None if frame.depth_mm is None else watch(frame.depth_mm)
    seen = with_fields(frame, image=image, depth_mm=depth)  # the same frame, reads noted
    trace = run(seen, params, prior, stack)
    reads = Reads(image.extent.rect, None if depth is None else depth.extent.rect)
    stored = frame.stored
    if stored is not None:
        for what, have, got in (("image", stored.image, reads.image), ("depth", stored.depth, reads.depth)):
            if not contains(have, got):
                trace.fail(OUTSIDE_RECORDING, f"the run read the {what} in {_box(got)}, the recording holds "
                                              f"{_box(have)}", status=OUTSIDE_RECORDING)
                break
    return trace, reads


def _box(r: Rect | None) -> str:
    return "nothing" if r is None else f"({int(r.x1)},{int(r.y1)})-({int(r.x2)},{int(r.y2)})"
