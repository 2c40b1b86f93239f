"""Read a ccs-viz recording back: its Params and version, its raw Frames, its per-frame results.

Reading uses rerun-sdk's own reader (``rerun.chunk.RrdReader``). A ``.rrd`` cut short (a
killed process, a full disk, a power loss) has no footer and ends inside a message; the
reader refuses such a file, so ``_recover`` walks the file's message framing, keeps every
complete message and hands that prefix to the reader. A frame counts as recovered when
both its raw rows (``camera/image`` and ``raw/frame``: metadata, calibration, rectangles,
depth) made it into the file; the others are counted and dropped.

The .rrd framing (rerun 0.41, ``re_log_encoding``): a 12-byte stream header ``RRF2`` +
version + options, then messages of a 16-byte header (kind u64 LE, payload length u64 LE)
and the payload; kind 0 is the end-of-stream message, followed by a 32-byte trailer that
ends in ``RRF2FOOT`` + u32.
"""

from __future__ import annotations

import json
import shutil
import struct
import tempfile
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ccs_pose.frame import Frame, Intrinsics, Rect, Rectangles, Truth
from ccs_pose.params import Params

from . import paths
from .errors import UserError
from .log import depth_from_planes
from .sinks import APPLICATION_ID

FOURCC = b"RRF2"
STREAM_HEADER = 12
MESSAGE_HEADER = 16
CONTENT_KINDS = (1, 2, 3)
"""SetStoreInfo, ArrowMsg, BlueprintActivationCommand (0, end of stream, is never kept)."""

_RAW = (paths.RAW_IMAGE, paths.RAW_FRAME)
_FRAME_TEXT = ("meta", "calibration", "rects")
_FRAME_DEPTH = ("depth_encoding", "depth_width", "depth_height")


@dataclass(frozen=True)
class RecordedFrame:
    """One replayable frame: its position on the ``frame`` timeline and the Frame itself."""

    seq: int
    frame: Frame
    capture_ns: int


