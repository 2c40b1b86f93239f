"""Read a ccs-viz recording back: its Params and version, its raw Frames, its per-frame results.

Reading uses rerun-sdk's own reader (``rerun.chunk.RrdReader``). A ``.rrd`` cut short (a
killed process, a full disk, a power loss) has no footer and ends inside a message; the
reader refuses such a file, so ``rerun_internals.complete_prefix`` walks the file's message framing, keeps every
complete message and hands that prefix to the reader. A frame counts as recovered when
its raw rows made it into the file: ``raw/frame`` (metadata, calibration, rectangles, the
exact image and depth regions) and, in format 2, ``camera/image`` (the whole lossless image;
format 3's is a JPEG for the views, taken when it is there); the others are counted and dropped.

A recording is a stranger's file: reading it runs nothing and unpickles nothing (Arrow data
through Rerun's reader, JSON texts), every message length is checked against
``ccs_pose.limits`` before the reader sees the file, every error of the reader (a flipped bit
shows as "lz4 error", "Arrow IPC deserialization error") ends reading at the damage with
what came before kept, and every value taken from the file (parameters, format, runtime,
frame numbers, a frame's fields) is validated with a one-line message.

The file framing walked here, and the other parts of Rerun this relies on without Rerun
promising them, are in ``ccs_viz.rerun_internals``.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import warnings
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ccs_pose import limits
from ccs_pose.frame import Frame, Intrinsics, Rect, Rectangles, Truth
from ccs_pose.params import Params

from ..errors import UserError
from ..recording import paths
from ..recording.log import decode_depth, depth_from_planes
from ..rerun_internals import (
    ENCODED_IMAGE_BLOB,
    IMAGE_BUFFER,
    IMAGE_FORMAT,
    MESSAGE_HEADER,
    STREAM_HEADER,
    TEXT_DOCUMENT_TEXT,
    MessageHeaders,
    complete_prefix,
    is_panic,
    is_rrd,
)

_BAD_VALUE = (ValueError, TypeError, KeyError, IndexError, AttributeError, OverflowError, RecursionError)
"""What rebuilding a frame from a file's values can raise (a JSON text that is not an object, a
missing key, a size that does not match its data): that frame is skipped with its reason."""

_RUNTIME_VALUE = 200
"""Longest runtime entry (a library's version, a CPU's name) kept from a recording, characters."""

_RAW = (paths.RAW_IMAGE, paths.RAW_FRAME)
_FRAME_TEXT = ("meta", "calibration", "rects")
_FRAME_DEPTH = ("depth_encoding", "depth_width", "depth_height")
_FRAME_BLOBS = ("image_bgr", "image_png", "depth_zlib")
"""Format 3: the exact regions (the image its BGR bytes or, before, a PNG; the depth
``log.encode_depth``'s blob)."""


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
    skipped: list[str] = field(default_factory=list)
    """Frames whose recorded values could not be rebuilt into a Frame, each with its reason."""
    _readable: Path | None = None
    _rows_file: Path | None = None
    """Only the messages of the rows a replay reads (``rows_index``), when the vet found them."""
    _results_text: dict[int, str] | None = field(default=None, repr=False)
    """The results text by frame, kept by the last ``frames()`` pass that reached the end."""
    _tmpdir: str | None = field(default=None, repr=False)

    @property
    def params(self) -> Params:
        try:
            return Params.from_recorded(self.properties["params"])
        except (KeyError, ValueError, TypeError) as e:
            raise UserError(f"{self.path}: recorded parameters unreadable ({str(e).splitlines()[0]})") from None

    @property
    def version(self) -> str:
        return str(self.properties.get("version", "unknown"))[:40]

    @property
    def runtime(self) -> dict[str, Any]:
        """The recording process's libraries and CPU (``ccs_viz.runtime``); {} when not kept."""
        try:
            value = json.loads(str(self.properties.get("runtime", "{}")))
        except (json.JSONDecodeError, RecursionError):
            return {}
        if not isinstance(value, dict):
            return {}
        # only short names and scalar values: a runtime block that lies cannot flood the terminal
        return {str(k)[:40]: v for k, v in value.items()
                if isinstance(v, (str, int, float)) and not isinstance(v, bool) and len(str(v)) <= _RUNTIME_VALUE}

    def frames(self) -> Iterator[RecordedFrame]:
        """Every complete frame, in ``frame`` order, rebuilt ahead of the caller on a thread.

        One pass over the file (``_frames_pass``) reads the raw rows, the dropped frames and
        the logged results together (``results()`` then reads nothing); the PNG and zlib
        decoding of the next frames, which release the GIL, run while the caller's pipeline
        works on this one (``ccs_viz.reading.prefetch``).
        """
        from .prefetch import prefetched

        return prefetched(self._frames_pass())

    def _frames_pass(self) -> Iterator[RecordedFrame]:
        """``frames()`` in the caller's thread.

        A frame's image and its ``raw/frame`` row can reach the file in different chunks
        (a frame without depth is small and waits in Rerun's batcher), so complete frames
        are held until the frames before them are out; the writer numbers frames 0, 1, 2 ...
        A frame the live loop ran but did not log is named in a ``raw/dropped`` row at the
        next logged frame: no gap to wait at from then on.
        """
        pending: dict[int, dict[str, Any]] = {}
        ready: dict[int, dict[str, Any]] = {}
        results: dict[int, str] = {}
        dropped: set[int] = set()
        self.incomplete = 0
        self.skipped = []
        self._results_text = None
        next_seq = 0
        content = ["/" + p for p in (*_RAW, paths.RAW_DROPPED, paths.RESULT)]
        for path, seq, value in self._rows(content):
            if path == paths.RESULT:
                results[seq] = value
                continue
            if path == paths.RAW_DROPPED:
                dropped.update(int(s) for s in value)
            else:
                got = pending.setdefault(seq, {})
                got[path] = value
                if all(p in got for p in _RAW):
                    ready[seq] = pending.pop(seq)
            if len(ready) > _HELD_FRAMES:  # a frame lost mid-file: do not hold the rest of the file in memory
                next_seq = min(ready)
            while next_seq in ready or next_seq in dropped:
                if next_seq in ready:
                    yield from self._rebuilt(next_seq, ready.pop(next_seq))
                next_seq += 1
        for seq in [s for s, got in pending.items() if _regions_only(got)]:
            ready[seq] = pending.pop(seq)  # format 3 replays without its context JPEG (a file cut short)
        for seq in sorted(ready):  # after a gap (a frame lost mid-file): the rest, in order
            yield from self._rebuilt(seq, ready.pop(seq))
        self.incomplete = len(pending)
        self._results_text = results

    def _rebuilt(self, seq: int, got: dict[str, Any]) -> Iterator[RecordedFrame]:
        """The frame, or nothing (its reason in ``skipped``) when its recorded values do not make one."""
        try:
            rf = _frame(seq, got, self.path)
            limits.check_image_size(rf.frame.size[0], rf.frame.size[1], f"frame {seq}'s image")
            yield rf
        except limits.LimitError as e:
            self.skipped.append(f"{self.path}: {e}")
        except UserError as e:
            self.skipped.append(str(e))
        except _BAD_VALUE as e:
            self.skipped.append(f"{self.path}: frame {seq}: recorded values do not make a frame "
                                f"({type(e).__name__}: {' '.join(str(e).split())[:120]})")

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
        """The logged ``Trace.to_result()`` of every frame, by ``frame`` sequence (kept by a
        finished ``frames()`` pass, else read)."""
        out: dict[int, dict[str, Any]] = {}
        rows = (((paths.RESULT, seq, text) for seq, text in self._results_text.items())
                if self._results_text is not None else self._rows(["/" + paths.RESULT]))
        for _, seq, text in rows:
            try:
                out[seq] = json.loads(text)
            except json.JSONDecodeError:
                raise UserError(f"{self.path}: frame {seq} has an unreadable result") from None
        return out

    def _rows(self, content: list[str]) -> Iterator[tuple[str, int, Any]]:
        """(entity path, frame sequence, decoded value) of every data row under ``content``."""
        from rerun.chunk import RrdReader

        from .rows_index import ROW_ENTITIES

        small = self._rows_file is not None and set(content) <= ROW_ENTITIES
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                reader = RrdReader(str(self._rows_file if small else self._readable or self.path))
            for chunk in _chunks(reader).filter(content=content, is_static=False):
                for path, seq, value in _decode_chunk(chunk):
                    limits.check_frame_seq(seq, str(self.path))
                    yield path, seq, value
        except limits.LimitError as e:
            self.damage = f"stopped reading: {e}"
        except Exception as e:  # noqa: BLE001 - a damaged message past the framing check: keep what came before
            self.damage = f"stopped reading at a damaged message ({_reader_error(e)})"
        except BaseException as e:  # pyo3's PanicException (a panic in Rerun's reader) is a BaseException
            if not is_panic(e):
                raise
            self.damage = f"stopped reading at a damaged message (Rerun's reader panicked: {_reader_error(e)})"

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
    if not is_rrd(head):
        raise UserError(f"{path}: not a Rerun 0.41 recording (.rrd)")
    messages = _check_message_sizes(path)
    rec = Recording(path, {})
    try:
        return _open_checked(path, rec, messages)
    except UserError:
        rec.close()
        raise
    except Exception as e:  # noqa: BLE001 - whatever else Rerun's reader raises on a damaged file
        rec.close()
        raise UserError(f"{path}: unreadable recording ({_reader_error(e)})") from None
    except BaseException as e:
        rec.close()
        if not is_panic(e):
            raise
        raise UserError(f"{path}: unreadable recording (Rerun's reader panicked: {_reader_error(e)})") from None


def _open_checked(path: Path, rec: Recording, messages: set[tuple[int, int]]) -> Recording:
    from .rrd_vet import copy_prefix, vet

    # Rerun's reader aborts on some damage; $CCS_VIZ_RRD_VET=0 only for `bench fuzz rrd`, which
    # fuzzes the reading below and counts each abort
    vetted = vet(path) if os.environ.get("CCS_VIZ_RRD_VET") != "0" else None
    safe = None if vetted is None else vetted.safe
    if safe is not None:
        if safe <= STREAM_HEADER:
            raise UserError(f"{path}: damaged beyond recovery (Rerun's reader crashes on its first message)")
        rec._tmpdir = tempfile.mkdtemp(prefix="ccs-viz-recover-")
        rec._readable = Path(rec._tmpdir) / path.name
        copy_prefix(path, rec._readable, safe)
        rec.damage = f"stopped reading at byte {safe}: a damaged message there crashes Rerun's reader"
        path_read = rec._readable
    else:
        path_read = path
    reader = _try_reader(path_read)
    if reader is None:
        cut = complete_prefix(path_read)
        if cut is None:
            raise UserError(f"{path}: damaged beyond recovery (no complete message)")
        rec._tmpdir = rec._tmpdir or tempfile.mkdtemp(prefix="ccs-viz-recover-")
        recovered = Path(rec._tmpdir) / ("recovered-" + path.name)
        copy_prefix(path_read, recovered, cut)
        rec._readable = recovered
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
    if not any(s.application_id == paths.APPLICATION_ID for s in stores):
        rec.close()
        raise UserError(f"{path}: not a ccs-viz recording (application {stores[0].application_id!r})")
    footer = _has_footer(reader)
    # the vetting child read the properties from these very bytes on its way; a file with Rerun's
    # footer is read through its manifest (its chunks in another order), so read as before
    said = None if vetted is None or footer else vetted.properties
    rec.properties = dict(said) if said is not None else _properties(reader)
    # the rows' spans must be whole messages of this file (a remembered verdict is a file of the cache's)
    if vetted is not None and vetted.rows is not None and not footer and set(vetted.rows) <= messages:
        from .rows_index import write_rows_file

        rec._tmpdir = rec._tmpdir or tempfile.mkdtemp(prefix="ccs-viz-recover-")
        rec._rows_file = Path(rec._tmpdir) / ("rows-" + path.name)
        write_rows_file(path, rec._rows_file, vetted.rows)
    if rec.truncated_at is None and not footer and not rec.properties.get("closed"):
        rec.truncated_at = path.stat().st_size  # cut between two messages: whole messages, no end
    if rec.properties.get("marker") != paths.MARKER:
        rec.close()
        raise UserError(f"{path}: not a ccs-viz recording (no ccs-viz recording properties)")
    fmt = rec.properties.get("format", 0)
    if not isinstance(fmt, int) or fmt not in paths.READ_FORMATS:
        rec.close()
        fmt = fmt if isinstance(fmt, int) else repr(fmt)[:20]
        raise UserError(f"{path}: recording format {fmt}, this ccs-viz reads formats "
                        f"{', '.join(map(str, paths.READ_FORMATS))}")
    rec.params  # noqa: B018 - validated now (a one-line UserError), not halfway through a replay
    return rec


_HELD_FRAMES = 64
"""Complete frames ``frames()`` holds back waiting for a lost earlier one before it gives up on it."""


def _check_message_sizes(path: Path) -> set[tuple[int, int]]:
    """Refuse a file whose framing declares a message over ``limits.MAX_RRD_MESSAGE_BYTES``; the
    (offset, length) of every message walked.

    Walks the message headers only (seeks, no reads of payloads), before Rerun's reader
    would allocate what a header asks for. Framing that stops making sense (a cut file,
    garbage) ends the walk: the recovery and the reader deal with that part.
    """
    seen: set[tuple[int, int]] = set()
    with open(path, "rb") as f:
        for off, _, length in MessageHeaders(f):
            if length > limits.MAX_RRD_MESSAGE_BYTES:
                raise UserError(f"{path}: a message at byte {off} declares {length} bytes, over the "
                                f"{limits.MAX_RRD_MESSAGE_BYTES >> 20} MB ccs-viz reads")
            seen.add((off, MESSAGE_HEADER + length))
    return seen


def _reader_error(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return (text[:160] or type(e).__name__)


def is_complete(path: Path) -> bool:
    """Whether the file is whole: Rerun's reader takes it, and it has Rerun's footer (older
    recordings) or the session's closing property (``paths.END_PROPERTY``): a footer-less file
    cut between two messages reads without an error."""
    if not path.is_file():
        return False
    reader = _try_reader(path)
    return reader is not None and (_has_footer(reader) or bool(_properties(reader).get("closed")))


def _has_footer(reader: Any) -> bool:
    try:
        reader.store()
    except RuntimeError:
        return False
    return True


def _chunks(reader: Any) -> Any:
    """The file's chunks, through its manifest when it has one (a complete file): only the
    chunks a filter keeps are then read (the raw rows of a replay: a third of the time of
    streaming the whole file); a file cut short has no manifest and is streamed."""
    try:
        return reader.store().stream()
    except RuntimeError:
        return reader.stream()


def _try_reader(path: Path) -> Any | None:
    from rerun.chunk import RrdReader

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            reader = RrdReader(str(path))
            reader.recordings()  # the reader is lazy: this is where a cut file fails
            return reader
    except Exception:  # noqa: BLE001 - RuntimeError for a cut file; a damaged one can raise others
        return None
    except BaseException as e:
        if not is_panic(e):
            raise
        return None




def _properties(reader: Any) -> dict[str, Any]:
    """The ``ccs_viz`` recording property's values (strings and numbers), and ``closed``."""
    from .rrd_vet import PROPERTY_ENTITIES, read_property

    out: dict[str, Any] = {}
    try:
        for chunk in _chunks(reader).filter(content=list(PROPERTY_ENTITIES)):
            read_property(chunk.entity_path, chunk.to_record_batch, out)
    except Exception:  # noqa: BLE001 - a damaged message further on: the properties before it stand
        pass  # (reading the frames stops at the same message and says so)
    except BaseException as e:
        if not is_panic(e):
            raise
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
        if ENCODED_IMAGE_BLOB in names:  # format 3: the context JPEG
            blobs = rb.column(ENCODED_IMAGE_BLOB)
            for i, seq in enumerate(seqs):
                cell = blobs[i]
                if cell.is_valid and len(cell):  # a list<uint8> cell: its bytes without a Python list
                    yield path, int(seq), cell.values[0].values.to_numpy(zero_copy_only=False).tobytes()
            return
        if IMAGE_BUFFER not in names or IMAGE_FORMAT not in names:
            return
        bufs, fmts = rb.column(IMAGE_BUFFER), rb.column(IMAGE_FORMAT)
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
    if path != paths.RESULT or TEXT_DOCUMENT_TEXT not in names:
        return
    col = rb.column(TEXT_DOCUMENT_TEXT)
    for i, seq in enumerate(seqs):
        cell = col[i].as_py()
        if cell:
            yield path, int(seq), cell[0]


def _frame_rows(rb: Any, names: set[str], seqs: np.ndarray) -> Iterator[tuple[str, int, Any]]:
    """raw/frame rows as dicts: the JSON texts, and the depth's planes and size when present."""
    if not set(_FRAME_TEXT) <= names:
        return
    depth = set(_FRAME_DEPTH) <= names
    cols = {k: rb.column(k) for k in names if k in _FRAME_TEXT + _FRAME_DEPTH + _FRAME_BLOBS
            or k.startswith("depth_plane")}
    for i, seq in enumerate(seqs):
        row: dict[str, Any] = {}
        for k in _FRAME_TEXT + _FRAME_BLOBS + ("depth_encoding",) + (_FRAME_DEPTH[1:] if depth else ()):
            if k not in cols:
                continue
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


def _regions_only(got: dict[str, Any]) -> bool:
    """A format-3 frame whose ``raw/frame`` row came without its context JPEG: it holds every
    pixel the pipeline reads, so it replays (its replay logs a context made of those pixels)."""
    row = got.get(paths.RAW_FRAME)
    return row is not None and '"image_region"' in row.get("meta", "")


def _frame(seq: int, got: dict[str, Any], src: Path) -> RecordedFrame:
    """Rebuild the Frame from its raw rows: format 3's exact regions (``_frame_regions``) or
    format 2's whole frame."""
    import rerun as rr

    row = got[paths.RAW_FRAME]
    meta = json.loads(row["meta"])
    if isinstance(got.get(paths.RAW_IMAGE), bytes) or "image_region" in meta:
        return _frame_regions(seq, row, meta, got.get(paths.RAW_IMAGE), src)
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
    return _recorded(seq, meta, row, image, depth, step_mm=0.0)  # format 2: the float, as recorded


def _frame_regions(seq: int, row: dict[str, Any], meta: dict[str, Any], context: Any, src: Path) -> RecordedFrame:
    """Format 3: the image and depth exactly over their recorded regions; elsewhere the image is
    black and the depth NaN, and ``Frame.stored`` says so (a replay that reads there is failed
    as ``outside_recording``, ``ccs_pose.reach``)."""
    import cv2

    from ccs_pose.reach import Stored

    def bad(what: str) -> UserError:
        return UserError(f"{src}: frame {seq}: {what}")

    try:
        w, h = int(meta["width"]), int(meta["height"])
        regions = [None if meta.get(k) is None else Rect(*(int(v) for v in meta[k]))
                   for k in ("image_region", "depth_region")]
    except (KeyError, TypeError, ValueError):
        raise bad("raw frame has no readable size or regions") from None
    image = np.zeros((h, w, 3), np.uint8)
    blobs: dict[str, Any] = {}
    if regions[0] is not None:
        r = regions[0]
        key = "image_bgr" if row.get("image_bgr") is not None else "image_png"
        crop = (_bgr(row[key], r.width, r.height) if key == "image_bgr"
                else _png(row.get("image_png"), cv2.IMREAD_COLOR))
        if crop is None or crop.shape != (r.height, r.width, 3) or not r.inside_image(w, h):
            raise bad("raw image region unreadable or not of its size")
        image[r.y1:r.y2, r.x1:r.x2] = crop
        blobs[key] = row[key]
    depth = None
    step = float(meta.get("depth_step_mm") or 0.0)
    if meta.get("has_depth"):
        depth = np.full((h, w), np.nan, np.float32)
        r, encoding = regions[1], row.get("depth_encoding")
        if r is not None:
            blob = row.get("depth_zlib")
            if not isinstance(encoding, str) or not isinstance(blob, bytes) or not r.inside_image(w, h):
                raise bad("raw depth region missing or outside the image")
            try:
                depth[r.y1:r.y2, r.x1:r.x2] = decode_depth(encoding, [blob], int(r.width), int(r.height))
            except (ValueError, zlib.error) as e:
                raise bad(f"raw depth region unreadable ({e})") from None
            blobs.update(depth_encoding=encoding, depth_zlib=blob)
    tracker = meta.get("tracker")
    stored = Stored(regions[0], regions[1] if depth is not None else None,
                    context if isinstance(context, bytes) else None, "image/jpeg",
                    tracker if isinstance(tracker, dict) else None, blobs)
    return _recorded(seq, meta, row, image, depth, step_mm=step, stored=stored)


def _recorded(seq: int, meta: dict[str, Any], row: dict[str, Any], image: np.ndarray, depth: np.ndarray | None,
              step_mm: float, stored: Any = None) -> RecordedFrame:
    """The Frame a recorded row rebuilds: its image and depth, with the row's calibration,
    rectangles and metadata (``stored``: format 3's ``ccs_pose.reach.Stored``)."""
    rects, truth = json.loads(row["rects"]), meta.get("truth")
    frame = Frame(
        name=meta["name"], image=image, depth_mm=depth,
        intrinsics=Intrinsics.from_json(json.loads(row["calibration"])),
        rects=Rectangles(upper=None if rects["upper"] is None else Rect(*rects["upper"]),
                         lower=None if rects["lower"] is None else Rect(*rects["lower"])),
        index=int(meta["index"]), timestamp_s=meta.get("timestamp_s"),
        truth=None if truth is None else Truth.from_dict(truth), depth_step_mm=step_mm, stored=stored)
    return RecordedFrame(seq, frame, int(meta["capture_time_ns"]))


def _bgr(blob: Any, width: int, height: int) -> np.ndarray | None:
    """The image region's BGR bytes as an image; None unless they are exactly its size."""
    if not isinstance(blob, bytes) or width < 0 or height < 0 or len(blob) != width * height * 3:
        return None
    return np.frombuffer(blob, np.uint8).reshape(height, width, 3)


def _png(blob: Any, flags: int) -> np.ndarray | None:
    import cv2

    if not isinstance(blob, bytes) or not blob:
        return None
    return cv2.imdecode(np.frombuffer(blob, np.uint8), flags)


