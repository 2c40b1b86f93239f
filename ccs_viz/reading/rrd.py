"""Read a ccs-viz recording back: its Params and version, its raw Frames, its per-frame results.

Rerun's reader runs in a child process (``rows_child``), never here: it aborts on some damage,
and a replay must end in its frames and a one-line reason, not a dead process. The child reads
the file once and streams what a replay reads of it (properties, raw rows, dropped frames,
results) while this process rebuilds frames and runs the pipeline (``rows_stream``); this
process imports nothing of Rerun to replay (a replay that logs nowhere never loads it).

A ``.rrd`` cut short (a killed process, a full disk, a power loss) has no footer and ends
inside a message; the child reads its complete messages (``rerun_internals.complete_prefix``).
A frame counts as recovered when its raw rows made it into the file: ``raw/frame`` (metadata,
calibration, rectangles, the exact image and depth regions) and, in format 2, ``camera/image``
(the whole lossless image; format 3's is a JPEG for the views, taken when it is there); the
others are counted and dropped.

A recording is a stranger's file: reading it runs nothing and unpickles nothing (Arrow data in
the child, JSON texts and bytes here), every message length is checked against
``ccs_pose.limits`` before the reader sees the file, every error of the reader (a flipped bit
shows as "lz4 error", "Arrow IPC deserialization error", an abort as the child's death) ends
reading at the damage with what came before kept, and every value taken from the file
(parameters, format, runtime, frame numbers, a frame's fields) is validated with a one-line message.
"""

from __future__ import annotations

import json
import zlib
from collections import deque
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
from ..rerun_internals import CHANNEL_U8, COLOR_MODEL_BGR, STREAM_HEADER, MessageHeaders, is_panic, is_rrd

_BAD_VALUE = (ValueError, TypeError, KeyError, IndexError, AttributeError, OverflowError, RecursionError)
"""What rebuilding a frame from a file's values can raise (a JSON text that is not an object, a
missing key, a size that does not match its data): that frame is skipped with its reason."""

_RUNTIME_VALUE = 200
"""Longest runtime entry (a library's version, a CPU's name) kept from a recording, characters."""

_RAW = (paths.RAW_IMAGE, paths.RAW_FRAME)

LEAD_IN_MAX = 64
"""A clip's or a snapshot's lead-in frames sit at frames -1 .. -LEAD_IN_MAX, each at its offset
from the recording's first frame (``clip``, ``recording.snapshot``): the raw inputs of the stack
that first frame ran with (``Params.stack_frames`` is at most 64), read, never replayed."""

_HELD_BYTES = 256 << 20
"""Most bytes of rows held while looking ahead (for the properties on opening, for a first
frame in ``require_frames``): a file that makes this process wait longer is refused or read on."""


@dataclass(frozen=True)
class RecordedFrame:
    """One replayable frame: its position on the ``frame`` timeline and the Frame itself."""

    seq: int
    frame: Frame
    capture_ns: int


class _Pass:
    """One reading of the file by the child (``rows_stream.RowStream``), with the rows read
    ahead of whoever takes them (``held``)."""

    def __init__(self, path: Path) -> None:
        from .rows_stream import RowStream

        self.stream = RowStream(path)
        self.messages = iter(self.stream)
        self.held: deque[tuple[str, dict[str, Any]]] = deque()
        self.held_bytes = 0
        self.taken = False

    def next(self) -> tuple[str, dict[str, Any]] | None:
        if self.held:
            return self.held.popleft()
        return next(self.messages, None)

    def hold(self, kind: str, fields: dict[str, Any]) -> None:
        self.held.append((kind, fields))
        self.held_bytes += _size(fields.get("v"))


def _size(v: Any) -> int:
    if isinstance(v, (bytes, str)):
        return len(v)
    if isinstance(v, np.ndarray):
        return v.nbytes
    if isinstance(v, dict):
        return sum(_size(x) for x in v.values())
    if isinstance(v, list):
        return sum(_size(x) for x in v)
    return 8


