"""Cut frames out of a recording into a self-contained one: what a bug report attaches.

The clip is the recording's own chunks for those frames (raw inputs, every view, the
results, the tracker's state before each frame), its recording properties (Params,
version, the recording machine's runtime) and the layout; nothing is re-encoded or
recomputed, so the clip replays exactly as the session did on those frames. Frames are
renumbered from 0 on the ``frame`` timeline (the reader streams them in that order); their
names, source indices and capture times stay, and the properties' ``note`` says where the
clip came from.

A clip that starts while a stack was held (``stack_frames``, on in live by default; ``ccs_pose.stack``) also
carries the raw inputs (``raw/frame`` only) of the stack's member frames as lead-in frames,
at frames -1, -2 ... before its first: the replay rebuilds from them the stack the first frame
ran with live (its recorded ``stack`` state), and never replays them as frames of their own.
"""

from __future__ import annotations

import re
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import UserError
from ..recording import paths

_SLICE = re.compile(r"^\s*(-?\d+)?\s*:\s*(-?\d+)?\s*(?::\s*(-?\d+)?\s*)?$")


def parse_frames(spec: str) -> slice:
    """``A:B`` (or ``A:B:STEP``) as a Python slice of the recording's frames; ``N`` alone is frame N."""
    if re.fullmatch(r"\s*-?\d+\s*", spec):
        i = int(spec)
        return slice(i, i + 1 if i != -1 else None)
    m = _SLICE.match(spec)
    if m is None:
        raise UserError(f"--frames {spec!r}: expected A:B as in Python slices (e.g. 10:70, -60:, :30, 5)")
    a, b, step = (None if g is None else int(g) for g in m.groups())
    if step == 0:
        raise UserError(f"--frames {spec!r}: the step cannot be 0")
    return slice(a, b, step)


@dataclass(frozen=True)
class ClipInfo:
    frames: int
    of: int
    first: int
    last: int
    out: Path
    lead_in: int = 0
    """Frames carried before the first as the stack it ran with (``_stack_members``)."""


def clip(src: Path, out: Path, spec: str) -> ClipInfo:
    """Write frames ``spec`` of ``src`` into ``out``; a one-line UserError for a bad slice or file."""
    from ..recording.blueprint import blueprint
    from ..recording.sinks import SinkOptions, open_session
    from .rrd import open_recording

    sel = parse_frames(spec)
    if out.exists() and out.resolve() == Path(src).resolve():
        raise UserError(f"{out}: that is the recording being clipped; write the clip to another file")
    with open_recording(src) as recording, tempfile.TemporaryDirectory(prefix="ccs-viz-clip-") as tmp:
        reader_path = str(_readable(Path(src), Path(tmp)))
        seqs = recorded_frames(reader_path)
        if not seqs:
            raise UserError(f"{src}: no raw inputs to clip (no frame was recorded)")
        chosen = seqs[sel]
        if not chosen:
            raise UserError(f"--frames {spec}: selects none of the {len(seqs)} frames of {src} "
                            f"(0..{len(seqs) - 1}, or negative from the end)")
        renumber = {s: k for k, s in enumerate(chosen)}
        lead_in = {s: s - chosen[0] for s in _stack_members(reader_path, chosen[0]) if s not in renumber}
        session = open_session(SinkOptions(save=out), f"clip {spec} of {Path(src).name}", blueprint())
        try:
            if lead_in:
                _copy(reader_path, session.rec, lead_in, raw_only=True)
            _copy(reader_path, session.rec, renumber)
            _note(session.rec, recording.properties, f"frames {spec} of {Path(src).name} "
                  f"(its frames {chosen[0]}..{chosen[-1]}, {len(chosen)} of {len(seqs)})")
        finally:
            session.close()
    return ClipInfo(len(chosen), len(seqs), chosen[0], chosen[-1], out, len(lead_in))


def _readable(src: Path, tmp: Path) -> Path:
    """What of ``src`` this process may read with Rerun's reader: the part a vetting child read
    safely (``rrd_vet``), and of that, when it is cut short, its complete messages."""
    from ..rerun_internals import complete_prefix
    from .rrd import _try_reader
    from .rrd_vet import copy_prefix, safe_copy

    path, safe = safe_copy(src, tmp)
    if safe is not None and safe <= 0:
        raise UserError(f"{src}: damaged beyond recovery (Rerun's reader crashes on its first message)")
    if _try_reader(path) is None:
        cut = complete_prefix(path)
        if cut is None:
            raise UserError(f"{src}: damaged beyond recovery (no complete message)")
        copy_prefix(path, tmp / ("complete-" + src.name), cut)
        path = tmp / ("complete-" + src.name)
    return path


def recorded_frames(path: str) -> list[int]:
    """The ``frame`` positions that hold raw inputs, in order."""
    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = RrdReader(path)
    from .rrd import chunks

    seen: set[int] = set()
    for chunk in chunks(reader).filter(content="/" + paths.RAW_FRAME, is_static=False):
        rb = chunk.to_record_batch()
        if "frame" in rb.schema.names:
            seen.update(int(v) for v in rb.column("frame").to_pylist() if v is not None and v >= 0)
    return sorted(seen)  # a clip's lead-in (frames < 0) is no frame of its own