@dataclass
class Recording:
    """An opened ccs-viz recording. Use as a context manager (a truncated file needs a temp copy)."""

    path: Path
    properties: dict[str, Any]
    truncated_at: int | None = None
    """File size when the file was cut short; None when complete."""
    incomplete: int = 0
    """Frames seen with some but not all raw inputs (set after iterating ``frames()``)."""
    damage: str | None = None
    """Why reading stopped early inside the complete part of the file, if it did."""
    _readable: Path | None = None
    _tmpdir: str | None = field(default=None, repr=False)

    @property
    def params(self) -> Params:
        try:
            return Params.from_json(self.properties["params"])
        except (KeyError, ValueError, TypeError) as e:
            raise UserError(f"{self.path}: recorded parameters unreadable ({str(e).splitlines()[0]})") from None

    @property
    def version(self) -> str:
        return str(self.properties.get("version", "unknown"))

    @property
    def runtime(self) -> dict[str, Any]:
        """The recording process's libraries and CPU (``ccs_viz.runtime``); {} when not kept."""
        try:
            value = json.loads(str(self.properties.get("runtime", "{}")))
        except json.JSONDecodeError:
            return {}
        return value if isinstance(value, dict) else {}

    def frames(self) -> Iterator[RecordedFrame]:
        """Every complete frame, in ``frame`` order.

        A frame's image and its ``raw/frame`` row can reach the file in different chunks
        (a frame without depth is small and waits in Rerun's batcher), so complete frames
        are held until the frames before them are out; the writer numbers frames 0, 1, 2 ...
        """
        pending: dict[int, dict[str, Any]] = {}
        ready: dict[int, dict[str, Any]] = {}
        self.incomplete = 0
        next_seq = 0
        dropped = self.dropped()  # frames the live loop ran but did not log: no gap to wait at
        for path, seq, value in self._rows(["/" + p for p in _RAW]):
            got = pending.setdefault(seq, {})
            got[path] = value
            if all(p in got for p in _RAW):
                ready[seq] = pending.pop(seq)
            while next_seq in ready or next_seq in dropped:
                if next_seq in ready:
                    yield _frame(next_seq, ready.pop(next_seq), self.path)
                next_seq += 1
        for seq in sorted(ready):  # after a gap (a frame lost mid-file): the rest, in order
            yield _frame(seq, ready.pop(seq), self.path)
        self.incomplete = len(pending)

    def dropped(self) -> set[int]:
        """The frames the live session ran but dropped from its log (``paths.RAW_DROPPED``)."""
        out: set[int] = set()
        for _, _, seqs in self._rows(["/" + paths.RAW_DROPPED]):
            out.update(int(s) for s in seqs)
        return out

    def require_frames(self) -> None:
        """A one-line error unless the file holds raw inputs (a frame's metadata at least)."""
        for _ in self._rows(["/" + paths.RAW_FRAME]):
            return
        raise UserError(f"{self.path}: no raw inputs to replay (no frame was recorded)")

    def results(self) -> dict[int, dict[str, Any]]:
        """The logged ``Trace.to_result()`` of every frame, by ``frame`` sequence."""
        out: dict[int, dict[str, Any]] = {}
        for _, seq, text in self._rows(["/" + paths.RESULT]):
            try:
                out[seq] = json.loads(text)
            except json.JSONDecodeError:
                raise UserError(f"{self.path}: frame {seq} has an unreadable result") from None
        return out

    def _rows(self, content: list[str]) -> Iterator[tuple[str, int, Any]]:
        """(entity path, frame sequence, decoded value) of every data row under ``content``."""
        from rerun.chunk import RrdReader

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            reader = RrdReader(str(self._readable or self.path))
        try:
            for chunk in reader.stream().filter(content=content, is_static=False):
                yield from _decode_chunk(chunk)
        except RuntimeError as e:  # a damaged message past the framing check: keep what came before
            self.damage = f"stopped reading at a damaged message ({str(e).splitlines()[0]})"

    def close(self) -> None:
        if self._tmpdir is not None:
            shutil.rmtree(self._tmpdir, ignore_errors=True)
            self._tmpdir = None

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_recording(path: str | Path) -> Recording:
    """Open and validate a ccs-viz .rrd; a foreign or unusable file is a one-line UserError."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such file")
    with open(path, "rb") as f:
        head = f.read(STREAM_HEADER)
    if head[:4] != FOURCC:
        raise UserError(f"{path}: not a Rerun 0.41 recording (.rrd)")
    rec = Recording(path, {})
    reader = _try_reader(path)
    if reader is None:
        cut = _recover(path)
        if cut is None:
            raise UserError(f"{path}: damaged beyond recovery (no complete message)")
        rec._tmpdir = tempfile.mkdtemp(prefix="ccs-viz-recover-")
        rec._readable = Path(rec._tmpdir) / path.name
        _copy_prefix(path, rec._readable, cut)
        rec.truncated_at = path.stat().st_size
        reader = _try_reader(rec._readable)
        if reader is None:
            rec.close()
            raise UserError(f"{path}: damaged beyond recovery (the Rerun reader refuses its complete part)")
    stores = reader.recordings()
    if not stores:
        rec.close()
        what = "cut short before any frame was written" if rec.truncated_at else "holds no recording"
        raise UserError(f"{path}: {what}")
    if not any(s.application_id == APPLICATION_ID for s in stores):
        rec.close()
        raise UserError(f"{path}: not a ccs-viz recording (application {stores[0].application_id!r})")
    rec.properties = _properties(reader)
    if rec.properties.get("marker") != paths.MARKER:
        rec.close()
        raise UserError(f"{path}: not a ccs-viz recording (no ccs-viz recording properties)")
    fmt = int(rec.properties.get("format", 0))
    if fmt != paths.FORMAT_VERSION:
        rec.close()
        raise UserError(f"{path}: recording format {fmt}, this ccs-viz reads format {paths.FORMAT_VERSION}")
    return rec


def is_complete(path: Path) -> bool:
    """Whether Rerun's reader takes the whole file (not cut short); about 0.2 s for 700 MB."""
    return path.is_file() and _try_reader(path) is not None


def _try_reader(path: Path) -> Any | None:
    from rerun.chunk import RrdReader

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            reader = RrdReader(str(path))
            reader.recordings()  # the reader is lazy: this is where a cut file fails
            return reader
    except RuntimeError:
        return None


def _recover(path: Path) -> int | None:
    """Length of the longest prefix made of whole messages (no end-of-stream), or None."""
    size = path.stat().st_size
    good: int | None = None
    with open(path, "rb") as f:
        off = 0
        while True:
            f.seek(off)
            head = f.read(MESSAGE_HEADER)
            if head[:4] == FOURCC and len(head) >= STREAM_HEADER:
                off += STREAM_HEADER
                continue
            if len(head) < MESSAGE_HEADER:
                break
            kind, length = struct.unpack("<QQ", head)
            end = off + MESSAGE_HEADER + length
            if kind not in CONTENT_KINDS or end > size:
                break  # end-of-stream with a lost trailer, garbage, or a message cut short
            off = end
            good = off
    return good


def _copy_prefix(src: Path, dst: Path, n: int) -> None:
    with open(src, "rb") as fi, open(dst, "wb") as fo:
        left = n
        while left > 0:
            buf = fi.read(min(left, 1 << 22))
            if not buf:
                break
            fo.write(buf)
            left -= len(buf)


