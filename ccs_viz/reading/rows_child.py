"""The reading child: the one process that runs Rerun's reader on a stranger's ``.rrd``.

``python -m ccs_viz.reading.rows_child FILE LAYOUT`` reads the file once and writes, on its stdout
(``rows_wire``), what a replay reads of it, as it reads: the recording stores, the recording
properties, then every row of the frames' raw inputs, the dropped frames and the logged
results (``Layout.row_entities``), decoded to texts, numbers and bytes; last an ``end`` message (with
the reader's error, if it stopped at one). The replaying process (``rows_stream``) rebuilds
frames and runs the pipeline on them meanwhile, on the other core.

Why a child: Rerun 0.41's reader aborts the process on some damage (a crafted or bit-flipped
Arrow buffer, found by ``ccs-viz bench fuzz rrd``), which no ``except`` can catch. Here an abort
ends the child, never the replay: the rows sent before it stand (every frame before the
damage replays) and the replay says where it stopped. A chunk Arrow calls invalid ends the
reading the same way, before any value of it is touched. The child imports only Rerun's
bindings and PyArrow (``rerun_internals.Reader``): its start-up is what the first frame waits for.

A file cut short (no footer, a message cut in half) is read as far as its complete messages
go (``rerun_internals.complete_prefix``), a copy of that prefix in a temporary folder.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterator

from ..rerun_internals import (
    ENCODED_IMAGE_BLOB,
    IMAGE_BUFFER,
    IMAGE_FORMAT,
    TEXT_DOCUMENT_TEXT,
    Reader,
    complete_prefix,
    is_panic,
    is_rerun_column,
    property_entity,
)
from .rows_wire import Raw, encode

TYPE_CHECKING = False
if TYPE_CHECKING:  # not imported at run time: the child starts without ``typing`` and ``pathlib``
    from pathlib import Path
    from typing import Any

_DTYPES = {"uint8": "|u1", "uint16": "<u2", "uint32": "<u4", "float": "<f4", "int8": "|i1", "int16": "<i2",
           "int32": "<i4", "int64": "<i8", "uint64": "<u8", "double": "<f8"}
"""Arrow's primitive types as NumPy dtype strings (``Raw``)."""


class Layout:
    """The entities a replay reads (``ccs_viz.recording.paths``' names, handed to the child on its
    command line: it need not import the ``ccs_pose`` package that ``paths`` does)."""

    def __init__(self, RAW_IMAGE: str, RAW_FRAME: str, RAW_DROPPED: str, RESULT: str,  # noqa: N803
                 PROPERTY: str, END_PROPERTY: str, DEPTH_PLANES: dict[str, int],  # noqa: N803
                 CONTEXT: str = "camera/image/context") -> None:  # noqa: N803
        self.RAW_IMAGE, self.RAW_FRAME, self.RAW_DROPPED, self.RESULT = RAW_IMAGE, RAW_FRAME, RAW_DROPPED, RESULT
        self.CONTEXT = CONTEXT
        self.PROPERTY, self.END_PROPERTY, self.DEPTH_PLANES = PROPERTY, END_PROPERTY, dict(DEPTH_PLANES)

    @staticmethod
    def of_paths() -> Layout:
        from ..recording import paths

        return Layout(paths.RAW_IMAGE, paths.RAW_FRAME, paths.RAW_DROPPED, paths.RESULT, paths.PROPERTY,
                      paths.END_PROPERTY, dict(paths.DEPTH_PLANES), paths.CONTEXT)

    def to_json(self) -> str:
        return json.dumps(vars(self))

    @property
    def property_entities(self) -> tuple[str, str]:
        return property_entity(self.PROPERTY), property_entity(self.END_PROPERTY)

    @property
    def row_entities(self) -> tuple[str, ...]:
        """The entities whose temporal rows a replay reads (frames, dropped frames, results; the
        context image where the recordings before held it and where it is now)."""
        return tuple("/" + p for p in (self.RAW_IMAGE, self.CONTEXT, self.RAW_FRAME, self.RAW_DROPPED, self.RESULT))

_FRAME_TEXT = ("meta", "calibration", "rects")
_FRAME_DEPTH = ("depth_encoding", "depth_width", "depth_height")
_FRAME_BLOBS = ("image_bgr", "image_png", "depth_zlib")
"""Format 3: the exact regions (the image its BGR bytes or, before, a PNG; the depth
``log.encode_depth``'s blob)."""