@dataclass
class Recording:
    """An opened ccs-viz recording. Use as a context manager (it ends its reading child)."""

    path: Path
    properties: dict[str, Any]
    incomplete: int = 0
    """Frames seen with some but not all raw inputs (set after iterating ``frames()``)."""
    damage: str | None = None
    """Why reading stopped early inside the complete part of the file, if it did."""
    skipped: list[str] = field(default_factory=list)
    """Frames whose recorded values could not be rebuilt into a Frame, each with its reason."""
    _cut: bool = False
    """The file ends inside a message (read as far as its complete messages go)."""
    _footer: bool | None = None
    """Whether the file has Rerun's footer; None until a reading got there."""
    _params: Params | None = field(default=None, repr=False)
    _pass: _Pass | None = field(default=None, repr=False)
    _results_text: dict[int, str] | None = field(default=None, repr=False)
    """The results text by frame, kept by the last reading that reached the end."""
    _dropped: set[int] | None = field(default=None, repr=False)
    _lead_in: dict[int, Frame] = field(default_factory=dict, repr=False)
    """A clip's lead-in frames read so far, by their (negative) ``frame`` position."""

    @property
    def params(self) -> Params:
        """The recorded parameters, as the file held them when it was opened."""
        if self._params is None:
            try:
                self._params = Params.from_recorded(self.properties["params"])
            except (KeyError, ValueError, TypeError) as e:
                raise UserError(f"{self.path}: recorded parameters unreadable ({str(e).splitlines()[0]})") from None
        return self._params

    @property
    def version(self) -> str:
        return str(self.properties.get("version", "unknown"))[:40]

    @property
    def truncated_at(self) -> int | None:
        """File size when the file was cut short (inside a message, or between two without the
        session's closing property); None when complete. Known once a reading reached the end."""
        if not self._cut and self._footer is None and self._pass is not None and not self._pass.taken:
            self._drain()  # asked before any reading: read to the end now
        if self._cut or (self._footer is False and not self.properties.get("closed")):
            return self.path.stat().st_size
        return None  # complete, or not known (a reading stopped early: a replay interrupted)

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

        One reading (``_frames_pass``) takes the raw rows, the dropped frames and the logged
        results together (``results()`` then reads nothing); the child reads the file on its
        own core while the decoding of the next frames here (``zlib``, releasing the GIL) runs
        while the caller's pipeline works on this one (``ccs_viz.reading.prefetch``).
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
        dropped: set[int] = set()
        self.incomplete = 0
        self.skipped = []
        next_seq = 0
        self._lead_in = {}
        for path, seq, value in self._rows(_RAW + (paths.RAW_DROPPED,)):
            if seq < 0:  # a clip's lead-in: its regions are all a stack needs of it
                if path == paths.RAW_FRAME:
                    self._lead_in.update((rf.seq, rf.frame) for rf in self._rebuilt(seq, {path: value}))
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

    def _rebuilt(self, seq: int, got: dict[str, Any]) -> Iterator[RecordedFrame]:
        """The frame, or nothing (its reason in ``skipped``) when its recorded values do not make one."""
        try:
            rf = _frame(seq, got, self.path)
            limits.check_image_size(rf.frame.size[0], rf.frame.size[1], f"frame {seq}'s image")
            if seq >= 0 and self._lead_in:
                rf = _with_lead_in(rf, self._lead_in)
                self._lead_in = {}  # the clip's first frame holds them; none after it needs them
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
        if self._dropped is None:
            self._drain()
        return set(self._dropped or ())

    def require_frames(self) -> None:
        """A one-line error unless the file holds raw inputs (a frame's metadata at least)."""
        p = self._pass if self._pass is not None and not self._pass.taken else None
        if p is not None:  # look ahead in the reading the replay takes next
            for kind, fields in p.held:
                if kind == "row" and fields.get("p") == paths.RAW_FRAME:
                    return
            while p.held_bytes <= _HELD_BYTES:
                got = next(p.messages, None)
                if got is None:
                    break
                p.hold(*got)
                if got[0] == "row" and got[1].get("p") == paths.RAW_FRAME:
                    return
            if p.held_bytes > _HELD_BYTES:
                return  # no frame yet in all that: the replay finds out (no complete frame)
        else:
            for _ in self._rows((paths.RAW_FRAME,)):
                return
        raise UserError(f"{self.path}: no raw inputs to replay (no frame was recorded)")

    def results(self) -> dict[int, dict[str, Any]]:
        """The logged ``Trace.to_result()`` of every frame, by ``frame`` sequence (kept by a
        reading that reached the end, else read)."""
        if self._results_text is None:
            self._drain()
        out: dict[int, dict[str, Any]] = {}
        for seq, text in (self._results_text or {}).items():
            try:
                out[seq] = json.loads(text)
            except (json.JSONDecodeError, TypeError, RecursionError):
                raise UserError(f"{self.path}: frame {seq} has an unreadable result") from None
        return out

    def _drain(self) -> None:
        for _ in self._rows(()):
            pass

    def _rows(self, content: tuple[str, ...]) -> Iterator[tuple[str, int, Any]]:
        """(entity path, frame sequence, decoded value) of every data row of the entities
        ``content``, from the reading opened with the file (once), else a new one. Every reading
        keeps the results, the dropped frames, the properties and how it ended."""
        p = self._pass if self._pass is not None and not self._pass.taken else self._new_pass()
        p.taken = True
        results: dict[int, str] = {}
        dropped: set[int] = set()
        try:
            while (got := p.next()) is not None:
                kind, fields = got
                if kind != "row":
                    self._note(kind, fields)
                    continue
                path, seq, value = fields.get("p"), fields.get("s"), fields.get("v")
                if not isinstance(seq, int) or isinstance(seq, bool):
                    continue
                try:
                    if not -LEAD_IN_MAX <= seq < 0:
                        limits.check_frame_seq(seq, str(self.path))
                except limits.LimitError as e:
                    self.damage = f"stopped reading: {e}"
                    return
                if path == paths.RESULT and isinstance(value, str):
                    results[seq] = value
                elif path == paths.RAW_DROPPED and isinstance(value, list):
                    dropped.update(s for s in value if isinstance(s, int) and not isinstance(s, bool))
                if path in content:
                    yield path, seq, value
            if p.stream.error is not None:
                self.damage = f"stopped reading: {p.stream.error}"
            self._results_text, self._dropped = results, dropped
            self._footer = bool(self._footer)
        finally:
            p.stream.close()

    def _new_pass(self) -> _Pass:
        p = _Pass(self.path)
        while (got := next(p.messages, None)) is not None and got[0] != "stores":
            self._note(*got)
        return p

    def _note(self, kind: str, fields: dict[str, Any]) -> None:
        """A reading's message other than a row: the properties, the footer, how it ended."""
        if kind == "prop" and isinstance(fields.get("values"), dict):
            self.properties.update(fields["values"])
        elif kind == "footer":
            self._footer = bool(fields.get("footer"))
        elif kind == "end" and fields.get("error"):
            self.damage = f"stopped reading at a damaged message ({str(fields['error'])[:200]})"
            self._footer = bool(self._footer)

    def close(self) -> None:
        if self._pass is not None:
            self._pass.stream.close()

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
    _check_message_sizes(path)
    rec = Recording(path, {})
    try:
        return _open_checked(path, rec)
    except BaseException:
        rec.close()
        raise


