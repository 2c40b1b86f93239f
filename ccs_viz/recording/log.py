"""Turn one ``Frame`` and its ``Trace`` into Rerun entities: one function per view.

Nothing here recomputes a pipeline stage; everything drawn is read off the Trace.
Whatever a frame does not have (no crop, no pose, no depth) is cleared, so the viewer
never shows the previous frame's stale result next to the current image.
Entity paths come from ``ccs_viz.recording.paths``; units are stated there.
"""

from __future__ import annotations

import functools
import json
import math
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any

import numpy as np

from ccs_pose import __version__
from ccs_pose.frame import Frame, Rect, Rectangles
from ccs_pose.geometry import robot_position
from ccs_pose.model import CIRCLE_IDS, CIRCLES, circle_points_mm
from ccs_pose.params import Params
from ccs_pose.trace import Trace

from ..rerun_internals import arrow_type
from ..runtime import runtime
from . import paths
from .components import clear, fixed, part, parts
from .pointcloud import CloudSettings, socket_cloud

SIZE_COLORS: dict[str, tuple[int, int, int]] = {
    "small": (255, 160, 0), "medium": (60, 220, 90), "large": (70, 150, 255), "xlarge": (230, 70, 230)}
"""Accepted ellipses, coloured by the size class of the circle they were classified as."""
UNCLASSIFIED = (255, 255, 255, 200)
"""Accepted by the fit gates but assigned to no circle."""
REJECTED = (150, 150, 150, 90)
CONTOUR = (0, 255, 255, 70)
RECT_COLORS = {"upper": (255, 220, 0), "lower": (0, 200, 255)}
CENTRE = (255, 60, 60)
REPROJECTED = (60, 255, 60)
OTHER = (255, 255, 255)
"""The second method's (``--also``) ellipses: a colour no size class has."""
TRUTH = (200, 200, 200, 150)
DEPTH_SAMPLE_COLORS = np.array([[255, 255, 255, 110], [0, 220, 255, 110], [255, 40, 40, 200]], np.uint8)
"""The face plane's depth samples: on the face, on the flange, and trimmed by its fit."""
MM = 1e-3
"""Millimetres → metres, the unit of the 3-D view."""
DEFAULT_CLOUD = CloudSettings(voxel_m=0.003)
"""The recorded cloud: Open3D's voxel average at 3 mm, about half the points (and bytes) of
2 mm. Averaged, the cloud shows the face's plane through the depth noise, which is what the
axes are judged against in the 3-D view; ``average=False`` (a sample every 3 mm as it is) costs
0.06 ms a frame against 0.48 but shows the noise, not the surface."""


def capture_ns(frame: Frame, fallback_s: float) -> int:
    """Capture time in ns on the ``capture_time`` timeline (a duration since the stream began).

    Sources stamp frames in seconds since their first frame (``Frame.timestamp_s``); a frame
    without a stamp gets ``fallback_s``, the session's own clock.
    """
    t = frame.timestamp_s if frame.timestamp_s is not None else fallback_s
    return round(t * 1e9)


# ----------------------------------------------------------------------------- session
def log_session(rec: Any, params: Params, *, source: str, note: str = "") -> None:
    """Recording properties (marker, format, version, Params, runtime) and the static scene."""
    import rerun as rr

    rec.send_property(paths.PROPERTY, rr.AnyValues(
        marker=paths.MARKER, format=paths.FORMAT_VERSION, version=__version__,
        params=params.to_json(), source=source, note=note, runtime=json.dumps(runtime())))
    rec.log(paths.WORLD, rr.ViewCoordinates.RDF, static=True)
    series = {**{p: f"{k} (mm)" for k, p in paths.POSITION.items()},
              **{p: f"{k} (°)" for k, p in paths.ROTATION.items()},
              paths.CENTRES_FOUND: "centres found (of 8)", paths.REPROJECTION: "reprojection error (px)"}
    for path, name in series.items():
        rec.log(path, rr.SeriesLines(names=name), rr.SeriesPoints(names=name, marker_sizes=2.0), static=True)
    rec.log(paths.STAGE_MS, rr.SeriesLines(names=list(paths.STAGE_SERIES)), static=True)


def set_time(rec: Any, seq: int, t_ns: int) -> None:
    """Both timelines: the frame sequence and the capture time (ns since the stream began)."""
    rec.set_time("frame", sequence=seq)
    rec.set_time("capture_time", duration=np.timedelta64(t_ns, "ns"))


def log_frame(rec: Any, seq: int, frame: Frame, trace: Trace, t_ns: int,
              cloud: CloudSettings = DEFAULT_CLOUD, raw: str = "region", tracker: dict | None = None,
              encoder: Executor | None = None, stack: dict | None = None) -> None:
    """Everything for one frame: every view of the trace, then the raw inputs (``raw``: one of
    ``RAW_MODES``; ``tracker``: the tracker's state before the frame, ``Tracker.snapshot``).
    ``encoder``: where the raw inputs are encoded (``encode_raw``: JPEG, NumPy, which let
    go of the GIL) while this thread logs the views; None encodes them here first.
    Safe from any thread: it only reads its arguments."""
    set_time(rec, seq, t_ns)
    args = (frame, t_ns, trace, raw, tracker, stack)  # stack: ``Stacker.state``, None without one
    pending = encoder.submit(encode_raw, *args) if encoder is not None else None
    row = encode_raw(*args) if pending is None else None
    log_depth_view(rec, frame)
    log_trace(rec, frame, trace, cloud)
    send_raw(rec, seq, t_ns, row if pending is None else pending.result())


def log_trace(rec: Any, frame: Frame, trace: Trace, cloud: CloudSettings = DEFAULT_CLOUD) -> None:
    log_rects(rec, frame.rects)
    log_stages(rec, trace)
    log_fits(rec, trace)
    log_subrects(rec, trace)
    log_centres(rec, trace)
    log_depth_samples(rec, trace)
    log_camera(rec, frame)
    log_points(rec, frame, trace, cloud)
    log_socket(rec, trace)
    log_truth(rec, frame)
    log_series(rec, trace)
    log_status(rec, trace)
    log_result(rec, trace)