def messages(path: str | Path, layout: Layout, alone: bool = False) -> Iterator[bytes]:
    """The child's messages for ``path``, in order (``rows_wire``), ``end`` last; ``alone``: in
    the child, whose reader may do without the ``rerun`` package (``rerun_internals.Reader``)."""
    tmp: list[str] = []  # a folder for the complete part of a file cut short, made when needed
    try:
        yield from _messages(str(path), layout, alone, tmp)
    finally:
        if tmp:
            import shutil

            shutil.rmtree(tmp[0], ignore_errors=True)


def _messages(path: str, layout: Layout, alone: bool, tmp: list[str]) -> Iterator[bytes]:
    """``messages``; ``tmp`` gets the folder it makes, if it makes one."""
    try:
        reader, cut = _reader(path, tmp, alone)
    except _Refused as e:
        yield encode("end", error=str(e), refused=True)
        return
    yield encode("stores", apps=reader.recordings(), cut=cut)
    error = None
    try:
        yield from _rows(reader, layout)
    except _Invalid as e:
        error = str(e)
    except Exception as e:  # noqa: BLE001 - a reader error (lz4, IPC): what came before stands
        error = _text(e)
    except BaseException as e:  # pyo3's PanicException (a panic in Rerun's reader)
        if not is_panic(e):
            raise
        error = "Rerun's reader panicked: " + _text(e)
    yield encode("end", error=error)


class _Refused(Exception):
    """The file does not open at all (the replaying process says "damaged beyond recovery")."""


class _Invalid(Exception):
    """A chunk whose Arrow data is not valid: not touched, reading ends there."""


def _reader(path: str, tmp: list[str], alone: bool) -> tuple[Reader, bool]:
    """Rerun's reader of the file, or of its complete messages when it is cut short; (reader, cut)."""
    try:
        return Reader(path, alone), False
    except Exception:  # noqa: BLE001 - RuntimeError for a cut file; a damaged one can raise others
        pass
    except BaseException as e:
        if not is_panic(e):
            raise
    n = complete_prefix(path)
    if n is None:
        raise _Refused("no complete message")
    import tempfile

    tmp.append(tempfile.mkdtemp(prefix="ccs-viz-read-"))
    prefix = os.path.join(tmp[0], "prefix.rrd")
    with open(path, "rb") as fi, open(prefix, "wb") as fo:
        fo.write(fi.read(n))
    try:
        return Reader(prefix, alone), True
    except Exception as e:  # noqa: BLE001
        raise _Refused(f"the Rerun reader refuses its complete part: {_text(e)}") from None
    except BaseException as e:
        if not is_panic(e):
            raise
        raise _Refused(f"Rerun's reader panicked: {_text(e)}") from None


def _rows(reader: Reader, layout: Layout) -> Iterator[bytes]:
    """The properties and rows, as messages. Through Rerun's footer (a file that has one) the
    properties are read first: its manifest orders chunks its own way."""
    chunks, footer = reader.chunks(list(layout.row_entities + layout.property_entities))
    if footer:
        props, _ = reader.chunks(list(layout.property_entities))
        for chunk in props:
            yield from _chunk_messages(chunk, layout, rows=False)
    for chunk in chunks:
        yield from _chunk_messages(chunk, layout, rows=True, props=not footer)
    yield encode("footer", footer=footer)


def _chunk_messages(chunk: Any, layout: Layout, rows: bool, props: bool = True) -> Iterator[bytes]:
    import pyarrow as pa

    entity = chunk.entity_path
    if entity in layout.property_entities:
        if not props:
            return
        out: dict[str, Any] = {}
        read_property(entity, lambda: _valid(chunk, pa), out, layout)
        yield encode("prop", values=out)
        return
    if not rows or chunk.is_static:
        return
    for path, seq, value in decode_chunk(entity, _valid(chunk, pa), layout):
        yield encode("row", p=path, s=seq, v=value)


def _valid(chunk: Any, pa: Any) -> Any:
    rb = chunk.to_record_batch()
    try:
        rb.validate(full=True)
    except pa.ArrowException as e:  # malformed Arrow data: not safe to touch from Python either
        raise _Invalid(f"invalid Arrow data in a chunk of {chunk.entity_path[:80]} ({_text(e)})") from None
    return rb


def _text(e: BaseException) -> str:
    return " ".join(str(e).split())[:160] or type(e).__name__


