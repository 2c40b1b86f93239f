"""Which messages of a ``.rrd`` hold the rows a replay reads, so a replay reads only those.

A session's file has no footer (Rerun's manifest made a long session's memory grow with every
frame), so Rerun's reader would decode every chunk of it (the stage images, the point cloud,
the plots: 70 chunks a frame, 2 ms a frame with the GIL held) to hand over the four a replay
reads (``ROW_ENTITIES``). The vetting child (``rrd_vet``), which decodes every chunk anyway,
notes which chunks those are; ``plan`` finds their messages in the file's framing (the
recording's own ArrowMsgs, in order, told from the blueprint's by their store id), writes them
with the file's other messages into a small file of their own and reads it back: the plan
stands only when that file holds exactly those chunks, in order, by their ids. The parent then
reads the same bytes (``write_rows_file``) instead of the whole file. Rows read from the small
file and from the whole file are the same rows; any doubt (a damaged or odd file) means no
plan, and the whole file is read as before.
"""

from __future__ import annotations

import tempfile
import warnings
from pathlib import Path

from ..recording import paths
from ..rerun_internals import ARROW_MSG, MESSAGE_HEADER, STREAM_HEADER, MessageHeaders, arrow_msg_store, property_entity

ROW_ENTITIES = frozenset(["/" + p for p in (paths.RAW_IMAGE, paths.RAW_FRAME, paths.RAW_DROPPED, paths.RESULT)]
                         + [property_entity(paths.PROPERTY), property_entity(paths.END_PROPERTY)])
"""The entity paths whose rows ``reading.rrd`` reads for a replay (frames, results, properties)."""

_STORE_HEAD = 256
"""Bytes of an ArrowMsg's payload read to find its store id (an id is ~50 bytes)."""

Spans = list[tuple[int, int]]
"""(byte offset, length) of whole messages, in file order."""


def plan(readable: Path, chunks: list[tuple[str, bool]]) -> Spans | None:
    """The messages holding the chunks flagged True (``chunks``: every chunk of the recording in
    stream order, (id, wanted)), plus the file's non-Arrow messages; None when unsure."""
    spans = _spans(readable, [w for _, w in chunks])
    if spans is None:
        return None
    with tempfile.TemporaryDirectory(prefix="ccs-viz-rows-") as tmp:
        probe = Path(tmp) / "rows.rrd"
        write_rows_file(readable, probe, spans)
        if _chunk_ids(probe) != [cid for cid, w in chunks if w]:
            return None
    return spans


def write_rows_file(src: Path, dst: Path, spans: Spans) -> None:
    """``src``'s stream header and the messages ``spans`` into ``dst``."""
    with open(src, "rb") as fi, open(dst, "wb") as fo:
        fo.write(fi.read(STREAM_HEADER))
        for off, length in spans:
            fi.seek(off)
            fo.write(fi.read(length))


def _spans(readable: Path, wanted: list[bool]) -> Spans | None:
    """The messages: non-Arrow ones all, the recording's ArrowMsgs where ``wanted``."""
    kept: Spans = []
    arrow: list[tuple[int, int, bytes]] = []
    with open(readable, "rb") as f:
        head = f.read(STREAM_HEADER)
        headers = MessageHeaders(f)
        for off, kind, length in headers:
            if kind != ARROW_MSG:
                kept.append((off, MESSAGE_HEADER + length))
                continue
            f.seek(off + MESSAGE_HEADER)
            store = arrow_msg_store(f.read(min(length, _STORE_HEAD)))
            if store is None:
                return None
            arrow.append((off, MESSAGE_HEADER + length, store))
    if len(head) < STREAM_HEADER or not arrow:
        return None
    stores: dict[bytes, int] = {}
    for _, _, store in arrow:
        stores[store] = stores.get(store, 0) + 1
    recording = [s for s, n in stores.items() if n == len(wanted)]
    if len(recording) != 1:
        return None
    mine = [(off, n) for off, n, store in arrow if store == recording[0]]
    kept += [span for span, w in zip(mine, wanted) if w]
    return sorted(kept)


def _chunk_ids(path: Path) -> list[str] | None:
    from rerun.chunk import RrdReader

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return [c.id for c in RrdReader(str(path)).stream()]
    except Exception:  # noqa: BLE001 - the small file does not read: no plan
        return None