# ----------------------------------------------------------------------------- raw inputs
RAW_MODES = ("region", "full")
"""``region``: the image and depth exactly where the pipeline reads them, the whole image as a
JPEG for the views; ``full``: the whole image and depth exactly (to run another detector later)."""
REPLAY_MARGIN = (0.05, 8)
"""What a recording keeps of the depth around the pipeline's reach (fraction of the region's size,
pixels), so that a replay with other parameters (a pose, so samples, that move) still finds its
pixels. The image needs none: the crops are fixed by the boxes, whatever the parameters."""
CONTEXT_JPEG_QUALITY = 75
CONTEXT_SCALES = {"region": 2, "full": 1}
"""How much smaller than the frame each ``RAW_MODES``' context JPEG is (``paths.CONTEXT``): half
the width and height for ``region`` (a quarter of the pixels to encode: a picture for the
views, the pipeline's pixels being exact in the raw row), the full resolution with ``--raw full``."""
IMAGE_BLOBS = ("image_bgr", "image_png")
"""The image region's forms: its BGR bytes as they are (the file's LZ4 compresses them, at a
fraction of a PNG's CPU), or a PNG (the whole image of ``--raw full``, and the recordings made
before)."""


@dataclass(frozen=True)
class RawRow:
    """A frame's raw inputs, encoded (``encode_raw``) and ready to send (``send_raw``)."""

    values: dict[str, Any]
    """The ``raw/frame`` row: JSON texts, the depth's encoding, the exact regions' blobs."""
    context: bytes
    """The whole image, a JPEG, for the views (``paths.CONTEXT``)."""
    context_scale: int = 1
    """The frame's size over the JPEG's (``CONTEXT_SCALES``): its ``Transform3D`` scale."""


def log_raw(rec: Any, frame: Frame, t_ns: int, trace: Trace | None = None, raw: str = "region",
            tracker: dict | None = None, *, seq: int) -> None:
    """The Frame for replay (``encode_raw``), sent (``send_raw``), and the depth view."""
    send_raw(rec, seq, t_ns, encode_raw(frame, t_ns, trace, raw, tracker))
    log_depth_view(rec, frame)


def encode_raw(frame: Frame, t_ns: int, trace: Trace | None = None, raw: str = "region",
               tracker: dict | None = None, stack: dict | None = None) -> RawRow:
    """The Frame for replay: calibration, rects, meta; the image and depth (exactly) over the
    region the pipeline reads plus ``REPLAY_MARGIN`` (``raw="full"``: all of them); the whole
    image as a JPEG for the views. Touches no recording (any thread may run it).

    A frame rebuilt from a recording (``frame.stored``) is stored as it was recorded, its
    encoded bytes reused: never more than the recording held.
    """
    from ccs_pose.reach import Stored

    stored = frame.stored if isinstance(frame.stored, Stored) else None
    w, h = frame.size
    if stored is not None:
        region_image, region_depth = stored.image, stored.depth
    elif raw == "full":
        region_image = Rect(0, 0, w, h)
        region_depth = None if frame.depth_mm is None else region_image
    else:
        region_image, region_depth = stored_regions(frame, trace)
    blobs = dict(stored.blobs) if stored is not None and stored.blobs else {}
    whole = raw == "full" and stored is None  # the whole frame: the compressed forms, twice smaller there
    if not blobs.keys() & IMAGE_BLOBS and region_image is not None:
        crop = np.ascontiguousarray(_cut(frame.image, region_image))
        blobs["image_png" if whole else "image_bgr"] = encode_png(crop) if whole else crop  # its bytes, as they are
    depth_encoding = blobs.pop("depth_encoding", None)
    if frame.depth_mm is not None and region_depth is not None and "depth_zlib" not in blobs:
        depth_encoding, (blob,) = encode_depth(_cut(frame.depth_mm, region_depth), frame.depth_step_mm, compress=whole)
        blobs["depth_zlib"] = blob
    meta = {"name": frame.name, "index": frame.index, "timestamp_s": frame.timestamp_s,
            "capture_time_ns": t_ns, "has_depth": frame.depth_mm is not None, "width": w, "height": h,
            "depth_step_mm": frame.depth_step_mm, "raw": "full" if raw == "full" and stored is None else "region",
            "image_region": _rect_json(region_image), "depth_region": _rect_json(region_depth),
            "tracker": tracker, "truth": None if frame.truth is None else frame.truth.to_dict()}
    if stack is not None:  # only with a stack held: the meta of every other frame stays as it was
        meta["stack"] = stack
    values: dict[str, Any] = {"meta": json.dumps(meta, default=_json_default),
                              "calibration": json.dumps(frame.intrinsics.to_dict()),
                              "rects": json.dumps(rects_to_json(frame.rects))}
    if depth_encoding is not None:
        values["depth_encoding"] = depth_encoding
    for k, b in blobs.items():
        values[k] = _arrow_bytes(b)
    if stored is not None and stored.context:
        context = stored.context
        scale = max(1, round(w / (jpeg_width(context) or w)))  # a recording's before held it at full size
    else:
        scale = CONTEXT_SCALES.get(raw, 1)
        context = encode_jpeg(context_image(frame.image, scale))
    return RawRow(values, context, scale)