def read_property(entity: str, rb: Any, out: dict[str, Any], layout: Layout) -> None:
    """Fold one chunk's recording-property rows into ``out`` (``rb``: its record batch, made
    when needed): the ``ccs_viz`` property's last values, and ``closed`` when the session's
    closing property (``paths.END_PROPERTY``) is there."""
    prop, end = layout.property_entities
    if entity == end:
        out["closed"] = True
        return
    if entity != prop:
        return
    rb = rb() if callable(rb) else rb
    for name in rb.schema.names:
        if is_rerun_column(name):
            continue
        cell = rb.column(name)[rb.num_rows - 1].as_py()
        if cell:
            out[name] = cell[0]


# ----------------------------------------------------------------------------- decoding
def decode_chunk(entity: str, rb: Any, paths: Layout) -> Iterator[tuple[str, int, Any]]:
    """(entity path, frame sequence, value) of a chunk's rows on the ``frame`` timeline; arrays as
    their bytes (``Raw``), read from Arrow's buffers without NumPy."""
    path = entity.lstrip("/")
    names = set(rb.schema.names)
    if "frame" not in names:
        return
    seqs = rb.column("frame").to_pylist()
    rows = [(i, s) for i, s in enumerate(seqs) if isinstance(s, int)]
    if path in (paths.RAW_IMAGE, paths.CONTEXT):
        if ENCODED_IMAGE_BLOB in names:  # format 3: the context JPEG (handed on as RAW_IMAGE's)
            blobs = rb.column(ENCODED_IMAGE_BLOB)
            for i, seq in rows:
                cell = blobs[i]
                if cell.is_valid and len(cell):  # a list<uint8> cell: its bytes without a Python list
                    raw = _raw(cell.values[0].values)
                    if raw is not None:
                        yield paths.RAW_IMAGE, seq, raw.data
            return
        if IMAGE_BUFFER not in names or IMAGE_FORMAT not in names:
            return
        bufs, fmts = rb.column(IMAGE_BUFFER), rb.column(IMAGE_FORMAT)
        for i, seq in rows:
            b, f = bufs[i], fmts[i].as_py()
            if b.is_valid and len(b) and f:
                yield path, seq, (_raw(b.values[0].values), f[0])
        return
    if path == paths.RAW_FRAME:
        yield from _frame_rows(rb, names, rows, paths)
        return
    if path == paths.RAW_DROPPED:
        if "seqs" in names:
            col = rb.column("seqs")
            for i, seq in rows:
                yield path, seq, col[i].as_py() or []
        return
    if path != paths.RESULT or TEXT_DOCUMENT_TEXT not in names:
        return
    col = rb.column(TEXT_DOCUMENT_TEXT)
    for i, seq in rows:
        cell = col[i].as_py()
        if cell:
            yield path, seq, cell[0]


def _raw(arr: Any) -> Raw | None:
    """A primitive Arrow array's values (its data buffer, over its offset and length)."""
    dtype = _DTYPES.get(str(arr.type))
    buffers = arr.buffers()
    if dtype is None or len(buffers) < 2 or buffers[1] is None:
        return None
    size = arr.type.bit_width // 8
    return Raw(buffers[1].slice(arr.offset * size, len(arr) * size).to_pybytes(), dtype)


def _frame_rows(rb: Any, names: set[str], rows: list[tuple[int, int]], paths: Layout) -> Iterator[tuple[str, int, Any]]:
    """raw/frame rows as dicts: the JSON texts, and the depth's planes and size when present."""
    if not set(_FRAME_TEXT) <= names:
        return
    depth = set(_FRAME_DEPTH) <= names
    cols = {k: rb.column(k) for k in names if k in _FRAME_TEXT + _FRAME_DEPTH + _FRAME_BLOBS
            or k.startswith("depth_plane")}
    for i, seq in rows:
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
                row["depth_planes"] = [_raw(p.values) for p in planes]
        yield paths.RAW_FRAME, seq, row


def _pyarrow_alone() -> None:
    """PyArrow without NumPy (optional to it): it starts in a third of the time, and nothing here
    needs NumPy (arrays are sent as their bytes). A PyArrow that insists gets NumPy after all."""
    if "numpy" in sys.modules:
        return
    sys.modules["numpy"] = None  # type: ignore[assignment]
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        for name in [m for m in sys.modules if m == "numpy" or m.split(".")[0] == "pyarrow"]:
            del sys.modules[name]
        import pyarrow  # noqa: F401


def main(path: str, layout: str) -> None:
    _pyarrow_alone()
    out = sys.stdout.buffer
    for message in messages(path, Layout(**json.loads(layout)), alone=True):
        out.write(message)
    out.flush()
    os._exit(0)  # no teardown of Rerun's threads: the parent has all it needs


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