def _properties(reader: Any) -> dict[str, Any]:
    """The ``ccs_viz`` recording property's values (strings and numbers)."""
    out: dict[str, Any] = {}
    entity = "/__properties/" + paths.PROPERTY
    for chunk in reader.stream().filter(content=entity):
        rb = chunk.to_record_batch()
        for name in rb.schema.names:
            if name.startswith("rerun.") or name in ("log_time",):
                continue
            cell = rb.column(name)[rb.num_rows - 1].as_py()
            if cell:
                out[name] = cell[0]
    return out


# ----------------------------------------------------------------------------- decoding
def _decode_chunk(chunk: Any) -> Iterator[tuple[str, int, Any]]:
    path = chunk.entity_path.lstrip("/")
    rb = chunk.to_record_batch()
    names = set(rb.schema.names)
    if "frame" not in names:
        return
    seqs = rb.column("frame").to_numpy(zero_copy_only=False)
    if path == paths.RAW_IMAGE:
        if "Image:buffer" not in names or "Image:format" not in names:
            return
        bufs, fmts = rb.column("Image:buffer"), rb.column("Image:format")
        for i, seq in enumerate(seqs):
            b, f = bufs[i], fmts[i].as_py()
            if b.is_valid and len(b) and f:
                yield path, int(seq), (b.values[0].values.to_numpy(zero_copy_only=False), f[0])
        return
    if path == paths.RAW_FRAME:
        yield from _frame_rows(rb, names, seqs)
        return
    if path == paths.RAW_DROPPED:
        if "seqs" in names:
            col = rb.column("seqs")
            for i, seq in enumerate(seqs):
                yield path, int(seq), col[i].as_py() or []
        return
    if path != paths.RESULT or "TextDocument:text" not in names:
        return
    col = rb.column("TextDocument:text")
    for i, seq in enumerate(seqs):
        cell = col[i].as_py()
        if cell:
            yield path, int(seq), cell[0]


def _frame_rows(rb: Any, names: set[str], seqs: np.ndarray) -> Iterator[tuple[str, int, Any]]:
    """raw/frame rows as dicts: the JSON texts, and the depth's planes and size when present."""
    if not set(_FRAME_TEXT) <= names:
        return
    depth = set(_FRAME_DEPTH) <= names
    cols = {k: rb.column(k) for k in names if k in _FRAME_TEXT + _FRAME_DEPTH or k.startswith("depth_plane")}
    for i, seq in enumerate(seqs):
        row: dict[str, Any] = {}
        for k in _FRAME_TEXT + (_FRAME_DEPTH if depth else ()):
            cell = cols[k][i].as_py()
            if cell:
                row[k] = cell[0]
        if not all(k in row for k in _FRAME_TEXT):
            continue
        if depth and "depth_encoding" in row:
            cells = [cols.get(f"depth_plane{k}") for k in range(paths.DEPTH_PLANES.get(row["depth_encoding"], 0))]
            planes = [c[i] for c in cells if c is not None]
            if planes and len(planes) == len(cells) and all(p.is_valid and len(p) for p in planes):
                row["depth_planes"] = [p.values.to_numpy(zero_copy_only=False) for p in planes]
        yield paths.RAW_FRAME, int(seq), row


def _frame(seq: int, got: dict[str, Any], src: Path) -> RecordedFrame:
    """Rebuild the exact Frame from its raw rows."""
    import rerun as rr

    row = got[paths.RAW_FRAME]
    meta = json.loads(row["meta"])
    data, fmt = got[paths.RAW_IMAGE]
    if fmt.get("color_model") != rr.ColorModel.BGR.value or fmt.get("channel_datatype") != rr.ChannelDatatype.U8.value:
        raise UserError(f"{src}: frame {seq}: raw image is not 8-bit BGR")
    image = np.array(data, dtype=np.uint8).reshape(fmt["height"], fmt["width"], 3)
    depth = None
    if meta.get("has_depth"):
        w, h, planes = row.get("depth_width"), row.get("depth_height"), row.get("depth_planes")
        encoding = row.get("depth_encoding")
        if (encoding not in paths.DEPTH_PLANES or planes is None or not isinstance(w, int) or not isinstance(h, int)
                or any(len(p) != w * h for p in planes)):
            raise UserError(f"{src}: frame {seq}: raw depth is not one of {', '.join(paths.DEPTH_PLANES)} of its size")
        depth = depth_from_planes(planes, w, h)
    rects = json.loads(row["rects"])
    truth = meta.get("truth")
    frame = Frame(
        name=meta["name"], image=image, depth_mm=depth,
        intrinsics=Intrinsics.from_json(json.loads(row["calibration"])),
        rects=Rectangles(upper=None if rects["upper"] is None else Rect(*rects["upper"]),
                         lower=None if rects["lower"] is None else Rect(*rects["lower"])),
        index=int(meta["index"]), timestamp_s=meta.get("timestamp_s"),
        truth=None if truth is None else Truth.from_dict(truth))
    return RecordedFrame(seq, frame, int(meta["capture_time_ns"]))