def context_image(img: np.ndarray, scale: int) -> np.ndarray:
    """``img`` at 1/``scale`` of its width and height (pixel areas averaged): the context image as
    it is stored."""
    import cv2

    if scale == 1:
        return img
    h, w = img.shape[:2]
    return cv2.resize(img, (max(1, w // scale), max(1, h // scale)), interpolation=cv2.INTER_AREA)


def jpeg_width(b: bytes) -> int | None:
    """A JPEG's width from its frame header (SOFn), None when it has none: no decoding."""
    at = 2
    while at + 9 <= len(b):
        if b[at] != 0xFF:
            return None
        marker = b[at + 1]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            at += 2
            continue
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            return int.from_bytes(b[at + 7:at + 9], "big")
        at += 2 + int.from_bytes(b[at + 2:at + 4], "big")
    return None


def send_raw(rec: Any, seq: int, t_ns: int, row: RawRow, context: bool = True) -> None:
    """The raw row and the JPEG, to the file at once, each a chunk of its own (``row_time``),
    while the views wait in Rerun's batcher and leave it many frames to a chunk: a file cut
    short (kill -9, power loss) holds every earlier frame's raw inputs whole however short the
    session, and the views do not pay a chunk (its schema, its encoding) per entity and frame.
    The raw row first: a file cut between the two still replays the frame (its regions are exact).
    ``context`` False: the raw row alone (a lead-in frame, which no view shows)."""
    import rerun as rr

    at = row_time(seq, t_ns)
    rec.send_columns(paths.RAW_FRAME, indexes=at,
                     columns=rr.AnyValues.columns(**{k: _arrow(v) for k, v in row.values.items()}))
    if not context:
        return
    rec.send_columns(paths.CONTEXT, indexes=at,
                     columns=[*rr.EncodedImage.columns(blob=_blob_column(row.context), media_type=["image/jpeg"]),
                              *_scale_column(row.context_scale)])


@functools.lru_cache(maxsize=4)
def _scale_column(scale: int) -> tuple[Any, ...]:
    """The one-row ``Transform3D(scale=scale)`` column of the context image (built once): Rerun
    applies a transform between 2-D spaces to an image, so the smaller JPEG covers the whole
    frame in full-image pixels, under the overlays."""
    import rerun as rr

    return tuple(rr.Transform3D.columns(scale=[[float(scale)] * 3]))


def row_time(seq: int, t_ns: int) -> list[Any]:
    """The time columns of one row sent with ``send_columns`` (a chunk of its own, past Rerun's
    batcher: it reaches the sinks at once, in the order sent) at frame ``seq`` and capture time
    ``t_ns``: the timelines ``rec.log`` gives a row (``log_time`` included), so readers see the
    same columns either way."""
    import time

    import rerun as rr

    return [rr.TimeColumn("frame", sequence=[seq]),
            rr.TimeColumn("capture_time", duration=np.array([t_ns], "timedelta64[ns]")),
            rr.TimeColumn("log_time", timestamp=np.array([time.time_ns()], "datetime64[ns]"))]


def log_depth_view(rec: Any, frame: Frame) -> None:
    """The depth at a glance (``depth_preview``), cleared for a frame without depth."""
    if frame.depth_mm is not None:
        rec.log(paths.DEPTH_VIEW, depth_image_u16(depth_preview(frame.depth_mm), 1000.0))
    else:
        rec.log(paths.DEPTH_VIEW, clear(False))


def _blob_column(b: bytes) -> list[np.ndarray]:
    """One Blob cell (an encoded image's bytes) for ``*.columns(blob=...)``."""
    return [np.frombuffer(b, np.uint8)]


def stored_regions(frame: Frame, trace: Trace | None) -> tuple[Rect | None, Rect | None]:
    """The regions of image and depth a recording keeps exactly: what either method (the flange's
    reach included) can read with the trace's parameters, what the run did read
    (``trace.reads``), and ``REPLAY_MARGIN`` around both."""
    from ccs_pose.reach import grow, read_region, union

    w, h = frame.size
    has_depth = frame.depth_mm is not None
    p = trace.params if trace is not None else Params()
    image = depth = None
    for method in ("robust", "thesis"):
        reach = read_region(frame.rects, w, h, _widest(p, method), has_depth)
        image, depth = union(image, reach.image), union(depth, reach.depth)
    reads = trace.reads if trace is not None else None
    if reads is not None:
        image, depth = union(image, reads.image), union(depth, reads.depth)
    fraction, pixels = REPLAY_MARGIN
    return image, (grow(depth, fraction, pixels, w, h) if has_depth else None)


def _widest(p: Params, method: str) -> Params:
    """``p`` for ``method`` with the flange's reach: built (and validated) once per session's
    parameters (a session's are the same object every frame), not every frame."""
    import dataclasses

    key = (id(p), method)
    hit = _WIDEST.get(key)
    if hit is None or hit[0] is not p:
        if len(_WIDEST) >= 8:
            _WIDEST.clear()
        hit = _WIDEST[key] = (p, dataclasses.replace(p, method=method, depth_plane_flange=1))
    return hit[1]


_WIDEST: dict[tuple[int, str], tuple[Params, Params]] = {}


def _cut(a: np.ndarray, r: Rect) -> np.ndarray:
    return a[int(r.y1):int(r.y2), int(r.x1):int(r.x2)]


def _rect_json(r: Rect | None) -> list[int] | None:
    return None if r is None else [int(v) for v in r.as_list()]


def encode_png(a: np.ndarray) -> bytes:
    """Lossless PNG (zlib level 1, Huffman only after PNG's row filters: as small as the default
    strategy on these images at half its time)."""
    import cv2

    flags = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY]
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(a), flags)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def encode_jpeg(img: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, CONTEXT_JPEG_QUALITY])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return buf.tobytes()


def encode_depth(depth: np.ndarray, step_mm: float, compress: bool = False) -> tuple[str, list[bytes]]:
    """The depth region exactly, as one compressed blob.

    Depth in ``step_mm`` steps (``Frame.depth_step_mm``) is stored as the count of steps, up to
    6.5 m at 0.1 mm as uint16, differenced along each row (wrapping: exact): a stereo camera's
    depth changes by a few steps from one pixel to the next, so each difference within ±127 is
    one signed byte and any other the escape byte -128 with the difference itself in a list of
    their own, with a plane that marks NaN and ±inf (``steps-u16d8-raw``). Those bytes are stored
    as they are: Rerun compresses every chunk it writes with LZ4, at a fraction of zlib's CPU
    (zlib was most of the cost of logging a frame) for a somewhat larger file. The recordings made
    before hold the same bytes zlib'd (``steps-u16d8-zlib``) or two-byte differences zlib'd
    (``steps-u16-zlib``), both still read; ``compress`` writes ``steps-u16d8-zlib`` (a whole
    frame, ``--raw full``, where the bytes matter more than the CPU). Counts that uint16 cannot hold (a
    negative depth, beyond 6.5 m) take the two-step ``steps-i32-zlib`` form, and a depth not in
    steps (a frame recorded before the step) the float32's bits the same way.

    Either way the decoder gives back the very same bits: the differences, their running sum,
    the escapes and zlib are lossless by construction (``tests/test_recording_format.py``
    round-trips them), so what is checked here is the one step that may not be, the counts:
    ``decode_depth``'s division of each count must give the very bits of the depth (a -0.0, a
    depth off the steps fail it and take the float's form).
    """
    d = np.ascontiguousarray(depth, dtype=np.float32)
    h, w = d.shape
    finite = np.isfinite(d)
    marks = np.zeros((h, w), np.uint8)
    holes = np.flatnonzero(~finite)  # a few percent of a stereo camera's pixels: looked at alone
    if holes.size:
        v = d.ravel()[holes]
        marks.ravel()[holes] = np.where(np.isnan(v), 1, np.where(v > 0, 2, 3))
    if step_mm > 0 and d.size:
        with np.errstate(invalid="ignore", over="ignore"):
            k = np.rint(d * np.float32(1.0 / step_mm))
        k.ravel()[holes] = 0
        lo, hi = float(k.min()), float(k.max())
        if 0 <= lo and hi <= 65535:
            n = k.astype(np.uint16)
            if _counts_exact(n, d, finite, step_mm):
                form = "zlib" if compress else "raw"
                return f"steps-u16d8-{form}:{step_mm!r}", [_pack_d8(n, marks, compress)]
        elif -(2**31 - 1) < lo and hi < 2**31 - 1:
            n = k.astype(np.int32)
            if _counts_exact(n, d, finite, step_mm):
                return f"steps-i32-zlib:{step_mm!r}", [_pack(n, marks)]
    return "float32-zlib", [_pack(d.view(np.int32), np.zeros((h, w), np.uint8))]