def _stack_members(path: str, seq: int) -> list[int]:
    """The frames whose crops frame ``seq`` was averaged with live (its recorded ``stack``
    state, ``ccs_pose.stack.Stacker.state``); [] when it ran alone or the recording predates it."""
    import json

    from rerun.chunk import RrdReader

    from .rrd import LEAD_IN_MAX, chunks

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = RrdReader(path)
    for chunk in chunks(reader).filter(content="/" + paths.RAW_FRAME, is_static=False):
        rb = chunk.to_record_batch()
        if "frame" not in rb.schema.names or "meta" not in rb.schema.names:
            continue
        for i, s in enumerate(rb.column("frame").to_pylist()):
            if s != seq:
                continue
            cell = rb.column("meta")[i].as_py()
            try:
                state = json.loads(cell[0]).get("stack") if cell else None
                members = [int(m[0]) for m in state["members"]] if isinstance(state, dict) else []
            except (ValueError, TypeError, KeyError, IndexError, AttributeError):
                return []
            return [seq + d for d in members if -LEAD_IN_MAX <= d < 0]
    return []


FLUSH_BYTES = 8_000_000
"""The clip's rows are regrouped into chunks of many frames, up to this many bytes held at a time:
a session's file holds a chunk per entity and frame (its batcher flushes every frame), and
each chunk carries its own schema, which a clip of many small chunks would repeat."""


def _copy(path: str, rec: Any, renumber: dict[int, int], raw_only: bool = False) -> None:
    """Every static chunk, and the rows of the chosen frames of every temporal one, renumbered
    and regrouped per entity (and column set) into chunks of many frames. ``raw_only``: the
    ``raw/frame`` rows only, nothing static (a stack's lead-in, copied first so that the
    replay has read it all when the clip's first frame comes)."""
    import numpy as np
    import pyarrow as pa
    from rerun.chunk import Chunk, RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = RrdReader(path)
    keys = np.array(sorted(renumber), np.int64)
    values = np.array([renumber[k] for k in sorted(renumber)], np.int64)
    groups: dict[tuple[str, Any], list[Any]] = {}
    held = 0

    def flush() -> None:
        for (entity, _), batches in groups.items():
            schema = batches[0].schema  # the chunk-level metadata (its id) of the first, the columns of all
            rows = pa.concat_batches([pa.RecordBatch.from_arrays(b.columns, schema=schema) for b in batches])
            for c in Chunk.from_record_batch(rows, entity_path=entity):
                rec.send_chunks(c)
        groups.clear()

    from .rrd import chunks

    source = chunks(reader).filter(content="/" + paths.RAW_FRAME, is_static=False) if raw_only else reader.stream()
    for chunk in source:
        if chunk.is_static:
            rec.send_chunks(chunk)
            continue
        rb = chunk.to_record_batch()
        if "frame" not in rb.schema.names:
            continue  # nothing ccs-viz logs is off the frame timeline
        i = rb.schema.get_field_index("frame")
        frame = rb.column(i).to_numpy(zero_copy_only=False)
        keep = np.isin(frame, keys)
        if not keep.any():
            continue
        sub = rb.filter(pa.array(keep))
        new = values[np.searchsorted(keys, frame[keep])]
        sub = sub.set_column(i, rb.schema.field(i), pa.array(new, pa.int64()))
        columns = tuple((f.name, str(f.type), tuple(sorted((f.metadata or {}).items()))) for f in sub.schema)
        groups.setdefault((chunk.entity_path, columns), []).append(sub)
        held += sub.nbytes
        if held > FLUSH_BYTES:
            flush()
            held = 0
    flush()


def rebuild_stack(stacker: Any, frame: Any, seq: int, params: Any, rec: Any) -> bool:
    """A replay's first frame ``seq``: the stack it ran with live, rebuilt from the clip's lead-in
    (``ccs_pose.stack.restore_stack``), and the lead-in logged again into ``rec`` (None: nowhere)."""
    from ccs_pose.stack import restore_stack

    if not restore_stack(stacker, frame, seq, params):
        return False
    if rec is not None:
        send_lead_in(rec, frame.stored.lead_in, seq)
    return True


def send_lead_in(rec: Any, frames: dict[int, Any], seq: int) -> None:
    """The lead-in ``frames`` (by offset from frame ``seq``) logged again, ``raw/frame`` rows only:
    a replay of a clip saved to a file keeps what its first frame's stack is rebuilt from."""
    from ..recording.log import encode_raw, send_raw

    for d, frame in sorted(frames.items()):
        # a frame rebuilt from its recording: stored as it was recorded
        send_raw(rec, seq + d, 0, encode_raw(frame, 0), context=False)


def _note(rec: Any, props: dict[str, Any], where: str) -> None:
    """The recording's properties again (the last row is what readers take), noting the clip."""
    import rerun as rr

    note = str(props.get("note") or "")
    note = (note + "; " if note else "") + "clip: " + where
    rec.send_property(paths.PROPERTY, rr.AnyValues(**{**props, "note": note}))