def _open_checked(path: Path, rec: Recording) -> Recording:
    """Start the reading, take its stores and properties (rows before them are held), validate."""
    p = rec._pass = _Pass(path)
    _warm()
    stores = None
    while (got := next(p.messages, None)) is not None:
        kind, fields = got
        if kind == "stores":
            stores, rec._cut = fields.get("apps"), bool(fields.get("cut"))
        elif kind == "end" and fields.get("refused"):
            raise UserError(f"{path}: damaged beyond recovery ({str(fields.get('error'))[:200]})")
        elif kind == "row":
            p.hold(kind, fields)
            if "marker" in rec.properties or p.held_bytes > _HELD_BYTES:
                break
            continue
        else:
            rec._note(kind, fields)
            if kind == "end":
                p.hold(kind, fields)
        if kind == "prop" and "marker" in rec.properties:
            break
    if stores is None:
        why = p.stream.error or "no recording in it"
        raise UserError(f"{path}: damaged beyond recovery ({why}, on its first message)")
    if not isinstance(stores, list) or not stores:
        what = "cut short before any frame was written" if rec._cut else "holds no recording"
        raise UserError(f"{path}: {what}")
    if paths.APPLICATION_ID not in stores:
        raise UserError(f"{path}: not a ccs-viz recording (application {str(stores[0])[:60]!r})")
    if rec.properties.get("marker") != paths.MARKER:
        if rec.damage is not None or p.stream.error is not None:
            raise UserError(f"{path}: damaged before its recording properties "
                            f"({(p.stream.error or rec.damage or '')[:200]})")
        raise UserError(f"{path}: not a ccs-viz recording (no ccs-viz recording properties)")
    fmt = rec.properties.get("format", 0)
    if not isinstance(fmt, int) or fmt not in paths.READ_FORMATS:
        fmt = fmt if isinstance(fmt, int) else repr(fmt)[:20]
        raise UserError(f"{path}: recording format {fmt}, this ccs-viz reads formats "
                        f"{', '.join(map(str, paths.READ_FORMATS))}")
    rec.params  # noqa: B018 - validated now (a one-line UserError), not halfway through a replay
    return rec


def _warm() -> None:
    """While the child starts (its interpreter, PyArrow: a quarter of a second): import what a
    replay runs next (the pipeline, loaded lazily on its first frame), so that it overlaps the
    child's start-up instead of following it."""
    import ccs_pose.pipeline  # noqa: F401
    import ccs_pose.reach  # noqa: F401
    import ccs_pose.track  # noqa: F401