def _counts_exact(n: np.ndarray, d: np.ndarray, finite: np.ndarray, step_mm: float) -> bool:
    """Whether ``decode_depth``'s float of each count is ``d``'s very bits wherever ``d`` is finite."""
    back = n.astype(np.float32)
    np.divide(back, np.float32(1.0 / float(step_mm)), out=back)
    differ = back.view(np.uint32) != d.view(np.uint32)
    differ &= finite
    return not differ.any()


def _row_differences(n: np.ndarray) -> np.ndarray:
    """Each row's first value, then the differences along it, in ``n``'s own integer type (wrapping)."""
    diff = np.empty_like(n)
    diff[:, 0] = n[:, 0]
    np.subtract(n[:, 1:], n[:, :-1], out=diff[:, 1:])
    return diff


def _framed(*parts: bytes) -> bytes:
    """Every part but the last after its length (4 bytes, little-endian), then the last."""
    return b"".join(len(p).to_bytes(4, "little") + p for p in parts[:-1]) + parts[-1]


def _pack(n: np.ndarray, marks: np.ndarray) -> bytes:
    """Each row's differences of ``n`` (its own integer type, wrapping), zlib level 1; then the marks."""
    import zlib

    return _framed(zlib.compress(_row_differences(n).tobytes(), 1), zlib.compress(marks.tobytes(), 1))


ESCAPE = -128
"""``steps-u16d8-zlib``: the byte of a difference beyond ±127, which is in the escapes' list instead."""


def _pack_d8(n: np.ndarray, marks: np.ndarray, compress: bool = False) -> bytes:
    """uint16 counts as one signed byte per row difference (``ESCAPE`` for the others, kept as
    int16 in order); then the marks. Each stream as it is (``steps-u16d8-raw``: the file's LZ4
    compresses it) or, ``compress``, zlib level 1 (``steps-u16d8-zlib``, the recordings before)."""
    import zlib

    diff = _row_differences(n).view(np.int16)
    far = (diff + np.int16(127)).view(np.uint16) > 254  # outside ±127 (wrapping: one pass, not three)
    small = diff.astype(np.int8)
    small[far] = ESCAPE
    parts = (small.tobytes(), diff[far].tobytes(), marks.tobytes())
    return _framed(*(zlib.compress(p, 1) for p in parts) if compress else parts)


def _parts(blob: bytes, count: int) -> list[bytes]:
    """``_framed``'s parts back; a ValueError when the lengths do not fit the blob."""
    out, at = [], 0
    for _ in range(count - 1):
        size = int.from_bytes(blob[at:at + 4], "little")
        if len(blob) < at + 4 + size:
            raise ValueError("depth blob shorter than its parts' lengths")
        out.append(blob[at + 4:at + 4 + size])
        at += 4 + size
    return [*out, blob[at:]]


def _inflate(data: bytes, size: int, what: str) -> bytes:
    """zlib's ``data`` back, which must be ``size`` bytes: never more is inflated (a stranger's
    file may hold a blob that inflates to gigabytes)."""
    import zlib

    z = zlib.decompressobj()
    out = z.decompress(data, size + 1)
    if len(out) != size or not z.eof:
        raise ValueError(f"depth blob's {what} is not the {size} bytes its size needs")
    return out


def _sized(data: bytes, size: int, what: str) -> bytes:
    """A stored part as it is, which must be ``size`` bytes."""
    if len(data) != size:
        raise ValueError(f"depth blob's {what} is not the {size} bytes its size needs")
    return data


def _unpack(blob: bytes, dtype: type, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    values, marks = _parts(blob, 2)
    npx = width * height
    diff = np.frombuffer(_inflate(values, npx * np.dtype(dtype).itemsize, "values"), dtype)
    marks_a = np.frombuffer(_inflate(marks, npx, "marks"), np.uint8)
    return np.cumsum(diff.reshape(height, width), axis=1, dtype=dtype), marks_a.reshape(height, width)


def _unpack_d8(blob: bytes, width: int, height: int, compressed: bool) -> tuple[np.ndarray, np.ndarray]:
    small, far, marks = _parts(blob, 3)
    npx = width * height
    unpack = _inflate if compressed else _sized
    diff = np.frombuffer(unpack(small, npx, "values"), np.int8).astype(np.int16)
    escaped = diff == ESCAPE
    n_far = int(np.count_nonzero(escaped))
    diff[escaped] = np.frombuffer(unpack(far, 2 * n_far, "escapes"), np.int16)
    marks_a = np.frombuffer(unpack(marks, npx, "marks"), np.uint8)
    n = np.cumsum(diff.view(np.uint16).reshape(height, width), axis=1, dtype=np.uint16)
    return n, marks_a.reshape(height, width)


def decode_depth(encoding: str, blobs: list[Any], width: int, height: int) -> np.ndarray:
    """Inverse of ``encode_depth`` (``blobs``: its one blob), for every encoding it ever wrote."""
    kind, _, step = encoding.partition(":")
    if kind in ("steps-u16d8-raw", "steps-u16d8-zlib"):
        n, marks = _unpack_d8(blobs[0], width, height, compressed=kind.endswith("zlib"))
    else:
        dtype = {"steps-u16-zlib": np.uint16, "steps-i32-zlib": np.int32, "float32-zlib": np.int32}.get(kind)
        if dtype is None:
            raise ValueError(f"unknown depth encoding {encoding!r}")
        n, marks = _unpack(blobs[0], dtype, width, height)
        if kind == "float32-zlib":
            return n.view(np.float32)
    out = n.astype(np.float32)
    np.divide(out, np.float32(1.0 / float(step)), out=out)
    if marks.any():
        out[marks == 1], out[marks == 2], out[marks == 3] = np.nan, np.inf, -np.inf
    return out


def _arrow_bytes(b: bytes | np.ndarray) -> Any:
    """One binary AnyValues value (a blob's bytes, or a contiguous array's): stored as it is,
    not parsed, over the object's own memory (``pa.array([b])`` copied it)."""
    import pyarrow as pa

    data = pa.py_buffer(b)
    offsets = pa.py_buffer(np.array([0, data.size], np.int32))
    return pa.Array.from_buffers(pa.binary(), 1, [None, offsets, data])


def depth_image_u16(depth: np.ndarray, meter: float) -> Any:
    """What ``rr.DepthImage(depth, meter=meter)`` logs for (H, W) uint16, without its copy and conversions."""
    import rerun as rr

    return [part(rr.DepthImage, "buffer", _image_buffer(depth, np.uint16)),
            part(rr.DepthImage, "format", _image_format(depth.shape[1], depth.shape[0], None, "U16")),
            *fixed(rr.DepthImage, meter=float(meter))]


def _image_buffer(img: np.ndarray, dtype: type) -> Any:
    """The ImageBuffer component over the array's own bytes."""
    import pyarrow as pa
    from rerun.components import ImageBufferBatch

    flat = np.ascontiguousarray(img, dtype=dtype).reshape(-1).view(np.uint8)
    return pa.ListArray.from_arrays(pa.array([0, flat.size], pa.int32()), _arrow_view(flat),
                                    type=arrow_type(ImageBufferBatch))


@functools.lru_cache(maxsize=32)
def _image_format(width: int, height: int, color_model: str | None, channel_datatype: str) -> Any:
    """The ImageFormat component as its arrow array, built once per size and kind: rerun
    converts a format object afresh on every call (most of what logging a small image
    costs here), and the six stage images of a frame share one size, the raw image and the
    depth view keep theirs all session."""
    import rerun as rr
    from rerun.components import ImageFormatBatch

    fmt = rr.components.ImageFormat(width=width, height=height, color_model=color_model,
                                    channel_datatype=channel_datatype)
    return ImageFormatBatch(fmt).as_arrow_array()


def _arrow(v: Any) -> Any:
    """One AnyValues value as the arrow array rerun would infer (string, int64), built directly:
    rerun's inference tries several parsers per value, every frame."""
    import pyarrow as pa

    if isinstance(v, str):
        return pa.array([v], pa.string())
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        return pa.array([int(v)], pa.int64())
    return v


def _arrow_view(a: np.ndarray) -> Any:
    """A pyarrow array of a's dtype over a's own memory (contiguous, 1-D): Rerun takes it as is
    (no parsing, no copy)."""
    import pyarrow as pa

    return pa.Array.from_buffers(pa.from_numpy_dtype(a.dtype), a.size, [None, pa.py_buffer(a)])


def depth_from_planes(planes: list[np.ndarray], width: int, height: int) -> np.ndarray:
    """Format 2's depth (its float32's two 16-bit halves, or the older recordings' four byte
    planes) as the identical (H, W) float32 array, NaNs included."""
    out = np.empty((height * width, len(planes)), np.dtype(f"u{4 // len(planes)}"))
    for k, p in enumerate(planes):
        out[:, k] = p
    return out.view(np.float32).reshape(height, width)


PREVIEW_STEP = 8
"""The depth view shows every 8th pixel of every 8th row: a picture of where depth is, in a
64th of the pixels."""


def depth_preview(depth_mm: np.ndarray) -> np.ndarray:
    """The depth at 1/``PREVIEW_STEP`` resolution, uint16 millimetres (0 = invalid), for the depth
    view; never read back.

    It is only a picture of where the depth is and where it is missing (the exact depth is
    in the raw row, the metric one in the point cloud), so its bytes are kept few.
    """
    import cv2

    h, w = depth_mm.shape
    half = cv2.resize(depth_mm, (max(1, w // PREVIEW_STEP), max(1, h // PREVIEW_STEP)), interpolation=cv2.INTER_NEAREST)
    np.nan_to_num(half, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
    return np.clip(half, 0.0, 65535.0, out=half).astype(np.uint16)


def rects_to_json(rects: Rectangles) -> dict[str, list[int] | None]:
    """Both boxes separately (a lower box without an upper one must survive the round trip)."""
    return {k: None if r is None else [int(v) for v in r.as_list()]
            for k, r in (("upper", rects.upper), ("lower", rects.lower))}


# ----------------------------------------------------------------------------- 2-D views
def log_rects(rec: Any, rects: Rectangles) -> None:
    import rerun as rr

    boxes = [(name, r) for name, r in (("upper", rects.upper), ("lower", rects.lower)) if r is not None]
    mins = np.array([(r.x1, r.y1) for _, r in boxes], np.float64).reshape(-1, 2)
    half = np.array([(r.width, r.height) for _, r in boxes], np.float64).reshape(-1, 2) / 2
    names = tuple(n for n, _ in boxes)
    rec.log(paths.RECTS, [*parts(rr.Boxes2D, centers=mins + half, half_sizes=half),
                          *fixed(rr.Boxes2D, labels=names, colors=tuple(RECT_COLORS[n] for n in names),
                                 show_labels=False)])  # drawn under each box they would cover the socket's lower half


def log_stages(rec: Any, trace: Trace) -> None:
    """The six crop-sized preprocessing images, as they are (8-bit gray): a crop is a few
    thousand pixels, so a PNG's fixed cost per image is most of what encoding it would cost,
    and the file's LZ4 takes the thresholded and edge images (nearly all one value) to little;
    cleared when the frame never got a crop."""

    for name, path in paths.STAGES.items():
        img = trace.images.get(name)
        rec.log(path, clear(False) if img is None else gray_image(img))


def gray_image(img: np.ndarray) -> Any:
    """What ``rr.Image(img, color_model="L")`` logs for (H, W) uint8, without its copy and conversions."""
    import rerun as rr

    return parts(rr.Image, buffer=_image_buffer(img, np.uint8),
                 format=_image_format(img.shape[1], img.shape[0], "L", "U8"))


def ellipse_polylines(centers: np.ndarray, axes: np.ndarray, angles_deg: np.ndarray, n: int = 48) -> np.ndarray:
    """(K, n + 1, 2) closed polylines of K rotated ellipses (semi-axes, angle of the major axis)."""
    cos_t, sin_t = _unit_circle(n)
    a, b = axes[:, 0:1], axes[:, 1:2]
    th = np.radians(angles_deg)[:, None]
    x, y = a * cos_t, b * sin_t
    u = centers[:, 0:1] + x * np.cos(th) - y * np.sin(th)
    v = centers[:, 1:2] + x * np.sin(th) + y * np.cos(th)
    return np.stack([u, v], axis=2)


@functools.lru_cache(maxsize=4)
def _unit_circle(n: int) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of n + 1 angles from 0 to 2π (the last closes the polyline), computed once."""
    t = np.linspace(0.0, 2.0 * np.pi, n + 1)
    cos_t, sin_t = np.cos(t), np.sin(t)
    cos_t.flags.writeable = sin_t.flags.writeable = False
    return cos_t, sin_t


def strips2d(strips: list[np.ndarray] | np.ndarray, offset: np.ndarray | None = None) -> Any:
    """Polylines as the LineStrip2D arrow column, built in one go (rerun's own path converts strip by strip).

    strips: (N_i, 2) arrays or one (K, N, 2) array, pixels; ``offset`` is subtracted from every point.
    """
    import pyarrow as pa
    from rerun.components import LineStrip2DBatch

    dt = arrow_type(LineStrip2DBatch)
    lens = np.fromiter((len(s) for s in strips), np.int32, len(strips))
    offsets = np.zeros(len(strips) + 1, np.int32)
    np.cumsum(lens, out=offsets[1:])
    flat = (np.concatenate([np.asarray(s).reshape(-1, 2) for s in strips]) if len(strips)
            else np.zeros((0, 2))).astype(np.float32)
    if offset is not None:
        flat -= np.asarray(offset, np.float32)
    inner = pa.FixedSizeListArray.from_arrays(pa.array(flat.reshape(-1)), type=dt.value_type)
    return pa.ListArray.from_arrays(pa.array(offsets), inner, type=dt)


def _origin(trace: Trace) -> np.ndarray:
    """Top-left corner of the crop, to move full-image pixels into crop pixels."""
    c = trace.crop
    return np.zeros(2) if c is None else np.array([c.x1, c.y1], dtype=np.float64)


def log_fits(rec: Any, trace: Trace) -> None:
    """All contours and every fit on the gray crop; accepted ones also on the full image."""
    import rerun as rr

    o = _origin(trace)
    rec.log(paths.CONTOURS, [part(rr.LineStrips2D, "strips", strips2d(trace.contours, o)),
                             *fixed(rr.LineStrips2D, colors=CONTOUR, radii=0.3)])
    circle_of = {i: cid for cid, i in trace.circles.items()}
    drawable = [(i, f) for i, f in enumerate(trace.fits) if _drawable(f, trace.crop)]
    acc = [(i, f) for i, f in drawable if f.accepted]
    rej = [(i, f) for i, f in drawable if not f.accepted]
    rec.log(paths.ACCEPTED, [
        *parts(rr.LineStrips2D, strips=strips2d(_strips(acc), o), labels=[str(circle_of.get(i, "")) for i, _ in acc],
               colors=_colors([SIZE_COLORS[CIRCLES[circle_of[i]].size] if i in circle_of else UNCLASSIFIED
                               for i, _ in acc])),
        *fixed(rr.LineStrips2D, radii=1.0, show_labels=True)])
    rec.log(paths.REJECTED, [
        *parts(rr.LineStrips2D, strips=strips2d(_strips(rej), o), labels=[f.reason or "" for _, f in rej]),
        *fixed(rr.LineStrips2D, colors=REJECTED, radii=0.5, show_labels=False)])
    classified = [(cid, trace.fits[i]) for cid, i in sorted(trace.circles.items())]
    # on the whole image the socket is a few dozen pixels wide: ten labels there hide it (they
    # show on hover; the crop view labels every circle)
    rec.log(paths.IMAGE_ELLIPSES, [
        *parts(rr.LineStrips2D, strips=strips2d(_strips(classified)), labels=[str(c) for c, _ in classified],
               colors=_colors([SIZE_COLORS[CIRCLES[c].size] for c, _ in classified])),
        *fixed(rr.LineStrips2D, radii=1.5, show_labels=False)])


def _colors(colors: list[tuple[int, ...]]) -> np.ndarray:
    """Colours (RGB or RGBA tuples) as the packed 0xRRGGBBAA uint32 Rerun stores, built in one go."""
    rgba = np.full((len(colors), 4), 255, np.uint32)
    for k, c in enumerate(colors):
        rgba[k, :len(c)] = c
    return (rgba[:, 0] << 24) | (rgba[:, 1] << 16) | (rgba[:, 2] << 8) | rgba[:, 3]


def _drawable(fit: Any, crop: Rect | None) -> bool:
    """A fit with a shape, not absurdly larger than the crop (a degenerate conic's huge
    axes would zoom the view out until the crop vanishes); such fits stay in the result."""
    if fit.center is None or fit.axes is None or not all(map(math.isfinite, (*fit.center, *fit.axes))):
        return False
    if crop is None:
        return True
    return max(fit.axes) <= max(crop.width, crop.height)


def _strips(fits: list[tuple[Any, Any]]) -> np.ndarray:
    if not fits:
        return np.zeros((0, 49, 2))
    return ellipse_polylines(np.array([f.center for _, f in fits], np.float64),
                             np.array([f.axes for _, f in fits], np.float64),
                             np.array([f.angle_deg or 0.0 for _, f in fits], np.float64))


def log_subrects(rec: Any, trace: Trace) -> None:
    import rerun as rr

    o = _origin(trace)
    items = sorted(trace.subrects.items())
    mins = np.array([(r.x1 - o[0], r.y1 - o[1]) for _, r in items], np.float64).reshape(-1, 2)
    half = np.array([(r.width, r.height) for _, r in items], np.float64).reshape(-1, 2) / 2
    rec.log(paths.SUBRECTS, [*parts(rr.Boxes2D, centers=mins + half, half_sizes=half, labels=[n for n, _ in items]),
                             *fixed(rr.Boxes2D, colors=(255, 255, 255, 120), radii=0.5, show_labels=False)])


def log_centres(rec: Any, trace: Trace) -> None:
    """PnP's image points (labelled with the centre index) and their reprojection."""
    import rerun as rr

    o = _origin(trace)
    pts = np.asarray(trace.image_points, np.float64).reshape(-1, 2)
    labels = [f"c{k}" for k in trace.centre_ids]
    rec.log(paths.CENTRES, [*parts(rr.Points2D, positions=pts - o, labels=labels),
                            *fixed(rr.Points2D, colors=CENTRE, radii=1.5, show_labels=False)])
    rep = np.asarray(trace.reprojected, np.float64).reshape(-1, 2)
    if not trace.ok:
        rep = np.zeros((0, 2))
    rec.log(paths.REPROJECTED, [part(rr.Points2D, "positions", rep - o),
                                *fixed(rr.Points2D, colors=REPROJECTED, radii=1.5)])
    rec.log(paths.IMAGE_REPROJECTED, [part(rr.Points2D, "positions", rep),
                                      *fixed(rr.Points2D, colors=REPROJECTED, radii=2.5)])


def log_depth_samples(rec: Any, trace: Trace) -> None:
    """Where the face plane read the depth (white: face, cyan: flange, red: trimmed): a tilt that
    is off shows here as samples that fell off the face or the flange."""
    import rerun as rr

    s = trace.depth_samples
    if s is None or len(s) == 0:
        rec.log(paths.IMAGE_DEPTH_SAMPLES, [part(rr.Points2D, "positions", np.zeros((0, 2), np.float32))])
        return
    kind = np.where(s[:, 3] == 1, s[:, 2], 2)
    rec.log(paths.IMAGE_DEPTH_SAMPLES, [*parts(rr.Points2D, positions=s[:, :2].astype(np.float32),
                                               colors=DEPTH_SAMPLE_COLORS[kind]), *fixed(rr.Points2D, radii=1.0)])


# ----------------------------------------------------------------------------- 3-D views
def log_camera(rec: Any, frame: Frame) -> None:

    w, h = frame.size
    K = np.asarray(frame.intrinsics.K, np.float64)
    rec.log(paths.CAMERA, _pinhole(tuple(K.T.ravel().tolist()), w, h))


@functools.lru_cache(maxsize=8)
def _pinhole(k_columns: tuple[float, ...], w: int, h: int) -> tuple[Any, ...]:
    """What ``rr.Pinhole(image_from_camera=K, resolution=[w, h], image_plane_distance=0.05)`` logs
    (``k_columns``: K column by column, Rerun's order); a session's camera keeps its intrinsics."""
    import rerun as rr

    K = np.array(k_columns, np.float64).reshape(3, 3).T
    return tuple(rr.Pinhole(image_from_camera=K, resolution=[w, h], image_plane_distance=0.05).as_component_batches())


def log_points(rec: Any, frame: Frame, trace: Trace, settings: CloudSettings) -> None:
    import rerun as rr

    crop = trace.crop or _union(frame.rects)
    if frame.depth_mm is None or crop is None:
        rec.log(paths.POINTS, clear(False))
        return
    pts, cols = socket_cloud(frame.depth_mm, frame.image, frame.intrinsics, crop, trace.z_mean_mm, settings)
    rec.log(paths.POINTS, [*parts(rr.Points3D, positions=pts, colors=cols),
                           *fixed(rr.Points3D, radii=0.6 * settings.voxel_m)])


def _union(rects: Rectangles) -> Rect | None:
    rs = [r for r in (rects.upper, rects.lower) if r is not None and not r.is_inverted]
    if not rs:
        return None
    return Rect(min(r.x1 for r in rs), min(r.y1 for r in rs), max(r.x2 for r in rs), max(r.y2 for r in rs))


@functools.lru_cache(maxsize=3)
def _model(kind: str = "estimate") -> tuple[Any, ...]:
    """The ten rims in the socket frame, metres, closed: built once (its component batches),
    logged under each pose. kind: "estimate" (coloured by size), "truth" (grey) or "other" (the
    second method's, white)."""
    return tuple(_model_archetype(kind).as_component_batches())


def _model_archetype(kind: str) -> Any:
    import rerun as rr

    strips = []
    for cid in CIRCLE_IDS:
        p = circle_points_mm(cid, 48) * MM
        strips.append(np.vstack([p, p[:1]]))
    if kind != "estimate":
        return rr.LineStrips3D(strips, colors=TRUTH if kind == "truth" else OTHER, radii=0.0003)
    return rr.LineStrips3D(strips, labels=[str(c) for c in CIRCLE_IDS],  # on hover: ten labels cover the socket
                           colors=[SIZE_COLORS[CIRCLES[c].size] for c in CIRCLE_IDS], radii=0.0006, show_labels=False)


def pose_transform(t_mm: Any, R: Any) -> Any:
    """A pose (rotation ``R``, translation in mm: child frame → parent frame) as the 3-D view's
    ``Transform3D``, in metres."""
    import rerun as rr

    return rr.Transform3D(translation=np.asarray(t_mm, np.float64) * MM, mat3x3=np.asarray(R, np.float64))


def pose_parts(t_mm: Any, R: Any) -> list[Any]:
    """What ``pose_transform`` logs, built directly (``components``)."""
    import rerun as rr

    return parts(rr.Transform3D, translation=np.asarray(t_mm, np.float64) * MM, mat3x3=np.asarray(R, np.float64))


def log_socket(rec: Any, trace: Trace) -> None:
    """PnP pose as Transform3D (socket → camera), the model's rims and the socket's axes."""
    import rerun as rr

    if not trace.ok or trace.pose is None:
        rec.log(paths.SOCKET, clear(True))
        return
    rec.log(paths.SOCKET, [*pose_parts(trace.pose.t_mm, trace.pose.R), *fixed(rr.TransformAxes3D, axis_length=0.03)])
    rec.log(paths.SOCKET_MODEL, _model("estimate"))


def log_truth(rec: Any, frame: Frame) -> None:
    """The simulator's ground-truth pose, dimmed, to compare with the estimate."""
    if frame.truth is None:
        rec.log(paths.TRUTH, clear(True))
        return
    rec.log(paths.TRUTH, pose_parts(frame.truth.t_mm, frame.truth.R))
    rec.log(paths.TRUTH_MODEL, _model("truth"))


# ----------------------------------------------------------------------------- series and text
def log_series(rec: Any, trace: Trace) -> None:
    """Pose (robot frame), centres found, reprojection error, per-stage milliseconds."""

    rec.log(paths.CENTRES_FOUND, scalar(trace.n_points))
    if trace.ok and trace.pose is not None:
        robot = trace.pose.robot
        for k, path in {**paths.POSITION, **paths.ROTATION}.items():
            rec.log(path, scalar(robot[k]))
        rec.log(paths.REPROJECTION, scalar(trace.pose.reprojection_px))
    if trace.timings_ms:
        rec.log(paths.STAGE_MS, stage_scalars(rec, trace.timings_ms))


_STAGE_AT = {stage: k for k, stage in enumerate(paths.STAGE_SERIES)}


def stage_scalars(rec: Any, timings_ms: dict[str, float]) -> list[Any]:
    """The stages' milliseconds and their total as one ``Scalars`` row of ``paths.STAGE_SERIES``
    (NaN: the stage did not run; one call instead of one per stage); a stage not in it is logged
    on its own entity here."""
    import rerun as rr

    row = np.full(len(paths.STAGE_SERIES), np.nan)
    for stage, ms in timings_ms.items():
        k = _STAGE_AT.get(stage)
        if k is None:
            rec.log(paths.stage_ms(stage), scalar(ms))
        else:
            row[k] = ms
    row[-1] = sum(timings_ms.values())
    return [part(rr.Scalars, "scalars", row)]


def scalar(v: Any) -> list[Any]:
    """What ``rr.Scalars(float(v))`` logs."""
    import rerun as rr

    return [part(rr.Scalars, "scalars", float(v))]


def status_line(trace: Trace) -> str:
    if trace.ok and trace.pose is not None:
        r = trace.pose.robot
        return (f"{trace.frame}: ok, {trace.n_points} centres, reprojection {trace.pose.reprojection_px:.2f} px, "
                f"x {r['x']:.1f} y {r['y']:.1f} z {r['z']:.1f} mm")
    code = f" ({trace.failure})" if trace.failure else ""
    return f"{trace.frame}: {trace.status}{code}: {trace.reason or 'no reason given'}"


def log_status(rec: Any, trace: Trace) -> None:
    import rerun as rr

    level = {"ok": rr.TextLogLevel.INFO, "error": rr.TextLogLevel.ERROR}.get(trace.status, rr.TextLogLevel.WARN)
    rec.log(paths.STATUS_LOG, parts(rr.TextLog, text=status_line(trace), level=level))


def log_source_error(rec: Any, name: str, reason: str) -> None:
    """A frame the source could not deliver (it is skipped; the session goes on)."""
    import rerun as rr

    rec.log(paths.STATUS_LOG, rr.TextLog(f"{name}: skipped by the source: {reason}", level=rr.TextLogLevel.ERROR))


def log_result(rec: Any, trace: Trace) -> None:
    """The per-frame result contract as JSON (what ``ccs-viz compare`` reads back), and the
    method's notes on how it got there."""

    rec.log(paths.RESULT, text_document(readable_json(trace.to_result())))
    rec.log(paths.NOTES, text_document(readable_json(trace.notes)))


def text_document(text: str) -> list[Any]:
    """What ``rr.TextDocument(text, media_type=rr.MediaType.TEXT)`` logs."""
    import rerun as rr

    return [part(rr.TextDocument, "text", text), *fixed(rr.TextDocument, media_type=rr.MediaType.TEXT)]


def readable_json(d: dict[str, Any]) -> str:
    """JSON laid out for reading in the viewer: a line per entry, and a line per entry of a
    nested mapping (a circle, a note); lists and deeper levels stay on their line.

    ``json.dumps(indent=...)`` puts every number on a line of its own and runs in pure
    Python; here each line is one call of the C encoder. Any JSON reader gets the same values back.
    """
    dumps = _ENCODER.encode

    def entry(k: Any, v: Any, pad: str) -> str:
        return f"{pad}{dumps(str(k))}: {dumps(v)}"

    lines = []
    for k, v in d.items():
        if isinstance(v, dict) and v and all(isinstance(k2, (str, int)) for k2 in v):
            inner = ",\n".join(entry(k2, v2, "  ") for k2, v2 in v.items())
            lines.append(f" {dumps(str(k))}: {{\n{inner}\n }}")
        else:
            lines.append(entry(k, v, " "))
    return "{\n" + ",\n".join(lines) + "\n}"


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, float) and math.isnan(o):
        return None
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


_ENCODER = json.JSONEncoder(default=_json_default)
"""``json.dumps(v, default=_json_default)`` without a new encoder per call (``readable_json``
calls it for every line)."""


# ----------------------------------------------------------------------------- tracking and a second method
def log_track(rec: Any, state: Any) -> None:
    """The tracker's smoothed pose and its 1-σ uncertainty (``ccs_pose.track.TrackState``)."""
    import rerun as rr

    if state is None or state.R is None:
        rec.log(paths.TRACK, clear(True))
        return
    rec.log(paths.TRACK, [*pose_parts(state.t_mm, state.R), *fixed(rr.TransformAxes3D, axis_length=0.02)])
    for k, path in paths.TRACKED.items():
        rec.log(path, scalar(state.robot[k]))
    for k, v in robot_position(state.sigma_t_mm).items():
        rec.log(paths.TRACK_SIGMA[k], scalar(v))


def log_other(rec: Any, trace: Trace) -> None:
    """A second method's result on the same frame: its ellipses, its pose, its series and status."""
    import rerun as rr

    fits = [(trace.fits[i], cid) for cid, i in sorted(trace.circles.items())]
    if fits:
        f = np.array([x.center for x, _ in fits], float)
        ax = np.array([x.axes for x, _ in fits], float)
        ang = np.array([x.angle_deg for x, _ in fits], float)
        rec.log(paths.IMAGE_OTHER, [
            *parts(rr.LineStrips2D, strips=strips2d(ellipse_polylines(f, ax, ang)),
                   labels=[f"{trace.params.method} {c}" for _, c in fits]),
            *fixed(rr.LineStrips2D, colors=OTHER, radii=0.5, show_labels=False)])
    else:
        rec.log(paths.IMAGE_OTHER, clear(True))
    rec.log(paths.OTHER_SERIES["centres"], scalar(trace.n_points))
    if trace.ok and trace.pose is not None:
        p = trace.pose
        rec.log(paths.OTHER, [*pose_parts(p.t_mm, p.R), *fixed(rr.TransformAxes3D, axis_length=0.015)])
        rec.log(paths.OTHER_MODEL, _model("other"))
        for k in ("x", "y", "z", "roll", "pitch", "yaw"):
            rec.log(paths.OTHER_SERIES[k], scalar(p.robot[k]))
    else:
        rec.log(paths.OTHER, clear(True))
    rec.log(paths.STATUS_LOG, parts(rr.TextLog, text=f"[{trace.params.method}] {status_line(trace)}",
                                    level=rr.TextLogLevel.DEBUG))
    rec.log(paths.RESULT_OTHER, text_document(readable_json(trace.to_result())))