_HELD_FRAMES = 64
"""Complete frames ``frames()`` holds back waiting for a lost earlier one before it gives up on it."""


def _check_message_sizes(path: Path) -> None:
    """Refuse a file whose framing declares a message over ``limits.MAX_RRD_MESSAGE_BYTES``.

    Walks the message headers only (seeks, no reads of payloads), before Rerun's reader
    would allocate what a header asks for. Framing that stops making sense (a cut file,
    garbage) ends the walk: the recovery and the reader deal with that part.
    """
    with open(path, "rb") as f:
        for off, _, length in MessageHeaders(f):
            if length > limits.MAX_RRD_MESSAGE_BYTES:
                raise UserError(f"{path}: a message at byte {off} declares {length} bytes, over the "
                                f"{limits.MAX_RRD_MESSAGE_BYTES >> 20} MB ccs-viz reads")


def _reader_error(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return (text[:160] or type(e).__name__)


# ----------------------------------------------------------------------------- a file of our own
def is_complete(path: Path) -> bool:
    """Whether a file this process wrote is whole: Rerun's reader takes it, and it has Rerun's
    footer (older recordings) or the session's closing property (``paths.END_PROPERTY``): a
    footer-less file cut between two messages reads without an error. In this process: only
    for a file of its own (a stranger's is read by the child)."""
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


def chunks(reader: Any) -> Any:
    """A ``rerun.chunk.RrdReader``'s chunks, through its manifest when it has one (a complete
    file): only the chunks a filter keeps are then read; a file cut short is streamed."""
    try:
        return reader.store().stream()
    except RuntimeError:
        return reader.stream()


def _try_reader(path: Path) -> Any | None:
    import warnings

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
    from .rows_child import Layout, read_property

    layout = Layout.of_paths()
    out: dict[str, Any] = {}
    try:
        for chunk in chunks(reader).filter(content=list(layout.property_entities)):
            read_property(chunk.entity_path, chunk.to_record_batch, out, layout)
    except Exception:  # noqa: BLE001 - a damaged message further on: the properties before it stand
        pass
    except BaseException as e:
        if not is_panic(e):
            raise
    return out


def _regions_only(got: dict[str, Any]) -> bool:
    """A format-3 frame whose ``raw/frame`` row came without its context JPEG: it holds every
    pixel the pipeline reads, so it replays (its replay logs a context made of those pixels)."""
    row = got.get(paths.RAW_FRAME)
    return row is not None and '"image_region"' in row.get("meta", "")


def _frame(seq: int, got: dict[str, Any], src: Path) -> RecordedFrame:
    """Rebuild the Frame from its raw rows: format 3's exact regions (``_frame_regions``) or
    format 2's whole frame."""
    row = got[paths.RAW_FRAME]
    meta = json.loads(row["meta"])
    if isinstance(got.get(paths.RAW_IMAGE), bytes) or "image_region" in meta:
        return _frame_regions(seq, row, meta, got.get(paths.RAW_IMAGE), src)
    data, fmt = got[paths.RAW_IMAGE]
    if fmt.get("color_model") != COLOR_MODEL_BGR or fmt.get("channel_datatype") != CHANNEL_U8:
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
    tracker, stack = meta.get("tracker"), meta.get("stack")
    stored = Stored(regions[0], regions[1] if depth is not None else None,
                    context if isinstance(context, bytes) else None, "image/jpeg",
                    tracker if isinstance(tracker, dict) else None, blobs,
                    stack if isinstance(stack, dict) else None)
    return _recorded(seq, meta, row, image, depth, step_mm=step, stored=stored)


def _with_lead_in(rf: RecordedFrame, lead_in: dict[int, Frame]) -> RecordedFrame:
    """``rf`` with the lead-in frames its recorded stack names (``Stored.lead_in``, by offset),
    when it names any: what a replay rebuilds the stack from (``ccs_pose.stack.restore_stack``)."""
    from dataclasses import replace

    stored = rf.frame.stored
    state = getattr(stored, "stack", None)
    members = state.get("members") if isinstance(state, dict) else None
    if not isinstance(members, list):
        return rf
    found = {}
    for m in members:  # a lead-in frame sits at its offset from the first frame (``LEAD_IN_MAX``)
        d = m[0] if isinstance(m, list) and m else None
        if isinstance(d, int) and d in lead_in:
            found[d] = lead_in[d]
    if not found:
        return rf
    return RecordedFrame(rf.seq, replace(rf.frame, stored=replace(stored, lead_in=found)), rf.capture_ns)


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


